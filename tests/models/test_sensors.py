"""Camera (P3.1–3.4, 3.55–3.58), Encoder (P3.59–3.61) and RateGyro, on the modules
and through the built FMUs."""
import math

import numpy as np
import pytest

from fmu_driver import open_instance
from fmurig.models.plants.camera.vision import angular_errors
from fmurig.models.plants.encoder.quantization import encoder_reading

RHO_AZ, RHO_EL = 0.3, 0.2


# -- camera ----------------------------------------------------------------------

@pytest.mark.parametrize("los, seen", [
    ((0.0, -1.0, 0.0), False),                            # behind: dy <= 0
    ((0.0, 0.0, 0.0), False),                             # dy = 0
    ((0.0, 10.0, 10.0 * math.tan(RHO_EL) * 1.001), False),  # outside in elevation
    ((0.0, 10.0, -10.0 * math.tan(RHO_EL) * 1.001), False),
    ((10.0 * math.tan(RHO_AZ) * 1.001, 10.0, 0.0), False),  # outside in azimuth
    ((-10.0 * math.tan(RHO_AZ) * 1.001, 10.0, 0.0), False),
    ((10.0 * math.tan(RHO_AZ) * 0.999, 10.0, 10.0 * math.tan(RHO_EL) * 0.999), True),
    ((0.3, 5.0, -0.2), True),
])
def test_field_of_view_branches_of_p3_2(los, seen):
    e_az, e_el, in_view = angular_errors(los, RHO_AZ, RHO_EL)
    assert in_view is seen
    if seen:
        assert e_az == pytest.approx(math.atan2(los[0], los[1]))  # P3.3
        assert e_el == pytest.approx(math.atan2(los[2], los[1]))  # P3.4
    else:
        assert (e_az, e_el) == (0.0, 0.0)


def test_camera_fmu_matches_p3_3_and_p3_4_with_bias(fmu_dir):
    cam = open_instance(fmu_dir / "Camera.fmu", rho_az=RHO_AZ, rho_el=RHO_EL, bias=0.01)
    cam.set(los_x=0.4, los_y=4.0, los_z=-0.3)
    assert cam.get("e_az", "e_el", "in_view") == pytest.approx(
        [math.atan(0.1) + 0.01, math.atan(-0.075) + 0.01, True])
    cam.set(los_y=-4.0)
    assert cam.get("e_az", "e_el", "in_view") == [0.0, 0.0, False]
    cam.close()


def _camera_samples(path, count, **parameters):
    cam = open_instance(path, los_x=0.0, los_y=10.0, los_z=0.0, **parameters)
    samples = []
    for k in range(count):
        first = cam.get("e_az", "e_el")
        assert cam.get("e_az", "e_el") == first, "one sample per communication point"
        samples.append(first)
        cam.step(k * 0.04, 0.04)
    cam.close()
    return np.array(samples)


def test_uniform_noise_stays_in_bounds_and_is_seeded(fmu_dir):
    path = fmu_dir / "Camera.fmu"
    a = _camera_samples(path, 10_000, noise_type=1, noise_level=0.002, seed=5)
    assert np.abs(a).max() <= 0.002 and np.abs(a).max() > 0.0019
    se = 0.002 / math.sqrt(3) / math.sqrt(len(a))
    assert np.all(np.abs(a.mean(axis=0)) <= 3 * se)
    assert np.array_equal(a, _camera_samples(path, 10_000, noise_type=1, noise_level=0.002, seed=5))
    assert not np.array_equal(a, _camera_samples(path, 10_000, noise_type=1, noise_level=0.002, seed=6))


def test_gaussian_noise_mean_and_sigma_within_three_standard_errors(fmu_dir):
    sigma, n = 0.003, 10_000
    a = _camera_samples(fmu_dir / "Camera.fmu", n, noise_type=2, noise_level=sigma, seed=11,
                        bias=0.001)
    for column in a.T:
        assert abs(column.mean() - 0.001) <= 3 * sigma / math.sqrt(n)
        assert abs(column.std(ddof=1) - sigma) <= 3 * sigma / math.sqrt(2 * (n - 1))


def test_extra_latency_delays_the_frame(fmu_dir):
    cam = open_instance(fmu_dir / "Camera.fmu", extra_latency=0.08)
    seen = []
    for k in range(6):
        cam.set(los_x=0.1 * k, los_y=10.0, los_z=0.0)
        seen.append(cam.get("e_az"))
        cam.step(k * 0.04, 0.04)
    # the reading at t_k is the frame captured at t_k − 0.08 s (nothing before 0.08 s)
    assert seen[:2] == [0.0, 0.0]
    assert seen[2:] == pytest.approx([math.atan(0.01 * k) for k in range(4)])
    cam.close()


# -- encoder -------------------------------------------------------------------

def _p360_reference(angle, slots):
    """P3.60–3.61 restated: floor for non-multiples; a negative exact multiple reads
    one slot low, as the seed's formula gives."""
    p = 2 * math.pi / slots
    ratio = angle / p
    k = math.floor(ratio)
    if angle < 0 and ratio == k:
        k -= 1
    return k * p


@pytest.mark.parametrize("slots", [36, 1024])
def test_encoder_reproduces_fig_3_30(fmu_dir, slots):
    """α = sin t over 0–10 s, sampled every 1 ms, through the FMU."""
    enc = open_instance(fmu_dir / "Encoder.fmu", nf=slots)
    p = 2 * math.pi / slots
    worst = 0.0
    for k in range(10_001):
        angle = math.sin(k * 1e-3)
        enc.set(angle=angle)
        reading = enc.get("angle_meas")
        assert reading == pytest.approx(_p360_reference(angle, slots), abs=1e-15)
        worst = max(worst, abs(reading - angle))
        enc.step(k * 1e-3, 1e-3)
    enc.close()
    assert worst <= p
    assert worst > 0.9 * p  # the quantization error really reaches one slot


def test_encoder_exact_multiples_and_negative_angles():
    p = 2 * math.pi / 8
    assert encoder_reading(0.0, 8) == 0.0
    assert encoder_reading(2 * p, 8) == pytest.approx(2 * p)
    assert encoder_reading(0.5 * p, 8) == 0.0          # positive: truncates
    assert encoder_reading(-0.5 * p, 8) == pytest.approx(-p)  # negative: one slot at once
    assert encoder_reading(-2 * p, 8) == pytest.approx(-3 * p)  # literal P3.61
    assert encoder_reading(-2.5 * p, 8) == pytest.approx(-3 * p)


# -- rate gyro -----------------------------------------------------------------

def test_rate_gyro_bias_noise_and_resolution(fmu_dir):
    gyro = open_instance(fmu_dir / "RateGyro.fmu", bias=0.02, resolution=0.01)
    gyro.set(rate=0.234)
    assert gyro.get("rate_meas") == pytest.approx(0.25)  # 0.254 → nearest 0.01
    gyro.close()
    readings = []
    for seed in (3, 3, 4):
        gyro = open_instance(fmu_dir / "RateGyro.fmu", noise_type=2, noise_level=0.01, seed=seed)
        gyro.set(rate=1.0)
        run = []
        for k in range(2000):
            run.append(gyro.get("rate_meas"))
            gyro.step(k * 1e-3, 1e-3)
        gyro.close()
        readings.append(np.array(run))
    assert np.array_equal(readings[0], readings[1]) and not np.array_equal(readings[0], readings[2])
    assert abs(readings[0].mean() - 1.0) <= 3 * 0.01 / math.sqrt(2000)
