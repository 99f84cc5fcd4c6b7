"""`fmurig frequency-response` against closed forms: the identified quadrotor model alone
against b̂/(s + a)² (Q6.6), the attitude loop against the loop gain python-control computes
from the discrete PID law (Q4.20–4.25, Tustin, the one-sample delay) and the plant
discretized at the same period, the pan-tilt motor against its armature-and-inertia
transfer function (docs/pantilt_dynamics.md); the command's files, figures and refusals."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

from fmurig.master import InputError
from fmurig.studies.frequency_response import frequency_response
from ssp_writer import ssd_text, write_archive

ROOT = Path(__file__).resolve().parents[2]
B_HAT, A = 48.0, 1.5                    # Q6.6, the FMU's defaults
KP, KI, KD, TAU, TS = 100 / 48, 0.08, 16 / 48, 0.005, 0.002   # AttitudePID's defaults (Q4.14–4.15, Q6.11)


def _fmurig(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fmurig", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def systems(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("frequency")
    plant = [("Plant", "QuadrotorRigIdentified.fmu", 0.001, [])]
    rest = [("rest", {"Plant": [("u_roll", "Real", 0.0)]})]
    write_archive(folder / "plant.ssp", ssd_text("plant", plant, [], base_step=0.001, stop_time=1.0,
                                                 parameter_sets=rest), [fmu_dir / "QuadrotorRigIdentified.fmu"])
    loop = [("Plant", "QuadrotorRigIdentified.fmu", TS, []), ("roll", "AttitudePID.fmu", TS, [])]
    wires = [("Plant", "phi", "roll", "angle"), ("Plant", "p", "roll", "rate"), ("roll", "u", "Plant", "u_roll")]
    at_rest = [("rest", {"roll": [("ref", "Real", 0.0)], "Plant": [("u_roll", "Real", 0.0)]})]
    write_archive(folder / "attitude.ssp", ssd_text("attitude", loop, wires, base_step=TS, stop_time=1.0,
                                                    parameter_sets=at_rest),
                  [fmu_dir / "QuadrotorRigIdentified.fmu", fmu_dir / "AttitudePID.fmu"])
    gimbal = [("PanTilt", "PanTilt.fmu", 0.001, [])]
    still = [("still", {"PanTilt": [("u1", "Real", 0.0), ("u2", "Real", 0.0)]})]
    write_archive(folder / "gimbal.ssp", ssd_text("gimbal", gimbal, [], base_step=0.001, stop_time=1.0,
                                                  parameter_sets=still), [fmu_dir / "PanTilt.fmu"])
    return folder


def _response(result):
    return np.array([r["omega"] for r in result.rows]), np.array(result.response)


def test_identified_model_alone_is_b_hat_over_s_plus_a_squared(systems):
    """A decade either side of the corner a: within 1 % and 1° of b̂/(jω + a)² (the rest is
    the input's hold over each 1 ms step, −ωT/2 in phase), and within 1e-4 of the same
    plant discretized with a zero-order hold."""
    result = frequency_response(systems / "plant.ssp", input="Plant.u_roll", output="Plant.phi",
                                parameter_set="rest", frequencies=[A / 10 / (2 * math.pi), A / (2 * math.pi),
                                                                   10 * A / (2 * math.pi)],
                                amplitude=0.001, at=0.001, settle=10.0, periods=2, log=lambda *_: None)
    omega, measured = _response(result)
    continuous = B_HAT / (1j * omega + A) ** 2
    assert np.all(np.abs(np.abs(measured) / np.abs(continuous) - 1) < 0.01)
    assert np.all(np.abs(np.degrees(np.angle(measured / continuous))) < 1.0)
    held = control.sample_system(control.tf([B_HAT], [1, 2 * A, A * A]), 0.001, "zoh")
    sampled = np.array([complex(held(np.exp(1j * w * 0.001))) for w in omega])
    assert np.all(np.abs(measured / sampled - 1) < 1e-4)
    assert result.units == {"input": "1", "output": "rad"}
    assert max(r["transient"] for r in result.rows) < 1e-4


def _attitude_loop_gain():
    """L(z) = C(z)·z⁻¹·P_zoh(z): the discrete law on the measured angle, one sample of
    computation delay, the plant held over each sample."""
    z = control.tf([1, 0], [1], TS)
    pole = (2 * TAU - TS) / (2 * TAU + TS)
    law = KP + KI * TS / 2 * (z + 1) / (z - 1) + KD * 2 / (2 * TAU + TS) * (z - 1) / (z - pole)
    plant = control.sample_system(control.tf([B_HAT], [1, 2 * A, A * A]), TS, "zoh")
    return law * plant / z


def test_attitude_loop_margins_equal_the_discrete_design(systems, tmp_path):
    folder = tmp_path / "attitude"
    result = frequency_response(systems / "attitude.ssp", open_loop="roll.u=Plant.u_roll", parameter_set="rest",
                                frequencies=["0.3:40:8"], amplitude=0.01, at=0.5, settle=1.0, periods=3,
                                folder=folder, log=lambda *_: None)
    loop = _attitude_loop_gain()
    omega, measured = _response(result)
    expected = np.array([complex(loop(np.exp(1j * w * TS))) for w in omega])
    assert np.all(np.abs(measured / expected - 1) < 1e-3)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(loop, method="frd")
    m = result.margins
    assert m["gain_margin"] == pytest.approx(gm, rel=0.05)
    assert m["phase_margin"] == pytest.approx(pm, rel=0.05)
    assert m["gain_crossover_frequency"] == pytest.approx(wgc / (2 * math.pi), rel=0.05)
    assert m["phase_crossover_frequency"] == pytest.approx(wpc / (2 * math.pi), rel=0.05)
    assert m["delay_margin"] == pytest.approx(math.radians(pm) / wgc, rel=0.05)
    summary = json.loads((folder / "frequency_response.json").read_text())
    assert summary["status"] == "completed" and summary["margins"]["phase_margin"] == m["phase_margin"]
    header = (folder / "frequency_response.csv").read_text().splitlines()[0]
    assert header.startswith("frequency [Hz],omega [rad/s],magnitude [1],magnitude_db [dB],phase [deg]")
    assert {p.name for p in result.figures} == {"bode.png", "nyquist.png"}


def test_pantilt_motor_is_its_armature_and_inertia_transfer_function(systems, fmu_dir):
    """α̇/u1 = n1·Kt1 / ((L1·s + R1)(J·s + b1) + n1²·Kt1·Ke1), J = J1z + J2z + n1²·Jr1 at β = 0,
    held over each 1 ms step: within 0.1 %; below 5 Hz (hold under 1°) the continuous one
    within 1 % and 1°."""
    from fmpy import read_model_description

    start = {v.name: float(v.start) for v in read_model_description(fmu_dir / "PanTilt.fmu").modelVariables
             if v.causality == "parameter" and v.type == "Real"}
    n, kt, ke, r, l, b = (start[k] for k in ("n1", "Kt1", "Ke1", "R1", "L1", "b1"))
    inertia = start["J1z"] + start["J2z"] + n * n * start["Jr1"]
    motor = control.tf([n * kt], np.polyadd(np.polymul([l, r], [inertia, b]), [n * n * kt * ke]))
    result = frequency_response(systems / "gimbal.ssp", input="PanTilt.u1", output="PanTilt.alpha_dot",
                                parameter_set="still", frequencies=[1.0, 4.0, 16.0, 60.0], amplitude=0.05, at=0.001,
                                settle=0.3, periods=4, log=lambda *_: None)
    omega, measured = _response(result)
    held = control.sample_system(motor, 0.001, "zoh")
    assert np.all(np.abs(measured / np.array([complex(held(np.exp(1j * w * 0.001))) for w in omega]) - 1) < 1e-3)
    low = omega < 2 * math.pi * 5
    continuous = np.array([complex(motor(1j * w)) for w in omega[low]])
    assert np.all(np.abs(np.abs(measured[low]) / np.abs(continuous) - 1) < 0.01)
    assert np.all(np.abs(np.degrees(np.angle(measured[low] / continuous))) < 1.0)
    assert result.units == {"input": "V", "output": "rad/s"}


def test_linearity_check_sees_saturation(systems):
    """Driven into its ±1 saturation the identified model's response depends on the
    amplitude: the linearity and distortion columns say so; in the linear range they do not."""
    common = dict(input="Plant.u_roll", output="Plant.phi", parameter_set="rest", frequencies=[2.0], at=0.001,
                  settle=10.0, periods=2, check_linearity=True, log=lambda *_: None)
    small = frequency_response(systems / "plant.ssp", amplitude=0.01, **common).rows[0]
    large = frequency_response(systems / "plant.ssp", amplitude=4.0, **common).rows[0]
    assert small["linearity"] < 1e-6 and small["distortion"] < 1e-3
    assert large["linearity"] > 0.05 and large["distortion"] > 0.01


def test_dask_workers_measure_the_same_points(systems):
    common = dict(input="Plant.u_roll", output="Plant.phi", parameter_set="rest", frequencies=[1.0, 3.0],
                  amplitude=0.001, at=0.001, settle=0.5, periods=2, log=lambda *_: None)
    here = frequency_response(systems / "plant.ssp", **common)
    there = frequency_response(systems / "plant.ssp", workers=2, **common)
    assert [r["real"] for r in there.rows] == [r["real"] for r in here.rows]
    assert [r["imag"] for r in there.rows] == [r["imag"] for r in here.rows]


@pytest.mark.parametrize("arguments, message", [
    (["--input", "Plant.phi", "--output", "Plant.phi"], "names no input of a component"),
    (["--input", "Plant.u_roll", "--output", "Plant.nothing"], "'Plant.nothing': no such component variable"),
    (["--open-loop", "Plant.phi=roll.rate"], "no connection from Plant.phi to roll.rate"),
    (["--open-loop", "roll.u"], "give FROM=TO"),
    (["--input", "Plant.u_roll", "--output", "Plant.phi", "--frequencies", "300"], "Nyquist frequency 250 Hz"),
    (["--input", "Plant.u_roll", "--output", "Plant.phi", "--frequencies", "a:b"], "START:STOP:N"),
    (["--input", "Plant.u_roll", "--output", "Plant.phi", "--at", "0.0031"], "not a whole number"),
    (["--input", "Plant.u_roll"], "give --input COMPONENT.VARIABLE and --output"),
    (["--open-loop", "roll.u=Plant.u_roll", "--frequencies", "3"], "at least two frequencies"),
])
def test_refusals_are_one_line(systems, tmp_path, arguments, message):
    if "--frequencies" not in arguments:
        arguments = arguments + ["--frequencies", "1", "2"]
    done = _fmurig("frequency-response", systems / "attitude.ssp", "--amplitude", "0.01", *arguments, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "results").exists()


def test_command_prints_margins_and_refuses_to_replace(systems, tmp_path):
    arguments = ["frequency-response", systems / "attitude.ssp", "--open-loop", "roll.u=Plant.u_roll",
                 "--parameter-set", "rest", "--frequencies", "1", "3", "30", "--amplitude", "0.01", "--at", "0.5",
                 "--settle", "0.5", "--periods", "2"]
    done = _fmurig(*arguments, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "phase margin" in done.stdout and "gain margin" in done.stdout and "delay margin" in done.stdout
    folder = tmp_path / "results" / "attitude" / "frequency_response"
    assert sorted(p.name for p in folder.iterdir() if p.name != ".lock") == ["bode.png", "frequency_response.csv",
                                                          "frequency_response.json", "nyquist.png"]
    before = (folder / "frequency_response.csv").read_bytes()
    again = _fmurig(*arguments, cwd=tmp_path)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert (folder / "frequency_response.csv").read_bytes() == before


def test_bad_operating_point_is_refused(systems):
    with pytest.raises(InputError, match="not a time after the start"):
        frequency_response(systems / "plant.ssp", input="Plant.u_roll", output="Plant.phi", frequencies=[1.0],
                           amplitude=0.01, at=-1.0, log=lambda *_: None)


def test_ctrl_c_keeps_the_points_measured_so_far(systems, tmp_path):
    import signal
    import time

    folder = tmp_path / "interrupted"
    process = subprocess.Popen([sys.executable, "-m", "fmurig", "frequency-response", systems / "attitude.ssp",
                                "--open-loop", "roll.u=Plant.u_roll", "--parameter-set", "rest", "--frequencies",
                                "5:40:30", "--amplitude", "0.01", "--at", "0.5", "--settle", "2", "--periods", "2",
                                "--folder", folder], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    table = folder / "frequency_response.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (table.is_file() and len(table.read_text().splitlines()) >= 3):
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted by SIGINT" in stderr and "Traceback" not in stderr
    rows = table.read_text().splitlines()
    assert 3 <= len(rows) < 31 and all(len(r.split(",")) == 10 for r in rows)
    summary = json.loads((folder / "frequency_response.json").read_text())
    assert summary["status"] == "interrupted" and len(summary["points"]) == len(rows) - 1
