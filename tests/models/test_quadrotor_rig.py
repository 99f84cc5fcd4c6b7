"""The rigid quadrotor bench and the mixer."""
import math

import numpy as np
import pytest
from scipy.optimize import curve_fit

from fmu_driver import open_instance
from fmurig.models.plants.mixer.allocation import duties, forces_and_torques

TS = 0.002


def _allocation_matrix(k1, k2, ell):
    """Q2 §2.3.4 with the τθ row of the seed's own equation τθ = ℓ(F_f − F_b)."""
    return np.array([[k1, k1, k1, k1], [0, -ell * k1, 0, ell * k1],
                     [ell * k1, 0, -ell * k1, 0], [-k2, k2, -k2, k2]])


def test_mixer_inverts_the_allocation_matrix(fmu_dir):
    M = _allocation_matrix(2.784, 0.05, 0.25)
    mixer = open_instance(fmu_dir / "Mixer.fmu")
    rng = np.random.default_rng(4)
    for _ in range(200):
        delta = rng.uniform(0.05, 0.95, 4)
        wrench = M @ delta
        mixer.set(F=wrench[0], tau_phi=wrench[1], tau_theta=wrench[2], tau_psi=wrench[3])
        got = mixer.get("delta_f", "delta_r", "delta_b", "delta_l")
        assert np.allclose(got, np.linalg.solve(M, wrench), atol=1e-12)
        assert np.allclose(forces_and_torques(got, 2.784, 0.05, 0.25), wrench, atol=1e-12)
    mixer.set(F=40.0, tau_phi=0.0, tau_theta=0.0, tau_psi=0.0)   # beyond full throttle
    assert mixer.get("delta_f", "delta_r", "delta_b", "delta_l") == [1.0] * 4
    assert min(duties(0.0, 1.0, 0.0, 0.0, 2.784, 0.05, 0.25)) < 0.0   # clipped in the FMU
    mixer.close()


def _response(fmu_dir, steps, **inputs):
    rig = open_instance(fmu_dir / "QuadrotorRig.fmu")
    rig.set(delta_f=0.5, delta_r=0.5, delta_b=0.5, delta_l=0.5)
    rig.set(**inputs)
    rows = []
    for k in range(steps):
        rig.step(k * TS, TS)
        rows.append(rig.get("phi", "theta", "psi", "r"))
    rig.close()
    return np.arange(1, steps + 1) * TS, np.array(rows)


def _model(t, b_hat, a, u=0.002):
    return b_hat * u / a ** 2 * (1 - np.exp(-a * t) * (1 + a * t))


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_small_angle_response_fits_the_identified_model(fmu_dir, axis):
    """A 0.002 differential duty step; fitted b̂/(s + a)² within 2 % of 48 and 1.5 (Q6.6)."""
    u = 0.002
    inputs = ({"delta_l": 0.5 + u / 2, "delta_r": 0.5 - u / 2} if axis == "roll"
              else {"delta_f": 0.5 + u / 2, "delta_b": 0.5 - u / 2})
    t, rows = _response(fmu_dir, 4000, **inputs)
    angle = rows[:, 0 if axis == "roll" else 1]
    (b_hat, a), _ = curve_fit(_model, t, angle, p0=(40.0, 1.0))
    assert b_hat == pytest.approx(48.0, rel=0.02) and a == pytest.approx(1.5, rel=0.02)
    assert np.abs(rows[:, 1 if axis == "roll" else 0]).max() < 1e-9   # the other axis stays still


def test_cross_joint_stops_hold_and_yaw_is_free(fmu_dir):
    t, rows = _response(fmu_dir, 1500, delta_l=1.0, delta_r=0.0)
    assert rows[:, 0].max() == pytest.approx(math.radians(45.0), abs=1e-12)
    assert rows[-1, 0] == pytest.approx(math.radians(45.0), abs=1e-12)
    t, rows = _response(fmu_dir, 2500, delta_r=0.6, delta_l=0.6, delta_f=0.4, delta_b=0.4)
    tau_psi = 0.05 * (0.6 + 0.6 - 0.4 - 0.4)
    # yaw is a free first-order axis: r = τψ/c·(1 − e^{−c·t/Jz}), no stop
    expected = tau_psi / 0.01 * (1 - np.exp(-0.01 * t / 0.027))
    assert np.abs(rows[:, 3] - expected).max() < 1e-8
    assert rows[-1, 2] > 4 * math.radians(45.0)                      # far past any stop


def test_specific_force_is_minus_gravity_in_body_axes(fmu_dir):
    rig = open_instance(fmu_dir / "QuadrotorRig.fmu", phi_0=0.3, theta_0=-0.2)
    f = np.array(rig.get("fx", "fy", "fz"))
    g = 9.80665
    assert f == pytest.approx([g * math.sin(-0.2), -g * math.sin(0.3) * math.cos(-0.2),
                               -g * math.cos(0.3) * math.cos(-0.2)])
    assert np.linalg.norm(f) == pytest.approx(g)
    rig.close()
