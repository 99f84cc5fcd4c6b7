"""The FMU under test: opening it, its experiment and reference results, and the C
host scripts the checks share (toolchain/conformance)."""
import csv
import statistics
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from toolchain import fmi_host
from toolchain.references import LS_REF

PASS, FAIL, SKIP = "pass", "fail", "skip"
RTOL, ATOL = 1e-5, 1e-8          # reference results: |x − r| ≤ RTOL·|r| + ATOL·max(1, max|r|)
DEFAULT_STOP, DEFAULT_POINTS = 1.0, 100   # no DefaultExperiment: [start, start + 1 s], 100 steps
SHORT_STEPS = 20                 # the checks that replay a run use its first 20 steps
ODD_FOLDER = "odd name %20 ação"


class UnusableInput(Exception):
    """A path that is not an FMI 2.0 co-simulation FMU at all: one line, exit 2."""


@dataclass
class Outcome:
    check: str
    status: str
    evidence: str = ""


@dataclass
class Subject:
    """An FMU under test, unpacked, with the experiment the checks run."""

    path: Path
    workdir: Path
    unpacked: object
    start: float
    stop: float
    step: float
    reference: dict = None        # {"time": [...], column: [...]}
    reference_source: str = ""
    inputs: list = field(default_factory=list)   # [(time, variable, value)]
    host_error: str = None        # why the C host cannot load the binary, or None

    @property
    def description(self):
        return self.unpacked.description

    def variables(self, causality=None, kinds="rib"):
        return [v for v in self.description.modelVariables
                if (causality is None or v.causality == causality) and fmi_host.KINDS.get(v.type, "-") in kinds]

    @property
    def co_simulation(self):
        return self.description.coSimulation


# -- opening an FMU -------------------------------------------------------------------------
def _number(text):
    text = text.strip()
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)
    except ValueError:
        return None


def read_csv(data, what):
    """{"time": [...], column: [...]} of a CSV in the Reference FMUs' format (a header row,
    `time` first); columns that are not numbers (strings, binaries) are left out."""
    rows = list(csv.reader(data.decode("utf-8-sig").splitlines()))
    if not rows or not rows[0] or rows[0][0].strip() != "time":
        raise UnusableInput(f"{what}: not a results CSV (the first column must be 'time')")
    header = [h.strip() for h in rows[0]]
    columns = {name: [] for name in header}
    for number, row in enumerate(rows[1:], 2):
        if len(row) != len(header):
            raise UnusableInput(f"{what}: line {number} has {len(row)} fields, the header {len(header)}")
        for name, text in zip(header, row):
            columns[name].append(_number(text))
    if any(t is None for t in columns["time"]) or len(columns["time"]) < 1:
        raise UnusableInput(f"{what}: the time column is not numeric")
    return {name: values for name, values in columns.items() if all(v is not None for v in values)}


def _layered_references(folder):
    """(result CSV path, inputs CSV path) named by the FMI-LS-REF manifest, or Nones."""
    manifest = folder / LS_REF / "fmi-ls-manifest.xml"
    if not manifest.is_file():
        return None, None
    try:
        root = etree.parse(str(manifest), etree.XMLParser(resolve_entities=False)).getroot()
    except etree.XMLSyntaxError:
        return None, None
    found = {}
    for related in root.iter("Related"):
        source = related.get("source", "")
        if "/" in source or "\\" in source or ".." in source:
            continue
        found.setdefault(related.get("role"), folder / LS_REF / source)
    return found.get("result"), found.get("input")


