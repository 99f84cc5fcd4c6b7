"""`fmurig plot RESULTS`: one PNG per component, its recorded signals on a shared time axis."""
import json
from pathlib import Path

from orchestrator.errors import InputError
from orchestrator.recording import read_table


def plot_results(results, output=None):
    """Write `<output>/<component>.png` for each component of a run; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = Path(results)
    meta_path = results / "run.json"
    if not meta_path.is_file():
        raise InputError(f"{results}: no run.json (not a results folder)")
    metadata = json.loads(meta_path.read_text())
    output = Path(output) if output else results / "plots"
    output.mkdir(parents=True, exist_ok=True)
    written = []
    for component, step in metadata["step_sizes"].items():
        table = read_table(results / f"{component}.{metadata['format']}")
        columns = [c for c in table if c != "time"]
        if not columns or len(table["time"]) == 0:
            continue
        fig, axes = plt.subplots(len(columns), 1, sharex=True, squeeze=False,
                                 figsize=(8, 1.6 + 1.4 * len(columns)))
        for ax, column in zip(axes[:, 0], columns):
            ax.plot(table["time"], table[column], drawstyle="steps-post" if step > metadata["base_step"] else "default")
            ax.set_ylabel(column, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{metadata['system']} / {component} (step {step:g} s, "
                     f"parameter set {metadata['parameter_set']})", fontsize=10)
        fig.tight_layout()
        path = output / f"{component}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written
