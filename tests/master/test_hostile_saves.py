"""Checkpoints and sweep caches are hostile input: crafted headers and files are
refused in one line (never exit 70, never read whole), nothing is written through planted
links, a checkpoint carries its parameter-set file by content, and a worker uses a cached
archive only from its private folder and only with the right digest."""
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmurig import master
from fmurig.master.checkpoints import MAGIC
from fmurig.master.errors import InputError, RunFailure

ROOT = Path(__file__).resolve().parents[2]
SYSTEM = "quadrotor_identified_pid"
MINE = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="mine">
  <ssv:Parameters>
    <ssv:Parameter name="roll.sample_period"><ssv:Real value="0.004"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def _fmurig(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "fmurig", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=timeout)


def _one_line_refusal(result):
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("fmurig: error:"), result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def checkpoint(fmu_dir, tmp_path_factory):
    output = tmp_path_factory.mktemp("checkpointed") / "run"
    master.run(fmu_dir / f"{SYSTEM}.ssp", stop_time=0.1, checkpoint_at=[0.05], output=output)
    return output / "checkpoints" / "0.05"


def _forged(checkpoint, target, edit=None, body=None):
    """A checkpoint whose header is edited (`edit(header)`) or replaced (`body`), its
    SHA-256 made right, so only its content can refuse it."""
    data = checkpoint.read_bytes()
    at = len(MAGIC) + 8
    length = int.from_bytes(data[len(MAGIC):at], "little")
    if body is None:
        header = json.loads(data[at:at + length])
        edit(header)
        body = json.dumps(header).encode()
    forged = MAGIC + len(body).to_bytes(8, "little") + body + data[at + length:-32]
    target.write_bytes(forged + hashlib.sha256(forged).digest())
    return target


@pytest.mark.parametrize("how", ["nested 100 000 deep", "record [1, null]", "time 1e308", "tick -1",
                                 "components not pairs", "step size 0"])
def test_crafted_headers_with_a_right_digest_are_refused_in_one_line(checkpoint, tmp_path, how):
    edits = {"record [1, null]": lambda h: h.update(record=[1, None]),
             "time 1e308": lambda h: h.update(time=1e308, stop_time=1e308),
             "tick -1": lambda h: h.update(tick=-1),
             "components not pairs": lambda h: h.update(components=[["a", 1]]),
             "step size 0": lambda h: h.update(step_sizes={"roll": 0.0})}
    body = (b"[" * 100_000 + b"]" * 100_000) if how.startswith("nested") else None
    forged = _forged(checkpoint, tmp_path / "forged", edits.get(how), body)
    for command in (["run", "--resume", forged, "--output", tmp_path / "o"],
                    ["sweep", SYSTEM, "--from-checkpoint", forged, "--vary", "roll.kp=[1.0]",
                     "--output", tmp_path / "s"]):
        assert "not a usable checkpoint" in _one_line_refusal(_fmurig(*command)), how


def test_a_device_or_a_huge_sparse_file_is_refused_before_it_is_read(checkpoint, tmp_path):
    sparse = tmp_path / "sparse"
    with open(sparse, "wb") as file:
        file.truncate(64 << 30)
    for path, says in (("/dev/zero", "not a regular file"), (sparse, "over the limit")):
        began = time.monotonic()
        assert says in _one_line_refusal(_fmurig("run", "--resume", path, "--output", tmp_path / "o", timeout=60))
        assert time.monotonic() - began < 30


def test_a_header_naming_a_huge_archive_is_refused_before_hashing_it(checkpoint, tmp_path):
    sparse = tmp_path / "huge.ssp"
    with open(sparse, "wb") as file:
        file.truncate(64 << 30)
    forged = _forged(checkpoint, tmp_path / "forged", lambda h: h.update(archive=str(sparse)))
    began = time.monotonic()
    assert "larger than the limit" in _one_line_refusal(_fmurig("run", "--resume", forged, "--output",
                                                                tmp_path / "o", timeout=60))
    assert time.monotonic() - began < 30


def test_checkpoints_are_not_written_through_planted_links(fmu_dir, tmp_path):
    output, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    output.mkdir()
    elsewhere.mkdir()
    (output / "checkpoints").symlink_to(elsewhere)
    result = _fmurig("run", fmu_dir / f"{SYSTEM}.ssp", "--stop-time", 0.1, "--checkpoint-at", 0.05, "--output", output,
                     "--overwrite")
    assert result.returncode == 0, result.stderr
    assert not (output / "checkpoints").is_symlink() and (output / "checkpoints" / "0.05").is_file()
    assert list(elsewhere.iterdir()) == []
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    (output / "checkpoints" / ".0.05.partial").symlink_to(victim)
    result = _fmurig("run", fmu_dir / f"{SYSTEM}.ssp", "--stop-time", 0.1, "--checkpoint-at", 0.05, "--output", output,
                     "--overwrite")
    assert result.returncode == 0, result.stderr
    assert victim.read_text() == "keep me\n"
    written = output / "checkpoints" / "0.05"
    assert written.is_file() and not written.is_symlink() and written.read_bytes().startswith(MAGIC)


def test_a_sweeps_rows_and_traces_are_not_written_through_planted_links(fmu_dir, tmp_path):
    output, elsewhere = tmp_path / "sweep", tmp_path / "elsewhere"
    output.mkdir()
    elsewhere.mkdir()
    (output / "rows").symlink_to(elsewhere)
    (output / "traces").symlink_to(elsewhere)
    result = _fmurig("sweep", fmu_dir / f"{SYSTEM}.ssp", "--vary", "roll.kp=[1.0,2.0]", "--stop-time", 0.05,
                     "--traces", "--scheduler", "serial", "--output", output)
    assert result.returncode == 0, result.stderr
    assert list(elsewhere.iterdir()) == []
    assert not (output / "rows").is_symlink() and len(list((output / "rows").iterdir())) == 2
    assert not (output / "traces").is_symlink() and len(list((output / "traces").iterdir())) == 2


