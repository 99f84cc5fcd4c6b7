"""The Python API (docs/api.md): `fmurig.simulate` keeps a run in memory and equals `fmurig
run` bit for bit; `import fmurig` is light; the hints hold under mypy; results folders are
never replaced without being asked; the page's worked example runs."""
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fmurig
from fmurig.master.plan import ALGORITHMS

ROOT = Path(__file__).resolve().parents[2]
FMURIG = [sys.executable, "-m", "fmurig"]


def _cli(args, cwd, fmu_dir, check=True):
    result = subprocess.run([*FMURIG, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "FMURIG_FMUS": str(fmu_dir)})
    if check:
        assert result.returncode == 0, result.stderr
    return result


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))


def test_import_fmurig_loads_no_heavy_module():
    code = ("import sys, fmurig; fmurig.__doc__; "
            "print([m for m in ('numpy', 'fmpy', 'dask', 'pyarrow', 'scipy', 'matplotlib', 'fmurig.master.api')"
            " if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_simulate_keeps_the_run_in_memory_and_equals_fmurig_run_bit_for_bit(fmu_dir, tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("FMURIG_FMUS", str(fmu_dir))
    result = fmurig.simulate("pantilt_sensors", stop_time=0.1)
    assert _files(work) == []                      # nothing written where the user is
    assert result.output is None and result.metadata["status"] == "completed"
    assert result.units["PanTilt"]["alpha"] == "rad" and result.units["Camera"]["time"] == "s"
    assert result["Camera"]["in_view"].dtype == np.bool_
    _cli(["run", "pantilt_sensors", "--stop-time", "0.1", "--output", tmp_path / "cli"], tmp_path, fmu_dir)
    on_disk = fmurig.load(tmp_path / "cli")
    assert list(result) == on_disk.components and len(result) == 9
    for component in result:
        assert list(result[component]) == list(on_disk[component])
        for column, values in result[component].items():
            assert np.array_equal(values, on_disk[component][column]), (component, column)
            assert np.array_equal(np.asarray(values, dtype=float).view(np.int64),
                                  np.asarray(on_disk[component][column], dtype=float).view(np.int64))


def test_a_saved_result_reads_back_equal_and_a_folder_with_results_is_refused(fmu_dir, tmp_path):
    result = fmurig.simulate(fmu_dir / "quadrotor_identified_pid.ssp", stop_time=0.05,
                             start_values={"roll.kp": 0.5}, algorithm="jacobi")
    for fmt in ("csv", "parquet"):
        folder = result.save(tmp_path / fmt, format=fmt)
        again = fmurig.load(folder)
        assert again.metadata["format"] == fmt and again.metadata["overrides"] == {"roll.kp": 0.5}
        assert all(np.array_equal(again[c][k], result[c][k]) for c in result for k in result[c])
        with pytest.raises(fmurig.InputError, match="holds results already"):
            result.save(folder, format=fmt)
    result.save(tmp_path / "csv", overwrite=True)


def test_a_run_in_memory_refuses_checkpoints_and_bad_arguments_by_name(fmu_dir):
    with pytest.raises(fmurig.InputError, match="--checkpoint-at: a run kept in memory"):
        fmurig.simulate(fmu_dir / "pantilt_sensors.ssp", stop_time=0.1, checkpoint_at=[0.05])
    with pytest.raises(fmurig.InputError, match="no_such_system"):
        fmurig.simulate("no_such_system")


def test_a_failed_run_in_memory_carries_what_it_recorded(test_fmu_dir, tmp_path):
    from ssp_writer import ssd_text, write_archive

    archive = write_archive(tmp_path / "fail.ssp", ssd_text("fail", [("f", "FailAt.fmu", 0.01, [("y", "output", "Real")])], [],
                                                            base_step=0.01, stop_time=1.0),
                            [test_fmu_dir / "FailAt.fmu"])
    with pytest.raises(fmurig.RunFailure) as failure:
        fmurig.simulate(archive)
    recorded = failure.value.result["f"]
    assert 40 < len(recorded["time"]) < 101 and recorded["time"][0] == 0.0
    assert failure.value.result.metadata["status"] == "failed"


def test_the_algorithm_hint_names_the_cores_algorithms():
    from typing import get_args

    from fmurig.api import Algorithm

    assert set(get_args(Algorithm)) == set(ALGORITHMS)


def test_the_api_type_checks_and_a_wrong_call_does_not(tmp_path):
    (tmp_path / "good.py").write_text(
        "import fmurig\n"
        "r = fmurig.simulate('pantilt_sensors', stop_time=0.1, step_sizes={'Camera': 0.02}, algorithm='jacobi')\n"
        "units: dict[str, str] = r.units['PanTilt']\n"
        "folder = r.save('x', format='parquet')\n"
        "again: fmurig.Result = fmurig.load(folder)\n")
    (tmp_path / "bad.py").write_text("import fmurig\nfmurig.simulate('s', stop_time='1', algorithm='gauss-seidel')\n")
    mypy = [sys.executable, "-m", "mypy", "--no-incremental", "--follow-imports=silent", "--ignore-missing-imports",
            "--cache-dir", str(tmp_path / "cache")]
    env = {**os.environ, "MYPYPATH": str(ROOT)}
    package = [str(ROOT / "fmurig" / name) for name in ("__init__.py", "api.py", "master/result.py")]
    good = subprocess.run([*mypy, *package, "good.py"], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert good.returncode == 0, good.stdout
    bad = subprocess.run([*mypy, "bad.py"], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert bad.returncode == 1 and '"stop_time"' in bad.stdout and "gauss-seidel" in bad.stdout, bad.stdout


def test_fmurig_run_names_its_folder_by_system_and_set_and_never_replaces_one(fmu_dir, tmp_path):
    _cli(["run", "pantilt_sensors", "--parameter-set", "ship", "--stop-time", "0.1"], tmp_path, fmu_dir)
    _cli(["run", "pantilt_sensors", "--stop-time", "0.2", "--checkpoint-at", "0.1"], tmp_path, fmu_dir)
    ship = fmurig.load(tmp_path / "results" / "pantilt_sensors" / "ship")
    nominal = fmurig.load(tmp_path / "results" / "pantilt_sensors" / "nominal")
    assert ship.metadata["parameter_set"] == "ship" and nominal.metadata["parameter_set"] == "nominal"
    before = (tmp_path / "results" / "pantilt_sensors" / "ship" / "PanTilt.csv").read_bytes()
    again = _cli(["run", "pantilt_sensors", "--parameter-set", "ship", "--stop-time", "0.3"], tmp_path, fmu_dir,
                 check=False)
    assert again.returncode == 2 and "holds results already" in again.stderr and "--overwrite" in again.stderr
    assert "Traceback" not in again.stderr
    assert (tmp_path / "results" / "pantilt_sensors" / "ship" / "PanTilt.csv").read_bytes() == before
    _cli(["run", "pantilt_sensors", "--parameter-set", "ship", "--stop-time", "0.3", "--overwrite"], tmp_path, fmu_dir)
    assert fmurig.load(tmp_path / "results" / "pantilt_sensors" / "ship")["PanTilt"]["time"][-1] == pytest.approx(0.3)
    resumed = _cli(["run", "--resume", "results/pantilt_sensors/nominal/checkpoints/0.1"], tmp_path, fmu_dir)
    assert "results/pantilt_sensors/nominal_from_0.1" in resumed.stdout
    assert nominal["PanTilt"]["time"][-1] == pytest.approx(0.2)   # the run resumed from is untouched


def test_the_api_pages_worked_example_runs(fmu_dir, tmp_path):
    page = (ROOT / "docs" / "api.md").read_text()
    (script,) = re.findall(r"```python\n(.*?)```", page, re.S)
    (tmp_path / "example.py").write_text(script)
    result = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300, env={**os.environ, "FMURIG_FMUS": str(fmu_dir)})
    assert result.returncode == 0, result.stderr
    rms = [float(v) for v in re.findall(r"rms error ([0-9.]+) mrad", result.stdout)]
    assert len(rms) == 2 and rms[1] > rms[0] > 0, result.stdout   # what the page says the script shows
    assert (tmp_path / "type3_camera_rate.png").stat().st_size > 10_000
    assert fmurig.load(tmp_path / "type3_ship").metadata["parameter_set"] == "ship"
