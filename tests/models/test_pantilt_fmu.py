"""PanTilt through the built FMU: the closed-form special cases of SPEC §3 (b),
independence from the communication step, supply saturation and elevation stops."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from fmu_driver import open_instance

STATE = ("alpha", "beta", "alpha_dot", "beta_dot", "i1", "i2")


def _armature_axis(J, motor, u, times):
    """(angle, rate, current) of J·q̈ = n·Kt·i − b·q̇, L·di/dt = u − R·i − Ke·n·q̇,
    from rest: the exact solution via the matrix exponential of the augmented system."""
    R, L, Kt, Ke, n, b = motor
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, 1], A[1, 2] = -b / J, n * Kt / J
    A[2, 1], A[2, 2], A[2, 3] = -Ke * n / L, -R / L, u / L
    return np.array([expm(A * t) @ [0.0, 0.0, 0.0, 1.0] for t in times])[:, :3]


def _run(path, steps, h, **parameters):
    fmu = open_instance(path, **parameters)
    rows = [fmu.get(*STATE)]
    for k in range(steps):
        fmu.step(k * h, h)
        rows.append(fmu.get(*STATE))
    fmu.close()
    return np.array(rows)


MOTOR = (2.0, 1e-3, 0.05, 0.05, 50.0, 1e-3)  # R L Kt Ke n b: the FMU defaults


def test_azimuth_step_on_fixed_base_is_the_linear_second_order_system(fmu_dir):
    h, steps, u = 1e-3, 600, 6.0
    rows = _run(fmu_dir / "PanTilt.fmu", steps, h, u1=u, u2=0.0)
    J = 4e-3 + 2e-3 + 50.0 ** 2 * 1e-5  # J1z + J2z + n1²·Jr1 at β ≡ 0
    exact = _armature_axis(J, MOTOR, u, np.arange(steps + 1) * h)
    assert np.abs(rows[:, 1]).max() == 0.0 and np.abs(rows[:, 5]).max() == 0.0  # β ≡ 0
    assert np.abs(rows[:, 0] - exact[:, 0]).max() <= 1e-6
    assert np.abs(rows[:, 2] - exact[:, 1]).max() <= 1e-6
    assert np.abs(rows[:, 4] - exact[:, 2]).max() <= 1e-6
    assert exact[-1, 1] == pytest.approx(2.399, rel=1e-3)  # a non-trivial spin-up


def test_elevation_step_on_fixed_base_is_the_linear_second_order_system(fmu_dir):
    h, steps, u = 1e-3, 500, 2.0
    rows = _run(fmu_dir / "PanTilt.fmu", steps, h, u1=0.0, u2=u)
    J = 2e-3 + 50.0 ** 2 * 1e-5  # J2x + n2²·Jr2
    exact = _armature_axis(J, MOTOR, u, np.arange(steps + 1) * h)
    assert np.abs(rows[:, [0, 2, 4]]).max() == 0.0  # α̇ ≡ 0
    assert np.abs(rows[:, 1] - exact[:, 0]).max() <= 1e-6
    assert np.abs(rows[:, 3] - exact[:, 1]).max() <= 1e-6
    assert np.abs(rows[:, 5] - exact[:, 2]).max() <= 1e-6


SHIP = dict(base_roll_amp=math.radians(10), base_roll_freq=0.2,
            base_pitch_amp=math.radians(5), base_pitch_freq=0.15, base_pitch_phase=1.0,
            base_yaw_rate=0.05, tc1=0.01, tc2=0.01)


def test_result_does_not_depend_on_the_communication_step(fmu_dir):
    """Same inputs (held over 10 ms) at 1 ms and 10 ms communication steps."""
    path = fmu_dir / "PanTilt.fmu"

    def voltages(k10):
        return 4.0 * math.sin(0.9 * k10 * 0.01), 3.0 * math.cos(1.3 * k10 * 0.01)

    trajectories = {}
    for h in (1e-3, 1e-2):
        fmu = open_instance(path, **SHIP)
        per = round(0.01 / h)
        rows = []
        for k in range(round(2.0 / h)):
            if k % per == 0:
                u1, u2 = voltages(k // per)
                fmu.set(u1=u1, u2=u2)
                rows.append(fmu.get(*STATE))
            fmu.step(k * h, h)
        rows.append(fmu.get(*STATE))
        fmu.close()
        trajectories[h] = np.array(rows)
    diff = np.abs(trajectories[1e-3] - trajectories[1e-2])
    assert diff[:, :2].max() <= 1e-6  # angles, rad
    assert np.abs(trajectories[1e-2][:, 2]).max() > 0.1, "the gimbal moves"


def test_supply_saturation_clamps_the_voltage(fmu_dir):
    path = fmu_dir / "PanTilt.fmu"
    clamped = _run(path, 300, 1e-3, u1=40.0, u2=0.0)
    at_limit = _run(path, 300, 1e-3, u1=12.0, u2=0.0)
    assert np.array_equal(clamped, at_limit)


def test_elevation_stop_holds_and_releases(fmu_dir):
    fmu = open_instance(fmu_dir / "PanTilt.fmu", u1=0.0, u2=12.0)
    limit = math.radians(80.0)
    t, h = 0.0, 1e-3
    betas = []
    for _ in range(1500):
        fmu.step(t, h)
        t += h
        betas.append(fmu.get("beta"))
    assert max(betas) == pytest.approx(limit, abs=1e-12)
    assert fmu.get("beta_dot") == 0.0
    fmu.set(u2=-12.0)
    for _ in range(100):
        fmu.step(t, h)
        t += h
    assert fmu.get("beta") < limit - 0.01 and fmu.get("beta_dot") < 0.0
    fmu.close()


def test_the_stall_current_at_the_stop_is_u_over_r_at_the_default_step(fmu_dir):
    """On the stop β̇ = 0, so no back-EMF: L·di2/dt = u2 − R·i2 settles at u2/R = 0.25 A
    (the DefaultExperiment, u2 = 0.5 V, reaches the stop at t ≈ 7 s)."""
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu_dir / "PanTilt.fmu"), output=["beta", "beta_dot", "i2"])
    assert result["beta"][-1] == pytest.approx(math.radians(80.0), abs=1e-12)
    assert result["beta_dot"][-1] == 0.0
    assert result["i2"][-1] == pytest.approx(0.5 / MOTOR[0], rel=1e-3)


def test_body2_rates_follow_the_base_roll(fmu_dir):
    """At α = β = 0 on a rolling base, ω2 = ω0 = (φ̇0, 0, 0)."""
    fmu = open_instance(fmu_dir / "PanTilt.fmu", u1=0.0, u2=0.0, base_roll_rate=0.3)
    assert fmu.get("w2x", "w2y", "w2z") == pytest.approx([0.3, 0.0, 0.0], abs=1e-12)
    fmu.close()
