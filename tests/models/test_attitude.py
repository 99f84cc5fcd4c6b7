"""Quadrotor attitude laws, their design and the identified plant."""
import math

import control
import numpy as np
import pytest

from fmurig import master
from fmurig.models.controllers.attitude.design import lyapunov_gains, pid_gains
from fmu_driver import open_instance
from fmurig.cli import main
from ssp_writer import ssd_text, write_archive

TS = 0.002


def test_design_formulas_match_the_thesis_numbers(capsys):
    assert pid_gains(10.0, 0.8, 100.0)["kp"] == pytest.approx(10000.0)      # Q4 §4.4.1
    assert pid_gains(10.0, 0.8, 100.0)["kd"] == pytest.approx(1600.0)
    lyapunov = lyapunov_gains(10.0, 0.8, 100.0)                               # Q5 §5.5.1
    assert (lyapunov["p11"], lyapunov["p22"]) == pytest.approx((6.25, 0.0625))
    identified = pid_gains(10.0, 0.8, 1.0 / 48.0)                             # Q6.9–6.11
    assert identified == pytest.approx({"kp": 100 / 48, "kd": 16 / 48, "ki": 3.84 / 48})
    assert lyapunov_gains(10.0, 0.8, 1 / 48)["kp_equivalent"] == pytest.approx(100 / 48)
    assert main(["design", "pid", "--wn", "10", "--zeta", "0.8", "--J", "100"]) == 0
    out = capsys.readouterr().out
    assert "kp = 10000" in out and "kd = 1600" in out and "= 0.5 s (2 %)" in out
    assert main(["design", "lyapunov", "--wn", "10", "--zeta", "0.8", "--b-hat", "48"]) == 0
    assert "p11 = 6.25" in capsys.readouterr().out
    assert main(["design", "pid", "--wn", "10", "--zeta", "0.8"]) == 2


def test_identified_plant_matches_its_closed_form(fmu_dir):
    """Constant command u: φ(t) = b̂u/a²·(1 − e^{−at}(1 + at)) from rest."""
    plant = open_instance(fmu_dir / "QuadrotorRigIdentified.fmu")
    plant.set(u_roll=0.2, u_pitch=-3.0)   # pitch saturates at −1
    worst = 0.0
    for k in range(1, 1501):
        plant.step((k - 1) * TS, TS)
        t = k * TS
        shape = 1 - math.exp(-1.5 * t) * (1 + 1.5 * t)
        phi, theta = plant.get("phi", "theta")
        worst = max(worst, abs(phi - 48 * 0.2 / 2.25 * shape), abs(theta + 48 / 2.25 * shape))
    plant.close()
    assert worst <= 1e-9


def _loop(tmp_path, fmu_dir, law, gains, plant, stop, disturbance=None, name="loop"):
    components = [("ref", "AngleSignal.fmu", TS, [("y", "output", "Real")]),
                  ("ctrl", f"{law}.fmu", TS, [("ref", "input", "Real"), ("angle", "input", "Real"),
                                               ("rate", "input", "Real"), ("u", "output", "Real")]),
                  ("rig", "QuadrotorRigIdentified.fmu", TS, [("u_roll", "input", "Real"), ("dist_roll", "input", "Real"),
                                                             ("phi", "output", "Real"), ("p", "output", "Real")])]
    connections = [("ref", "y", "ctrl", "ref"), ("rig", "phi", "ctrl", "angle"), ("rig", "p", "ctrl", "rate"),
                   ("ctrl", "u", "rig", "u_roll")]
    values = {"ref": [("offset", "Real", 1.0), ("amp", "Real", 0.0)], "ctrl": gains, "rig": plant}
    if disturbance is not None:
        components.append(("dist", "Signal.fmu", TS, [("y", "output", "Real")]))
        connections.append(("dist", "y", "rig", "dist_roll"))
        values["dist"] = [("amp", "Real", 0.0), ("step_amp", "Real", disturbance), ("step_time", "Real", 0.0)]
    ssd = ssd_text(name, components, connections, base_step=TS, stop_time=stop, parameter_sets=[("nominal", values)])
    fmus = [fmu_dir / f for f in ("AngleSignal.fmu", "Signal.fmu", f"{law}.fmu", "QuadrotorRigIdentified.fmu")]
    archive = write_archive(tmp_path / f"{name}.ssp", ssd, fmus)
    return master.run(archive, output=tmp_path / name)["rig"]


J, WN, ZETA, TAU = 100.0, 10.0, 0.8, 0.005
DOUBLE_INTEGRATOR = [("a", "Real", 0.0), ("b_hat", "Real", 1.0 / J), ("u_limit", "Real", 1e9)]


def _pid(kp, ki, kd):
    return [("kp", "Real", kp), ("ki", "Real", ki), ("kd", "Real", kd), ("tau", "Real", TAU),
            ("u_limit", "Real", 1e9)]


def _continuous(kp, ki, kd, t):
    """Step response of the continuous loop of the same gains (derivative on the angle)."""
    G = control.tf([1.0], [J, 0.0, 0.0])
    forward = control.tf([kp, ki], [1.0, 0.0]) if ki else control.tf([kp], [1.0])
    derivative = control.tf([kd, 0.0], [TAU, 1.0])
    loop = forward * control.feedback(G, forward + derivative)
    return control.step_response(loop, t).outputs


