"""The thesis schedule of P3 §3.3.1 (i.1–ii.5), written out literally as one monolithic
loop over the plant and sensor models, reproduces the orchestrator's default-mode run
of a type-2 system (with stand-in controllers)."""
import math

import numpy as np

from fmurig import master
from fmurig.models.plants.camera.vision import angular_errors
from fmurig.models.plants.encoder.quantization import encoder_reading
from fmurig.models.plants.pantilt import dynamics
from fmurig.models.plants.prescribed import Prescribed
from ssp_writer import ssd_text, write_archive

DT1, DT2, STOP, KP, SLOTS = 0.04, 0.001, 2.0, 20.0, 4096


def _type2_archive(tmp_path, fmu_dir, test_fmu_dir):
    rad = lambda names, kind: [(n, kind, "Real") for n in names]  # noqa: E731
    components = [
        ("Target", "Target.fmu", DT2, rad("xyz", "output")),
        ("PanTilt", "PanTilt.fmu", DT2, rad(("u1", "u2", "target_x", "target_y", "target_z"), "input")
         + rad(("alpha", "beta", "los_x", "los_y", "los_z"), "output")),
        ("Camera", "Camera.fmu", DT1, rad(("los_x", "los_y", "los_z"), "input")
         + rad(("e_az", "e_el"), "output") + [("in_view", "output", "Boolean")]),
        ("enc_alpha", "Encoder.fmu", DT2, [("angle", "input", "Real"), ("angle_meas", "output", "Real")]),
        ("enc_beta", "Encoder.fmu", DT2, [("angle", "input", "Real"), ("angle_meas", "output", "Real")]),
        ("outer", "OuterStandIn.fmu", DT1, rad(("e_az", "e_el", "alpha_meas", "beta_meas"), "input")
         + [("in_view", "input", "Boolean")] + rad(("alpha_d", "beta_d"), "output")),
        ("inner", "InnerStandIn.fmu", DT2, rad(("alpha_d", "beta_d", "alpha_meas", "beta_meas"), "input")
         + rad(("u1", "u2"), "output")),
    ]
    connections = [("Target", a, "PanTilt", f"target_{a}") for a in "xyz"]
    connections += [("PanTilt", f"los_{a}", "Camera", f"los_{a}") for a in "xyz"]
    connections += [("PanTilt", "alpha", "enc_alpha", "angle"), ("PanTilt", "beta", "enc_beta", "angle")]
    connections += [("Camera", v, "outer", v) for v in ("e_az", "e_el", "in_view")]
    connections += [("enc_alpha", "angle_meas", "outer", "alpha_meas"), ("enc_beta", "angle_meas", "outer", "beta_meas"),
                    ("enc_alpha", "angle_meas", "inner", "alpha_meas"), ("enc_beta", "angle_meas", "inner", "beta_meas"),
                    ("outer", "alpha_d", "inner", "alpha_d"), ("outer", "beta_d", "inner", "beta_d"),
                    ("inner", "u1", "PanTilt", "u1"), ("inner", "u2", "PanTilt", "u2")]
    sets = [("nominal", {"enc_alpha": [("nf", "Integer", SLOTS)], "enc_beta": [("nf", "Integer", SLOTS)],
                         "inner": [("kp", "Real", KP)]})]
    ssd = ssd_text("type2_standins", components, connections, base_step=DT2, stop_time=STOP, parameter_sets=sets)
    fmus = {fmu_dir / c[1] for c in components if (fmu_dir / c[1]).exists()}
    fmus |= {test_fmu_dir / c[1] for c in components if (test_fmu_dir / c[1]).exists()}
    return write_archive(tmp_path / "type2.ssp", ssd, sorted(fmus))


def _literal_schedule():
    """P3 §3.3.1 i.1–ii.5 with the FMUs' default parameters, as one loop."""
    gimbal, base = dynamics.Gimbal(), dynamics.BaseMotion()
    plant = dynamics.PanTiltPlant(gimbal, base, [0.0] * 6)
    target = (Prescribed(amp=2.0, freq=0.05), Prescribed(offset=10.0), Prescribed(amp=0.5, freq=0.1))
    clamp = lambda u: max(-12.0, min(12.0, u))  # noqa: E731
    per_outer = round(DT1 / DT2)
    set_point_in_use = (0.0, 0.0)    # α_d, β_d of (t − Δt1); none computed before t = 0
    set_point_next = None
    voltages_in_use = (0.0, 0.0)     # computed at (t − Δt2)
    trajectory = [tuple(plant.state[:2])]
    for j in range(round(STOP / DT2)):
        t = j * DT2
        alpha_bar = encoder_reading(plant.state[0], SLOTS)
        beta_bar = encoder_reading(plant.state[1], SLOTS)
        if j % per_outer == 0:   # i.1 / ii.1: an outer instant
            if set_point_next is not None:
                set_point_in_use = set_point_next
            position, transform = base.pose(t)
            los = dynamics.line_of_sight(gimbal, plant.state[0], plant.state[1], position, transform,
                                         tuple(s.evaluate(t)[0] for s in target))
            e_az, e_el, seen = angular_errors(los, 0.3, 0.3)
            set_point_next = (alpha_bar - e_az, beta_bar + e_el) if seen else (alpha_bar, beta_bar)
        alpha_d, beta_d = set_point_in_use
        computed = (clamp(KP * (alpha_d - alpha_bar)), clamp(KP * (beta_d - beta_bar)))
        plant.step(t, DT2, *voltages_in_use)   # i.2 / i.4: ZOH of the voltages of t − Δt2
        voltages_in_use = computed
        trajectory.append(tuple(plant.state[:2]))
    return np.array(trajectory)


def test_literal_type2_schedule_matches_the_orchestrator(tmp_path, fmu_dir, test_fmu_dir):
    archive = _type2_archive(tmp_path, fmu_dir, test_fmu_dir)
    result = master.run(archive, output=tmp_path / "out")
    pantilt = result["PanTilt"]
    expected = _literal_schedule()
    ours = np.column_stack([pantilt["alpha"], pantilt["beta"]])
    assert ours.shape == expected.shape
    assert np.abs(ours - expected).max() <= 1e-9
    assert np.ptp(expected[:, 0]) > 0.1 and np.ptp(expected[:, 1]) > 0.02, "the gimbal tracks"
    # the target stays in view: the camera sees it at every frame after the first second
    camera = result["Camera"]
    assert camera["in_view"][camera["time"] >= 1.0].all()
    # and Jacobi stepping (every sensor a step late) does not give this trajectory
    jacobi = master.run(archive, algorithm="jacobi", output=tmp_path / "jacobi")["PanTilt"]
    assert np.abs(jacobi["alpha"] - expected[:, 0]).max() > 1e-6
    assert math.isfinite(ours.sum())
