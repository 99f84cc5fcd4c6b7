"""The three shipped pan-tilt architectures: in view on nominal, the thesis
schedule on the real type-2 system, and the comparison table."""
import numpy as np
import pytest

from fmurig import master
from fmurig.models.controllers.pid import DiscretePID
from fmurig.models.controllers.pointing.geometry import pointing_correction
from fmurig.studies.compare import COLUMNS, compare
from fmurig.models.plants.camera.vision import angular_errors
from fmurig.models.plants.encoder.quantization import encoder_reading
from fmurig.models.plants.pantilt import dynamics
from fmurig.models.plants.prescribed import Prescribed

SYSTEMS = ("pantilt_vision_pid", "pantilt_encoder_cascade", "pantilt_gyro_fuzzy")


@pytest.mark.parametrize("system", SYSTEMS)
def test_target_stays_in_view_through_the_nominal_run(fmu_dir, tmp_path, system):
    result = master.run(fmu_dir / f"{system}.ssp", output=tmp_path / system)
    assert result.metadata["stop_time"] == 20.0
    camera, plant = result["Camera"], result["PanTilt"]
    assert camera["in_view"].all()
    assert plant["pointing_error"].max() < 0.05
    assert np.ptp(plant["alpha"]) > 0.2, "the gimbal follows the moving target"


def test_type3_keeps_its_rate_loop_when_the_target_leaves_the_view(fmu_dir, tmp_path):
    """P3 §3.4.3 (after P3.38): out of view the desired rates are zero and the gyro loop
    keeps running, so on the moving ship the camera holds still in inertial space (with
    the voltages zeroed, as types 1 and 2 do, it rode the ship at 0.16 rad/s RMS)."""
    result = master.run(fmu_dir / "pantilt_gyro_fuzzy.ssp", parameter_set="ship", stop_time=8.0,
                        overrides={"Target.x_step_amp": 20.0, "Target.x_step_time": 3.0}, output=tmp_path / "t3")
    camera, plant = result["Camera"], result["PanTilt"]
    assert camera["in_view"][camera["time"] < 3.0].all()
    left = camera["time"][~camera["in_view"].astype(bool)]
    assert len(left) and left[0] < 3.2 and np.all(camera["time"][camera["time"] > left[0]] >= left[0])
    after = plant["time"] >= left[0] + 0.5
    inertial_rate = np.hypot(plant["w2x"][after], plant["w2z"][after])
    rms = float(np.sqrt(np.mean(inertial_rate ** 2)))
    assert rms < 0.02, f"camera inertial rate RMS {rms:.4f} rad/s out of view"
    voltages = result["RateStabilizer"]
    assert np.abs(voltages["u1"][voltages["time"] >= left[0] + 0.5]).max() > 0.01, "the loop works out of view"


def _literal_type2(stop, dt1=0.04, dt2=0.001, slots=4096):
    """P3 §3.3.1 i.1–ii.5 with the shipped laws and gains: Pointing (P3.12–3.30) every
    Δt1, JointPID (P3.31–3.34) every Δt2, the plant integrated with the voltages of
    t − Δt2 and the set-points of the previous outer instant."""
    gimbal, base = dynamics.Gimbal(), dynamics.BaseMotion()
    plant = dynamics.PanTiltPlant(gimbal, base, [0.0] * 6)
    target = (Prescribed(amp=2.0, freq=0.05), Prescribed(offset=10.0), Prescribed(amp=0.5, freq=0.1))
    pid1, pid2 = DiscretePID(80.0, 20.0, 0.0, 12.0), DiscretePID(80.0, 20.0, 0.0, 12.0)
    per_outer = round(dt1 / dt2)
    set_point, next_set_point, seen_now = (0.0, 0.0), None, True
    voltages = (0.0, 0.0)
    trajectory = [tuple(plant.state[:2])]
    for j in range(round(stop / dt2)):
        t = j * dt2
        alpha_bar, beta_bar = encoder_reading(plant.state[0], slots), encoder_reading(plant.state[1], slots)
        if j % per_outer == 0:
            if next_set_point is not None:
                set_point = next_set_point
            position, transform = base.pose(t)
            los = dynamics.line_of_sight(gimbal, *plant.state[:2], position, transform,
                                         tuple(s.evaluate(t)[0] for s in target))
            e_az, e_el, seen_now = angular_errors(los, 0.3, 0.3)
            a_prime, b_prime = pointing_correction(e_az, e_el, beta_bar) if seen_now else (0.0, 0.0)
            next_set_point = (alpha_bar + a_prime, beta_bar + b_prime)
        if seen_now:
            computed = (pid1.update(set_point[0] - alpha_bar, dt2), pid2.update(set_point[1] - beta_bar, dt2))
        else:
            pid1.reset(), pid2.reset()
            computed = (0.0, 0.0)
        plant.step(t, dt2, *voltages)
        voltages = computed
        trajectory.append(tuple(plant.state[:2]))
    return np.array(trajectory)


def test_literal_schedule_reproduces_the_shipped_type2_system(fmu_dir, tmp_path):
    result = master.run(fmu_dir / "pantilt_encoder_cascade.ssp", stop_time=2.0, output=tmp_path / "t2")
    plant = result["PanTilt"]
    expected = _literal_type2(2.0)
    assert np.abs(np.column_stack([plant["alpha"], plant["beta"]]) - expected).max() <= 1e-9
    assert np.ptp(expected[:, 0]) > 0.01


def test_comparison_table_on_a_short_horizon(fmu_dir, tmp_path):
    table, table_path, figure = compare("ship", stop_time=1.0, output=tmp_path / "cmp", log=lambda *_: None,
                                        systems=[fmu_dir / f"{s}.ssp" for s in SYSTEMS])
    assert list(table) == list(SYSTEMS)
    for row in table.values():
        assert set(row) == set(COLUMNS)
        assert 0.0 < row["rms_error_rad"] <= row["max_error_rad"] < 0.1
        assert row["in_view_fraction"] == 1.0 and 0.0 < row["peak_voltage_V"] <= 12.0
        assert row["energy_J"] > 0.0
    lines = table_path.read_text().splitlines()
    assert lines[0] == "system," + ",".join(COLUMNS) and len(lines) == 4
    assert figure.read_bytes()[:4] == b"\x89PNG"
