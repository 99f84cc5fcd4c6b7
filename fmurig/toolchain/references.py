"""Reference results of the shipped FMUs, in the FMI-LS-REF layer every FMU carries.

Each model folder keeps `reference/<FMU>_out.csv` — the outputs over the FMU's
DefaultExperiment — and, for an FMU with inputs, `reference/<FMU>_in.csv`, the signal that
drives them (`drive`). The files are committed and reviewed: the build copies them into
`extra/org.fmi-standard.fmi-ls-ref/` and never writes them, so a change in the numbers
is a failing `fmurig validate` and a diff to read. After a deliberate change of a model,
rewrite them with `python -m fmurig.toolchain.references [FMU ...]` (FMPy runs each built FMU
in fmus/) and review the diff against the tests' independent references
(docs/conformance.md).
"""
import math
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu

LS_REF = "extra/org.fmi-standard.fmi-ls-ref"
FOLDER = "reference"
MAX_ROWS = 1000
AMPLITUDE = {"rad": 0.1, "m": 0.5, "V": 2.0, "N.m": 0.01, "rad/s": 0.2, "m/s2": 0.5, "N": 0.5}
MANIFEST = """<?xml version="1.0" encoding="UTF-8"?>
<fmiReferences
    xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"
    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"
    fmi-ls:fmi-ls-version="1.0.0-alpha.1">
    <Related type="text/csv" source="{name}_out.csv" role="result" description="Outputs of the default experiment"/>
{inputs}</fmiReferences>
"""


def experiment(md):
    """(start, stop, spacing): the DefaultExperiment, at most MAX_ROWS rows (a spacing that
    is a whole number of its steps)."""
    de = md.defaultExperiment
    start, stop, step = float(de.startTime or 0.0), float(de.stopTime), float(de.stepSize)
    steps = round((stop - start) / step)
    factor = math.ceil(steps / MAX_ROWS)
    return start, stop, step * factor


def drive(md):
    """The inputs' signal at the reference's communication points: each Real input swings
    around its start value once over the run (by 20 % of it plus a unit's typical
    amplitude), each Boolean is true for the first 80 % and false after, Integers stay."""
    start, stop, spacing = experiment(md)
    times = start + spacing * np.arange(round((stop - start) / spacing) + 1)
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    if not inputs:
        return None
    columns = [("time", np.float64)] + [(v.name, np.bool_ if v.type == "Boolean" else np.float64
                                         if v.type == "Real" else np.int32) for v in inputs]
    table = np.zeros(len(times), dtype=columns)
    table["time"] = times
    phase = 2.0 * math.pi * (times - start) / (stop - start)
    for v in inputs:
        base = float(v.start) if v.type == "Real" else v.start
        if v.type == "Real":
            table[v.name] = base + (0.2 * abs(base) + AMPLITUDE.get(v.unit, 0.1)) * np.sin(phase)
        elif v.type == "Boolean":
            table[v.name] = times < start + 0.8 * (stop - start)
        else:
            table[v.name] = int(base)
    return table


def _text(value):
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(int(value))


def csv_text(table):
    lines = [",".join(table.dtype.names)]
    lines += [",".join(_text(row[name]) for name in table.dtype.names) for row in table]
    return "\n".join(lines) + "\n"


def layer(folder, name):
    """{archive entry: bytes} of the FMI-LS-REF layer from the committed files of the FMU
    `name` in the model `folder`; empty if they are not there."""
    result, inputs = Path(folder) / FOLDER / f"{name}_out.csv", Path(folder) / FOLDER / f"{name}_in.csv"
    if not result.is_file():
        return {}
    entries = {f"{LS_REF}/{result.name}": result.read_bytes()}
    related = ""
    if inputs.is_file():
        entries[f"{LS_REF}/{inputs.name}"] = inputs.read_bytes()
        related = f'    <Related type="text/csv" source="{inputs.name}" role="input" description="Inputs of the default experiment"/>\n'
    entries[f"{LS_REF}/fmi-ls-manifest.xml"] = MANIFEST.format(name=name, inputs=related).encode()
    return entries


def write(fmu, folder):
    """Run the built `fmu` in FMPy over its reference experiment and write the files."""
    md = read_model_description(str(fmu))
    name = md.coSimulation.modelIdentifier
    start, stop, spacing = experiment(md)
    inputs = drive(md)
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type != "String"]
    result = simulate_fmu(str(fmu), start_time=start, stop_time=stop, output_interval=spacing, input=inputs,
                          output=outputs, validate=False)
    target = Path(folder) / FOLDER
    target.mkdir(exist_ok=True)
    (target / f"{name}_out.csv").write_text(csv_text(result))
    if inputs is not None:
        (target / f"{name}_in.csv").write_text(csv_text(inputs))
    return target / f"{name}_out.csv"


if __name__ == "__main__":
    from fmurig.toolchain.build import CATALOGUE, ROOT

    wanted = set(sys.argv[1:])
    for module, name in CATALOGUE:
        if not wanted or name in wanted:
            print("wrote", write(ROOT / "fmus" / f"{name}.fmu", ROOT.joinpath(*module.split(".")[:-1])))
