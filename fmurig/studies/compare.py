"""`fmurig compare`: the three pan-tilt architectures on one parameter set, under one or
more timing conditions (master algorithm × extra camera latency).

Metrics per run (the pointing error is the true angle between the optical axis and the
target, PanTilt.pointing_error): RMS and maximum pointing error after the first second
(the acquisition transient excluded), fraction of camera frames with the target in view,
peak |u| over both motors, and the electrical energy delivered to the armatures,
∫ (u1·i1 + u2·i2) dt (trapezoidal at the plant's step).
"""
import itertools
from pathlib import Path

import numpy as np

from fmurig.master import InputError, require

ARCHITECTURES = ("pantilt_vision_pid", "pantilt_encoder_cascade", "pantilt_gyro_fuzzy")
LABELS = {"pantilt_vision_pid": "type 1 vision PID", "pantilt_encoder_cascade": "type 2 encoder cascade",
          "pantilt_gyro_fuzzy": "type 3 gyro + fuzzy"}
COLUMNS = ("rms_error_rad", "max_error_rad", "in_view_fraction", "peak_voltage_V", "energy_J")
SETTLED_AFTER = 1.0   # s: the error metrics leave out the acquisition transient


def metrics(result):
    plant, camera = result["PanTilt"], result["Camera"]
    t = plant["time"]
    power = plant["u1"] * plant["i1"] + plant["u2"] * plant["i2"]
    settled = t >= min(SETTLED_AFTER, t[-1])
    error = plant["pointing_error"][settled]
    return {"rms_error_rad": float(np.sqrt(np.mean(error ** 2))), "max_error_rad": float(error.max()),
            "in_view_fraction": float(np.mean(camera["in_view"])),
            "peak_voltage_V": float(max(np.abs(plant["u1"]).max(), np.abs(plant["u2"]).max())),
            "energy_J": float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))}


def _run(system, parameter_set, stop_time, output, algorithm="feedthrough", latency=0.0, overrides=None):
    from fmurig import master

    settings = {**(overrides or {}), **({"Camera.extra_latency": latency} if latency else {})}
    return master.run(system, parameter_set=parameter_set, stop_time=stop_time, algorithm=algorithm,
                      overrides=settings, record=["PanTilt.u1", "PanTilt.u2"], output=output,
                      overwrite=True)   # the comparison's own folder, made again


def compare(parameter_set="ship", stop_time=None, output=None, systems=None, log=print,
            algorithm="feedthrough", latency=0.0, overrides=None):
    """Run each system (names of built systems or archive paths) under one condition;
    returns ({system name: metrics}, table path, figure path). `overrides` ({'COMP.VAR': value})
    and `latency` (the camera's extra latency [s]) apply to every system."""
    require("matplotlib", "compare's overlay plot")
    from fmurig.master import RESULTS

    output = Path(output) if output else RESULTS / f"compare_{parameter_set}"
    output.mkdir(parents=True, exist_ok=True)
    results, table = {}, {}
    for system in systems or ARCHITECTURES:
        name = Path(system).stem
        result = _run(system, parameter_set, stop_time, output / name, algorithm, latency, overrides)
        results[name] = result
        table[name] = metrics(result)
        log(f"ran {name}")
    table_path = output / "comparison.csv"
    with open(table_path, "w") as handle:
        handle.write("system," + ",".join(COLUMNS) + "\n")
        for system, row in table.items():
            handle.write(system + "," + ",".join(repr(row[c]) for c in COLUMNS) + "\n")
    first = (systems or ARCHITECTURES)[0]
    figure = _overlay(results, output / "comparison.png", parameter_set,
                      base_motion(first, parameter_set, {**(overrides or {})}))
    return table, table_path, figure


def format_table(table):
    lines = [f"{'architecture':<24} {'RMS err':>10} {'max err':>10} {'in view':>8} {'peak |u|':>9} {'energy':>9}",
             f"{'':<24} {'[mrad]':>10} {'[mrad]':>10} {'[%]':>8} {'[V]':>9} {'[J]':>9}"]
    for system, row in table.items():
        lines.append(f"{LABELS.get(system, system):<24} {1e3 * row['rms_error_rad']:10.3f} "
                     f"{1e3 * row['max_error_rad']:10.3f} {100 * row['in_view_fraction']:8.1f} "
                     f"{row['peak_voltage_V']:9.3f} {row['energy_J']:9.4f}")
    return "\n".join(lines)


