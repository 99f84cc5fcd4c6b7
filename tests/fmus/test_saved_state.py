"""Saved FMU states are hostile input: crafted frames never crash a plain C host,
restored values must satisfy what fmi2SetReal would take, and the frame reader survives a
fuzz run under AddressSanitizer and UndefinedBehaviorSanitizer."""
import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmurig.toolchain import fmi_host
from fmurig.toolchain.export import export

ROOT = Path(__file__).resolve().parents[2]
FUZZ = ROOT / "tests" / "fuzz" / "state_frame.c"


def _frame(guid, payload, machine=4, time=0.0):
    """An fmurig state frame written here from the layout in fmurig/fmu/fmu_state.h."""
    g = guid.encode()
    body = (b"fmurigST" + struct.pack("<II", 1, len(g)) + g + struct.pack("<IdQ", machine, time, len(payload))
            + payload)
    return body + struct.pack("<I", zlib.crc32(body))


def _unframe(data):
    g = struct.unpack_from("<I", data, 12)[0]
    machine, time, n = struct.unpack_from("<IdQ", data, 16 + g)
    return data[16:16 + g].decode(), machine, time, data[16 + g + 20:16 + g + 20 + n]


@pytest.fixture(scope="module")
def system(fmu_dir, tmp_path_factory):
    return export(fmu_dir / "quadrotor_identified_pid.ssp", output=tmp_path_factory.mktemp("exported") / "q.fmu")


@pytest.mark.parametrize("which", ["Camera", "system"])
@pytest.mark.parametrize("size", [21, 24, 36])
def test_a_frame_declaring_a_guid_longer_than_itself_is_refused_without_a_crash(fmu_dir, system, tmp_path, which,
                                                                              size):
    path = system if which == "system" else fmu_dir / "Camera.fmu"
    unpacked = fmi_host.unpack(path, tmp_path / "fmu")
    crafted = bytearray(size)
    crafted[:8] = b"fmurigST"
    struct.pack_into("<II", crafted, 8, 1, size - 12)     # the GUID runs past the end
    (tmp_path / "crafted.bin").write_bytes(bytes(crafted))
    run = fmi_host.run_script(unpacked.load(0) + ["initialize 0 0 1", f"restore 0 {tmp_path / 'crafted.bin'}",
                                                  "step 0 0 0.002", "free 0"],
                              env=fmi_host.clean_environment(home=tmp_path), timeout=120)
    assert run.finished, run.describe()
    assert "status 0 fmi2DeSerializeFMUstate 3" in run.lines
    assert "ok 0 step" in run.lines          # the instance goes on with its own state


def _camera_state(fmu_dir, tmp_path):
    """A Camera state saved after initialization, before its clock starts."""
    unpacked = fmi_host.unpack(fmu_dir / "Camera.fmu", tmp_path / "fmu")
    saved = tmp_path / "state.bin"
    run = fmi_host.run_script(unpacked.load(0) + ["initialize 0 0 1", f"save 0 {saved}", "free 0"],
                              env=fmi_host.clean_environment(home=tmp_path))
    assert "ok 0 save" in run.lines, run.describe()
    return unpacked, saved.read_bytes()


def _edited(data, name, value):
    guid, machine, time, payload = _unframe(data)
    version, tree = json.loads(payload)
    entry = next(e for e in tree if e[0] == name)
    entry[1] = value
    return _frame(guid, json.dumps([version, tree], separators=(",", ":")).encode(), machine, time)


@pytest.mark.parametrize("name, value, message", [
    ("rho_az", ["F", "nan"], "'rho_az' is not finite"),
    ("rho_az", -5.0, "parameter 'rho_az' = -5 must be in (0, 1.5708)"),
    ("noise_level", -1.0, "parameter 'noise_level' = -1 must be >= 0"),
    ("sample_period", "fast", "'sample_period' is a str, not a float"),
])
def test_a_restored_state_is_checked_like_set_values_and_a_refused_one_changes_nothing(fmu_dir, tmp_path, name,
                                                                                     value, message):
    unpacked, data = _camera_state(fmu_dir, tmp_path)
    crafted = tmp_path / "crafted.bin"
    crafted.write_bytes(_edited(data, name, value))
    outputs = " ".join(str(v.valueReference) for v in unpacked.outputs() if v.type == "Real")
    head = unpacked.load(0) + ["initialize 0 0 1"]
    tail = ["step 0 0 0.04", f"get 0 r {outputs}", "free 0"]
    env = fmi_host.clean_environment(home=tmp_path)
    refused = fmi_host.run_script(head + [f"restore 0 {crafted}"] + tail, env=env)
    untouched = fmi_host.run_script(head + tail, env=env)
    assert "status 0 fmi2DeSerializeFMUstate 3" in refused.lines or "status 0 fmi2SetFMUstate 3" in refused.lines
    assert any(message in line for line in refused.logs), refused.logs
    assert refused.answers(0, "values") == untouched.answers(0, "values")


