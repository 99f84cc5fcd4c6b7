"""Type 3 robust to latency and to the master's timing: the shipped pursuit
gains track with 0–2 extra camera frames under both algorithms, stay well ahead of
type 1, and the shipped archive keeps the target in view in libcosim; the linearized
outer loop predicts which gains are stable."""
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmurig import master
from fmurig.models.controllers.fuzzy_pursuit.mamdani import flc

STOP = 20.0
M1, DELTA = 1.0 / 0.3, 0.04
SHIPPED = {"M2": 2.0, "M3": 0.08}
THESIS = {"M2": 4 * DELTA / 0.3, "M3": 0.3 / (8 * DELTA)}


def _pointing(fmu_dir, tmp_path, system, parameter_set, algorithm="feedthrough", latency=0.0, stop=STOP):
    overrides = {"Camera.extra_latency": latency} if latency else {}
    result = master.run(fmu_dir / f"{system}.ssp", parameter_set=parameter_set, stop_time=stop,
                        algorithm=algorithm, overrides=overrides,
                        output=tmp_path / f"{system}-{parameter_set}-{algorithm}-{latency}")
    plant = result["PanTilt"]
    return plant["time"], plant["pointing_error"], result["Camera"]["in_view"]


ROBUSTNESS = ["--algorithm", "feedthrough", "jacobi", "--latency", "0", "0.04", "0.08"]


def _readme_table(parameter_set):
    """The table the README shows under its `<!-- robustness SET -->` mark: what
    `fmurig compare --parameter-set SET --algorithm feedthrough jacobi --latency 0 0.04 0.08`
    printed."""
    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    return text.split(f"<!-- robustness {parameter_set} -->\n", 1)[1].split("\n\n", 1)[0].strip()


def _readme_robustness(parameter_set):
    """{(algorithm, latency): [(RMS, max) mrad per architecture: type 1, 2, 3]} of that table."""
    rows = re.findall(r"^\| (feedthrough|jacobi), extra latency ([0-9.]+) ms \| (.+) \|$",
                      _readme_table(parameter_set), re.M)
    return {(algorithm, float(ms) / 1e3): [tuple(float(x) for x in cell.split(" / ")) for cell in cells.split(" | ")]
            for algorithm, ms, cells in rows}


