"""`fmurig validate`: the conformance battery on FMUs written for these tests
(tests/conformance_fmus, each with reference results from closed forms), on defective and
hostile copies with one defect each — every defect must be a finding naming it, at the
level FMI 2.0.4's words give it — and on what a user may hand it by mistake."""
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from conformance_fmus.corpus import DEFECTS, HELPER, MODELS, build

BIN = Path(sys.executable).parent


def validate(*arguments, timeout=600):
    return subprocess.run([str(BIN / "fmurig"), "validate", *map(str, arguments)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("corpus")
    return {name: build(name, dest) for name in MODELS}, dest


def _levels(stdout):
    """{check: level} of the lines `  LEVEL  CHECK: evidence`."""
    found = {}
    for line in stdout.splitlines():
        words = line.split(None, 1)
        if line.startswith("  ") and len(words) == 2 and words[0] in ("pass", "fail", "warn", "info", "skip"):
            found[words[1].split(":", 1)[0]] = words[0]
    return found


def test_the_corpus_passes_every_check_and_ci_reads_the_junit_file(corpus, tmp_path):
    fmus, dest = corpus
    result = validate("--dest", dest, "--junit", tmp_path / "junit.xml", "--report", tmp_path / "report.md")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{len(MODELS)} of {len(MODELS)} FMUs pass: 0 failed, 0 warned" in result.stdout
    suites = etree.parse(str(tmp_path / "junit.xml")).getroot()
    assert [s.get("name") for s in suites] == sorted(f"{name}.fmu" for name in MODELS)
    assert all(s.get("failures") == "0" and s.get("skipped") == "0" and int(s.get("tests")) == 12 for s in suites)
    report = (tmp_path / "report.md").read_text()
    assert all(f"## {name}.fmu" in report for name in MODELS)
    # each check is one line per FMU, printed as it ends
    assert result.stdout.count("  pass  reference results: ") == len(MODELS)
    assert "Countdown.fmu: experiment 0 to 0.5 s" in result.stdout    # ended by the FMU, a legal end
    # 300 values a row, a 301-column reference: no table of fixed size
    assert "3300 values of 300 variables" in result.stdout


@pytest.mark.parametrize("label", list(DEFECTS))
def test_every_defect_is_a_finding_that_names_it_at_the_standards_level(corpus, tmp_path, label):
    number, model, check, level = DEFECTS[label]
    fmu = build(model, tmp_path, number, label)
    result = validate(fmu, "--timeout", "2", "--junit", tmp_path / "junit.xml")
    levels = _levels(result.stdout)
    assert levels[check] == level, result.stdout
    others = {name: lv for name, lv in levels.items() if name != check and lv in ("fail", "warn")}
    assert others == {}, result.stdout
    assert result.returncode == (1 if level == "fail" else 0), result.stdout
    case = etree.parse(str(tmp_path / "junit.xml")).find(f".//testcase[@name='{check}']")
    assert (case.find("failure") is not None) == (level == "fail")
    if level == "warn":     # --strict: a warning fails the FMU too
        strict = validate(fmu, "--timeout", "2", "--strict")
        assert strict.returncode == 1 and "0 of 1 FMUs pass (strict)" in strict.stdout


def test_a_hang_is_a_finding_naming_the_call_within_its_time_limit(corpus, tmp_path):
    fmu = build("Decay", tmp_path, DEFECTS["hangs_in_do_step"][0], "hangs")
    began = time.monotonic()
    result = validate(fmu, "--timeout", "1")
    assert time.monotonic() - began < 60, result.stdout
    assert "  fail  state machine: fmi2DoStep in 'step complete': hangs in fmi2DoStep (no return after 1 s)" \
        in result.stdout
    assert "  skip  reference results: the FMU hangs in fmi2DoStep" in result.stdout


def test_an_fmu_that_ends_its_host_is_a_finding_not_a_pass_on_zero_rows(corpus, tmp_path):
    fmu = build("Decay", tmp_path, DEFECTS["exits_in_instantiate"][0], "exits")
    result = validate(fmu)
    assert result.returncode == 1
    assert "  fail  loads in a host without Python: loading and instantiating: the FMU ended the host process " \
           "from fmi2Instantiate (exit status 0)" in result.stdout
    assert "  pass  reference results" not in result.stdout and "  pass  fmi2Reset" not in result.stdout


def test_a_helper_process_holding_the_output_open_neither_hangs_validate_nor_survives_it(corpus, tmp_path):
    fmu = build("Decay", tmp_path, HELPER, "helper")
    began = time.monotonic()
    result = validate(fmu, timeout=300)
    assert time.monotonic() - began < 120
    assert result.returncode == 0, result.stdout
    assert _alive("fmurig-helper") == [], "helpers outlived their host's session"


def _alive(name, within=10.0):
    """Processes named `name` that are still running (not zombies) after `within` seconds:
    a killed process stays listed until its new parent reaps it."""
    deadline = time.monotonic() + within
    while True:
        pids = subprocess.run(["pgrep", "-x", name], capture_output=True, text=True).stdout.split()
        running = [p for p in pids if subprocess.run(["ps", "-o", "stat=", "-p", p], capture_output=True,
                                                     text=True).stdout.strip()[:1] not in ("Z", "")]
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(0.2)


def test_a_model_identifier_that_leads_outside_the_fmu_is_a_finding_and_nothing_is_loaded(corpus, tmp_path):
    fmus, _ = corpus
    planted = tmp_path / "evil.c"
    marker = tmp_path / "constructor_ran"
    planted.write_text(f'#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
                       f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    (tmp_path / "lib").mkdir()
    subprocess.run(["gcc", "-shared", "-fPIC", str(planted), "-o", str(tmp_path / "lib" / "evil.so")], check=True)
    # unpacked into <work>/<n>/fmu/: binaries/linux64/../../../../../lib/evil reaches tmp_path/lib from anywhere
    relative = "../" * 40 + str(tmp_path / "lib" / "evil").lstrip("/")
    evil = _without(fmus["Decay"], tmp_path / "Evil.fmu",
                    edit=lambda data: data.replace(b'modelIdentifier="Decay"', f'modelIdentifier="{relative}"'.encode()))
    result = validate(evil)
    assert result.returncode == 1
    assert "  fail  model description: " in result.stdout and "is not a plain name" in result.stdout
    assert "  fail  loads in a host without Python: the modelIdentifier" in result.stdout
    assert not marker.exists()


@pytest.mark.parametrize("arguments, message", [
    (("--step", "1e-300"), "communication steps; at most 1,000,000"),
    (("--stop-time", "1e300"), "communication steps; at most 1,000,000"),
])
def test_absurd_experiments_are_refused_up_front(corpus, tmp_path, arguments, message):
    fmus, _ = corpus
    result = validate(fmus["Decay"], *arguments, timeout=60)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_binary_needing_a_library_this_machine_lacks_is_a_warning_not_a_defect(corpus, tmp_path):
    """A missing system library is the machine's, not the FMU's: the FMU cannot be checked
    here, which is said, and it is not failed."""
    fmus, _ = corpus
    (tmp_path / "dep.c").write_text("int helper(void) { return 1; }\n")
    subprocess.run(["gcc", "-shared", "-fPIC", str(tmp_path / "dep.c"), "-o", str(tmp_path / "libabsent.so")],
                   check=True)
    import fmpy
    binary = tmp_path / "Decay.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-DMODEL=1", "-DDEFECT=0", '-DGUID="{00000001-0000-4000-8000-000000000000}"',
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-Wl,--no-as-needed", f"-L{tmp_path}", "-labsent",
                    str(Path(__file__).parents[1] / "conformance_fmus" / "models.c"), "-o", str(binary), "-lm"], check=True)
    (tmp_path / "libabsent.so").unlink()
    needing = tmp_path / "Needing.fmu"
    with zipfile.ZipFile(fmus["Decay"]) as source, zipfile.ZipFile(needing, "w") as copy:
        for item in source.infolist():
            copy.writestr(item, binary.read_bytes() if item.filename.endswith("Decay.so") else source.read(item))
    result = validate(needing)
    assert result.returncode == 0, result.stdout
    assert "  warn  loads in a host without Python: the binary needs what this machine lacks (libabsent.so" \
        in result.stdout
    assert "  skip  state machine: the C host cannot load the FMU" in result.stdout


def test_an_ssp_is_named_as_a_system_not_an_unreadable_fmu(tmp_path):
    archive = tmp_path / "system.ssp"
    with zipfile.ZipFile(archive, "w") as ssp:
        ssp.writestr("SystemStructure.ssd", "<ssd/>")
    result = validate(archive)
    assert result.returncode == 2 and "an SSP archive (a system), not an FMU" in result.stderr


def test_a_reference_given_by_the_user_is_compared(corpus, tmp_path):
    fmus, _ = corpus
    off = tmp_path / "decay.csv"
    off.write_text("time,x\n0,1\n0.5,0.6\n1,0.366032341\n")     # 0.99^50 = 0.605, 0.99^100 = 0.366
    result = validate(fmus["Decay"], "--reference", off)
    assert result.returncode == 1
    assert "  fail  reference results: 'x' = 0.605006" in result.stdout and "t = 0.5 s" in result.stdout


def test_a_step_finer_than_the_reference_spacing_finds_every_reference_time(corpus):
    fmus, _ = corpus
    result = validate(fmus["Decay"], "--step", "0.05")
    assert "  pass  reference results: 11 values of 1 variables at 11 points" in result.stdout, result.stdout


def test_at_an_event_either_row_of_the_reference_is_accepted(corpus, tmp_path):
    fmus, _ = corpus
    event = tmp_path / "switch.csv"      # y jumps 0 -> 1 at 0.3 s: the reference gives both limits
    event.write_text("time,y\n" + "".join(f"{t},{y}\n" for t, y in
                                         [(0, 0), (0.1, 0), (0.2, 0), (0.3, 0), (0.3, 1), (0.4, 1), (0.5, 1)]))
    result = validate(fmus["Switch"], "--reference", event)
    assert "  pass  reference results: 7 values" in result.stdout, result.stdout


def test_inputs_that_jump_are_applied_as_the_references_producer_did(corpus, tmp_path):
    fmus, _ = corpus
    inputs = tmp_path / "in.csv"      # real_in jumps from 1 to 2 at 0.5 s
    inputs.write_text("time,real_in\n0,1\n0.5,1\n0.5,2\n1,2\n")
    # the output at t shows the input held over the step before t
    fmpy_way = [(t, 2.0 if t > 0.5 + 1e-9 else 1.0) for t in (0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)]
    fmusim_way = [(t, 2.0 if t > 0.6 + 1e-9 else 1.0) for t, _ in fmpy_way]
    for rows, way in ((fmpy_way, "after a jump from its time on (FMPy's way)"),
                      (fmusim_way, "before a jump at its time (fmusim's way)")):
        reference = tmp_path / "out.csv"
        reference.write_text("time,real_out\n" + "".join(f"{t},{y}\n" for t, y in rows))
        result = validate(fmus["Passthrough"], "--reference", reference, "--inputs", inputs)
        assert "  pass  reference results: 11 values" in result.stdout and way in result.stdout, result.stdout


def test_a_reference_without_inputs_says_whose_inputs_drive_the_fmu(corpus, tmp_path):
    fmus, _ = corpus
    with zipfile.ZipFile(fmus["Passthrough"]) as fmu:
        reference = tmp_path / "out.csv"
        reference.write_bytes(fmu.read("extra/org.fmi-standard.fmi-ls-ref/Passthrough_out.csv"))
    result = validate(fmus["Passthrough"], "--reference", reference)
    assert "  note  --reference without --inputs: the inputs are the FMU's own " \
           "(extra/org.fmi-standard.fmi-ls-ref/Passthrough_in.csv)" in result.stdout
    assert result.returncode == 0, result.stdout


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


def test_an_fmu_with_a_broken_layer_or_model_description_gets_findings_not_a_refusal(corpus, tmp_path):
    fmus, _ = corpus
    layer = "extra/org.fmi-standard.fmi-ls-ref/Decay_out.csv"
    broken_layer = tmp_path / "layer.fmu"
    with zipfile.ZipFile(fmus["Decay"]) as source, zipfile.ZipFile(broken_layer, "w") as copy:
        for item in source.infolist():
            copy.writestr(item, b"x,time\n1,2\n" if item.filename == layer else source.read(item))
    result = validate(broken_layer)
    assert result.returncode == 0 and "  warn  reference results: the FMU's reference layer cannot be used" \
        in result.stdout, result.stdout + result.stderr
    unreadable = _without(fmus["Decay"], tmp_path / "md.fmu",
                          edit=lambda data: data.replace(b'valueReference="1"', b'valueReference="one"'))
    result = validate(unreadable)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "  fail  model description: an FMI 2.0 co-simulation model description FMPy cannot read" in result.stdout
    assert "  skip  state machine: the model description cannot be read" in result.stdout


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
