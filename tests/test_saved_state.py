"""Saved FMU states are hostile input (issue 33): crafted frames never crash a plain C host,
restored values must satisfy what fmi2SetReal would take, and the frame reader survives a
fuzz run under AddressSanitizer and UndefinedBehaviorSanitizer."""
import json
import struct
import subprocess
import zlib
from pathlib import Path

import pytest

from toolchain import fmi_host
from toolchain.export import export

ROOT = Path(__file__).resolve().parent.parent
FUZZ = ROOT / "tests" / "fuzz" / "state_frame.c"


def _frame(guid, payload, machine=4, time=0.0):
    """An fmurig state frame written here from the layout in fmucore/fmu_state.h."""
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


def test_the_frame_reader_survives_a_fuzz_run_under_asan_and_ubsan(tmp_path):
    """A bounded run here (20 000 inputs); longer by hand:
    `gcc -fsanitize=address,undefined -Ifmucore tests/fuzz/state_frame.c -o f && ./f 10000000 1`,
    or as a libFuzzer target with clang (see the file)."""
    program = tmp_path / "state_frame"
    subprocess.run(["gcc", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1",
                    f"-I{ROOT / 'fmucore'}", str(FUZZ), "-o", str(program)], check=True, capture_output=True)
    result = subprocess.run([str(program), "20000", "7"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "ok 20000 inputs" in result.stdout, result.stderr[-2000:]