@pytest.mark.parametrize("kind", ["PID", "PD"])
def test_double_integrator_step_follows_the_continuous_loop(tmp_path, fmu_dir, kind):
    gains = pid_gains(WN, ZETA, J)
    ki = gains["ki"] if kind == "PID" else 0.0
    rig = _loop(tmp_path, fmu_dir, "AttitudePID", _pid(gains["kp"], ki, gains["kd"]), DOUBLE_INTEGRATOR, 3.0)
    reference = _continuous(gains["kp"], ki, gains["kd"], rig["time"])
    assert np.abs(rig["phi"] - reference).max() <= 0.03
    info = control.step_info(rig["phi"], T=rig["time"], SettlingTimeThreshold=0.02)
    assert info["SettlingTime"] < 1.0 and info["Overshoot"] < 6.0


@pytest.mark.parametrize("scale", [0.6, 1.4])
def test_both_laws_stay_stable_at_plus_minus_40_percent_inertia(tmp_path, fmu_dir, scale):
    gains, lyapunov = pid_gains(WN, ZETA, J), lyapunov_gains(WN, ZETA, J)
    plant = [("a", "Real", 0.0), ("b_hat", "Real", 1.0 / (scale * J)), ("u_limit", "Real", 1e9)]
    for law, values in (("AttitudePID", _pid(gains["kp"], gains["ki"], gains["kd"])),
                        ("AttitudeLyapunov", [("J", "Real", J), ("p11", "Real", lyapunov["p11"]),
                                              ("p22", "Real", lyapunov["p22"]), ("ki", "Real", gains["ki"]),
                                              ("tau", "Real", TAU), ("u_limit", "Real", 1e9)])):
        rig = _loop(tmp_path, fmu_dir, law, values, plant, 4.0, name=f"{law}{scale}")
        tail = rig["time"] > 3.0
        assert np.abs(rig["phi"][tail] - 1.0).max() < 0.02, law


def test_pid_and_lyapunov_are_identical_for_a_constant_reference(tmp_path, fmu_dir):
    """Q6.5: kp = J·p11/p22, kd = J/p22 on the identified plant (Ts = 2 ms, saturating)."""
    Jid = 1.0 / 48.0
    lyapunov = lyapunov_gains(WN, ZETA, Jid)
    plant = [("b_hat", "Real", 48.0), ("a", "Real", 1.5)]
    pid = _loop(tmp_path, fmu_dir, "AttitudePID",
                [("kp", "Real", lyapunov["kp_equivalent"]), ("kd", "Real", lyapunov["kd_equivalent"]),
                 ("ki", "Real", lyapunov["ki"]), ("tau", "Real", TAU)], plant, 3.0, name="pid")
    lya = _loop(tmp_path, fmu_dir, "AttitudeLyapunov",
                [("J", "Real", Jid), ("p11", "Real", lyapunov["p11"]), ("p22", "Real", lyapunov["p22"]),
                 ("ki", "Real", lyapunov["ki"]), ("tau", "Real", TAU)], plant, 3.0, name="lyapunov")
    assert np.abs(pid["phi"] - lya["phi"]).max() <= 1e-12
    assert pid["phi"][-1] == pytest.approx(1.0, abs=0.05)


def test_integral_removes_the_steady_error_of_a_step_disturbance(tmp_path, fmu_dir):
    """PD settles at d/kp; the PID's error decays below 1 % of d/kp within 150 s (slowly:
    ki = 3.84·J puts the integral pole near −0.039 rad/s)."""
    gains, d = pid_gains(WN, ZETA, J), 100.0
    pd = _loop(tmp_path, fmu_dir, "AttitudePID", _pid(gains["kp"], 0.0, gains["kd"]), DOUBLE_INTEGRATOR,
               10.0, disturbance=d, name="pd")
    assert 1.0 - pd["phi"][-1] == pytest.approx(-d / gains["kp"], rel=0.01)
    pid = _loop(tmp_path, fmu_dir, "AttitudePID", _pid(gains["kp"], gains["ki"], gains["kd"]), DOUBLE_INTEGRATOR,
                150.0, disturbance=d, name="pidd")
    assert abs(1.0 - pid["phi"][-1]) < 0.01 * d / gains["kp"]
    assert abs(1.0 - pid["phi"][pid["time"] >= 10.0][0]) > 0.5 * d / gains["kp"]  # still large at 10 s


def test_design_writes_a_parameter_set_the_build_packs(tmp_path, capsys):
    from fmurig.toolchain.pack import parameter_sets

    folder = tmp_path / "system"
    folder.mkdir()
    assert main(["design", "lyapunov", "--wn", "10", "--zeta", "0.8", "--J", "100",
                 "--write", str(folder / "designed.ssv"), "--name", "designed"]) == 0
    assert main(["design", "pid", "--wn", "5", "--zeta", "1", "--b-hat", "48", "--components", "roll",
                 "--write", str(folder / "slow.ssv"), "--name", "slow"]) == 0
    capsys.readouterr()
    sets = dict(parameter_sets(folder))
    lyapunov = {(c, p.get("name")): float(p[0].get("value")) for c, ps in sets["designed"].items() for p in ps}
    assert lyapunov == {("roll", "J"): 100.0, ("roll", "p11"): 6.25, ("roll", "p22"): 0.0625,
                        ("roll", "ki"): 384.0, ("pitch", "J"): 100.0, ("pitch", "p11"): 6.25,
                        ("pitch", "p22"): 0.0625, ("pitch", "ki"): 384.0}
    pid = {p.get("name"): float(p[0].get("value")) for p in sets["slow"]["roll"]}
    assert pid == pytest.approx({"kp": 25 / 48, "ki": 3.84 / 48, "kd": 10 / 48})
    assert main(["design", "--kc", "1", "--tc", "1", "--write", str(folder / "x.ssv")]) == 2
