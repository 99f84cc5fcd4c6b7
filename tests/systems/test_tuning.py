"""Gain design and the Ziegler–Nichols experiment."""
import math

import numpy as np
import pytest

from fmurig.cli import main
from fmurig.studies.tuning import growth_rate, ziegler_nichols_experiment
from ssp_writer import ssd_text, write_archive


def test_design_prints_table_p3_1_and_the_fuzzy_gains(capsys):
    assert main(["design", "--kc", "40", "--tc", "0.2", "--rho", "0.3", "--outer-step", "0.04"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: [float(x) for x in line.split()[1:]] for line in out.splitlines()
            if line.strip().split()[:1] in (["P"], ["PI"], ["PID"])}
    assert rows["P"] == [20.0, 0.0, 0.0]            # 0.5 kc
    assert rows["PI"] == [16.0, 100.0, 0.0]         # 0.4 kc, 0.5 kc/Tc
    assert rows["PID"] == pytest.approx([24.0, 240.0, 0.6])  # 0.6 kc, 1.2 kc/Tc, 0.075 kc·Tc
    assert "M1 = 3.33333 1/rad, M2 = 0.533333 s/rad, M3 = 0.9375 rad/s" in out  # 1/ρ, 4Δ1/ρ, ρ/(8Δ1)
    assert main(["design"]) == 2


def test_growth_rate_of_a_known_damped_sine():
    t = np.arange(0, 20, 0.001)
    sigma, period = growth_rate(t, 0.3 + np.exp(-0.1 * t) * np.sin(2 * np.pi * t / 1.7))
    # the signal's mean over the window shifts the peaks a little: a few % on σ
    assert sigma == pytest.approx(-0.1, rel=0.06) and period == pytest.approx(1.7, rel=1e-3)


def _lag_archive(tmp_path, fmu_dir, test_fmu_dir, gain, tau):
    components = [("plant", "ThirdOrderLag.fmu", 0.001, [("u", "input", "Real"), ("y", "output", "Real")]),
                  ("JointPID", "JointPID.fmu", 0.001, [("alpha_meas", "input", "Real"), ("u1", "output", "Real")])]
    sets = [("nominal", {"plant": [("K", "Real", gain), ("tau", "Real", tau)]})]
    ssd = ssd_text("lag", components, [("plant", "y", "JointPID", "alpha_meas"), ("JointPID", "u1", "plant", "u")],
                   stop_time=15.0, parameter_sets=sets)
    return write_archive(tmp_path / "lag.ssp", ssd, [test_fmu_dir / "ThirdOrderLag.fmu", fmu_dir / "JointPID.fmu"])


def test_ziegler_nichols_recovers_an_analytic_ultimate_gain(tmp_path, fmu_dir, test_fmu_dir):
    gain, tau = 2.0, 0.5
    archive = _lag_archive(tmp_path, fmu_dir, test_fmu_dir, gain, tau)
    kc, tc, controller, trials = ziegler_nichols_experiment(archive, "az", measure="plant.y",
                                                            duration=15.0, start_gain=1.0, log=lambda *_: None)
    assert controller == "JointPID"
    assert kc == pytest.approx(8.0 / gain, rel=0.02)
    assert tc == pytest.approx(2 * math.pi * tau / math.sqrt(3.0), rel=0.02)
    assert len(trials) < 25


def test_tune_command_writes_a_parameter_set(tmp_path, fmu_dir, test_fmu_dir, capsys):
    archive = _lag_archive(tmp_path, fmu_dir, test_fmu_dir, 4.0, 0.5)
    written = tmp_path / "zn.ssv"
    code = main(["tune", "ziegler-nichols", str(archive), "--axis", "az", "--measure", "plant.y",
                 "--duration", "15", "--write", str(written), "--kind", "PI"])
    out = capsys.readouterr().out
    assert code == 0 and "Ziegler-Nichols (Table P3.1)" in out
    text = written.read_text()
    assert 'name="JointPID.kp1"' in text and 'name="JointPID.ki1"' in text
    kp = float(text.split('name="JointPID.kp1"><ssv:Real value="')[1].split('"')[0])
    assert kp == pytest.approx(0.4 * 8.0 / 4.0, rel=0.02)