def test_a_checkpoint_keeps_its_parameter_set_file_by_content(fmu_dir, tmp_path):
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    (here / "mine.ssv").write_text(MINE)
    (there / "mine.ssv").write_text(MINE.replace("0.004", "0.002"))    # another file of the same name
    result = _fmurig("run", fmu_dir / f"{SYSTEM}.ssp", "--parameter-set", "mine.ssv", "--stop-time", 0.1,
                     "--checkpoint-at", 0.05, "--output", here / "full", cwd=here)
    assert result.returncode == 0, result.stderr
    (here / "mine.ssv").unlink()
    for cwd in (here, there):
        resumed = _fmurig("run", "--resume", here / "full" / "checkpoints" / "0.05", "--output", cwd / "resumed",
                          cwd=cwd)
        assert resumed.returncode == 0, resumed.stderr
        full = (here / "full" / "roll.csv").read_text().splitlines()
        rows = (cwd / "resumed" / "roll.csv").read_text().splitlines()
        assert rows[1:] == [line for line in full[1:] if float(line.split(",")[0]) >= 0.05], cwd


def test_a_worker_uses_a_cached_archive_only_from_its_private_folder_and_with_its_digest(tmp_path, monkeypatch):
    from fmurig.studies.run_on_worker import _archive_on_worker

    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    data = b"the real archive"
    sha256 = hashlib.sha256(data).hexdigest()
    cache = tmp_path / f"fmurig-sweep-{os.getuid()}"
    cache.mkdir(mode=0o700)
    (cache / f"{sha256}.ssp").write_bytes(b"a planted archive")
    assert _archive_on_worker(data, sha256).read_bytes() == data
    cache.chmod(0o777)
    with pytest.raises(RunFailure, match="not a private folder"):
        _archive_on_worker(data, sha256)
    cache.chmod(0o700)
    cache.rename(tmp_path / "moved")
    cache.symlink_to(tmp_path / "moved")
    with pytest.raises(RunFailure, match="not a private folder"):
        _archive_on_worker(data, sha256)


@pytest.mark.parametrize("arguments", [["--checkpoint-at", "0.0_5"], ["--stop-time", "0_1"], ["--stop-time", "inf"]])
def test_numbers_on_the_command_line_are_xml_schema_numbers(fmu_dir, tmp_path, arguments):
    result = _fmurig("run", fmu_dir / f"{SYSTEM}.ssp", *arguments, "--output", tmp_path / "o")
    assert result.returncode == 2 and "xs:double" in result.stderr, result.stderr
    assert not (tmp_path / "o" / "checkpoints").exists()


def test_plot_sweep_names_a_metric_column_of_text(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"run": [0, 1], "status": ["completed"] * 2, "roll.kp": [1.0, 2.0],
                             "overshoot": ["high", "low"]}), tmp_path / "sweep.parquet")
    (tmp_path / "sweep.json").write_text(json.dumps({"variations": ["roll.kp=[1,2]"]}))
    result = _fmurig("plot-sweep", tmp_path)
    assert "column 'overshoot' is not numeric" in _one_line_refusal(result)


def test_planted_sweep_rows_of_another_shape_run_again_and_nested_files_are_refused(fmu_dir, tmp_path):
    output = tmp_path / "sweep"
    arguments = ["sweep", fmu_dir / f"{SYSTEM}.ssp", "--vary", "roll.kp=[1.0,2.0]", "--stop-time", 0.05,
                 "--scheduler", "serial", "--output", output]
    assert _fmurig(*arguments).returncode == 0
    rows = sorted((output / "rows").iterdir())
    expected = json.loads(rows[0].read_text())
    rows[0].write_text("[1, 2]")                          # valid JSON, not a row
    rows[1].write_text(json.dumps(dict(json.loads(rows[1].read_text()), run="zero")))
    result = _fmurig(*arguments)
    assert result.returncode == 0, result.stderr
    assert json.loads(rows[0].read_text()) == expected and json.loads(rows[1].read_text())["run"] == 1
    (output / "sweep.json").write_text("[" * 100_000 + "]" * 100_000)
    assert "nested too deeply" in _one_line_refusal(_fmurig(*arguments))
    (output / "sweep.json").unlink()
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "run.json").write_text("{" * 50_000)
    assert "not a results folder" in _one_line_refusal(_fmurig("plot", tmp_path / "results"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                        max_size=4), max_leaves=30))
def test_any_header_with_a_right_digest_is_a_checkpoint_or_an_input_error(tmp_path, header):
    from fmurig.master.checkpoints import read_checkpoint

    body = json.dumps(header).encode()
    data = MAGIC + len(body).to_bytes(8, "little") + body + b"snapshot"
    path = tmp_path / "forged"
    path.write_bytes(data + hashlib.sha256(data).digest())
    try:
        read_checkpoint(path)
    except InputError:
        pass


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=200))
def test_any_bytes_are_a_checkpoint_or_an_input_error(tmp_path_factory, data):
    from fmurig.master.checkpoints import read_checkpoint

    path = tmp_path_factory.mktemp("bytes") / "any"
    path.write_bytes(MAGIC + data if data[:1] == b"\0" else data)
    try:
        read_checkpoint(path)
    except InputError:
        pass
