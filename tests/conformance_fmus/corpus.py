"""Build the conformance tests' own FMUs (models.c) with gcc: six models, each with its
reference results in the FMI-LS-REF layer computed here from closed forms, and defective
or hostile copies with one defect each."""
import math
import subprocess
import zipfile
from pathlib import Path

import fmpy

HERE = Path(__file__).parent
LS_MANIFEST = """<?xml version="1.0" encoding="UTF-8"?>
<fmiReferences xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"
    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref" fmi-ls:fmi-ls-version="1.0.0-alpha.1">
    <Related type="text/csv" source="{name}_out.csv" role="result" description="Output of the default experiment"/>
{inputs}</fmiReferences>
"""
STEP = 0.1
WIDE = 300
TIMES = [round(n * STEP, 10) for n in range(11)]


def _real(vr, name, causality, variability="continuous", start=None):
    attributes = f' start="{start!r}"' if start is not None else ""
    initial = ' initial="exact"' if causality == "parameter" else ""
    return (f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"{initial}><Real{attributes}/></ScalarVariable>\n')


MODELS = {
    # name: (model number, variables, outputs as (index, dependencies), state capability)
    "Decay": (1, _real(0, "x", "output") + _real(1, "k", "parameter", "fixed", 1.0)
              + _real(2, "x0", "parameter", "fixed", 1.0), [(1, "")], True),
    "Passthrough": (2, _real(0, "real_in", "input", start=0.0) + _real(1, "real_out", "output")
                    + '    <ScalarVariable name="int_in" valueReference="0" causality="input" variability="discrete">'
                      '<Integer start="0"/></ScalarVariable>\n'
                    + '    <ScalarVariable name="int_out" valueReference="1" causality="output" variability="discrete">'
                      '<Integer/></ScalarVariable>\n'
                    + '    <ScalarVariable name="bool_in" valueReference="0" causality="input" variability="discrete">'
                      '<Boolean start="false"/></ScalarVariable>\n'
                    + '    <ScalarVariable name="bool_out" valueReference="1" causality="output" variability="discrete">'
                      '<Boolean/></ScalarVariable>\n', [(2, "1"), (4, "3"), (6, "5")], False),
    "Resource": (3, _real(0, "y", "output"), [(1, "")], False),
    "Countdown": (4, '    <ScalarVariable name="n" valueReference="0" causality="output" variability="discrete">'
                     '<Integer/></ScalarVariable>\n', [(1, "")], False),
    "Switch": (5, _real(0, "y", "output"), [(1, "")], False),
    # 300 inputs and 300 outputs: more values per row than any fixed table of 256
    "Wide": (6, "".join(_real(i, f"u{i + 1}", "input", start=0.5 * (i + 1)) for i in range(WIDE))
             + "".join(_real(WIDE + i, f"y{i + 1}", "output") for i in range(WIDE)),
             [(WIDE + i + 1, str(i + 1)) for i in range(WIDE)], False),
}
DEFECTS = {  # name: (defect number, model, the check that must name it, at which level)
    "reset_does_nothing": (1, "Decay", "fmi2Reset", "fail"),
    "state_not_restored": (2, "Decay", "FMU state", "fail"),
    # FMI 2.0 leaves these call sequences undefined: answering fmi2OK is no defect
    "negative_step_accepted": (3, "Decay", "fmi2DoStep arguments", "info"),
    "steps_in_any_state": (4, "Decay", "state machine", "info"),
    "communication_point_unchecked": (5, "Decay", "fmi2DoStep arguments", "info"),
    "off_the_reference": (6, "Decay", "reference results", "fail"),
    "state_claimed_without_capability": (7, "Passthrough", "FMU state", "info"),
    "hidden_direct_dependency": (8, "Passthrough", "direct dependencies", "fail"),
    "hidden_dependency_of_output_300": (8, "Wide", "direct dependencies", "fail"),
    "hangs_in_do_step": (9, "Decay", "state machine", "fail"),
    "exits_in_instantiate": (10, "Decay", "loads in a host without Python", "fail"),
    "crashes_where_undefined": (12, "Decay", "state machine", "warn"),
}
HELPER = 11   # leaves a process behind that holds the host's output open


def _inputs(t):
    return math.sin(3.0 * t), int(round(10 * t)) % 4, int(t >= 0.45)


def references(name):
    """(result rows, inputs rows or None): closed forms of what each model computes."""
    if name == "Decay":      # Euler in 0.01 s steps: x_n = 0.99^(10 n)
        return [("time", "x")] + [(t, 0.99 ** round(t / 0.01)) for t in TIMES], None
    if name == "Passthrough":   # inputs held over each step: the row at t_n shows u(t_{n-1})
        inputs = [("time", "real_in", "int_in", "bool_in")] + [(t, *_inputs(t)) for t in TIMES]
        rows = [("time", "real_out", "int_out", "bool_out")]
        rows += [(t, *_inputs(TIMES[max(0, i - 1)])) for i, t in enumerate(TIMES)]
        return rows, inputs
    if name == "Resource":
        return [("time", "y")] + [(t, 97.5) for t in TIMES], None
    if name == "Countdown":   # ends the simulation at 0.5 s
        return [("time", "n")] + [(t, round(t / 0.1)) for t in TIMES if t <= 0.5 + 1e-9], None
    if name == "Wide":        # the inputs at their start values, fed through
        return [("time", *(f"y{i + 1}" for i in range(WIDE)))] + [(t, *(0.5 * (i + 1) for i in range(WIDE)))
                                                                   for t in TIMES], None
    return [("time", "y")] + [(t, 1.0 if t >= 0.3 - 1e-12 else 0.0) for t in TIMES], None


def _csv(rows):
    return "".join(",".join(("true" if v is True else repr(v) if isinstance(v, float) else str(v)) for v in row) + "\n"
                   for row in rows)


def model_description(name, guid, defect=0):
    number, variables, outputs, capable = MODELS[name]
    if defect == 8:
        hidden = outputs[-1][0] if name == "Wide" else 2
        outputs = [(index, "") if index == hidden else (index, deps) for index, deps in outputs]
    structure = "".join(f'      <Unknown index="{i}" dependencies="{d}"/>\n' for i, d in outputs)
    flag = "true" if capable else "false"
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
            f'guid="{guid}" variableNamingConvention="flat" numberOfEventIndicators="0">\n'
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
            f'canGetAndSetFMUstate="{flag}" canSerializeFMUstate="{flag}"/>\n'
            f'  <DefaultExperiment startTime="0" stopTime="1" stepSize="{STEP}"/>\n'
            f'  <ModelVariables>\n{variables}  </ModelVariables>\n'
            f'  <ModelStructure>\n    <Outputs>\n{structure}    </Outputs>\n'
            f'    <InitialUnknowns>\n{structure}    </InitialUnknowns>\n  </ModelStructure>\n'
            f'</fmiModelDescription>\n')


