"""`fmurig reproduce quadrotor` and the step metrics it reports."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from fmurig.studies.metrics import recovery_time, step_metrics

BIN = Path(sys.executable).parent
J, KP, KD, KI = 100.0, 10000.0, 1600.0, 384.0


@pytest.mark.parametrize("seed", range(6))
def test_step_metrics_agree_with_python_control(seed):
    rng = np.random.default_rng(seed)
    wn, zeta = rng.uniform(2.0, 20.0), rng.uniform(0.3, 1.1)
    ki = rng.choice([0.0, rng.uniform(0.01, 0.5) * wn ** 3])
    loop = control.tf([wn ** 2, ki], [1.0, 2 * zeta * wn, wn ** 2, ki]) if ki else \
        control.tf([wn ** 2], [1.0, 2 * zeta * wn, wn ** 2])
    t = np.linspace(0.0, 40.0 / (zeta * wn) + (20.0 / ki * wn ** 2 if ki else 0.0), 20001)
    y = control.step_response(loop, t).outputs
    reference = control.step_info(loop, T=t, SettlingTimeThreshold=0.02)
    ours = step_metrics(t, y, 1.0)
    assert ours["overshoot_pct"] == pytest.approx(reference["Overshoot"], abs=1e-9)
    assert ours["settling_time_s"] == pytest.approx(reference["SettlingTime"], abs=2 * (t[1] - t[0]))


def test_recovery_time_of_a_decaying_exponential():
    t = np.linspace(0.0, 10.0, 100001)
    assert recovery_time(t, np.exp(-(t - 1.0).clip(0)), 0.01, 1.0) == pytest.approx(np.log(100), abs=1e-3)


@pytest.fixture(scope="module")
def reproduction(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    result = subprocess.run([str(BIN / "fmurig"), "reproduce", "quadrotor", "--output", str(out)],
                            capture_output=True, text=True, timeout=900,
                            env={**os.environ, "FMURIG_FMUS": str(fmu_dir)})   # the tests' build
    assert result.returncode == 0, result.stderr
    with open(out / "table.csv") as handle:
        rows = {(r["figure"], r["case"]): r for r in csv.DictReader(handle)}
    return out, rows, result.stdout


def _value(rows, figure, case, column):
    return float(rows[(figure, case)][column])


@pytest.mark.slow   # the reproduction takes about half a minute
def test_reproduce_writes_every_figure(reproduction):
    out, _, stdout = reproduction
    for name in ("fig_4_8_pd_inertia", "fig_4_11_pd_vs_pid_disturbance", "fig_4_12_pid_inertia_disturbance",
                 "fig_5_7_lyapunov_inertia", "fig_5_8_lyapunov_inertia_disturbance",
                 "fig_6_3_identified_pid", "fig_6_5_identified_lyapunov", "integral_gain_tradeoff"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert name in stdout
    assert (out / "table.md").read_text().startswith("| figure | case |")


@pytest.mark.slow   # the reproduction takes about half a minute
def test_continuous_figures_match_python_control(reproduction):
    _, rows, _ = reproduction
    t = np.linspace(0.0, 3.0, 1501)
    for law, case, ki in (("Fig. 4.8", "pd, J at 100 %", 0.0), ("4.12 (no disturbance)", "pid, J at 100 %", KI)):
        loop = control.tf([KP, ki], [J, KD, KP, ki]) if ki else control.tf([KP], [J, KD, KP])
        info = control.step_info(loop, T=t, SettlingTimeThreshold=0.02)
        assert _value(rows, law, case, "continuous_settling_s") == pytest.approx(info["SettlingTime"], abs=0.005)
        assert _value(rows, law, case, "continuous_overshoot_pct") == pytest.approx(info["Overshoot"], abs=0.01)


@pytest.mark.slow   # the reproduction takes about half a minute
def test_sampled_loops_stay_close_to_the_design_and_stable_at_40_percent(reproduction):
    _, rows, _ = reproduction
    for figure, law in (("Fig. 4.8", "pd"), ("Fig. 5.7", "lyapunov"), ("4.12 (no disturbance)", "pid")):
        for percent in ("60 %", "100 %", "140 %"):
            settling = _value(rows, figure, f"{law}, J at {percent}", "settling_2pct_s")
            assert 0.2 < settling < 1.0
            assert _value(rows, figure, f"{law}, J at {percent}", "overshoot_pct") < 6.0
    # Q6.5: without integral the Lyapunov law is the PD
    assert rows[("Fig. 5.7", "lyapunov, J at 140 %")]["settling_2pct_s"] == \
        rows[("Fig. 4.8", "pd, J at 140 %")]["settling_2pct_s"]


@pytest.mark.slow   # the reproduction takes about half a minute
def test_disturbance_rows_show_d_over_kp_and_the_slow_integral(reproduction):
    _, rows, _ = reproduction
    d_over_kp = 1000.0 / KP
    pd = ("4.11", "pd, step disturbance d = 1000 at 1 s")
    pid = ("4.11", "pid, step disturbance d = 1000 at 1 s")
    assert -_value(rows, *pd, "error_at_60s") == pytest.approx(d_over_kp, rel=0.01)
    assert 0.5 * d_over_kp < -_value(rows, *pid, "error_at_10s") < d_over_kp
    assert -_value(rows, *pid, "error_at_60s") < 0.2 * d_over_kp


@pytest.mark.slow   # the reproduction takes about half a minute
def test_larger_integral_gain_trades_overshoot_for_disturbance_rejection(reproduction):
    _, rows, _ = reproduction
    cases = [rows[("ki trade-off", f"PID, ki = {r}·J")] for r in ("3.84", "20", "50", "100")]
    poles = [float(c["integral_pole"]) for c in cases]
    expected = []
    for ratio in (3.84, 20.0, 50.0, 100.0):
        roots = control.tf([1.0], [J, KD, KP, ratio * J]).poles()
        expected.append(roots[np.abs(roots.imag) < 1e-9].real[0])
    assert poles == pytest.approx(expected, rel=1e-6)
    overshoot = [float(c["overshoot_pct"]) for c in cases]
    assert overshoot == sorted(overshoot) and overshoot[-1] > 3 * overshoot[0]
    recovery = [float(c["recovery_to_1pct_of_d_over_kp_s"]) for c in cases[1:]]
    assert recovery == sorted(recovery, reverse=True)


@pytest.mark.slow   # the reproduction takes about half a minute
def test_identified_plant_rows(reproduction):
    _, rows, _ = reproduction
    pid = rows[("6.3", "pid, identified plant, IMU noise, roll step 0.2 rad at 0.5 s")]
    assert float(pid["settling_5pct_s"]) < 1.0 and float(pid["rms_error_1_5_to_2s"]) < 0.01
    lyapunov = rows[("6.5", "lyapunov, identified plant, IMU noise, roll step 0.2 rad at 0.5 s")]
    assert float(lyapunov["settling_5pct_s"]) < 1.0 and float(lyapunov["rms_error_1_5_to_2s"]) < 0.01
    same = rows[("6.3 vs 6.5", "max |φ_PID − φ_Lyapunov|, stepped references, same noise (Q6.14–6.15: one law)")]
    assert float(same["max_difference"]) <= 1e-12


@pytest.mark.slow   # the reproduction takes about half a minute
def test_the_readmes_quadrotor_table_holds_the_reproductions_numbers(reproduction):
    """The README's summary of `fmurig reproduce quadrotor`: each sampled-loop cell is the
    reproduction's settling time (s) and overshoot (%) as rounded there."""
    _, rows, _ = reproduction
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = {line.split(" | ")[0].strip("| "): [c.strip(" |") for c in line.split(" | ")[1:]]
             for line in readme.splitlines() if line.startswith(("| PD ", "| PID |", "| Lyapunov without"))}

    def cell(figure, case):
        return _value(rows, figure, case, "settling_2pct_s"), _value(rows, figure, case, "overshoot_pct")

    pd, pid = cell("Fig. 4.8", "pd, J at 100 %"), cell("4.12 (no disturbance)", "pid, J at 100 %")
    assert table["PD (Fig. 4.8)"][2] == f"{pd[0]:.3f} s, {pd[1]:.2f} %"
    assert table["PID"][2] == f"{pid[0]:.3f} s, {pid[1]:.2f} %"
    assert table["Lyapunov without integral (Fig. 5.7)"][2].startswith(
        "{0:.3f} s, {1:.2f} %".format(*cell("Fig. 5.7", "lyapunov, J at 100 %")))
    low, high = cell("Fig. 4.8", "pd, J at 60 %"), cell("Fig. 4.8", "pd, J at 140 %")
    assert table["PD at 60 % / 140 % J"][2] == f"{low[0]:.2f} s / {high[0]:.2f} s, {low[1]:.0f} / {high[1]:.1f} %"