def robustness(parameter_set="ship", stop_time=None, output=None, systems=None, log=print,
               algorithms=("feedthrough",), latencies=(0.0,), overrides=None):
    """Every system under every (algorithm, latency); returns ({(algorithm, latency):
    {system: metrics}}, table path)."""
    require("matplotlib", "the robustness table's plot")
    from fmurig.master import RESULTS

    if not algorithms or not latencies:
        raise InputError("compare: give at least one --algorithm and one --latency")
    for latency in latencies:
        if not latency >= 0.0:
            raise InputError(f"--latency {latency}: must be >= 0 s")
    output = Path(output) if output else RESULTS / f"robustness_{parameter_set}"
    output.mkdir(parents=True, exist_ok=True)
    table = {}
    for algorithm, latency in itertools.product(algorithms, latencies):
        row = table.setdefault((algorithm, latency), {})
        for system in systems or ARCHITECTURES:
            name = Path(system).stem
            folder = output / f"{name}_{algorithm}_{latency:g}s"
            row[name] = metrics(_run(system, parameter_set, stop_time, folder, algorithm, latency, overrides))
            log(f"ran {name}, {algorithm}, extra latency {latency:g} s")
    path = output / "robustness.csv"
    with open(path, "w") as handle:
        handle.write("algorithm,extra_latency_s,system," + ",".join(COLUMNS) + "\n")
        for (algorithm, latency), row in table.items():
            for system, values in row.items():
                handle.write(f"{algorithm},{latency!r},{system}," + ",".join(repr(values[c]) for c in COLUMNS) + "\n")
    return table, path


def format_robustness(table):
    """A markdown table: one row per condition, RMS / max pointing error per architecture."""
    systems = list(next(iter(table.values())))
    lines = ["| condition | " + " | ".join(f"{LABELS.get(s, s)} RMS / max [mrad]" for s in systems) + " |",
             "|---|" + "---|" * len(systems)]
    for (algorithm, latency), row in table.items():
        cells = [f"{1e3 * row[s]['rms_error_rad']:.2f} / {1e3 * row[s]['max_error_rad']:.2f}" for s in systems]
        lines.append(f"| {algorithm}, extra latency {1e3 * latency:g} ms | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def base_motion(system, parameter_set, overrides=None):
    """{'roll', 'pitch'} of the PanTilt base as functions of time [rad]: the prescribed
    signals its parameters define (offset + rate·t + amp·sin(2π·freq·t + phase) +
    step_amp·H(t − step_time), docs/signals_and_sensors.md), or None for a fixed base."""
    import tempfile

    from fmurig.master import build_plan, load_system, resolve_system

    with tempfile.TemporaryDirectory(prefix="fmurig_compare_") as workdir:
        plan = build_plan(load_system(resolve_system(system), workdir), parameter_set, overrides)
    plant = next(c for c in plan.components if c.name == "PanTilt")
    starts = {v.name: v.start for v in plant.model.modelVariables}

    def value(name):
        return float(plant.start_values.get(name, starts.get(name)) or 0.0)

    motion = {}
    for axis in ("roll", "pitch"):
        p = {k: value(f"base_{axis}_{k}") for k in ("offset", "rate", "amp", "freq", "phase", "step_amp", "step_time")}
        if any(p[k] for k in ("offset", "rate", "amp", "step_amp")):
            motion[axis] = p
    if not motion:
        return None

    def at(p, t):
        return (p["offset"] + p["rate"] * t + p["amp"] * np.sin(2 * np.pi * p["freq"] * t + p["phase"])
                + p["step_amp"] * (t >= p["step_time"]))

    return {axis: (lambda t, p=p: at(p, t)) for axis, p in motion.items()}


def _overlay(results, path, parameter_set, base=None):
    """The pointing error of every architecture on one axis (the excluded transient shaded),
    the base motion above it when the base moves, and each architecture's voltages on an
    axis of its own, all on one voltage scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    top = 1 if base else 0
    fig, axes = plt.subplots(1 + top + len(results), 1, sharex=True, figsize=(9, 2.4 + 2.0 * (len(results) + top)),
                             layout="constrained")
    error_axis, voltage_axes = axes[top], axes[top + 1:]
    for ax in voltage_axes[1:]:
        ax.sharey(voltage_axes[0])
    for number, (system, result) in enumerate(results.items()):
        plant = result["PanTilt"]
        label = LABELS.get(system, system)
        error_axis.plot(plant["time"], 1e3 * plant["pointing_error"], label=label)
        voltage_axes[number].plot(plant["time"], plant["u1"], label="u1 (azimuth)", linewidth=0.8)
        voltage_axes[number].plot(plant["time"], plant["u2"], label="u2 (elevation)", linewidth=0.8)
        voltage_axes[number].set_ylabel(f"{label}\nvoltage [V]", fontsize=8)
        voltage_axes[number].legend(fontsize=7, loc="upper right")
    if base:
        t = next(iter(results.values()))["PanTilt"]["time"]
        for axis, motion in base.items():
            axes[0].plot(t, np.degrees(motion(t)), label=f"base {axis}")
        axes[0].set_ylabel("base motion [deg]")
        axes[0].legend(fontsize=8, loc="upper right")
    error_axis.axvspan(0.0, SETTLED_AFTER, color="grey", alpha=0.15,
                       label=f"excluded from the metrics (first {SETTLED_AFTER:g} s)")
    error_axis.set_ylabel("pointing error [mrad]")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    error_axis.legend(fontsize=8)
    fig.suptitle(f"Pan-tilt architectures on parameter set '{parameter_set}'")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
