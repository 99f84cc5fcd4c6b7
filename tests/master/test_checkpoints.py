"""Checkpoints: `fmurig run --checkpoint-at T` saves the running system, `--resume` continues
it in a new process, and the tables from T on equal the uninterrupted run's bit for bit;
checkpoints that are damaged, altered, foreign or of another format are refused with exit
2 and one line."""
import hashlib
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmurig import master
from fmurig.master.checkpoints import MAGIC
from ssp_writer import ssd_text, write_archive

ROOT = Path(__file__).resolve().parents[2]


def _fmurig(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "fmurig", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)})


def _rows_from(table, time):
    """The CSV text of a table from `time` on, header first, exactly as written."""
    lines = Path(table).read_text().splitlines()
    return [lines[0]] + [line for line in lines[1:] if float(line.split(",", 1)[0]) >= time]


def _same_tables_from(full, resumed, time):
    tables = sorted(p.name for p in Path(full).glob("*.csv"))
    assert tables == sorted(p.name for p in Path(resumed).glob("*.csv")) and tables
    for name in tables:
        expected, got = _rows_from(Path(full) / name, time), (Path(resumed) / name).read_text().splitlines()
        assert got == expected, f"{name}: the resumed table differs from the uninterrupted run's after t = {time}"


def test_a_resumed_noisy_run_equals_the_uninterrupted_one_bit_for_bit(fmu_dir, tmp_path):
    """The issue's acceptance: pantilt_gyro_fuzzy, noisy set, 4 s, checkpoint at 2 s, resumed
    in a new process without naming the system."""
    archive = fmu_dir / "pantilt_gyro_fuzzy.ssp"
    full = _fmurig("run", archive, "--parameter-set", "noisy", "--stop-time", 4, "--checkpoint-at", 2,
                   "--output", tmp_path / "full")
    assert full.returncode == 0, full.stderr
    checkpoint = tmp_path / "full" / "checkpoints" / "2"
    assert checkpoint.read_bytes().startswith(MAGIC)
    resumed = _fmurig("run", "--resume", checkpoint, "--output", tmp_path / "resumed", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    _same_tables_from(tmp_path / "full", tmp_path / "resumed", 2.0)
    metadata = json.loads((tmp_path / "resumed" / "run.json").read_text())
    assert metadata["status"] == "completed" and metadata["resumed_from"]["time"] == 2.0
    assert metadata["parameter_set"] == "noisy" and metadata["seeds"] == \
        json.loads((tmp_path / "full" / "run.json").read_text())["seeds"]


@pytest.mark.parametrize("algorithm", ["feedthrough", "jacobi"])
def test_a_checkpoint_inside_a_camera_frame_resumes_exactly(fmu_dir, tmp_path, algorithm):
    """At t = 0.61 s the 40 ms camera and the 20 ms vision loop are in the middle of their
    steps: their outputs in flight are part of the snapshot. Resumed through the API to a
    later stop time than the checkpointed run's, against a run straight to it."""
    archive = fmu_dir / "pantilt_vision_pid.ssp"
    master.run(archive, stop_time=1.0, algorithm=algorithm, checkpoint_at=[0.3, 0.61],
               overrides={"Target.x_step_amp": 2.0, "Target.x_step_time": 0.5},
               output=tmp_path / "first", progress=None)
    straight = master.run(archive, stop_time=1.5, algorithm=algorithm,
                          overrides={"Target.x_step_amp": 2.0, "Target.x_step_time": 0.5},
                          output=tmp_path / "straight")
    assert sorted(p.name for p in (tmp_path / "first" / "checkpoints").iterdir()) == ["0.3", "0.61"]
    resumed = master.run(None, resume=tmp_path / "first" / "checkpoints" / "0.61", stop_time=1.5,
                         output=tmp_path / "resumed")
    _same_tables_from(straight.output, resumed.output, 0.61)
    assert resumed.metadata["algorithm"] == algorithm


def _damaged(checkpoint, tmp_path, how):
    data = bytearray(checkpoint.read_bytes())
    if how == "flipped byte":
        data[len(data) // 2] ^= 0x01
    elif how == "truncated":
        data = data[:len(data) // 3]
    elif how == "not a checkpoint":
        data = b"PK\x03\x04 a zip, say" + bytes(data[40:80])
    elif how in ("edited header", "other format", "header says tick 0"):
        at = len(MAGIC) + 8
        length = int.from_bytes(data[len(MAGIC):at], "little")
        header = json.loads(data[at:at + length])
        if how == "other format":
            header["format"] = 99
        elif how == "header says tick 0":
            header["tick"] = 0
        else:
            header["overrides"] = {"Camera.noise_level": 1.0}
        body = json.dumps(header).encode()
        data = bytearray(MAGIC + len(body).to_bytes(8, "little") + body + data[at + length:-32])
        if how != "edited header":   # the digest made right: refused on its content
            data += hashlib.sha256(data).digest()
        else:
            data += b"\0" * 32
    elif how == "snapshot of another plan":
        at = len(MAGIC) + 8
        length = int.from_bytes(data[len(MAGIC):at], "little")
        data = bytearray(data[:at + length] + b"FMRGSNP1" + (3).to_bytes(8, "little"))
        data += hashlib.sha256(data).digest()
    path = tmp_path / how.replace(" ", "_")
    path.write_bytes(bytes(data))
    return path


@pytest.fixture(scope="module")
def checkpoint(fmu_dir, tmp_path_factory):
    output = tmp_path_factory.mktemp("checkpointed") / "run"
    master.run(fmu_dir / "pantilt_encoder_cascade.ssp", stop_time=0.4, checkpoint_at=[0.2], output=output)
    return output / "checkpoints" / "0.2"


@pytest.mark.parametrize("how", ["flipped byte", "truncated", "not a checkpoint", "edited header", "other format",
                                 "header says tick 0", "snapshot of another plan"])
def test_damaged_or_altered_checkpoints_are_refused_in_one_line(checkpoint, tmp_path, how):
    bad = _damaged(checkpoint, tmp_path, how)
    result = _fmurig("run", "--resume", bad, "--output", tmp_path / "out")
    assert result.returncode == 2, (how, result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fmurig: error:") and "checkpoint" in lines[0], \
        (how, result.stderr)
    assert "Traceback" not in result.stderr


def test_a_checkpoint_of_another_archive_is_refused(fmu_dir, checkpoint, tmp_path):
    result = _fmurig("run", fmu_dir / "pantilt_vision_pid.ssp", "--resume", checkpoint, "--output", tmp_path / "o")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "a checkpoint of pantilt_encoder_cascade" in result.stderr and "pantilt_vision_pid" in result.stderr


def test_options_the_checkpoint_fixes_cannot_be_given_with_resume(checkpoint, tmp_path):
    for option in (["--step-size", "Camera=0.08"], ["--parameter-set", "ship"], ["--algorithm", "jacobi"]):
        result = _fmurig("run", "--resume", checkpoint, *option, "--output", tmp_path / "o")
        assert result.returncode == 2 and "the checkpoint fixes it" in result.stderr, result.stderr


@pytest.mark.parametrize("change, says", [("Camera.noise_level=0.1", "is a fixed parameter"),
                                          ("PanTilt.u1=1", "is driven by a connection"),
                                          ("Target.x_step_amp=abc", "not a valid Real value"),
                                          ("Target.nosuch=1", "has no variable 'nosuch'")])
def test_only_tunable_parameters_and_open_inputs_change_at_resume(checkpoint, tmp_path, change, says):
    result = _fmurig("run", "--resume", checkpoint, "--set", change, "--output", tmp_path / "o")
    assert result.returncode == 2 and says in result.stderr and len(result.stderr.splitlines()) == 1, result.stderr


def test_a_tunable_parameter_changed_at_resume_acts_from_there(fmu_dir, checkpoint, tmp_path):
    """The target steps 1 m in x at 0.3 s: changed when resuming at 0.2 s, the run equals a
    run that had the step from the start (it acts only after 0.2 s)."""
    archive = fmu_dir / "pantilt_encoder_cascade.ssp"
    straight = master.run(archive, stop_time=0.4, output=tmp_path / "straight",
                          overrides={"Target.x_step_amp": 1.0, "Target.x_step_time": 0.3})
    plain = master.run(archive, stop_time=0.4, output=tmp_path / "plain")
    changed = master.run(None, resume=checkpoint, output=tmp_path / "changed",
                         overrides={"Target.x_step_amp": 1.0, "Target.x_step_time": 0.3})
    _same_tables_from(straight.output, changed.output, 0.2)
    assert changed["Target"]["x"][-1] == pytest.approx(plain["Target"]["x"][-1] + 1.0, abs=1e-12)
    assert changed.metadata["resumed_from"]["changes"] == {"Target.x_step_amp": 1.0, "Target.x_step_time": 0.3}


@pytest.mark.parametrize("times, says", [(["0.0005"], "not a whole number of base steps"),
                                         (["5"], "not between the start"), (["0"], "not between the start"),
                                         (["nan"], "not a finite number")])
def test_checkpoint_times_off_the_base_step_or_outside_the_run_are_refused(fmu_dir, tmp_path, times, says):
    result = _fmurig("run", fmu_dir / "pantilt_encoder_cascade.ssp", "--stop-time", "0.1", "--checkpoint-at",
                     *times, "--output", tmp_path / "o")
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "o").exists()


def test_a_component_that_cannot_serialize_its_state_is_named_before_the_run(fmu_dir, tmp_path):
    """An FMU whose model description says it cannot serialize its state: --checkpoint-at is
    refused before anything runs, naming the component."""
    plain = tmp_path / "Signal.fmu"
    with zipfile.ZipFile(fmu_dir / "Signal.fmu") as source, zipfile.ZipFile(plain, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canSerializeFMUstate="true"', b'canSerializeFMUstate="false"')
            target.writestr(item, data)
    archive = write_archive(tmp_path / "one.ssp", ssd_text("one", [("ref", "Signal.fmu", None, [])], []), [plain])
    result = _fmurig("run", archive, "--checkpoint-at", "0.5", "--output", tmp_path / "o")
    assert result.returncode == 2 and "component 'ref'" in result.stderr and "cannot save its state" in result.stderr, \
        result.stderr
    assert _fmurig("run", archive, "--output", tmp_path / "p").returncode == 0


def test_a_warm_start_sweep_gives_the_full_sweeps_rows(fmu_dir, tmp_path):
    """Target steps at 0.5 s by a varied amplitude; from a checkpoint at 0.4 s, the sweep's
    rows and its runs' tables after 0.4 s equal those of the sweep that runs from 0 s
    (with the checkpointed run's seeds)."""
    import pyarrow.parquet as pq

    from fmurig.studies.sweep import SERIAL, Sweep

    archive = fmu_dir / "pantilt_vision_pid.ssp"
    transient = master.run(archive, stop_time=0.401, checkpoint_at=[0.4], output=tmp_path / "transient",
                           overrides={"Target.x_step_time": 0.5})
    seeds = [f"{c}.seed=[{s}]" for c, s in transient.metadata["seeds"].items()]
    metrics = ["final:PanTilt.alpha", "final:VisionPID.u1"]
    full = Sweep(archive, None, ["Target.x_step_amp=[0.5, 2.0]", "Target.x_step_time=[0.5]", *seeds],
                 metrics=metrics, stop_time=0.8, output=tmp_path / "full", traces=True).run(SERIAL, log=lambda *_: None)
    warm = Sweep(archive, None, ["Target.x_step_amp=[0.5, 2.0]"], metrics=metrics, stop_time=0.8,
                 output=tmp_path / "warm", traces=True,
                 from_checkpoint=tmp_path / "transient" / "checkpoints" / "0.4").run(SERIAL, log=lambda *_: None)
    a, b = pq.read_table(full).to_pydict(), pq.read_table(warm).to_pydict()
    assert b["status"] == ["completed", "completed"], b["message"]
    for column in ("Target.x_step_amp", *[c for c in b if c.startswith(("PanTilt", "VisionPID"))]):
        assert a[column] == b[column], column
    assert len(set(a[next(c for c in a if c.startswith("PanTilt"))])) == 2   # the amplitude matters
    for run in ("run-00000", "run-00001"):
        tables = sorted((tmp_path / "warm" / "traces" / run).glob("*.parquet"))
        assert [t.name for t in tables] == sorted(p.name for p in (tmp_path / "full" / "traces" / run).iterdir())
        for table in tables:
            mine = pq.read_table(table).to_pydict()
            theirs = pq.read_table(tmp_path / "full" / "traces" / run / table.name).to_pydict()
            kept = [i for i, t in enumerate(theirs["time"]) if t >= 0.4]
            assert mine == {c: [v[i] for i in kept] for c, v in theirs.items()}, (run, table.name)


@pytest.mark.parametrize("vary, says", [("Camera.noise_level=[0.001]", "is a fixed parameter"),
                                        ("Camera@step=[0.08]", "cannot change from a checkpoint"),
                                        ("PanTilt.u1=[1]", "driven by a connection")])
def test_a_warm_start_sweep_refuses_what_cannot_change_after_initialization(fmu_dir, tmp_path, vary, says):
    archive = fmu_dir / "pantilt_vision_pid.ssp"
    master.run(archive, stop_time=0.2, checkpoint_at=[0.1], output=tmp_path / "t")
    result = _fmurig("sweep", archive, "--vary", vary, "--from-checkpoint", tmp_path / "t" / "checkpoints" / "0.1",
                     "--scheduler", "serial", "--output", tmp_path / "s")
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "s" / "rows").exists()
    other = _fmurig("sweep", fmu_dir / "pantilt_encoder_cascade.ssp", "--vary", "Target.x_step_amp=[1]",
                    "--from-checkpoint", tmp_path / "t" / "checkpoints" / "0.1", "--scheduler", "serial",
                    "--output", tmp_path / "s2")
    assert other.returncode == 2 and "not of the sweep's archive" in other.stderr, other.stderr


def test_a_checkpoint_naming_another_file_as_its_archive_is_refused_before_it_is_read(checkpoint, tmp_path):
    """The header names the archive; one whose SHA-256 is not the header's is refused
    before it is parsed (a crafted checkpoint cannot make fmurig read a file as an SSP)."""
    data = checkpoint.read_bytes()
    at = len(MAGIC) + 8
    length = int.from_bytes(data[len(MAGIC):at], "little")
    header = json.loads(data[at:at + length])
    other = tmp_path / "not_an_archive.txt"
    other.write_text("private\n")
    header["archive"] = str(other)
    body = json.dumps(header).encode()
    forged = MAGIC + len(body).to_bytes(8, "little") + body + data[at + length:-32]
    (tmp_path / "forged").write_bytes(forged + hashlib.sha256(forged).digest())
    result = _fmurig("run", "--resume", tmp_path / "forged", "--output", tmp_path / "o")
    assert result.returncode == 2 and "not of" in result.stderr and str(other) in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