def test_a_sample_period_that_would_never_end_a_step_is_an_error_not_a_hang(fmu_dir, tmp_path):
    unpacked, data = _camera_state(fmu_dir, tmp_path)
    crafted = tmp_path / "crafted.bin"
    crafted.write_bytes(_edited(data, "sample_period", 1e-300))
    run = fmi_host.run_script(unpacked.load(0) + ["initialize 0 0 1", f"restore 0 {crafted}", "step 0 0 0.04",
                                                  "free 0"],
                              env=fmi_host.clean_environment(home=tmp_path), timeout=60, watchdog=20)
    assert run.finished, run.describe()
    assert "status 0 fmi2DoStep 3" in run.lines
    assert any("samples of sample_period" in line for line in run.logs), run.logs


SANITIZERS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]


@pytest.mark.parametrize("target, sources, include", [
    ("state_frame", [FUZZ], "fmurig/fmu"),
    ("snapshot", [ROOT / "tests" / "fuzz" / "snapshot.c", ROOT / "fmurig" / "master" / "stepping.c"], "fmurig/master"),
])
def test_the_readers_of_saved_bytes_survive_a_fuzz_run_under_asan_and_ubsan(tmp_path, target, sources, include):
    """The FMU-state frame reader and the master core's snapshot reader, each on 20 000
    crafted and mutated inputs here; longer by hand (tests/fuzz/*.c say how, also as
    libFuzzer targets)."""
    program = tmp_path / target
    subprocess.run(["gcc", *SANITIZERS, f"-I{ROOT / include}", *map(str, sources), "-o", str(program), "-lm",
                    "-lpthread"], check=True, capture_output=True)
    result = subprocess.run([str(program), "20000", "7"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "ok 20000 inputs" in result.stdout, result.stderr[-2000:]


def _libasan():
    found = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    return found if found.startswith("/") and Path(found).exists() else None


@pytest.mark.slow
@pytest.mark.skipif(_libasan() is None, reason="gcc has no AddressSanitizer runtime here")
def test_the_shim_the_exported_loader_and_the_core_pass_the_fmi_checks_under_asan_and_ubsan(fmu_dir, tmp_path):
    """FMURIG_SANITIZE builds every fmurig binary with the sanitizers: a component FMU (the
    status shim and its state functions), an exported system (the loader and the master
    core) and the C host run the whole conformance battery — FMPy and libcosim with the
    runtime preloaded — and crafted state frames; a memory error or undefined behaviour
    aborts the host, which is a finding."""
    env = dict(os.environ, FMURIG_SANITIZE="address,undefined", ASAN_OPTIONS="detect_leaks=0:abort_on_error=1",
               UBSAN_OPTIONS="print_stacktrace=1", XDG_CACHE_HOME=str(tmp_path / "cache"))
    python = [sys.executable, "-c"]
    subprocess.run(python + [f"from fmurig.toolchain.build import build_all; build_all({str(tmp_path)!r}, names=['Camera'])"],
                   env=env, check=True, capture_output=True, timeout=600)
    subprocess.run(python + ["from fmurig.toolchain.export import export; export("
                             f"{str(fmu_dir / 'quadrotor_identified_pid.ssp')!r}, output={str(tmp_path / 'q.fmu')!r}, "
                             "reference=False)"], env=env, check=True, capture_output=True, timeout=600)
    preloaded = dict(env, LD_PRELOAD=_libasan())
    fmus = [tmp_path / "Camera.fmu", tmp_path / "q.fmu"]
    result = subprocess.run([str(Path(sys.executable).parent / "fmurig"), "validate", *map(str, fmus)], env=preloaded,
                            capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0 and "2 of 2 FMUs pass: 0 failed, 0 warned" in result.stdout, result.stdout
    crafted = tmp_path / "crafted.bin"
    crafted.write_bytes(b"fmurigST" + struct.pack("<II", 1, 24) + bytes(12))
    script = ("import sys; from fmurig.toolchain import fmi_host\n"
              "for path in sys.argv[1:-1]:\n"
              "    u = fmi_host.unpack(path, path + '.unpacked')\n"
              "    run = fmi_host.run_script(u.load(0) + ['initialize 0 0 1', f'restore 0 {sys.argv[-1]}', "
              "'step 0 0 0.002', 'free 0'], env=fmi_host.clean_environment(home=sys.argv[-1] + '.home'))\n"
              "    print(run.finished, 'status 0 fmi2DeSerializeFMUstate 3' in run.lines, run.describe())\n")
    (tmp_path / "crafted.bin.home").mkdir()
    restored = subprocess.run(python + [script, *map(str, fmus), str(crafted)], env=env, capture_output=True,
                              text=True, timeout=600)
    assert restored.returncode == 0, restored.stderr[-2000:]
    assert [line.split()[:2] for line in restored.stdout.splitlines()] == [["True", "True"]] * 2, restored.stdout
    plans = subprocess.run(python + [PLAN_FUZZ, str(tmp_path / "q.fmu"), str(tmp_path / "plans"), "200"], env=env,
                           capture_output=True, text=True, timeout=900)
    assert plans.returncode == 0 and plans.stdout.strip() == "200 plans, no crash", plans.stdout + plans.stderr[-2000:]


# The exported system's loader reads resources/plan.txt at fmi2Instantiate: mutated plans
# (numbers at their extremes, lines dropped, repeated, cut, swapped) must each be refused
# or taken, never crash the sanitized loader.
PLAN_FUZZ = """
import random, sys
from pathlib import Path
from fmurig.toolchain import fmi_host
fmu, folder, count = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
unpacked = fmi_host.unpack(fmu, folder / "fmu")
lines = (unpacked.folder / "resources" / "plan.txt").read_text().splitlines()
extremes = ["-1", "0", "2147483647", "4294967295", "-2147483649", "1e308", "nan", "-inf", "99999999999999", "0x1p-1074"]
rng = random.Random(5)
crashed = []
for n in range(count):
    plan = list(lines)
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(len(plan))
        words = plan[at].split()
        how = rng.randrange(5)
        if how == 0 and len(words) > 1:
            words[rng.randrange(1, len(words))] = rng.choice(extremes)
            plan[at] = " ".join(words)
        elif how == 1:
            del plan[at]
        elif how == 2:
            plan.insert(at, plan[at])
        elif how == 3:
            plan[at] = plan[at][:rng.randrange(len(plan[at]) + 1)]
        else:
            other = rng.randrange(len(plan))
            plan[at], plan[other] = plan[other], plan[at]
    variant = folder / f"v{n}"
    variant.mkdir()
    (variant / "plan.txt").write_text("\\n".join(plan) + "\\n")
    run = fmi_host.run_script(unpacked.load(0)[:1] + [f"instantiate 0 q {unpacked.guid} {variant.as_uri()}", "free 0"],
                              env=fmi_host.clean_environment(home=folder), timeout=120)
    if run.returncode < 0 or any(line.startswith("crashed ") for line in run.lines) or "Sanitizer" in run.stderr:
        crashed.append((n, run.describe()))
print(f"{count} plans, no crash" if not crashed else crashed[:3])
"""


@settings(max_examples=500, deadline=None)
@given(document=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=6),
                             lambda inner: st.lists(inner, max_size=5), max_leaves=40))
def test_the_python_state_reader_answers_any_document_with_a_state_or_a_state_error(document):
    """fmurig.fmu.state.restore, which every fmurig FMU runs on the payload of a frame: any
    JSON document (mostly malformed tagged values) is fields or StateError, never another
    exception."""
    from fmurig.fmu import state

    for data in (json.dumps(document).encode(), json.dumps([state.FORMAT, document]).encode(),
                 json.dumps([state.FORMAT, [["x", document]]]).encode()):
        try:
            state.restore(data, ("fmurig.models", "fmurig.fmu"))
        except state.StateError:
            pass
