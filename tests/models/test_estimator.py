"""AttitudeEstimator: annex A's gravity-vector filter and annex B's Kalman filter,
as laws and through the IMU and estimator FMUs."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmurig.models.controllers.attitude.estimation import (GravityVectorFilter, TiltKalmanFilter,
                                             accelerometer_angles)
from fmu_driver import open_instance
from fmurig.models.plants.imu.adc import STANDARD_GRAVITY as G
from fmurig.models.plants.quadrotor_rig.dynamics import specific_force

H = 0.002
ACC_LSB = 3.3 / 1023 / 0.4785 * G


def test_gyro_vector_formulas_rebuild_the_unit_vector():
    """A.53, A.54, A.60: (Axz, Ayz) and the sign of Rz determine a unit R."""
    rng = np.random.default_rng(0)
    f = GravityVectorFilter(rz_threshold=0.0)
    for _ in range(200):
        r = rng.normal(size=3)
        r /= np.linalg.norm(r)
        rebuilt = f._gyro_vector(tuple(r), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), H)
        assert np.allclose(rebuilt, r, atol=1e-12)


def tilt_readings(phi, theta):
    return specific_force(phi, theta)


def drive(law, angles, rates):
    out = []
    for (phi, theta), w in zip(angles, rates):
        law.accept(law.propose(tilt_readings(phi, theta), w, H))
        out.append(law.angles(law.state))
    return np.array(out)


@pytest.mark.parametrize("law", [GravityVectorFilter(), TiltKalmanFilter()], ids=["annexA", "annexB"])
def test_laws_recover_a_static_tilt_and_a_pure_roll_exactly(law):
    static = drive(law, [(0.3, -0.2)] * 50, [(0.0, 0.0, 0.0)] * 50)
    assert np.abs(static[-1] - (0.3, -0.2)).max() < 1e-12
    law.state = None
    t = np.arange(500) * H
    roll = drive(law, [(-0.25 + 0.5 * tk, 0.0) for tk in t], [(0.5, 0.0, 0.0)] * len(t))
    assert np.abs(roll[:, 0] - (-0.25 + 0.5 * t)).max() < 1e-9


def test_kalman_filter_learns_a_gyro_bias():
    law = TiltKalmanFilter()
    bias = 0.05
    for _ in range(15000):
        law.accept(law.propose(tilt_readings(0.1, 0.2), (bias, -bias, 0.0), H))
    p_hat, q_hat = law.body_rates(law.state, (bias, -bias, 0.0))
    assert abs(p_hat) < 0.02 * bias and abs(q_hat) < 0.02 * bias
    assert np.abs(np.array(law.angles(law.state)) - (0.1, 0.2)).max() < 1e-4


def test_kalman_covariance_follows_the_riccati_equation():
    """Table B.4 between samples: Ṗ = AP + PAᵀ + Q, integrated by scipy from P⁺."""
    law = TiltKalmanFilter(q_angle=0.3, q_bias=0.2, r_angle=0.1, p0_bias=0.5)
    law.accept(law.propose(tilt_readings(0.0, 0.0), (0.0, 0.0, 0.0), H))
    a = np.array([[0.0, -1.0], [0.0, 0.0]])
    q = np.diag([0.3, 0.2])
    p_plus = np.array(law.state[0][0][1])
    dt = 0.05
    riccati = solve_ivp(lambda t, p: (a @ p.reshape(2, 2) + p.reshape(2, 2) @ a.T + q).ravel(),
                        (0.0, dt), p_plus.ravel(), rtol=1e-12, atol=1e-14).y[:, -1].reshape(2, 2)
    law.accept(law.propose(tilt_readings(0.0, 0.0), (0.0, 0.0, 0.0), dt))
    c = np.array([[1.0, 0.0]])
    gain = riccati @ c.T / (0.1 + c @ riccati @ c.T)
    expected = (np.eye(2) - gain @ c) @ riccati
    assert np.allclose(law.state[0][0][1], expected, rtol=1e-9, atol=1e-12)


def run_imu_and_estimator(fmu_dir, mode, angle_at, rate, n, noise=0.0):
    imu = open_instance(fmu_dir / "IMU.fmu", "imu", noise_type=2 if noise else 0,
                        noise_level=noise, seed=3)
    est = open_instance(fmu_dir / "AttitudeEstimator.fmu", "estimator", mode=mode)
    rows = []
    for k in range(n):
        phi, theta = angle_at(k * H)
        f = specific_force(phi, theta)
        imu.set(fx=f[0], fy=f[1], fz=f[2], p=rate, q=0.0, r=0.0)
        readings = dict(zip(("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z"),
                            imu.get("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")))
        est.set(**readings)
        rows.append((phi, theta) + tuple(est.get("phi_hat", "theta_hat", "phi_acc")))
        imu.step(k * H, H)
        est.step(k * H, H)
    imu.close()
    est.close()
    return np.array(rows)


def quantization_bound(phi, theta):
    """Largest tilt error of accelerometer readings within half an LSB per axis."""
    f = np.array(specific_force(phi, theta))
    errors = [np.abs(np.array(accelerometer_angles(c)) - (phi, theta)).max()
              for c in [f + ACC_LSB / 2 * (2 * np.array(s) - 1) for s in np.ndindex(2, 2, 2)]]
    return max(errors)


@pytest.mark.parametrize("mode", [0, 1])
def test_fmus_recover_a_static_tilt_within_the_quantization_bound(fmu_dir, mode):
    rows = run_imu_and_estimator(fmu_dir, mode, lambda t: (0.3, -0.2), 0.0, 500)
    bound = quantization_bound(0.3, -0.2)
    assert 1e-3 < bound < 0.01
    assert np.abs(rows[-1, 2:4] - (0.3, -0.2)).max() <= bound


@pytest.mark.parametrize("mode", [0, 1])
def test_fmus_track_a_roll_at_known_rate(fmu_dir, mode):
    rows = run_imu_and_estimator(fmu_dir, mode, lambda t: (-0.25 + 0.5 * t, 0.0), 0.5, 500)
    assert np.abs(rows[50:, 2] - rows[50:, 0]).max() <= quantization_bound(0.25, 0.0)


@pytest.mark.parametrize("mode", [0, 1])
def test_filtered_angle_is_less_noisy_than_the_accelerometer_angle(fmu_dir, mode):
    rows = run_imu_and_estimator(fmu_dir, mode, lambda t: (0.0, 0.0), 0.0, 2000, noise=0.5)
    filtered, raw = rows[500:, 2].std(), rows[500:, 4].std()
    assert raw > 0.03 and filtered < 0.3 * raw
