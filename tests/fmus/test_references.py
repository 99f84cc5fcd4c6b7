"""The reference results every shipped FMU carries (FMI-LS-REF): committed beside
each model, copied into the FMU byte for byte by the build (never regenerated), and — for
the models with a closed form — equal to that closed form, computed here without the
model's code. Row n of a result is the outputs after the step that ends at t_n, with the
inputs of row n − 1 held over that step (FMPy's loop, and `fmurig validate`'s)."""
import csv
import math
import zipfile

import numpy as np
import pytest

from fmurig.models.controllers.attitude.laws import AttitudePID
from fmurig.toolchain.build import CATALOGUE, ROOT
from fmurig.toolchain.references import LS_REF


def _folder(module):
    return ROOT.joinpath(*module.split(".")[:-1]) / "reference"


def _table(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    parse = lambda text: {"true": 1.0, "false": 0.0}.get(text, None) if text in ("true", "false") else float(text)  # noqa: E731
    return {name: np.array([parse(row[i]) for row in rows[1:]]) for i, name in enumerate(rows[0])}


@pytest.mark.parametrize("module, name", CATALOGUE)
def test_every_fmu_carries_its_committed_references_byte_for_byte(fmu_dir, module, name):
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    expected = {f"{name}_out.csv"} | ({f"{name}_in.csv"} if any(v.causality == "input" for v in md.modelVariables) else set())
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as fmu:
        layered = {n.rsplit("/", 1)[1]: fmu.read(n) for n in fmu.namelist() if n.startswith(LS_REF + "/")}
    assert set(layered) == expected | {"fmi-ls-manifest.xml"}
    for file in expected:
        assert layered[file] == (_folder(module) / file).read_bytes(), file
        assert f'source="{file}"' in layered["fmi-ls-manifest.xml"].decode()
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    columns = list(_table(_folder(module) / f"{name}_out.csv"))
    assert columns[0] == "time" and sorted(columns[1:]) == sorted(outputs)


def _pairs(name, folder):
    inputs, outputs = _table(folder / f"{name}_in.csv"), _table(folder / f"{name}_out.csv")
    held = {k: np.concatenate([v[:1], v[:-1]]) for k, v in inputs.items()}   # row n: inputs of row n − 1
    return held, outputs


def test_encoder_reference_is_the_p3_60_quantization():
    held, out = _pairs("Encoder", ROOT / "fmurig" / "models" / "plants" / "encoder" / "reference")
    slot = 2 * math.pi / 1024
    expected = [math.trunc(a / slot) * slot if a >= 0 else math.trunc(a / slot) * slot - slot for a in held["angle"]]
    assert np.allclose(out["angle_meas"], expected, rtol=0, atol=1e-15)


def test_rate_gyro_reference_is_its_input_without_errors():
    held, out = _pairs("RateGyro", ROOT / "fmurig" / "models" / "plants" / "rate_gyro" / "reference")
    assert np.array_equal(out["rate_meas"], held["rate"])


def test_camera_reference_is_the_p3_2_to_3_4_geometry():
    held, out = _pairs("Camera", ROOT / "fmurig" / "models" / "plants" / "camera" / "reference")
    dx, dy, dz = held["los_x"], held["los_y"], held["los_z"]
    seen = (dy > 0) & (np.abs(dx / dy) <= math.tan(0.3)) & (np.abs(dz / dy) <= math.tan(0.3))
    assert np.array_equal(out["in_view"], seen.astype(float)) and seen.any()
    assert np.allclose(out["e_az"], np.where(seen, np.arctan(dx / dy), 0.0), rtol=0, atol=1e-15)
    assert np.allclose(out["e_el"], np.where(seen, np.arctan(dz / dy), 0.0), rtol=0, atol=1e-15)


def test_mixer_reference_inverts_the_q2_force_and_torque_map():
    held, out = _pairs("Mixer", ROOT / "fmurig" / "models" / "plants" / "mixer" / "reference")
    k1, k2, ell = 2.784, 0.05, 0.25
    # [F, τφ, τθ, τψ] = A·[δf, δr, δb, δl] (Q2 §2.3.4), solved by numpy
    a = np.array([[k1, k1, k1, k1], [0, -ell * k1, 0, ell * k1], [ell * k1, 0, -ell * k1, 0], [-k2, k2, -k2, k2]])
    for n in range(len(out["time"])):
        b = [held["F"][n], held["tau_phi"][n] + ell * k1 * held["u_roll"][n],
             held["tau_theta"][n] + ell * k1 * held["u_pitch"][n], held["tau_psi"][n] + k2 * held["u_yaw"][n]]
        duty = np.clip(np.linalg.solve(a, b), 0.0, 1.0)
        assert np.allclose([out[f"delta_{m}"][n] for m in "frbl"], duty, rtol=0, atol=1e-12)


def test_attitude_pid_reference_is_its_law_sampled_every_ts_one_sample_late():
    inputs, out = _table(ROOT / "fmurig" / "models" / "controllers" / "attitude_pid" / "reference" / "AttitudePID_in.csv"), \
        _table(ROOT / "fmurig" / "models" / "controllers" / "attitude_pid" / "reference" / "AttitudePID_out.csv")
    law = AttitudePID(100.0 / 48.0, 3.84 / 48.0, 16.0 / 48.0, 0.005, 1.0, False)
    samples = [law.update(r, a, q, 0.002) for r, a, q in zip(inputs["ref"], inputs["angle"], inputs["rate"])]
    assert out["u"][0] == 0.0
    assert np.array_equal(out["u"][1:], samples[:-1])
