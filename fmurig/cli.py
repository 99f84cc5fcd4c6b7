"""The `fmurig` command line."""
import argparse
import os
import signal
import sys
from functools import partial
from pathlib import Path

from orchestrator.errors import InputError, RunFailure, RunInterrupted

EXIT_USAGE = 2
EXIT_INTERNAL = 70   # sysexits' EX_SOFTWARE
EXIT_FAILED = 1


def _build(args):
    from toolchain.build import build_all   # the toolchain only for this command
    build_all(Path(args.dest), names=args.names or None)
    return 0


def _validate(args):
    import tempfile

    from toolchain import conformance

    paths = args.fmus or sorted(Path(args.dest).glob("*.fmu"))
    if not paths:
        print(f"fmurig: error: no FMUs in {args.dest}: run 'fmurig build' first", file=sys.stderr)
        return EXIT_USAGE
    with tempfile.TemporaryDirectory(prefix="fmurig_validate_") as workdir:
        try:
            results = conformance.validate(paths, workdir, args.reference, args.inputs, args.stop_time, args.step,
                                           out=lambda line: print(line, flush=True))
        except conformance.UnusableInput as exc:
            print(f"fmurig: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    if args.junit:
        conformance.write_junit(results, args.junit)
    if args.report:
        conformance.write_report(results, args.report)
    print(conformance.summary(results))
    return 1 if any(o.status == conformance.FAIL for outcomes in results.values() for o in outcomes) else 0


def _export(args):
    from toolchain.export import export

    print(f"wrote {export(args.system, args.parameter_set, args.algorithm, args.expose or (), args.output, not args.no_reference)}")
    return 0


def _demo(args):
    from studies.demo import run

    run(Path(args.dest), Path(args.output))
    return 0


def _progress_bar():
    from tqdm import tqdm

    bar = {}

    def update(done, total):
        if "bar" not in bar:
            bar["bar"] = tqdm(total=total, unit="tick", delay=2.0, leave=False, file=sys.stderr)
        bar["bar"].update(done - bar["bar"].n)
        if done >= total - 100:
            bar["bar"].close()

    return update


def _summary(result):
    meta = result.metadata
    wall = meta.get("wall_time") or 0.0
    simulated = meta["stop_time"] - meta["start_time"]
    lines = [f"{meta['system']}: {meta['status']}, parameter set {meta['parameter_set']}, "
             f"algorithm {meta['algorithm']}",
             f"  simulated {simulated:g} s in {wall:.2f} s wall ({simulated / wall if wall else 0:.2f}x real time), "
             f"base step {meta['base_step']:g} s"]
    for component in result.components:
        table = result[component]
        columns = [c for c in table if c != "time"]
        last = ", ".join(f"{c}={table[c][-1]:.4g}" for c in columns[:4]) if len(table["time"]) else ""
        lines.append(f"  {component:<16} every {meta['step_sizes'][component]:g} s, "
                     f"{len(table['time'])} rows  {last}")
    lines.append(f"  results in {result.output}")
    return "\n".join(lines)


def _run(args):
    import orchestrator

    result = orchestrator.run(args.system, parameter_set=args.parameter_set,
                              stop_time=args.stop_time, overrides=args.set or (),
                              algorithm=args.algorithm, output=args.output, format=args.format,
                              record=args.record or (), progress=_progress_bar(),
                              step_sizes=args.step_size or ())
    print(_summary(result))
    return 0


def _plot(args):
    from studies.plotting import plot_results

    def warn(message):
        print(f"fmurig: warning: {message}", file=sys.stderr)

    for path in plot_results(args.results, args.output, warn):
        print(f"wrote {path}")
    return 0


def _design(args):
    from studies.tuning import (attitude_design, attitude_gains, attitude_parameters, design_table,
                                     write_parameter_set)

    if args.law:
        print("\n".join(attitude_design(args.law, args.wn, args.zeta, args.J, args.b_hat)))
        if args.write:
            J, gains = attitude_gains(args.law, args.wn, args.zeta, args.J, args.b_hat)
            values = attitude_parameters(args.law, J, gains, args.components or ["roll", "pitch"])
            path = write_parameter_set(args.write, args.name, values)
            print(f"wrote {', '.join(values)} to {path}")
    elif args.write:
        raise InputError("design: --write needs a law (pid or lyapunov)")
    else:
        print("\n".join(design_table(args.kc, args.tc, args.rho, args.outer_step)))
    return 0


def _tune(args):
    from studies.tuning import (tune_summary, write_parameter_set, ziegler_nichols_experiment,
                                     axis_gains)
    from controllers.gains import ziegler_nichols

    print(f"Ziegler-Nichols ultimate-gain experiment on {args.system}, axis {args.axis}:")
    kc, tc, controller, _ = ziegler_nichols_experiment(
        args.system, args.axis, measure=args.measure, duration=args.duration,
        start_gain=args.start_gain, offset=args.offset, parameter_set=args.parameter_set)
    print("\n".join(tune_summary(kc, tc)))
    if args.write:
        values = axis_gains(controller, args.axis, ziegler_nichols(kc, tc, args.kind))
        path = write_parameter_set(args.write, args.name, values)
        print(f"wrote {args.kind} gains {', '.join(values)} to {path}")
    return 0


def _compare(args):
    from studies.compare import compare, format_table

    algorithms, latencies = args.algorithm or ["feedthrough"], args.latency or [0.0]
    if len(algorithms) > 1 or len(latencies) > 1:
        from studies.compare import format_robustness, robustness

        table, path = robustness(args.parameter_set, args.stop_time, args.output, algorithms=algorithms,
                                 latencies=latencies, overrides=args.set or ())
        print(format_robustness(table))
        print(f"table: {path}")
        return 0
    table, table_path, figure = compare(args.parameter_set, args.stop_time, args.output,
                                        algorithm=algorithms[0], latency=latencies[0], overrides=args.set or ())
    print(format_table(table))
    print(f"table: {table_path}\nplot:  {figure}")
    return 0


def _sweep(args):
    from studies.sweep import Sweep, load_study

    study = load_study(args.study) if args.study else {}
    system = args.system or study.get("system")
    if not system:
        raise InputError("sweep: give SYSTEM or --study FILE")
    sweep = Sweep(system, parameter_set=args.parameter_set or study.get("parameter_set"),
                  variations=(args.vary or []) + ([] if args.vary else study.get("vary", [])),
                  samples=args.samples if args.samples is not None else study.get("samples", 1),
                  seed=args.seed if args.seed is not None else study.get("seed", 0),
                  metrics=args.metrics or study.get("metrics"),
                  stop_time=args.stop_time or study.get("stop_time"), output=args.output, traces=args.traces)
    print(f"sweep of {sweep.name}: {len(sweep.runs)} runs into {sweep.output}")
    bar = {}

    def progress(counts):
        from tqdm import tqdm
        if "bar" not in bar:
            bar["bar"] = tqdm(total=counts["done"] + counts["remaining"], unit="run", file=sys.stderr)
        bar["bar"].set_postfix(failed=counts["failed"], remaining=counts["remaining"], refresh=False)
        bar["bar"].update(counts["done"] - bar["bar"].n)

    try:
        table = sweep.run(args.scheduler, args.workers, progress)
    finally:   # the bar's line ends before any message
        if "bar" in bar:
            bar["bar"].close()
    import pyarrow.parquet as pq

    status = pq.read_table(table, columns=["status"]).column("status").to_pylist()
    print(f"{status.count('completed')} completed, {len(status) - status.count('completed')} failed; "
          f"table: {table}")
    return 0


def _plot_sweep(args):
    from studies.plotting import plot_sweep

    for path in plot_sweep(args.sweep, x=args.x, metrics=args.metrics, output=args.output, group=args.group,
                           log_y=args.log_y):
        print(f"wrote {path}")
    return 0


def _reproduce(args):
    from studies.reproduce import quadrotor

    figures, csv_path, md_path = quadrotor(args.output)
    print(md_path.read_text(), end="")
    print("figures:\n" + "\n".join(f"  {f}" for f in figures) + f"\ntable: {csv_path}")
    return 0


class _ShowDefaults(argparse.HelpFormatter):
    """Help that names each option's default, unless its text already does."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.option_strings and "default" not in text and action.default not in (None, False, argparse.SUPPRESS):
            text += " (default: %(default)s)"
        return text


def _version():
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("fmurig")
    except PackageNotFoundError:
        return "(not installed)"


def parser():
    p = argparse.ArgumentParser(prog="fmurig", description="FMI co-simulation of pan-tilt "
                                "tracking and quadrotor attitude control")
    p.add_argument("--version", action="version", version=f"fmurig {_version()}")
    sub = p.add_subparsers(dest="command", required=True,
                           parser_class=partial(argparse.ArgumentParser, formatter_class=_ShowDefaults))
    b = sub.add_parser("build", help="build every FMU into fmus/")
    b.add_argument("names", nargs="*", help="build only these FMUs (default: all)")
    b.add_argument("--dest", default="fmus", help="output folder")
    b.set_defaults(run=_build)
    v = sub.add_parser("validate", help="conformance test of any FMI 2.0 co-simulation FMU (docs/conformance.md)")
    v.add_argument("fmus", nargs="*", help="FMU files (default: every FMU in --dest)")
    v.add_argument("--dest", default=os.environ.get("FMURIG_FMUS") or "fmus", help="FMU folder ($FMURIG_FMUS or fmus)")
    v.add_argument("--reference", help="reference results CSV (default: the FMU's FMI-LS-REF layer)")
    v.add_argument("--inputs", help="inputs CSV for the reference run (default: the FMU's FMI-LS-REF layer)")
    v.add_argument("--stop-time", type=float, help="stop time [s] (default: the reference's, the "
                   "DefaultExperiment's, or start + 1 s)")
    v.add_argument("--step", type=float, help="communication step [s] (default: the reference's spacing, the "
                   "DefaultExperiment's, or 1/100 of the run)")
    v.add_argument("--report", help="also write a Markdown report to this file")
    v.add_argument("--junit", help="also write a JUnit XML file (for CI) to this file")
    v.set_defaults(run=_validate)
    r = sub.add_parser("run", help="run an SSP system (a .ssp, a folder, or a built system's name)")
    r.add_argument("system", help="a .ssp archive, an unpacked folder or a built system's name")
    r.add_argument("--parameter-set", help="parameter set of the system (default: its first, nominal)")
    r.add_argument("--stop-time", type=float, help="stop time [s] (default: the system's)")
    r.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter or input start value (repeatable)")
    r.add_argument("--algorithm", default="feedthrough", choices=("feedthrough", "jacobi"),
                   help="feedthrough (default): direct-feedthrough outputs are seen at the same "
                   "tick; jacobi: libcosim's fixed-step algorithm")
    r.add_argument("--step-size", action="append", metavar="COMPONENT=SECONDS",
                   help="replace a component's communication step (a multiple of the base step)")
    r.add_argument("--record", action="append", metavar="COMPONENT.VARIABLE",
                   help="record a variable besides the outputs (repeatable)")
    r.add_argument("--output", help="results folder (default: results/<system>)")
    r.add_argument("--format", default="csv", choices=("csv", "parquet"), help="table format")
    r.set_defaults(run=_run)
    ex = sub.add_parser("export", help="write a system as one FMI 2.0 co-simulation FMU")
    ex.add_argument("system", help="a .ssp archive, an unpacked folder or a built system's name")
    ex.add_argument("--parameter-set", help="the parameter set whose values are the FMU's starts")
    ex.add_argument("--algorithm", default="feedthrough", choices=("feedthrough", "jacobi"),
                    help="master algorithm of the exported FMU (as for run)")
    ex.add_argument("--expose", nargs="+", action="extend", metavar="COMPONENT.VARIABLE",
                    help="outputs, and inputs no connection drives, to expose besides the system's own "
                    "connectors (default, when the system declares none: every output and open input)")
    ex.add_argument("--output", help="the FMU's path (default fmus/SYSTEM.fmu)")
    ex.add_argument("--no-reference", action="store_true",
                    help="skip the run of the system that gives the FMU its reference results (FMI-LS-REF)")
    ex.set_defaults(run=_export)
    pl = sub.add_parser("plot", help="write PNG figures of a results folder")
    pl.add_argument("results", help="a results folder (with run.json)")
    pl.add_argument("--output", help="figure folder (default: RESULTS/plots)")
    pl.set_defaults(run=_plot)
    de = sub.add_parser("design", help="print gains from the theses' design formulas")
    de.add_argument("law", nargs="?", choices=("pid", "lyapunov"),
                    help="quadrotor attitude law (omit for the pan-tilt formulas)")
    de.add_argument("--wn", type=float, help="natural frequency [rad/s] (attitude)")
    de.add_argument("--zeta", type=float, help="damping ratio (attitude)")
    de.add_argument("--J", type=float, help="inertia, command per unit angular acceleration (attitude)")
    de.add_argument("--b-hat", type=float, help="identified gain b_hat, J = 1/b_hat (attitude)")
    de.add_argument("--kc", type=float, help="ultimate gain (Ziegler-Nichols)")
    de.add_argument("--tc", type=float, help="ultimate period [s] (Ziegler-Nichols)")
    de.add_argument("--rho", type=float, help="camera half-angle [rad] (fuzzy gains)")
    de.add_argument("--outer-step", type=float, help="outer-loop step [s] (fuzzy gains)")
    de.add_argument("--write", metavar="FILE.ssv", help="write the attitude gains as a parameter set")
    de.add_argument("--name", default="design", help="name of the written parameter set")
    de.add_argument("--components", nargs="+", action="extend",
                    help="controller components the written set applies to (default: roll pitch)")
    de.set_defaults(run=_design)
    tu = sub.add_parser("tune", help="run a tuning experiment on the FMUs")
    tu.add_argument("method", choices=("ziegler-nichols",), help="tuning experiment")
    tu.add_argument("system", help="a pan-tilt system archive or built system's name")
    tu.add_argument("--axis", required=True, choices=("az", "el"), help="azimuth or elevation loop")
    tu.add_argument("--measure", help="COMPONENT.VARIABLE whose oscillation is measured "
                    "(default PanTilt.alpha or PanTilt.beta)")
    tu.add_argument("--parameter-set", help="parameter set of the system (default: its first)")
    tu.add_argument("--duration", type=float, default=10.0, help="length of each trial [s]")
    tu.add_argument("--start-gain", type=float, default=1.0, help="proportional gain of the first trial")
    tu.add_argument("--offset", type=float, default=0.02, help="initial angle offset [rad]")
    tu.add_argument("--write", metavar="FILE.ssv", help="write the gains as a parameter set")
    tu.add_argument("--name", default="ziegler_nichols", help="name of the written parameter set")
    tu.add_argument("--kind", default="PID", choices=("P", "PI", "PID"), help="controller the written gains are for")
    tu.set_defaults(run=_tune)
    co = sub.add_parser("compare", help="the three pan-tilt architectures on one parameter set")
    co.add_argument("--parameter-set", default="ship", help="parameter set of the three systems")
    co.add_argument("--stop-time", type=float, help="stop time [s] (default: the systems')")
    co.add_argument("--output", help="folder for runs, table and plot (default results/compare_SET)")
    co.add_argument("--algorithm", nargs="+", action="extend", choices=("feedthrough", "jacobi"),
                    help="master algorithm(s) (default feedthrough); several give a robustness table")
    co.add_argument("--latency", nargs="+", action="extend", type=float, metavar="SECONDS",
                    help="extra camera latency (Camera.extra_latency, a multiple of the 40 ms frame); "
                    "several give a robustness table")
    co.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                    help="override a parameter in every system (repeatable)")
    co.set_defaults(run=_compare)
    sw = sub.add_parser("sweep", help="many runs of a system over varied parameters, on a Dask cluster")
    sw.add_argument("system", nargs="?", help="a .ssp archive or a built system's name")
    sw.add_argument("--study", help="a study file (TOML) or a shipped study's name; options override it")
    sw.add_argument("--parameter-set", help="parameter set of the system (default: its first)")
    sw.add_argument("--vary", action="append", metavar="TARGET[,TARGET]=SPEC",
                    help="comp.var or comp@step = [a,b,...] | START:STOP:STEP | linspace(a,b,n) | "
                    "uniform(a,b) | normal(mean,sd) (repeatable)")
    sw.add_argument("--samples", type=int, help="runs per grid point (default 1)")
    sw.add_argument("--seed", type=int, help="sweep seed (default 0)")
    sw.add_argument("--metrics", nargs="+", action="extend", help="pantilt | step:COMP.VAR:REF.VAR | rms|max|final|mean:COMP.VAR")
    sw.add_argument("--stop-time", type=float, help="stop time [s] (default: the system's)")
    sw.add_argument("--scheduler", help="address of a dask.distributed scheduler, or 'serial' for "
                    "in-process (default: a local cluster)")
    sw.add_argument("--workers", type=int, help="local cluster size (default: the number of cores)")
    sw.add_argument("--output", help="sweep folder (default results/sweep_<system>)")
    sw.add_argument("--traces", action="store_true", help="keep every run's recorded tables")
    sw.set_defaults(run=_sweep)
    ps = sub.add_parser("plot-sweep", help="figures of a sweep: metric vs. a parameter, histograms")
    ps.add_argument("sweep", help="a sweep folder (with sweep.parquet)")
    ps.add_argument("--x", help="varied parameter on the x axis (default: the first)")
    ps.add_argument("--metrics", nargs="+", action="extend", help="metric columns (default: all)")
    ps.add_argument("--group", help="a second varied parameter: one curve per value")
    ps.add_argument("--log-y", action="store_true", help="logarithmic metric axis")
    ps.add_argument("--output", help="figure folder (default SWEEP/plots)")
    ps.set_defaults(run=_plot_sweep)
    rp = sub.add_parser("reproduce", help="regenerate a thesis's simulation results as figures and a table")
    rp.add_argument("thesis", choices=("quadrotor",), help="which thesis")
    rp.add_argument("--output", help="folder for runs, figures and table (default results/quadrotor)")
    rp.set_defaults(run=_reproduce)
    d = sub.add_parser("demo", help="run the built FMUs and systems, write plots and tables to results/demo")
    d.add_argument("--dest", default=os.environ.get("FMURIG_FMUS") or "fmus", help="FMU folder ($FMURIG_FMUS or fmus)")
    d.add_argument("--output", default=str(Path("results") / "demo"), help="folder for plots and tables")
    d.set_defaults(run=_demo)
    return p


class Terminated(BaseException):
    """SIGTERM or SIGHUP outside a run (a run defers them and stops at a tick boundary)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signal = signum


def _terminate(signum, frame):
    raise Terminated(signum)


def main(argv=None):
    args = parser().parse_args(argv)
    previous = {signum: signal.signal(signum, _terminate) for signum in (signal.SIGTERM, signal.SIGHUP)}
    try:
        return args.run(args)
    except InputError as exc:   # toolchain.build's BuildError too
        print(f"fmurig: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:   # a path the user gave that cannot be read or written
        where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        print(f"fmurig: error: {where + ': ' if where else ''}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except RunInterrupted as exc:
        print(f"fmurig: {exc}", file=sys.stderr)
        return 128 + exc.signal
    except RunFailure as exc:
        print(f"fmurig: run failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("fmurig: interrupted by SIGINT", file=sys.stderr)
        return 128 + signal.SIGINT
    except Terminated as exc:
        print(f"fmurig: interrupted by {signal.Signals(exc.signal).name}", file=sys.stderr)
        return 128 + exc.signal
    except Exception as exc:   # a defect of fmurig: still one line, never a traceback
        print(f"fmurig: internal error: {type(exc).__name__}: {exc} (a defect of fmurig; please report "
              "it with the command that caused it)", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
