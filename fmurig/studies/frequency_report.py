"""What `fmurig frequency-response` writes and prints: the table (CSV, units in its header),
the JSON summary, the Bode figure (magnitude in dB and phase in degrees against frequency in
Hz, the margins marked), for a loop the Nyquist figure (L(jω) against the critical point −1
and the unit circle), and the printed table of points and margins."""
import math

from fmurig.master import InputError
from fmurig.studies.frequency_response import COLUMN_UNITS, COLUMNS, SUMMARY, TABLE
from fmurig.studies.plotting import _save

DOUBTFUL = 0.1   # distortion or transient above this: the point is drawn open (read it with care)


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
    frequencies and margins marked; points whose checks exceed DOUBTFUL drawn open."""
    import numpy as np
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    plt = _pyplot()
    rows = result.rows
    frequency = np.array([r["frequency"] for r in rows])
    magnitude = np.array([r["magnitude_db"] for r in rows])
    phase = np.degrees(np.unwrap(np.radians([r["phase"] for r in rows])))
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5), layout="constrained")
    doubtful = np.array([max(r["distortion"], r["transient"]) > DOUBTFUL for r in rows])
    for ax, values in ((top, magnitude), (bottom, phase)):
        ax.semilogx(frequency, values, "-", color="C0", lw=1.2)
        ax.semilogx(frequency[~doubtful], values[~doubtful], "o", color="C0", markersize=3.5, label="measured")
        if doubtful.any():
            ax.semilogx(frequency[doubtful], values[doubtful], "o", markerfacecolor="white", color="C0",
                        markersize=5, label=f"distortion or transient > {DOUBTFUL:.0%}")
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    if doubtful.any():
        top.legend(fontsize=7, loc="lower left")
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
                        textcoords="offset points", xytext=(5, -14), fontsize=8, color="C2")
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


class Writer:
    """The results folder: the table rewritten as each point arrives (an interrupted study
    keeps what it measured), the JSON summary and the figures at the end."""

    def __init__(self, folder, overwrite, experiment, units):
        from fmurig.master import lock_folder, own_folder

        try:
            self.folder = own_folder(folder)
        except OSError as exc:
            raise InputError(f"--folder {folder}: cannot write there ({exc.strerror or exc})") from None
        if not overwrite and any(p.name != ".lock" for p in self.folder.iterdir()):
            raise InputError(f"--folder {folder}: holds results already (give --overwrite to replace them)")
        self.lock = lock_folder(self.folder, "another study is writing there")
        for name in (TABLE, SUMMARY, "bode.png", "nyquist.png"):
            (self.folder / name).unlink(missing_ok=True)
        self.experiment, self.units = experiment, units

    def _unit(self, column):
        ratio = "1" if self.units["input"] == self.units["output"] else f"{self.units['output']}/{self.units['input']}"
        return COLUMN_UNITS.get(column, ratio if column in ("magnitude", "real", "imag") else "1")

    def rows(self, rows):
        from fmurig.master import replace_atomically

        lines = [",".join(f"{c} [{self._unit(c)}]" for c in COLUMNS)]
        for row in sorted(rows, key=lambda r: r["frequency"]):
            lines.append(",".join("" if row[c] is None else repr(float(row[c])) for c in COLUMNS))
        replace_atomically(self.folder / TABLE, "\n".join(lines) + "\n")

    def finish(self, result):
        import json

        from fmurig.master import replace_atomically

        try:
            self.rows(result.rows)
            summary = _finite({"status": result.status, "experiment": result.experiment.__dict__,
                               "units": result.units, "margins": result.margins, "points": result.rows})
            replace_atomically(self.folder / SUMMARY, json.dumps(summary, indent=1, sort_keys=True, default=str) + "\n")
            figures = []
            if result.rows:
                figures.append(bode_figure(result, self.folder / "bode.png"))
                if result.experiment.loop:
                    figures.append(nyquist_figure(result, self.folder / "nyquist.png"))
            return figures
        finally:
            self.lock.close()


def _finite(value):
    """`value` with every non-finite number as None (JSON has none)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return None if isinstance(value, float) and not math.isfinite(value) else value


def format_result(result):
    """The points and, for a loop, the margins, as the command prints them."""
    units = result.units
    ratio = "1" if units["input"] == units["output"] else f"{units['output']}/{units['input']}"
    lines = [f"{'f [Hz]':>10} {'|H| [' + ratio + ']':>14} {'|H| [dB]':>9} {'phase [deg]':>11} {'distortion':>10} "
             f"{'transient':>9}" + (f" {'linearity':>9}" if result.experiment.check_linearity else "")]
    for r in result.rows:
        lines.append(f"{r['frequency']:10.4g} {r['magnitude']:14.5g} {r['magnitude_db']:9.2f} {r['phase']:11.2f} "
                     f"{r['distortion']:10.1e} {r['transient']:9.1e}"
                     + (f" {r['linearity']:9.1e}" if r["linearity"] is not None else ""))
    m = result.margins
    if result.experiment.loop:
        def show(value, form, unit):
            return "none in the measured range" if value is None else f"{value:{form}} {unit}"
        lines += ["", f"gain margin     {show(m['gain_margin_db'], '.2f', 'dB')}"
                  + (f" (×{m['gain_margin']:.3g}) at {m['phase_crossover_frequency']:.4g} Hz"
                     if m["gain_margin_db"] is not None else ""),
                  f"phase margin    {show(m['phase_margin'], '.2f', 'deg')}"
                  + (f" at {m['gain_crossover_frequency']:.4g} Hz" if m["phase_margin"] is not None else ""),
                  f"delay margin    {show(m['delay_margin'], '.4g', 's')}",
                  f"stability margin {show(m['stability_margin'], '.3g', '')} (least |1 + L|)"]
    return "\n".join(lines)
