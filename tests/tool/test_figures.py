"""Every figure the README and docs/ show, looked at: each is made by the code that made it
(with small inputs where the real one takes minutes), and every axis of it must have a
label with a unit in brackets — `[rad]`, `[V]`, `[mrad]`, `[deg]`, `[Hz]`, `[count]` — or
say what it counts. Also the plots' content rules: booleans as steps on their own axis,
panels by unit, runs that never settled counted, the shipped value marked."""
import json
import re
from pathlib import Path

import matplotlib
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

import fmurig  # noqa: E402
from fmurig.studies import compare, demo, frequency_report, plotting, reproduce  # noqa: E402
from fmurig.studies.frequency_response import Experiment, FrequencyResponse  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture
def saved(monkeypatch):
    """The figures saved while the fixture is active: [(path, [(x label, y label, title)])]."""
    found = []
    original = Figure.savefig

    def looking(self, target, *args, **kwargs):
        found.append((str(getattr(target, "name", target)),
                      [(ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) for ax in self.axes if ax.get_visible()]))
        return original(self, target, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", looking)
    return found


def _every_axis_has_units(figures, shared_x=True):
    assert figures
    for path, axes in figures:
        for number, (x, y, _) in enumerate(axes):
            assert UNIT.search(y), f"{path}: axis {number} has no unit on its y label '{y}'"
            last = number == len(axes) - 1
            if x or last or not shared_x:
                assert UNIT.search(x), f"{path}: axis {number} has no unit on its x label '{x}'"


def test_the_readme_and_docs_show_only_figures_checked_here():
    shown = set()
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        shown |= set(re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", page.read_text()))
    assert {Path(p).name for p in shown} == {"pantilt_standalone.png", "type3_latency_margin.png",
                                             "comparison_ship.png", "quadrotor_integral_gain.png",
                                             "type3_pursuit_bode.png"}


def test_pantilt_alone_and_the_encoder_figure(fmu_dir, tmp_path, saved):
    demo.pantilt_standalone(fmu_dir, tmp_path)
    _every_axis_has_units(saved)
    saved.clear()
    import matplotlib.axes
    lines = []
    original = matplotlib.axes.Axes.plot

    def keep(self, *args, **kwargs):
        drawn = original(self, *args, **kwargs)
        lines.extend(drawn)
        return drawn

    matplotlib.axes.Axes.plot = keep
    try:
        demo.encoder_fig_3_30(fmu_dir, tmp_path)
    finally:
        matplotlib.axes.Axes.plot = original
    _every_axis_has_units(saved)
    true = next(line for line in lines if "(true)" in line.get_label())
    quantized = [line for line in lines if "angle_meas" in line.get_label()]
    assert true.get_linewidth() > max(q.get_linewidth() for q in quantized) and true.get_zorder() < quantized[0].get_zorder()


def _tables(t):
    error = 1e-3 * (1 + np.sin(t))
    return {"PanTilt": {"time": t, "pointing_error": error, "u1": np.sin(3 * t), "u2": 0.2 * np.cos(t)}}


def test_the_comparison_figure_shows_the_base_and_the_excluded_transient(tmp_path, saved):
    t = np.linspace(0.0, 4.0, 401)
    results = {name: _tables(t) for name in compare.ARCHITECTURES}
    base = compare.base_motion("pantilt_gyro_fuzzy", "ship")
    assert base is not None and set(base) == {"roll", "pitch"}
    assert np.degrees(np.max(np.abs(base["roll"](np.linspace(0, 10, 1001))))) == pytest.approx(10.0, rel=1e-3)
    assert compare.base_motion("pantilt_gyro_fuzzy", "nominal") is None
    compare._overlay(results, tmp_path / "comparison.png", "ship", base)
    _every_axis_has_units(saved)
    labels = [y for _, y, _ in saved[0][1]]
    assert labels[0] == "base motion [deg]" and labels[1] == "pointing error [mrad]"
    assert all("voltage [V]" in y for y in labels[2:])


def test_the_integral_gain_figure(tmp_path, saved):
    class Runs:
        output = tmp_path

        def run(self, name, system, parameter_set, stop_time, overrides):
            t = np.linspace(0.0, stop_time, 301)
            return {"Plant": {"time": t, "phi": 1.0 - np.exp(-3 * t)}}

        def row(self, *args, **kwargs):
            pass

    reproduce._integral_gain_figure(Runs(), [])
    _every_axis_has_units(saved, shared_x=False)


def _sweep(folder, never_settled=3):
    latency = np.repeat([0.0, 0.04, 0.08], 12)
    scale = np.tile(np.linspace(0.04, 0.47, 12), 3)
    rms = 1e-3 * (1 + 10 * scale * (1 + 20 * latency)) * np.exp(np.random.default_rng(1).normal(0, 0.3, 36))
    settling = np.where(np.arange(36) < never_settled, np.nan, 2 + scale)
    columns = {"run": np.arange(36), "seed": np.zeros(36, int), "status": ["completed"] * 36,
               "message": [None] * 36, "Camera.extra_latency": latency, "FuzzyPursuit.M3_az": scale,
               "rms_error_rad": rms, "Plant.phi:settling_time_s": settling}
    folder.mkdir()
    pq.write_table(pa.table(columns), folder / "sweep.parquet")
    (folder / "sweep.json").write_text(json.dumps({
        "system": "pantilt_gyro_fuzzy", "variations": ["Camera.extra_latency=[0, 0.04, 0.08]",
                                                       "FuzzyPursuit.M3_az=linspace(0.04, 0.47, 12)"],
        "units": {"Camera.extra_latency": "s", "FuzzyPursuit.M3_az": "rad/s2"}}))
    return folder


def test_the_latency_margin_figure_has_units_and_the_shipped_value(tmp_path, saved):
    sweep = _sweep(tmp_path / "sweep")
    plotting.plot_sweep(sweep, x="FuzzyPursuit.M3_az", group="Camera.extra_latency", log_y=True,
                        metrics=["rms_error_rad", "Plant.phi:settling_time_s"], mark=(0.08, "shipped M3"))
    _every_axis_has_units(saved, shared_x=False)
    titles = {axes[0][2]: axes[0] for _, axes in saved}
    x, y, _ = titles["pantilt_gyro_fuzzy: RMS pointing error [rad] vs FuzzyPursuit.M3_az [rad/s2] (36 runs)"]
    assert x == "FuzzyPursuit.M3_az [rad/s2]" and y == "RMS pointing error [rad]"
    x, y, _ = titles["pantilt_gyro_fuzzy: Plant.phi settling time [s] (36 runs, 3 never settled)"]
    assert y == "runs [count]"


def test_overlaid_runs_group_panels_by_unit_and_draw_booleans_as_steps(fmu_dir, tmp_path, saved):
    for name, step in (("fast", None), ("slow", {"Camera": 0.08})):
        fmurig.simulate(fmu_dir / "pantilt_gyro_fuzzy.ssp", stop_time=0.4, step_sizes=step, output=tmp_path / name)
    path = plotting.plot_overlay([tmp_path / "fast", tmp_path / "slow"],
                                 ["PanTilt.alpha", "PanTilt.beta", "PanTilt.alpha_dot", "Camera.in_view"],
                                 tmp_path / "plots")
    assert path.name == "overlay.png"
    _every_axis_has_units(saved)
    labels = [y for _, y, _ in saved[0][1]]
    assert labels == ["[rad]", "[rad/s]", "in_view [true/false]"]


def test_the_bode_and_nyquist_figures(tmp_path, saved):
    experiment = Experiment("loop.ssp", None, {}, {}, "feedthrough", "Plant.u_roll", "roll.u", True, 1.0, 0.01, 4,
                            2.0, 10.0)
    omega = 2 * np.pi * np.logspace(-1, 1.5, 12)
    response = 30 / (1j * omega * (1 + 1j * omega / 20))
    rows = [{"frequency": w / (2 * np.pi), "omega": w, "magnitude": abs(h), "magnitude_db": 20 * np.log10(abs(h)),
             "phase": np.degrees(np.angle(h)), "real": h.real, "imag": h.imag, "distortion": 0.0, "transient": 0.0,
             "linearity": None} for w, h in zip(omega, response)]
    result = FrequencyResponse(experiment, rows, {"input": "1", "output": "1"},
                               {"gain_crossover_frequency": 4.0, "phase_margin": 40.0,
                                "phase_crossover_frequency": None, "gain_margin_db": None})
    frequency_report.bode_figure(result, tmp_path / "bode.png")
    frequency_report.nyquist_figure(result, tmp_path / "nyquist.png")
    _every_axis_has_units(saved)
    assert saved[0][1][0][1] == "magnitude [dB]" and saved[0][1][1][1] == "phase [deg]"
    assert saved[0][1][1][0] == "frequency [Hz]"
