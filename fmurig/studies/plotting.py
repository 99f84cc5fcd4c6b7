"""`fmurig plot RESULTS`: one PNG per component of a run, or chosen variables of several runs
overlaid; `fmurig plot-sweep`: a sweep's metrics."""
import re
from pathlib import Path

from fmurig.master import InputError, new_file, read_json, require


def plot_results(results, output=None, warn=None):
    """Write `<output>/<component>.png` for each component of a run; returns the paths.
    `warn(message)` hears of a completed run's table that ends before the run did."""
    require("matplotlib", "plots")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fmurig.master import Result

    results = Path(results)
    if not (results / "run.json").is_file():
        raise InputError(f"{results}: no run.json (not a results folder)")
    result = Result.load(results)
    metadata = result.metadata
    numbers = (int, float)
    if not (isinstance(metadata.get("base_step"), numbers) and isinstance(metadata["step_sizes"], dict)
            and all(isinstance(s, numbers) for s in metadata["step_sizes"].values())):
        raise InputError(f"{results}/run.json: 'base_step' and 'step_sizes' must be numbers (a damaged run.json)")
    output = _folder(Path(output) if output else results / "plots")
    written = []
    for component, step in metadata["step_sizes"].items():
        table = result[component]
        if warn is not None:
            _check_complete(metadata, component, step, table["time"], warn)
        columns = [c for c in table if c != "time"]
        if not columns or len(table["time"]) == 0:
            continue
        fig, axes = plt.subplots(len(columns), 1, sharex=True, squeeze=False, layout="constrained",
                                 figsize=(8, 1.6 + 1.4 * len(columns)))
        units = metadata.get("units", {}).get(component, {}) if isinstance(metadata.get("units"), dict) else {}
        for ax, column in zip(axes[:, 0], columns):
            ax.plot(table["time"], table[column], drawstyle="steps-post" if step > metadata["base_step"] else "default")
            unit = units.get(column) if isinstance(units, dict) else None
            ax.set_ylabel(f"{column} [{unit}]" if isinstance(unit, str) and unit else column, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{metadata.get('system')} / {component} (step {step:g} s, "
                     f"parameter set {metadata.get('parameter_set')})", fontsize=10)
        written.append(_save(fig, output / f"{component}.png"))
    return written


def plot_overlay(runs, variables, output=None):
    """`fmurig plot RUN [RUN …] --variables COMP.VAR …`: the chosen variables of every run
    in one figure, one panel per unit (every variable in it on the same scale, the unit on
    its axis) and one per Boolean or Integer variable, drawn as steps; each run's curves
    share a line style, each variable a colour. Returns the figure's path."""
    require("matplotlib", "plots")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fmurig.master import Result

    if not variables:
        raise InputError("plot: several runs are overlaid by chosen variables: give --variables COMP.VAR …")
    loaded = []
    for run in map(Path, runs):
        if not (run / "run.json").is_file():
            raise InputError(f"{run}: no run.json (not a results folder)")
        loaded.append((run, Result.load(run)))
    panels = {}   # (kind, unit or variable) -> [variable]
    for variable in variables:
        component, _, name = variable.partition(".")
        where = [run for run, result in loaded if component not in result or name not in result[component]]
        if where:
            raise InputError(f"--variables '{variable}': not recorded in {where[0]}")
        run, result = loaded[0]
        kind = (result.metadata.get("types") or {}).get(component, {}).get(name, "Real")
        unit = result.units.get(component, {}).get(name) or "1"
        key = ("steps", variable) if kind in ("Boolean", "Integer", "Enumeration") else ("line", unit)
        panels.setdefault(key, []).append((variable, kind, unit))
    ordered = sorted(panels.items(), key=lambda item: item[0][0] == "steps")
    fig, axes = plt.subplots(len(ordered), 1, sharex=True, squeeze=False, layout="constrained",
                             figsize=(8, 1.6 + 1.8 * len(ordered)))
    styles = ["-", "--", ":", "-."]
    for ax, ((kind, _), members) in zip(axes[:, 0], ordered):
        for colour, (variable, vtype, unit) in enumerate(members):
            component, _, name = variable.partition(".")
            for number, (run, result) in enumerate(loaded):
                table = result[component]
                label = variable if len(loaded) == 1 else f"{run.name}: {variable}"
                ax.plot(table["time"], table[name], styles[number % len(styles)], color=f"C{colour % 10}",
                        drawstyle="steps-post" if kind == "steps" else "default", label=label, linewidth=1.0)
        if kind == "steps":
            variable, vtype, unit = members[0]
            ax.set_ylabel(f"{variable.partition('.')[2]} [{'true/false' if vtype == 'Boolean' else unit}]",
                          fontsize=8)
            if vtype == "Boolean":
                ax.set_yticks([0, 1], ["false", "true"])
        else:
            ax.set_ylabel(f"[{members[0][2]}]", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(" vs ".join(run.name for run, _ in loaded), fontsize=10)
    output = _folder(Path(output) if output else loaded[0][0] / "plots")
    return _save(fig, output / "overlay.png")


def plot_sweep(sweep, x=None, metrics=None, output=None, group=None, log_y=False, mark=None):
    """`fmurig plot-sweep`: for each metric, its value against one varied parameter (per
    value — binned for continuous values — the mean and ±1 standard deviation, or the
    median and quartiles where the runs are not normally distributed; every run as a dot;
    runs that never settled as crosses), one curve per value of a second varied parameter
    `group` if given, `mark` (x, label) as a vertical line; and its histogram over the
    completed runs, those without a value counted in a bar of their own. Every axis carries
    the unit the FMUs declare. Returns the paths."""
    require("matplotlib", "plots")
    require("scipy", "plots")
    require("pyarrow", "a sweep's table")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import pyarrow.parquet as pq
    from matplotlib.ticker import MaxNLocator

    from fmurig.studies.metrics import label as metric_label

    sweep = Path(sweep)
    table_path, definition_path = sweep / "sweep.parquet", sweep / "sweep.json"
    if not table_path.is_file() or not definition_path.is_file():
        raise InputError(f"{sweep}: no sweep.parquet/sweep.json (not a sweep folder)")
    try:
        definition = read_json(definition_path)
        table = pq.read_table(table_path).to_pydict()
    except (OSError, ValueError) as exc:   # damaged files: what json and pyarrow raise
        raise InputError(f"{sweep}: not a readable sweep ({exc})") from None
    if not (isinstance(definition, dict) and isinstance(definition.get("variations"), list)
            and all(isinstance(v, str) for v in definition["variations"])):
        raise InputError(f"{definition_path}: not a sweep definition (no list of variations)")
    if not {"run", "status"} <= set(table):
        raise InputError(f"{table_path}: not a sweep table (no 'run' and 'status' columns)")
    varied = [c for c in table if c not in ("run", "seed", "status", "message")
              and any(c in v.split("=")[0].split(",") for v in definition["variations"])]
    x = x or (varied[0] if varied else None)
    for option, name in (("--x", x), ("--group", group)):
        if name is not None and name not in table:
            raise InputError(f"{option} '{name}': not a column of the sweep (varied: {', '.join(varied) or 'none'})")
    columns = metrics or [c for c in table if c not in ("run", "seed", "status", "message") and c not in varied]
    missing = [c for c in columns if c not in table]
    if missing:
        raise InputError(f"--metrics: no column {', '.join(missing)}")
    ok = np.array([s == "completed" for s in table["status"]])
    units = definition.get("units") if isinstance(definition.get("units"), dict) else {}

    def named(column):
        return metric_label(column, units)

    output = _folder(Path(output) if output else sweep / "plots")
    written = []
    for column in columns:
        values = _numbers(table, column, table_path)[ok]
        finite = np.isfinite(values)
        unsettled = int((~finite).sum())   # completed runs without a value: never settled (or reached it)
        counted = f"{int(ok.sum())} runs" + (f", {unsettled} never settled" if unsettled else "")
        safe = _file_safe(column)
        if x is not None:
            xs = _numbers(table, x, table_path)[ok]
            fig, ax = plt.subplots(figsize=(7, 4))
            ax.plot(xs[finite], values[finite], ".", alpha=0.4, label="runs")
            groups = _numbers(table, group, table_path)[ok] if group else np.zeros(len(xs))
            for number, value in enumerate(np.unique(groups)):
                member = finite & (groups == value)
                colour = f"C{(number + 1) % 10}"
                if member.any():
                    centres, middle, low, high, how = _spread(xs[member], values[member])
                    text = f"{named(group)} = {value:g}" if group else how
                    ax.errorbar(centres, middle, yerr=[middle - low, high - middle], fmt="o-", capsize=3,
                                color=colour, label=text + (f" ({how})" if group and how != "one run each" else ""))
                missing = (~finite) & (groups == value)
                if missing.any():
                    ax.plot(xs[missing], np.full(missing.sum(), np.nanmax(values) if finite.any() else 1.0), "x",
                            color=colour, markersize=8, label="never settled" + (f" ({value:g})" if group else ""))
            if log_y:
                ax.set_yscale("log")
            if mark is not None:
                ax.axvline(mark[0], color="grey", ls="--", lw=1.0, label=mark[1])
            ax.set_xlabel(named(x))
            ax.set_ylabel(named(column))
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            ax.set_title(f"{definition.get('system', sweep.name)}: {named(column)} vs {named(x)} ({counted})",
                         fontsize=10)
            name = f"{safe}_vs_{_file_safe(x)}" + (f"_by_{_file_safe(group)}" if group else "")
            written.append(_save(fig, output / f"{name}.png"))
        fig, ax = plt.subplots(figsize=(6, 4))
        counts, edges, _ = ax.hist(values[finite], bins=min(30, max(5, int(np.sqrt(finite.sum())) + 1)),
                                   label=f"{int(finite.sum())} with a value")
        if unsettled:
            width = edges[1] - edges[0] if len(edges) > 1 else 1.0
            where = (edges[-1] if len(edges) else 0.0) + 1.5 * width
            ax.bar([where], [unsettled], width=width, color="C3", hatch="//", label=f"{unsettled} never settled")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(named(column))
        ax.set_ylabel("runs [count]")
        ax.legend(fontsize=8)
        ax.set_title(f"{definition.get('system', sweep.name)}: {named(column)} ({counted})", fontsize=10)
        written.append(_save(fig, output / f"{safe}_histogram.png"))
    return written


def _numbers(table, column, where):
    """A sweep column as floats (None as NaN), or InputError naming a column of text."""
    import numpy as np

    try:
        return np.array([np.nan if v is None else v for v in table[column]], float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: column '{column}' is not numeric") from None


def _check_complete(metadata, component, step, times, warn):
    """A completed run's table reaches its last communication point, within one step of
    the run's end."""
    end = metadata.get("time")
    if metadata.get("status") != "completed" or not isinstance(end, (int, float)):
        return
    last = float(times[-1]) if len(times) else None
    if last is None or last < end - step - 1e-9 * max(1.0, abs(end)):
        reached = "has no rows" if last is None else f"ends at t={last:.9g} s"
        warn(f"table '{component}' {reached}, but the run completed at t={end:.9g} s (run.json): "
             "the table was cut short")


def _folder(path):
    """`path` as a folder for figures, or InputError."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--output {path}: cannot write figures there ({exc.strerror})") from None
    return path


def _save(fig, path):
    import matplotlib.pyplot as plt

    if not fig.get_constrained_layout():
        fig.tight_layout()
    try:
        with new_file(path, binary=True) as handle:
            fig.savefig(handle, dpi=100, format="png")
    except OSError as exc:
        raise InputError(f"{path}: cannot write the figure ({exc.strerror})") from None
    finally:
        plt.close(fig)
    return path


def _file_safe(name):
    return re.sub(r"[^\w.-]+", "_", name)


def _spread(xs, values, bins=10):
    """(centres, middle, low, high, how) per distinct x, or in equal-width bins: the mean ± 1
    standard deviation, or — where a group of at least 8 runs fails the Shapiro–Wilk test
    of normality (p < 0.05) — the median and quartiles (one run per value: that run)."""
    import numpy as np
    from scipy.stats import shapiro

    distinct = np.unique(xs)
    if len(distinct) <= 20:
        groups = [(v, values[xs == v]) for v in distinct]
    else:
        edges = np.linspace(xs.min(), xs.max(), bins + 1)
        index = np.clip(np.digitize(xs, edges) - 1, 0, bins - 1)
        groups = [((edges[i] + edges[i + 1]) / 2, values[index == i]) for i in range(bins) if (index == i).any()]
    if all(len(g) == 1 for _, g in groups):
        values = np.array([g[0] for _, g in groups])
        return np.array([c for c, _ in groups]), values, values, values, "one run each"
    skewed = any(len(g) >= 8 and np.ptp(g) > 0 and shapiro(g).pvalue < 0.05 for _, g in groups)
    if skewed:
        quartiles = np.array([np.percentile(g, [25, 50, 75]) for _, g in groups])
        return (np.array([c for c, _ in groups]), quartiles[:, 1], quartiles[:, 0], quartiles[:, 2],
                "median and quartiles")
    means = np.array([g.mean() for _, g in groups])
    spreads = np.array([g.std() for _, g in groups])
    return np.array([c for c, _ in groups]), means, means - spreads, means + spreads, "mean ± 1 sd"
