"""`fmurig demo`: run the built FMUs on their own with fmpy and plot what they do."""
from pathlib import Path

import numpy as np

from fmurig.master import RESULTS, require


def _plot(path, time, series, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(series), 1, sharex=True, figsize=(8, 2.2 * len(series)))
    for ax, (label, curves) in zip(np.atleast_1d(axes), series.items()):
        for name, values in curves.items():
            if "(true)" in name:   # wide and pale beneath the quantized readings, which would hide it
                ax.plot(time, values, label=name, color="grey", linewidth=4, alpha=0.45, zorder=1)
            else:
                ax.plot(time, values, label=name, drawstyle="steps-post" if "meas" in name else "default",
                        linewidth=1.0, zorder=2)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pantilt_standalone(fmu_dir, out):
    """The PanTilt FMU's default experiment: spin-up and elevation stop."""
    from fmpy import simulate_fmu
    r = simulate_fmu(str(fmu_dir / "PanTilt.fmu"), output_interval=0.01)
    path = out / "pantilt_standalone.png"
    _plot(path, r["time"], {
        "angle [rad]": {"alpha": r["alpha"], "beta": r["beta"]},
        "rate [rad/s]": {"alpha_dot": r["alpha_dot"], "beta_dot": r["beta_dot"]},
        "current [A]": {"i1": r["i1"], "i2": r["i2"]},
    }, "PanTilt alone: u1 = 1 V, u2 = 0.5 V from rest; beta stops at 80°")
    return path


def encoder_fig_3_30(fmu_dir, out):
    """The thesis's Fig. 3.30: α = sin t read by encoders of 36 and 1024 slots."""
    from fmpy import simulate_fmu
    t = np.linspace(0.0, 10.0, 10_001)
    signal = np.array(list(zip(t, np.sin(t))), dtype=[("time", float), ("angle", float)])
    curves = {"alpha = sin t (true)": np.sin(t)}
    for slots in (36, 1024):
        r = simulate_fmu(str(fmu_dir / "Encoder.fmu"), stop_time=10.0, step_size=1e-3,
                         output_interval=1e-3, input=signal, start_values={"nf": slots})
        curves[f"angle_meas, nf = {slots}"] = np.interp(t, r["time"], r["angle_meas"])
    path = out / "encoder_fig_3_30.png"
    _plot(path, t, {"angle [rad]": curves}, "Encoder quantization (P3.60-3.61, Fig. 3.30)")
    return path


def gyro_fuzzy_on_a_ship(fmu_dir, out):
    """Type 3 (gyro stabilization + fuzzy pursuit) on a rolling, pitching base."""
    from fmurig import master
    from fmurig.studies.plotting import plot_results

    result = master.run(fmu_dir / "pantilt_gyro_fuzzy.ssp", parameter_set="ship",
                        output=out / "pantilt_gyro_fuzzy_ship", overwrite=True)   # the demo's own folder
    return result.output, plot_results(result.output)


def run(fmu_dir=Path("fmus"), out=RESULTS / "demo", log=print):
    require("matplotlib", "the demo's plots")
    from fmurig.studies.compare import compare, format_table

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    log(f"wrote {pantilt_standalone(fmu_dir, out)}")
    log(f"wrote {encoder_fig_3_30(fmu_dir, out)}")
    results, figures = gyro_fuzzy_on_a_ship(fmu_dir, out)
    log(f"ran pantilt_gyro_fuzzy on 'ship': tables and run.json in {results}, "
        f"{len(figures)} figures in {results / 'plots'}")
    table, table_path, figure = compare("ship", output=out / "compare_ship",
                                        systems=[fmu_dir / f"{name}.ssp" for name in
                                                 ("pantilt_vision_pid", "pantilt_encoder_cascade",
                                                  "pantilt_gyro_fuzzy")], log=lambda *_: None)
    log("the three architectures on 'ship' (20 s):")
    log(format_table(table))
    log(f"comparison table {table_path}, overlay plot {figure}")
    return out
