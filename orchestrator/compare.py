"""`fmurig compare`: the three pan-tilt architectures on one parameter set.

Metrics per run (the pointing error is the true angle between the optical axis and the
target, PanTilt.pointing_error): RMS and maximum pointing error, fraction of camera
frames with the target in view, peak |u| over both motors, and the electrical energy
delivered to the armatures, ∫ (u1·i1 + u2·i2) dt (trapezoidal at the plant's step).
"""
from pathlib import Path

import numpy as np

ARCHITECTURES = ("pantilt_vision_pid", "pantilt_encoder_cascade", "pantilt_gyro_fuzzy")
LABELS = {"pantilt_vision_pid": "type 1 vision PID", "pantilt_encoder_cascade": "type 2 encoder cascade",
          "pantilt_gyro_fuzzy": "type 3 gyro + fuzzy"}
COLUMNS = ("rms_error_rad", "max_error_rad", "in_view_fraction", "peak_voltage_V", "energy_J")


def metrics(result):
    plant, camera = result["PanTilt"], result["Camera"]
    t = plant["time"]
    power = plant["u1"] * plant["i1"] + plant["u2"] * plant["i2"]
    error = plant["pointing_error"]
    return {"rms_error_rad": float(np.sqrt(np.mean(error ** 2))), "max_error_rad": float(error.max()),
            "in_view_fraction": float(np.mean(camera["in_view"])),
            "peak_voltage_V": float(max(np.abs(plant["u1"]).max(), np.abs(plant["u2"]).max())),
            "energy_J": float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))}


def compare(parameter_set="ship", stop_time=None, output=None, systems=ARCHITECTURES, log=print):
    """Run each system (names of built systems or archive paths); returns
    ({system name: metrics}, table path, figure path)."""
    import orchestrator
    from orchestrator.api import ROOT

    output = Path(output) if output else ROOT / "results" / f"compare_{parameter_set}"
    output.mkdir(parents=True, exist_ok=True)
    results, table = {}, {}
    for system in systems:
        name = Path(system).stem
        result = orchestrator.run(system, parameter_set=parameter_set, stop_time=stop_time,
                                  record=["PanTilt.u1", "PanTilt.u2"], output=output / name)
        results[name] = result
        table[name] = metrics(result)
        log(f"ran {name}")
    table_path = output / "comparison.csv"
    with open(table_path, "w") as handle:
        handle.write("system," + ",".join(COLUMNS) + "\n")
        for system, row in table.items():
            handle.write(system + "," + ",".join(repr(row[c]) for c in COLUMNS) + "\n")
    figure = _overlay(results, output / "comparison.png", parameter_set)
    return table, table_path, figure


def format_table(table):
    lines = [f"{'architecture':<24} {'RMS err':>10} {'max err':>10} {'in view':>8} {'peak |u|':>9} {'energy':>9}",
             f"{'':<24} {'[mrad]':>10} {'[mrad]':>10} {'[%]':>8} {'[V]':>9} {'[J]':>9}"]
    for system, row in table.items():
        lines.append(f"{LABELS.get(system, system):<24} {1e3 * row['rms_error_rad']:10.3f} "
                     f"{1e3 * row['max_error_rad']:10.3f} {100 * row['in_view_fraction']:8.1f} "
                     f"{row['peak_voltage_V']:9.3f} {row['energy_J']:9.4f}")
    return "\n".join(lines)


def _overlay(results, path, parameter_set):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    for system, result in results.items():
        plant = result["PanTilt"]
        label = LABELS.get(system, system)
        axes[0].plot(plant["time"], 1e3 * plant["pointing_error"], label=label)
        axes[1].plot(plant["time"], plant["u1"], label=label)
        axes[2].plot(plant["time"], plant["u2"], label=label)
    axes[0].set_ylabel("pointing error [mrad]")
    axes[1].set_ylabel("u1 [V]")
    axes[2].set_ylabel("u2 [V]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Pan-tilt architectures on parameter set '{parameter_set}'")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
