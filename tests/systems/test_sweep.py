"""Sweeps: variation specs, seeds, Dask vs. in-process, failures, resume, plots,
the shipped studies, and per-component step sizes."""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from fmurig import master
from fmurig.master.errors import InputError
from fmurig.studies.sweep import Sweep
from fmurig.studies.variations import load_study, parse_variation, run_seed, run_specs


BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]
SYSTEM = "quadrotor_double_integrator_pid"


def test_variation_specs():
    assert parse_variation("a.x=[1, 2, 3]").values == (1, 2, 3)
    assert parse_variation("a.x,b.y=36,64").targets == ("a.x", "b.y")
    assert parse_variation("a@step=0.01:0.05:0.01").values == (0.01, 0.02, 0.03, 0.04, 0.05)
    assert parse_variation("a.n=36:100:32").values == (36, 68, 100)
    assert parse_variation("a.x=linspace(0, 1, 3)").values == (0.0, 0.5, 1.0)
    assert parse_variation("a.x=uniform(1, 2)").parameters == (1.0, 2.0)
    assert parse_variation("a.x=normal(0, 0.1)").distribution == "normal"
    for bad in ("a.x", "x=[1]", "a.x=uniform(2, 1)", "a.x=normal(0, -1)", "a.x=1:0:1", "a.x=[]",
                "a.x=linspace(0, 1, 2.5)", "a.x=abc"):
        with pytest.raises(InputError, match="--vary"):
            parse_variation(bad)


def test_run_seeds_depend_on_the_sweep_seed_and_the_index_alone():
    variations = [parse_variation("a.x=[1, 2]"), parse_variation("a.y=uniform(0, 1)")]
    specs = run_specs(variations, 3, 7, ["noisy"])
    assert [s.index for s in specs] == list(range(6))
    for spec in specs:
        expected = int(np.random.SeedSequence([7, spec.index]).generate_state(1)[0])
        assert spec.seed == expected == run_seed(7, spec.index)
        drawn = np.random.Generator(np.random.PCG64(expected)).uniform(0.0, 1.0)
        assert spec.values["a.y"] == drawn
        assert spec.overrides["noisy.seed"] == np.random.SeedSequence([expected, 0]).generate_state(1)[0] >> 1
    assert [s.values["a.x"] for s in specs] == [1, 1, 1, 2, 2, 2]
    other = run_specs([parse_variation("a.z=[5]")] + variations, 3, 7, [])
    assert [s.seed for s in other] == [s.seed for s in specs]


def _sweep(fmu_dir, output, **options):
    options.setdefault("variations", ["Plant.b_hat=uniform(0.00714, 0.01667)", "roll.kd=[1400, 1600]"])
    options.setdefault("samples", 10)
    return Sweep(fmu_dir / f"{SYSTEM}.ssp", seed=5, output=output, **options)


def _rows(path):
    table = pq.read_table(path).to_pydict()
    return sorted(zip(*[table[c] for c in table]), key=lambda row: row[0]), list(table)


@pytest.mark.serial   # a local Dask cluster of two worker processes: run alone
def test_local_cluster_of_two_workers_equals_runs_in_process(fmu_dir, tmp_path):
    serial = _sweep(fmu_dir, tmp_path / "serial").run("serial")
    counts = []
    dask = _sweep(fmu_dir, tmp_path / "dask").run(workers=2, progress=lambda c: counts.append(dict(c)))
    assert counts[0] == {"done": 0, "failed": 0, "remaining": 20}, "progress before the first run"
    assert len(counts) == 21 and counts[-1] == {"done": 20, "failed": 0, "remaining": 0}
    rows, columns = _rows(serial)
    assert (rows, columns) == _rows(dask)
    assert len(rows) == 20 and {r[2] for r in rows} == {"completed"}
    assert columns[:6] == ["run", "seed", "status", "message", "Plant.b_hat", "roll.kd"]
    settling = np.array([r[columns.index("Plant.phi:settling_time_s")] for r in rows])
    assert np.all((settling > 0.2) & (settling < 1.5))


def test_same_seed_reproduces_the_table_bit_for_bit(fmu_dir, tmp_path):
    first = _sweep(fmu_dir, tmp_path / "a", samples=3).run("serial")
    second = _sweep(fmu_dir, tmp_path / "b", samples=3).run("serial")
    assert first.read_bytes() == second.read_bytes()
    other = Sweep(fmu_dir / f"{SYSTEM}.ssp", seed=6, output=tmp_path / "c", samples=3,
                  variations=["Plant.b_hat=uniform(0.00714, 0.01667)", "roll.kd=[1400, 1600]"]).run("serial")
    assert _rows(other)[0] != _rows(first)[0]


def test_noise_seeds_differ_per_run_and_repeat_per_seed(fmu_dir, tmp_path):
    def run(name):
        sweep = Sweep(fmu_dir / "quadrotor_identified_pid.ssp", variations=["Plant.b_hat=[48]"], samples=2,
                      seed=1, stop_time=1.0, output=tmp_path / name, traces=True)
        return sweep.run("serial"), sweep.output
    path, output = run("x")
    table = pq.read_table(path).to_pydict()
    assert table["Plant.phi:rms_error"][0] != table["Plant.phi:rms_error"][1]
    assert run("y")[0].read_bytes() == path.read_bytes()
    trace = pq.read_table(output / "traces" / "run-00000" / "IMU.parquet").to_pydict()
    assert len(trace["acc_y"]) == 501 and np.std(trace["acc_y"]) > 0


