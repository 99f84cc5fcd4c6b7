"""IMU through the annex's ADC model: worked numbers, round trip, errors."""
import math

import numpy as np
import pytest

from fmu_driver import open_instance
from fmurig.models.plants.imu import adc

G = adc.STANDARD_GRAVITY


def test_accelerometer_readback_of_the_annex_worked_numbers():
    """QA.4–A.11: 586, 630, 561 counts → ≈ 0.5, 0.79, 0.33 g."""
    readings = [adc.accelerometer_reading(c, 1.65, 0.4785, 10, 3.3) for c in (586, 630, 561)]
    assert readings == pytest.approx([0.5, 0.79, 0.33], abs=0.01)
    assert readings[0] == pytest.approx((586 * 3.3 / 1023 - 1.65) / 0.4785)


def test_gyro_readback_of_the_annex_worked_numbers():
    """QA.27: 571 and 323 counts → ≈ 306 and −94 deg/s."""
    assert adc.gyro_reading(571, 1.23, 0.002, 10, 3.3) == pytest.approx(306, abs=0.5)
    assert adc.gyro_reading(323, 1.23, 0.002, 10, 3.3) == pytest.approx(-94, abs=0.5)


def test_fmu_round_trip_is_within_half_a_count(fmu_dir):
    imu = open_instance(fmu_dir / "IMU.fmu")
    acc_lsb = 3.3 / 1023 / 0.4785 * G
    gyro_lsb = math.radians(3.3 / 1023 / 0.002)
    rng = np.random.default_rng(1)
    for _ in range(300):
        f = rng.uniform(-1.5 * G, 1.5 * G, 3)
        w = rng.uniform(-4.0, 4.0, 3)
        imu.set(fx=f[0], fy=f[1], fz=f[2], p=w[0], q=w[1], r=w[2])
        acc = imu.get("acc_x", "acc_y", "acc_z")
        gyro = imu.get("gyro_x", "gyro_y", "gyro_z")
        assert np.abs(np.array(acc) - f).max() <= acc_lsb / 2 + 1e-12
        assert np.abs(np.array(gyro) - w).max() <= gyro_lsb / 2 + 1e-12
        counts = imu.get("adc_acc_x")
        assert counts == round((1.65 + 0.4785 * f[0] / G) * 1023 / 3.3)
    imu.close()


def test_adc_saturates_at_full_scale(fmu_dir):
    imu = open_instance(fmu_dir / "IMU.fmu")
    imu.set(fx=100 * G, p=-100.0)
    assert imu.get("adc_acc_x") == 1023 and imu.get("adc_gyro_x") == 0
    imu.close()


def test_errors_are_seeded_and_drawn_once_per_sample(fmu_dir):
    def run(seed):
        imu = open_instance(fmu_dir / "IMU.fmu", noise_type=2, noise_level=0.5, gyro_noise_level=0.05,
                            gyro_bias=0.01, seed=seed, bits=16)
        imu.set(fx=0.0, fy=0.0, fz=-G, p=0.0, q=0.0, r=0.0)
        rows = []
        for k in range(2000):
            first = imu.get("acc_x", "gyro_x")
            assert imu.get("acc_x", "gyro_x") == first
            rows.append(first)
            imu.step(k * 0.002, 0.002)
        imu.close()
        return np.array(rows)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a[:, 0].std() == pytest.approx(0.5, rel=0.1) and a[:, 1].mean() == pytest.approx(0.01, abs=0.005)
