"""The four shipped quadrotor systems: PID ≡ Lyapunov through reference
steps and IMU noise, every parameter set holds the references, the disturbance offset."""
import numpy as np
import pytest

from fmurig import master

PLANTS = ("identified", "rig")
SETS = ("nominal", "inertia_minus_40", "inertia_plus_40", "disturbance")
CONSTANT_REFERENCES = {"ref_roll.offset": 0.2, "ref_roll.step_amp": 0.0,
                       "ref_pitch.offset": -0.1, "ref_pitch.step_amp": 0.0}


def _run(fmu_dir, tmp_path, system, parameter_set="nominal", overrides=None, stop_time=None):
    return master.run(fmu_dir / f"{system}.ssp", parameter_set=parameter_set, stop_time=stop_time,
                      overrides=overrides, output=tmp_path / f"{system}-{parameter_set}")


@pytest.mark.parametrize("plant", PLANTS)
def test_pid_and_lyapunov_systems_coincide_through_the_same_sensor_noise(fmu_dir, tmp_path, plant):
    """Q6.5 with the shipped gains (kp = J·p11/p22, kd = J/p22), IMU noise seed 11."""
    runs = [_run(fmu_dir, tmp_path, f"quadrotor_{plant}_{law}", overrides=CONSTANT_REFERENCES)
            for law in ("pid", "lyapunov")]
    for column in ("phi", "theta", "p", "q"):
        assert np.abs(runs[0]["Plant"][column] - runs[1]["Plant"][column]).max() <= 1e-12
    assert runs[0]["IMU"]["acc_y"].std() > 0.01, "the noise is on"
    assert runs[0]["Plant"]["phi"][-1] == pytest.approx(0.2, abs=0.01)


@pytest.mark.parametrize("parameter_set", SETS)
@pytest.mark.parametrize("plant", PLANTS)
def test_pid_systems_hold_the_references_on_every_set(fmu_dir, tmp_path, plant, parameter_set):
    result = _run(fmu_dir, tmp_path, f"quadrotor_{plant}_pid", parameter_set)
    time, states = result["Plant"]["time"], result["Plant"]
    last = time >= 4.0
    roll_offset = 0.0
    if parameter_set == "disturbance":
        # PD-like offset d/kp: the integral (pole near −0.039 rad/s) has barely acted in 2 s
        roll_offset = 0.05 / (100.0 / 48.0)
    assert np.abs(states["phi"][last] - 0.2 - roll_offset).max() < 0.3 * 0.024 + 0.01
    assert np.abs(states["theta"][last] + 0.1).max() < 0.01
    assert np.abs(result["Estimator"]["phi_hat"] - states["phi"]).max() < 0.03


@pytest.mark.parametrize("plant", PLANTS)
def test_pid_and_lyapunov_systems_are_one_law_through_reference_steps_and_noise(fmu_dir, tmp_path, plant):
    """Q6.14–6.15 with Q5.8 as the thesis writes it (feedback of the measured angle and
    its derivative): the two laws coincide for every reference, the nominal set's steps
    (roll 0.2 rad at 0.5 s, pitch −0.1 rad at 2 s) and IMU noise included."""
    runs = [_run(fmu_dir, tmp_path, f"quadrotor_{plant}_{law}") for law in ("pid", "lyapunov")]
    for column in ("phi", "theta"):
        assert np.abs(runs[0]["Plant"][column] - runs[1]["Plant"][column]).max() <= 1e-12


@pytest.mark.parametrize("plant", PLANTS)
def test_the_lyapunov_law_tracks_the_reference_steps_without_saturating(fmu_dir, tmp_path, plant):
    result = _run(fmu_dir, tmp_path, f"quadrotor_{plant}_lyapunov")
    states = result["Plant"]
    time = states["time"]
    roll_at = np.searchsorted(time, 0.5 + 1.5)
    pitch_at = np.searchsorted(time, 2.0 + 1.5)
    assert abs(states["phi"][roll_at] - 0.2) < 0.02 * 0.2
    assert abs(states["theta"][pitch_at] + 0.1) < 0.02 * 0.1
    for axis in ("roll", "pitch"):
        assert np.abs(result[axis]["u"]).max() < 1.0, f"{axis}: the command saturates"
