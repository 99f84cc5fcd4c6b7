"""The figures of `fmurig frequency-response`: Bode (magnitude in dB and phase in degrees
against frequency in Hz, the margins marked) and, for a loop, Nyquist (L(jω) against the
critical point −1 and the unit circle)."""
import math

from fmurig.studies.plotting import _save


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(result):
    experiment = result.experiment
    what = (f"loop gain L(jω) at {experiment.measured} → {experiment.injected}" if experiment.loop
            else f"{experiment.injected} → {experiment.measured}")
    return f"{result.experiment.archive.rsplit('/', 1)[-1]}: {what}, from t = {experiment.at:g} s"


def bode_figure(result, path):
    """Magnitude [dB] and unwrapped phase [deg] against frequency [Hz]; a loop's crossover
    frequencies and margins marked."""
    import numpy as np

    plt = _pyplot()
    rows = result.rows
    frequency = np.array([r["frequency"] for r in rows])
    magnitude = np.array([r["magnitude_db"] for r in rows])
    phase = np.degrees(np.unwrap(np.radians([r["phase"] for r in rows])))
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5), layout="constrained")
    top.semilogx(frequency, magnitude, "o-", markersize=3)
    bottom.semilogx(frequency, phase, "o-", markersize=3)
    ratio = "1" if result.units["input"] == result.units["output"] else \
        f"{result.units['output']}/{result.units['input']}"
    top.set_ylabel("magnitude [dB]" if ratio == "1" else f"magnitude [dB re 1 {ratio}]")
    bottom.set_ylabel("phase [deg]")
    bottom.set_xlabel("frequency [Hz]")
    margins = result.margins
    if margins.get("gain_crossover_frequency"):
        f = margins["gain_crossover_frequency"]
        top.axhline(0.0, color="grey", lw=0.8)
        bottom.axhline(-180.0, color="grey", lw=0.8)
        for ax in (top, bottom):
            ax.axvline(f, color="C2", ls="--", lw=0.8)
        bottom.annotate(f"PM {margins['phase_margin']:.1f}° at {f:.3g} Hz", (f, -180.0 + margins["phase_margin"]),
                        textcoords="offset points", xytext=(5, 5), fontsize=8, color="C2")
    if margins.get("phase_crossover_frequency") and margins.get("gain_margin_db") is not None:
        f = margins["phase_crossover_frequency"]
        for ax in (top, bottom):
            ax.axvline(f, color="C3", ls=":", lw=0.8)
        top.annotate(f"GM {margins['gain_margin_db']:.1f} dB at {f:.3g} Hz", (f, -margins["gain_margin_db"]),
                     textcoords="offset points", xytext=(-5, 8), fontsize=8, color="C3", ha="right")
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(_title(result), fontsize=9)
    return _save(fig, path)


def nyquist_figure(result, path):
    """L(jω) in the complex plane (the measured points and their mirror for −ω), the
    critical point −1 and the unit circle."""
    import numpy as np

    plt = _pyplot()
    response = np.array(result.response)
    fig, ax = plt.subplots(figsize=(5.5, 5.5), layout="constrained")
    ax.plot(response.real, response.imag, "o-", markersize=3, label="L(jω), ω > 0 (measured)")
    ax.plot(response.real, -response.imag, "--", color="C0", alpha=0.4, label="ω < 0 (mirror)")
    circle = np.linspace(0, 2 * math.pi, 200)
    ax.plot(np.cos(circle), np.sin(circle), color="grey", lw=0.6, label="|L| = 1")
    ax.plot([-1], [0], "x", color="C3", markersize=9, label="critical point −1")
    reach = max(2.0, float(np.min(np.abs(response))) * 3) if len(response) else 2.0
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L(jω) [1]")
    ax.set_ylabel("Im L(jω) [1]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(_title(result), fontsize=9)
    return _save(fig, path)