def test_failed_runs_are_rows_and_resume_runs_only_what_is_missing(fmu_dir, tmp_path):
    """A loop gain 1e12 times the design's (b̂ = 1e10) makes the sampled loop unstable; with
    the saturation lifted the state overflows: those runs fail alone."""
    options = dict(variations=["Plant.b_hat=[0.01, 1e10]", "roll.u_limit,Plant.u_limit=[1e300]"], samples=3)
    first = _sweep(fmu_dir, tmp_path / "s", **options)
    complete = first.run("serial").read_bytes()
    table = pq.read_table(tmp_path / "s" / "sweep.parquet").to_pydict()
    assert table["status"] == ["completed"] * 3 + ["failed"] * 3
    assert all("'Plant'" in m and "state became non-finite" in m for m in table["message"][3:])
    assert all(m is None for m in table["message"][:3])
    assert np.isnan(table["Plant.phi:settling_time_s"][4])
    (tmp_path / "s" / "rows" / "run-00001.json").unlink()
    (tmp_path / "s" / "rows" / "run-00004.json").unlink()
    counts, log = [], []
    again = _sweep(fmu_dir, tmp_path / "s", **options).run("serial", progress=lambda c: counts.append(dict(c)),
                                                           log=log.append)
    assert len(counts) == 3 and counts[0]["remaining"] == 2 and "4 of 6 runs already finished" in log[0]
    assert again.read_bytes() == complete
    with pytest.raises(InputError, match="different sweep"):
        _sweep(fmu_dir, tmp_path / "s", variations=["Plant.b_hat=[0.01]"]).run("serial")


@pytest.mark.serial   # SIGINT at a chosen moment
def test_an_interrupted_command_line_sweep_resumes(fmu_dir, tmp_path):
    out = tmp_path / "cli"
    command = [str(BIN / "fmurig"), "sweep", str(fmu_dir / f"{SYSTEM}.ssp"), "--vary",
               "Plant.b_hat=uniform(0.008, 0.012)", "--samples", "20", "--seed", "9",
               "--scheduler", "serial", "--stop-time", "2", "--output", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while len(list((out / "rows").glob("*.json"))) < 4 and time.time() < deadline:
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    finished = len(list((out / "rows").glob("*.json")))
    assert 4 <= finished < 20
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert f"{finished} of 20 runs already finished" in result.stdout
    assert "20 completed, 0 failed" in result.stdout
    assert pq.read_table(out / "sweep.parquet").num_rows == 20


def test_plot_sweep_writes_metric_and_histogram_figures(fmu_dir, tmp_path):
    table = _sweep(fmu_dir, tmp_path / "p", samples=4).run("serial")
    result = subprocess.run([str(BIN / "fmurig"), "plot-sweep", str(table.parent), "--metrics",
                             "Plant.phi:overshoot_pct"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    pngs = sorted(p.name for p in (table.parent / "plots").glob("*.png"))
    assert pngs == ["Plant.phi_overshoot_pct_histogram.png", "Plant.phi_overshoot_pct_vs_Plant.b_hat.png"]
    bad = subprocess.run([str(BIN / "fmurig"), "plot-sweep", str(table.parent), "--x", "nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--x 'nope'" in bad.stderr


@pytest.mark.parametrize("study", sorted((ROOT / "fmurig" / "systems" / "studies").glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_studies_validate(fmu_dir, tmp_path, study):
    spec = load_study(study)
    sweep = Sweep(fmu_dir / f"{spec['system']}.ssp", spec.get("parameter_set"), spec["vary"],
                  spec.get("samples", 1), spec.get("seed", 0), spec.get("metrics"), spec.get("stop_time"),
                  output=tmp_path / "s")
    assert len(sweep.runs) >= 8


def test_bad_sweeps_name_the_culprit(fmu_dir, tmp_path):
    archive = fmu_dir / f"{SYSTEM}.ssp"
    with pytest.raises(InputError, match="unknown component 'Nope'"):
        Sweep(archive, variations=["Nope.x=[1]"], output=tmp_path)
    with pytest.raises(InputError, match="not a multiple of the base step"):
        Sweep(archive, variations=["roll@step=[0.003]"], output=tmp_path)
    with pytest.raises(InputError, match="metric 'rms:phi'"):
        Sweep(archive, variations=["roll.kp=[1]"], metrics=["rms:phi"], output=tmp_path)


def test_step_size_override_changes_a_components_rate(fmu_dir, tmp_path):
    result = master.run(fmu_dir / "pantilt_vision_pid.ssp", stop_time=1.0, output=tmp_path / "r",
                        step_sizes={"Camera": 0.02, "VisionPID": 0.02})
    assert result.metadata["step_sizes"]["Camera"] == pytest.approx(0.02)
    assert len(result["Camera"]["time"]) == 51
    assert json.loads((tmp_path / "r" / "run.json").read_text())["step_sizes"]["PanTilt"] == pytest.approx(0.001)
    with pytest.raises(InputError, match="--step-size 'Cam=0.02': unknown component"):
        master.run(fmu_dir / "pantilt_vision_pid.ssp", stop_time=1.0, step_sizes={"Cam": 0.02})


def test_sweep_plot_labels_say_what_a_column_measures():
    from fmurig.studies.metrics import label

    assert label("Plant.phi:settling_time_s") == "Plant.phi settling time [s]"
    assert label("Plant.phi:overshoot_pct") == "Plant.phi overshoot [%]"
    assert label("PanTilt.alpha:rms") == "RMS of PanTilt.alpha"
    assert label("Camera@step") == "Camera communication step [s]"
    assert label("rms_error_rad") == "RMS pointing error [rad]"
    assert label("Plant.b_hat") == "Plant.b_hat"
