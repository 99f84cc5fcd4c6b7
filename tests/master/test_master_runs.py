"""Whole runs: equality with libcosim on every shipped archive, reproducibility, failure
handling and the results layout."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmurig import master
from libcosim_runner import run_libcosim
from fmurig.master.errors import RunFailure
from fmurig.master.recording import read_table
from ssp_writer import ssd_text, write_archive

BIN = Path(sys.executable).parent


def _shipped(fmu_dir):
    archives = sorted(fmu_dir.glob("*.ssp"))
    assert archives, "the build packs the systems under ssp/"
    return archives


def test_jacobi_equals_libcosim_on_every_shipped_archive(fmu_dir, tmp_path):
    for archive in _shipped(fmu_dir):
        ours = master.run(archive, algorithm="jacobi", stop_time=0.4, output=tmp_path / archive.stem)
        meta = ours.metadata
        reference = run_libcosim(archive, 0.4, meta["base_step"], meta["step_sizes"])
        compared = 0
        for component, columns in reference.items():
            table = ours[component]
            rows = [int(i) for i in np.searchsorted(table["time"], np.array(columns["time"]) - 1e-12)]
            assert np.allclose(table["time"][rows], columns["time"], atol=1e-12, rtol=0)
            for name, values in columns.items():
                if name == "time":
                    continue
                difference = np.abs(table[name][rows] - np.array(values))
                assert difference.max() <= 1e-9, f"{archive.stem}: {component}.{name}"
                compared += len(values)
        assert compared > 1000


def test_same_seed_same_archive_gives_byte_identical_results(fmu_dir, tmp_path):
    archive = fmu_dir / "pantilt_sensors.ssp"
    for fmt in ("csv", "parquet"):
        runs = [master.run(archive, parameter_set="noisy", stop_time=0.3, format=fmt,
                           output=tmp_path / f"{fmt}{i}") for i in range(2)]
        files = sorted(p.name for p in runs[0].output.glob(f"*.{fmt}"))
        assert len(files) == 9
        for name in files:
            assert (runs[0].output / name).read_bytes() == (runs[1].output / name).read_bytes(), name
    other = master.run(archive, parameter_set="noisy", stop_time=0.3,
                       overrides={"Camera.seed": 8}, output=tmp_path / "other")
    assert (other.output / "Camera.csv").read_bytes() != (runs[0].output.parent / "csv0" / "Camera.csv").read_bytes()


def test_results_layout_and_metadata(fmu_dir, tmp_path):
    result = master.run(fmu_dir / "pantilt_sensors.ssp", parameter_set="ship", stop_time=0.2,
                        overrides={"PanTilt.tc1": 0.002}, record=["PanTilt.i1_0"],
                        output=tmp_path / "out")
    header = (tmp_path / "out" / "PanTilt.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "los_x" in header and header[-1] == "i1_0"
    camera = result["Camera"]
    assert np.allclose(camera["time"], np.arange(0, 0.2001, 0.04), atol=1e-12)
    meta = json.loads((tmp_path / "out" / "run.json").read_text())
    assert meta["archive_sha256"] and len(meta["archive_sha256"]) == 64
    assert meta["parameter_set"] == "ship" and meta["overrides"] == {"PanTilt.tc1": 0.002}
    assert meta["step_sizes"]["Camera"] == 0.04 and meta["base_step"] == 0.001
    assert meta["algorithm"] == "feedthrough" and meta["status"] == "completed"
    assert set(meta["seeds"]) == {"Camera", "gyro_x2", "gyro_z2"}
    assert meta["versions"]["fmpy"] and meta["wall_time"] > 0
    spent = meta["component_wall_time"]
    assert set(spent) == set(meta["step_sizes"]) and 0 < sum(spent.values()) < meta["wall_time"]
    assert set(camera["in_view"]) <= {0.0, 1.0} and "in_view" in (tmp_path / "out" / "Camera.csv").read_text()


def test_the_stepping_loop_is_compiled_into_the_users_cache(fmu_dir, tmp_path):
    """A fresh cache (as on a new machine or worker): the first run compiles stepping.c
    with the C compiler and runs with it."""
    script = ("import sys\nfrom fmurig import master\n"
              f"master.run({str(fmu_dir / 'pantilt_sensors.ssp')!r}, stop_time=0.05, output=sys.argv[1])\n")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    subprocess.run([sys.executable, "-c", script, str(tmp_path / "out")], check=True, env=env)
    assert [p.name.split("-")[0] for p in (tmp_path / "cache" / "fmurig").glob("*.so")] == ["stepping"]
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "completed"


def _failing_archive(tmp_path, test_fmu_dir):
    ssd = ssd_text("failing", [("clock", "Clock.fmu", None, [("t", "output", "Real")]),
                               ("fragile", "FailAt.fmu", None, [("y", "output", "Real")])],
                   [], base_step=0.001, stop_time=1.0)
    return write_archive(tmp_path / "failing.ssp", ssd, [test_fmu_dir / "Clock.fmu", test_fmu_dir / "FailAt.fmu"])


def test_failing_fmu_stops_the_run_and_keeps_results(tmp_path, test_fmu_dir):
    archive = _failing_archive(tmp_path, test_fmu_dir)
    with pytest.raises(RunFailure) as info:
        master.run(archive, output=tmp_path / "out")
    message = str(info.value)
    assert "component 'fragile'" in message and "t=0.5 s" in message and "output 'y'" in message
    table = np.genfromtxt(tmp_path / "out" / "fragile.csv", delimiter=",", names=True)
    assert table["time"][-1] == pytest.approx(0.5) and np.allclose(table["y"][1:], table["time"][1:])
    meta = json.loads((tmp_path / "out" / "run.json").read_text())
    assert meta["status"] == "failed" and "fragile" in meta["message"]


def test_failing_fmu_exit_status_from_the_cli(tmp_path, test_fmu_dir):
    archive = _failing_archive(tmp_path, test_fmu_dir)
    result = subprocess.run([str(BIN / "fmurig"), "run", str(archive), "--output", str(tmp_path / "cli"),
                             "--format", "parquet"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 1
    assert "run failed: component 'fragile'" in result.stderr and "t=0.5 s" in result.stderr
    import pyarrow.parquet as pq
    assert pq.read_table(tmp_path / "cli" / "fragile.parquet").column("time").to_pylist()[-1] == pytest.approx(0.5)


def test_cli_run_prints_a_summary_and_plot_writes_figures(fmu_dir, tmp_path):
    out = tmp_path / "cli"
    result = subprocess.run([str(BIN / "fmurig"), "run", str(fmu_dir / "pantilt_sensors.ssp"),
                             "--stop-time", "0.1", "--output", str(out)], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "pantilt_sensors: completed" in result.stdout and "Camera" in result.stdout
    plotted = subprocess.run([str(BIN / "fmurig"), "plot", str(out)], capture_output=True, text=True,
                             timeout=120)
    assert plotted.returncode == 0, plotted.stderr
    pngs = sorted((out / "plots").glob("*.png"))
    assert len(pngs) == 9 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_the_stepping_loop_makes_no_invalid_memory_access(fmu_dir, tmp_path):
    """A short run of the flagship under valgrind: no report involves the C tick loop or
    the FMUs' binaries (CPython's own reports without its suppressions are ignored)."""
    script = ("import sys\nfrom fmurig import master\n"
              f"master.run({str(fmu_dir / 'pantilt_gyro_fuzzy.ssp')!r}, parameter_set='ship',"
              " stop_time=0.1, output=sys.argv[1], format='parquet')\n")
    result = subprocess.run(["valgrind", "--num-callers=30", sys.executable, "-c", script, str(tmp_path)],
                            capture_output=True, text=True, timeout=900,
                            env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "ERROR SUMMARY" in result.stderr
    reports = re.split(r"\n==\d+== \n", result.stderr)
    ours = [r for r in reports if "stepping-" in r or "binaries/linux64" in r]
    assert not ours, ours[0]
    assert len(read_table(tmp_path / "PanTilt.parquet")["time"]) == 101


def test_warnings_of_the_fmus_reach_run_json_and_the_summary(tmp_path, test_fmu_dir):
    """A step that logs a warning answers fmi2Warning (the status shim); the run completes,
    run.json lists the FMU's messages and `fmurig run` says how many there were. A run
    without warnings lists none."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    from fmpy.model_description import read_model_description

    path = test_fmu_dir / "WarnAt.fmu"
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="w")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.fmi2DoStep(fmu.component, 0.0, 0.5, 1) == 0
    assert fmu.fmi2DoStep(fmu.component, 0.5, 0.25, 1) == 1   # fmi2Warning
    fmu.terminate()
    fmu.freeInstance()

    ssd = ssd_text("warning", [("w", "WarnAt.fmu", None, [("y", "output", "Real")])], [], base_step=0.1,
                   stop_time=1.0)
    archive = write_archive(tmp_path / "warning.ssp", ssd, [path])
    result = subprocess.run([str(BIN / "fmurig"), "run", str(archive), "--output", str(tmp_path / "cli")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    meta = json.loads((tmp_path / "cli" / "run.json").read_text())
    assert meta["status"] == "completed" and meta["warnings"]
    assert all(w.startswith("w: ") and "past warn_time" in w for w in meta["warnings"]), meta["warnings"]
    assert f"{len(meta['warnings'])} warning(s) from the FMUs" in result.stdout, result.stdout
    quiet = master.run(archive, output=tmp_path / "quiet", overrides={"w.warn_time": 2.0})
    assert quiet.metadata["warnings"] == []