def build(name, dest, defect=0, label=None):
    """Build the model `name` (with `defect`) into `dest/<label or name>.fmu`."""
    label = label or name
    number = MODELS[name][0]
    guid = "{%08d-0000-4000-8000-%012d}" % (number, defect)
    work = Path(dest) / f"build_{label}"
    binary = work / "binaries" / "linux64" / f"{name}.so"
    binary.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", f"-DMODEL={number}", f"-DDEFECT={defect}",
                    f'-DGUID="{guid}"', f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(HERE / "models.c"),
                    "-o", str(binary), "-lm"], check=True, capture_output=True)
    result, inputs = references(name)
    entries = {"modelDescription.xml": model_description(name, guid, defect),
               "extra/org.fmi-standard.fmi-ls-ref/fmi-ls-manifest.xml": LS_MANIFEST.format(
                   name=name, inputs=f'    <Related type="text/csv" source="{name}_in.csv" role="input"/>\n'
                   if inputs else ""),
               f"extra/org.fmi-standard.fmi-ls-ref/{name}_out.csv": _csv(result)}
    if inputs:
        entries[f"extra/org.fmi-standard.fmi-ls-ref/{name}_in.csv"] = _csv(inputs)
    if name == "Resource":
        entries["resources/value.txt"] = "97.5\n"
    target = Path(dest) / f"{label}.fmu"
    with zipfile.ZipFile(target, "w") as archive:
        for entry, text in entries.items():
            archive.writestr(entry, text)
        archive.write(binary, f"binaries/linux64/{name}.so")
    return target
