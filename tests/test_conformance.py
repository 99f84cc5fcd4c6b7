"""`fmurig validate` (issue 23): the conformance battery on FMUs written for these tests
(tests/conformance_fmus, each with reference results from closed forms), on defective
copies with one defect each — every defect must be a finding naming it — and on what a
user may hand it by mistake."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from conformance_fmus.corpus import DEFECTS, MODELS, build

BIN = Path(sys.executable).parent


def validate(*arguments, timeout=600):
    return subprocess.run([str(BIN / "fmurig"), "validate", *map(str, arguments)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("corpus")
    return {name: build(name, dest) for name in MODELS}, dest


def test_the_corpus_passes_every_check_and_ci_reads_the_junit_file(corpus, tmp_path):
    fmus, _ = corpus
    result = validate(*fmus.values(), "--junit", tmp_path / "junit.xml", "--report", tmp_path / "report.md")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "5 of 5 FMUs pass every check, 0 findings" in result.stdout
    suites = etree.parse(str(tmp_path / "junit.xml")).getroot()
    assert [s.get("name") for s in suites] == [f"{name}.fmu" for name in MODELS]
    assert all(s.get("failures") == "0" and s.get("skipped") == "0" and int(s.get("tests")) == 11 for s in suites)
    report = (tmp_path / "report.md").read_text()
    assert all(f"## {name}.fmu" in report for name in MODELS)
    # each check is one line per FMU, printed as it ends
    assert result.stdout.count("  pass  reference results: ") == 5
    assert "Countdown.fmu: experiment 0 to 0.5 s" in result.stdout    # ended by the FMU, a legal end


@pytest.mark.parametrize("label", list(DEFECTS))
def test_every_defect_is_a_finding_that_names_it(corpus, tmp_path, label):
    number, model, check = DEFECTS[label]
    fmu = build(model, tmp_path, number, label)
    result = validate(fmu, "--junit", tmp_path / "junit.xml")
    assert result.returncode == 1, result.stdout
    failed = [line for line in result.stdout.splitlines() if line.startswith("  fail  ")]
    assert failed and failed[0].startswith(f"  fail  {check}: "), result.stdout
    assert len(failed) == 1, failed
    case = etree.parse(str(tmp_path / "junit.xml")).find(f".//testcase[@name='{check}']")
    assert case.find("failure") is not None


def test_a_reference_given_by_the_user_is_compared(corpus, tmp_path):
    fmus, _ = corpus
    off = tmp_path / "decay.csv"
    off.write_text("time,x\n0,1\n0.5,0.6\n1,0.366032341\n")     # 0.99^50 = 0.605, 0.99^100 = 0.366
    result = validate(fmus["Decay"], "--reference", off)
    assert result.returncode == 1
    assert "  fail  reference results: 'x' = 0.605006" in result.stdout and "t = 0.5 s" in result.stdout


def _without(fmu, target, drop=(), edit=lambda data: data):
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        for item in source.infolist():
            if not any(item.filename.startswith(d) for d in drop):
                data = source.read(item)
                copy.writestr(item, edit(data) if item.filename == "modelDescription.xml" else data)
    return target


def test_an_fmu_without_default_experiment_or_reference_runs_on_the_documented_default(corpus, tmp_path):
    fmus, _ = corpus
    bare = _without(fmus["Decay"], tmp_path / "Decay.fmu", drop=("extra/",),
                    edit=lambda data: data.replace(b'  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>\n', b""))
    result = validate(bare)
    assert result.returncode == 0, result.stdout
    assert "experiment 0 to 1 s, step 0.01 s" in result.stdout
    assert "  skip  reference results: no reference results" in result.stdout


def test_a_stock_pythonfmu_fmu_is_named_as_needing_python_in_its_host(tmp_path):
    script = tmp_path / "Twice.py"
    script.write_text(
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class Twice(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.u, self.y = 1.0, 2.0\n"
        "        self.register_variable(Real('u', causality=Fmi2Causality.input))\n"
        "        self.register_variable(Real('y', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        self.y = 2.0 * self.u\n"
        "        return True\n")
    subprocess.run([str(BIN / "pythonfmu"), "build", "-f", str(script), "-d", str(tmp_path)], check=True,
                   capture_output=True, timeout=300)
    result = validate(tmp_path / "Twice.fmu")
    assert result.returncode == 1
    assert "  fail  loads in a host without Python: the binary needs a Python in its host process" in result.stdout
    assert "_Py_NoneStruct" in result.stdout
    assert "  skip  state machine: the C host cannot load the FMU" in result.stdout


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.fmu", "missing.fmu: no such file"),
    (lambda d: (d / "notes.fmu").write_text("hello") and d / "notes.fmu", "not an FMU (not a zip archive)"),
    (lambda d: _empty_zip(d / "empty.fmu"), "unreadable FMU"),
])
def test_unusable_input_is_one_line_and_exit_2(tmp_path, make, message):
    result = validate(make(tmp_path))
    assert result.returncode == 2 and result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def _empty_zip(path):
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "no model description")
    return path