def open_subject(path, workdir, reference=None, inputs=None, stop_time=None, step=None):
    """The Subject for `path`, or UnusableInput naming why it cannot be checked."""
    path = Path(path)
    if not path.is_file():
        raise UnusableInput(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise UnusableInput(f"{path}: not an FMU (not a zip archive)")
    try:
        unpacked = fmi_host.unpack(path, Path(workdir) / "fmu")
    except Exception as exc:   # fmpy and the zip reader raise plain exceptions
        raise UnusableInput(f"{path}: unreadable FMU ({exc})") from None
    md = unpacked.description
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise UnusableInput(f"{path}: not an FMI 2.0 co-simulation FMU (fmiVersion {md.fmiVersion})")
    experiment = md.defaultExperiment
    start = float(experiment.startTime) if experiment and experiment.startTime else 0.0
    stop = float(experiment.stopTime) if experiment and experiment.stopTime else start + DEFAULT_STOP
    interval = float(experiment.stepSize) if experiment and experiment.stepSize else None
    layered_result, layered_inputs = _layered_references(unpacked.folder)
    result_file = Path(reference) if reference else layered_result
    subject = Subject(path, Path(workdir), unpacked, start, stop, interval or (stop - start) / DEFAULT_POINTS)
    if result_file is not None:
        if not result_file.is_file():
            raise UnusableInput(f"{result_file}: no such reference file")
        subject.reference = read_csv(result_file.read_bytes(), str(result_file))
        subject.reference_source = str(reference) if reference else f"{LS_REF}/{result_file.name}"
        times = subject.reference["time"]
        subject.start, subject.stop = times[0], times[-1]
        if len(times) > 1:
            gaps = [b - a for a, b in zip(times, times[1:])]
            uniform = max(gaps) - min(gaps) <= 1e-6 * max(gaps)
            subject.step = (times[-1] - times[0]) / len(gaps) if uniform else statistics.median(gaps)
    inputs_file = Path(inputs) if inputs else layered_inputs
    if inputs_file is not None:
        subject.inputs = _inputs(subject, read_csv(inputs_file.read_bytes(), str(inputs_file)), inputs_file)
    if stop_time is not None:
        subject.stop = float(stop_time)
    if step is not None:
        subject.step = float(step)
    if not (subject.stop > subject.start and subject.step > 0):
        raise UnusableInput(f"{path}: the experiment [{subject.start:g}, {subject.stop:g}] s with step "
                            f"{subject.step:g} s is empty")
    return subject


def _inputs(subject, table, where):
    variables = {v.name: v for v in subject.variables("input")}
    rows = []
    for name, values in table.items():
        if name == "time":
            continue
        if name not in variables:
            raise UnusableInput(f"{where}: column '{name}' is not an input of the FMU")
        rows += [(t, variables[name], value) for t, value in zip(table["time"], values)]
    return sorted(rows, key=lambda row: row[0])


# -- the C host -----------------------------------------------------------------------------
def _run(subject, commands):
    return fmi_host.run_script(commands, env=fmi_host.clean_environment(home=subject.workdir))


def _crash(run):
    return f"the host process died with signal {-run.returncode}" if run.returncode < 0 else None


def _record(subject, slot=0):
    return subject.unpacked.record_commands(slot, subject.variables("output"))


def _simulate(subject, stop=None, folder=None, recorded=None):
    """Commands loading, recording (the outputs, or `recorded`), running [start, stop] with
    the subject's inputs, then freeing, in slot 0."""
    unpacked = subject.unpacked if folder is None else fmi_host.unpack(subject.path, folder)
    stop = subject.stop if stop is None else stop
    inputs = []
    if subject.inputs:
        table = subject.workdir / "inputs.txt"
        table.write_text("".join(f"{t!r} {fmi_host.KINDS[v.type]} {v.valueReference} {float(x)!r}\n"
                                 for t, v, x in subject.inputs))
        inputs = [f"inputs 0 {table}"]
    record = unpacked.record_commands(0, subject.variables("output") if recorded is None else recorded)
    return (unpacked.load(0) + record + inputs
            + [f"simulate 0 {subject.start.hex()} {stop.hex()} {subject.step.hex()}", "free 0", "unload 0"])


def _short_stop(subject):
    return min(subject.stop, subject.start + SHORT_STEPS * subject.step)


def _rows(run):
    return [line.split()[2:] for line in run.answers(0, "row")]


def _needs_host(subject, name):
    if subject.host_error:
        return Outcome(name, SKIP, "the C host cannot load the FMU (see 'loads in a host without Python')")
    return None