def _rms(t, e, start, stop=np.inf):
    window = (t >= start) & (t < stop)
    return float(np.sqrt(np.mean(e[window] ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("parameter_set", ("nominal",))   # ship: test_the_readmes_robustness_table_is_the_commands
def test_type3_holds_its_accuracy_with_latency_and_under_jacobi(fmu_dir, tmp_path, parameter_set):
    limits = {("feedthrough", 0.0): 2e-3, ("feedthrough", 0.04): 2e-3, ("jacobi", 0.0): 2e-3,
              ("feedthrough", 0.08): 5e-3}
    type3 = {}
    readme = _readme_robustness(parameter_set)
    assert len(readme) == 6, readme
    for (algorithm, latency), limit in limits.items():
        t, e, _ = _pointing(fmu_dir, tmp_path, "pantilt_gyro_fuzzy", parameter_set, algorithm, latency)
        type3[(algorithm, latency)] = rms = _rms(t, e, 1.0)
        assert rms <= limit, (algorithm, latency, rms)
        assert _rms(t, e, STOP - 5.0) <= _rms(t, e, 1.0, 6.0), f"{algorithm}, {latency} s: the error grows"
        shown = readme[(algorithm, latency)][2]   # the README's numbers are these runs'
        assert abs(shown[0] - 1e3 * rms) <= 0.0051 and abs(shown[1] - 1e3 * e[t >= 1.0].max()) <= 0.0051, \
            (algorithm, latency, shown, 1e3 * rms)
    # on a ship the gyro loop rejects the base motion that type 1 only sees through the
    # camera; on a fixed base both are left with the target's acceleration, which the
    # latency margin bounds for type 3 (its acceleration constant M3·a·M1/Δ ≲ 25 s⁻² for
    # two frames, docs/fuzzy_pursuit.md)
    better = 5.0 if parameter_set == "ship" else 3.0
    for latency in (0.0, 0.04):
        t, e, _ = _pointing(fmu_dir, tmp_path, "pantilt_vision_pid", parameter_set, latency=latency)
        assert _rms(t, e, 1.0) >= better * type3[("feedthrough", latency)], latency
        shown = readme[("feedthrough", latency)][0]
        assert abs(shown[0] - 1e3 * _rms(t, e, 1.0)) <= 0.0051, (latency, shown)


# the latency margin is two frames; Jacobi shows every frame one frame later
@pytest.mark.parametrize("algorithm, frames", [("feedthrough", 0), ("feedthrough", 1), ("feedthrough", 2),
                                               ("jacobi", 0), ("jacobi", 1)])
def test_type3_keeps_the_target_in_view_on_the_noisy_set(fmu_dir, tmp_path, algorithm, frames):
    t, e, in_view = _pointing(fmu_dir, tmp_path, "pantilt_gyro_fuzzy", "noisy", algorithm, frames * DELTA, stop=10.0)
    assert np.all(in_view[frames + 2:]), "the target left the field of view"
    assert _rms(t, e, 1.0) < 5e-3


def test_the_thesis_first_estimate_oscillates_where_the_shipped_gains_do_not(fmu_dir, tmp_path):
    t, e, _ = _pointing(fmu_dir, tmp_path, "pantilt_gyro_fuzzy", "ship_first_estimate", stop=10.0)
    assert _rms(t, e, 1.0) > 10 * 2e-3


def _variant(archive, parameter_set, folder):
    """The SSD of `parameter_set` in the unpacked `archive`: SystemStructure.ssd binds
    `nominal`, NAME.ssd the set NAME (libcosim loads either file)."""
    with zipfile.ZipFile(archive) as src:
        src.extractall(folder)
    return folder / ("SystemStructure.ssd" if parameter_set == "nominal" else f"{parameter_set}.ssd")


@pytest.mark.parametrize("parameter_set", ("nominal", "ship", "noisy"))
def test_libcosim_keeps_the_target_in_view_with_the_shipped_archive(fmu_dir, tmp_path, parameter_set):
    from libcosimpy.CosimEnums import CosimVariableCausality
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ssd = _variant(fmu_dir / "pantilt_gyro_fuzzy.ssp", parameter_set, tmp_path / "system")
    execution = CosimExecution.from_ssp_file(ssp_path=str(ssd))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    camera = slaves["Camera"]
    in_view = next(v.reference for v in execution.slave_variables(camera)
                   if v.name == b"in_view" and v.causality == CosimVariableCausality.OUTPUT.value)
    seen = []
    for _ in range(250):   # 10 s in camera frames
        assert execution.step(40)
        seen.append(observer.last_boolean_values(camera, [in_view])[0])
    assert all(seen[2:]), f"libcosim lost the target on '{parameter_set}'"


def _loop_radius(m2, m3, frames):
    """Largest |z| of the linearized outer loop: w[k+1] = w[k] + M3·(a·M1·ê[k] + b·M2·(ê[k] −
    ê[k−1])/Δ), θ[k+1] = θ[k] + Δ·w[k] (an ideal rate loop), ê[k] = r[k−L] − θ[k−L], with a and
    b the slopes of the Mamdani surface at the origin."""
    h = 1e-6
    a = (flc(h, 0.0, 0.0) - flc(-h, 0.0, 0.0)) / (2 * h)
    b = (flc(0.0, h, 0.0) - flc(0.0, -h, 0.0)) / (2 * h)
    ki, kd = m3 * a * M1, m3 * b * m2 / DELTA
    poly = np.polymul([1.0, -2.0, 1.0], [1.0] + [0.0] * (frames + 1))
    poly[-2:] += DELTA * np.array([ki + kd, -kd])
    return max(abs(np.roots(poly)))


def test_the_linearized_outer_loop_predicts_the_latency_margins():
    """The thesis's first estimate is unstable even without extra latency; the gains shipped
    before this issue (M3 halved) stable at 0 frames and unstable at 1; the shipped gains
    stable up to 2 frames (with margin) — what the runs above measure."""
    assert _loop_radius(THESIS["M2"], THESIS["M3"], 0) > 1.0
    assert _loop_radius(THESIS["M2"], THESIS["M3"] / 2, 0) < 1.0 < _loop_radius(THESIS["M2"], THESIS["M3"] / 2, 1)
    assert max(_loop_radius(SHIPPED["M2"], SHIPPED["M3"], frames) for frames in (0, 1, 2)) < 0.96


@pytest.mark.slow
def test_the_readmes_robustness_table_is_the_commands(fmu_dir, tmp_path, capsys, monkeypatch):
    """The README's command, run: its table is the README's, row for row (and its first
    condition's rows are the README's `fmurig compare --parameter-set ship` table); type 3 on the
    ship keeps its accuracy up to two frames of latency (one under Jacobi) where type 1
    is at least five times worse (the gyro loop rejects the base motion type 1 sees only
    through the camera)."""
    import csv

    from fmurig.cli import main
    from fmurig.studies import compare as compare_module

    monkeypatch.setattr(compare_module, "ARCHITECTURES", tuple(str(fmu_dir / f"{s}.ssp")
                                                               for s in compare_module.ARCHITECTURES))
    code = main(["compare", "--parameter-set", "ship", *ROBUSTNESS, "--output", str(tmp_path / "rob")])
    out = capsys.readouterr().out
    assert code == 0
    printed = out[out.index("| condition |"):].split("\n\n")[0].strip()
    printed = "\n".join(line for line in printed.splitlines() if line.startswith("|"))
    assert printed == _readme_table("ship")
    rows = list(csv.DictReader(open(tmp_path / "rob" / "robustness.csv")))
    assert len(rows) == 3 * 6
    rms = {(r["system"], r["algorithm"], float(r["extra_latency_s"])): float(r["rms_error_rad"]) for r in rows}
    # its first condition is `fmurig compare --parameter-set ship`'s runs: the README's first table
    plain = {r["system"]: {c: float(r[c]) for c in compare_module.COLUMNS} for r in rows
             if r["algorithm"] == "feedthrough" and float(r["extra_latency_s"]) == 0.0}
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    shown = readme.split("<!-- compare ship -->\n```\n", 1)[1].split("\n```", 1)[0]
    assert shown == compare_module.format_table(plain)
    for (algorithm, latency), limit in {("feedthrough", 0.0): 2e-3, ("feedthrough", 0.04): 2e-3,
                                        ("jacobi", 0.0): 2e-3, ("feedthrough", 0.08): 5e-3}.items():
        assert rms[("pantilt_gyro_fuzzy", algorithm, latency)] <= limit, (algorithm, latency)
        plant = master.Result.load(tmp_path / "rob" / f"pantilt_gyro_fuzzy_{algorithm}_{latency:g}s")["PanTilt"]
        t, e = plant["time"], plant["pointing_error"]
        assert _rms(t, e, STOP - 5.0) <= _rms(t, e, 1.0, 6.0), f"{algorithm}, {latency} s: the error grows"
    for latency in (0.0, 0.04):
        assert rms[("pantilt_vision_pid", "feedthrough", latency)] >= 5 * rms[("pantilt_gyro_fuzzy", "feedthrough",
                                                                              latency)]
    assert main(["compare", "--latency", "-0.04", "0", "--output", str(tmp_path / "bad")]) == 2
