"""The `fmurig` command line."""
import contextlib
import os
import signal
import sys
import time
from pathlib import Path

from fmurig.master.errors import InputError, RunFailure, RunInterrupted

EXIT_USAGE = 2
EXIT_INTERNAL = 70   # sysexits' EX_SOFTWARE
EXIT_FAILED = 1


def _build(args):
    from fmurig.toolchain.build import build_all   # the toolchain only for this command
    build_all(Path(args.dest), names=args.names or None, force=args.force, standalone=args.standalone)
    return 0


def _validate(args):
    import tempfile

    from fmurig.toolchain import conformance

    if args.host and not (os.path.isfile(args.host) and os.access(args.host, os.X_OK)):
        print(f"fmurig: error: --host {args.host}: not an executable program", file=sys.stderr)
        return EXIT_USAGE
    paths = args.fmus or sorted(Path(args.dest).glob("*.fmu"))
    if not paths:
        print(f"fmurig: error: no FMUs in {args.dest}: run 'fmurig build' first", file=sys.stderr)
        return EXIT_USAGE
    with tempfile.TemporaryDirectory(prefix="fmurig_validate_") as workdir:
        try:
            results = conformance.validate(paths, workdir, args.reference, args.inputs, args.stop_time, args.step,
                                           out=lambda line: print(line, flush=True), timeout=args.timeout,
                                           budget=args.budget, host=args.host)
        except conformance.UnusableInput as exc:
            print(f"fmurig: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    if args.junit:
        conformance.write_junit(results, args.junit, args.strict)
    if args.report:
        conformance.write_report(results, args.report, args.strict)
    print(conformance.summary(results, args.strict))
    return 1 if any(conformance.failed(outcomes, args.strict) for outcomes in results.values()) else 0


def _list(args):
    from fmurig.studies import catalogue

    if args.what in ("sets", "variables") and not args.system:
        print(f"fmurig: error: 'fmurig list {args.what}' needs a SYSTEM (fmurig list systems names them)",
              file=sys.stderr)
        return EXIT_USAGE
    if args.what == "systems":
        rows = catalogue.systems()
        if not rows:
            print("no built systems: run 'fmurig build' first", file=sys.stderr)
        for name, components, sets, base_step, stop in rows:
            print(f"{name}: {components}\n  parameter sets: {sets}; base step {base_step:g} s, stop {stop:g} s")
    elif args.what == "sets":
        for name, target, value in catalogue.parameter_sets(args.system):
            print(f"{name:16} {target} = {value}")
    elif args.what == "variables":
        for component, name, causality, kind, unit, start, description in catalogue.variables(args.system):
            unit = f" [{unit}]" if unit else ""
            start = f" = {start}" if start != "" else ""
            print(f"{component}.{name}{unit}: {causality} {kind}{start}  {description}")
    else:
        for name, system, varies, description in catalogue.studies():
            print(f"{name}: {system}, varying {varies}\n  {description}")
    return 0


def _export(args):
    from fmurig.toolchain.export import export

    print(f"wrote {export(args.system, args.parameter_set, args.algorithm, args.expose or (), args.output, not args.no_reference, fmi_version=int(args.fmi_version), standalone=args.standalone)}")
    return 0


def _demo(args):
    from fmurig.studies.demo import run

    run(Path(args.dest), Path(args.output))
    return 0


@contextlib.contextmanager
def _progress_bar():
    """A run's tick bar (shown after 2 s: a shorter run never imports tqdm), cleared when
    the run ends however it ends: a message after it starts a line of its own."""
    bar, started = {}, time.monotonic()

    def update(done, total):
        if "bar" not in bar:
            if time.monotonic() - started < 2.0:
                return
            from tqdm import tqdm

            bar["bar"] = tqdm(total=total, initial=done, unit="tick", leave=False, file=sys.stderr)
        bar["bar"].update(done - bar["bar"].n)
        if done >= total - 100:
            bar["bar"].close()

    try:
        yield update
    finally:
        if "bar" in bar:
            bar["bar"].close()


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
    if meta.get("warnings"):
        lines.append(f"  {len(meta['warnings'])} warning(s) from the FMUs, the first: {meta['warnings'][0]} "
                     "(all in run.json)")
    lines.append(f"  results in {result.output}")
    return "\n".join(lines)


def pairs(texts, option, separator="="):
    """Repeated 'KEY=VALUE' options as {KEY: VALUE text} (a later KEY wins)."""
    found = {}
    for text in texts or ():
        key, sep, value = text.partition(separator)
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"{option} '{text}': expected "
                             + ("COMPONENT=SECONDS" if option == "--step-size" else "component.variable=value"))
        found[key.strip()] = value.strip()
    return found


def _run(args):
    from fmurig.master.interrupts import DeferredSignals

    with DeferredSignals(force=False):   # a signal from here on is noted, not lost in start-up
        return _run_deferred(args)


def _run_deferred(args):
    from fmurig import master

    if args.resume:
        given = [o for o, v in (("--parameter-set", args.parameter_set), ("--step-size", args.step_size),
                                ("--record", args.record)) if v]
        if given or args.algorithm != "feedthrough":
            raise InputError(f"--resume: {', '.join(given) or '--algorithm'} cannot be given: the checkpoint fixes it")
    elif not args.system:
        raise InputError("run: give SYSTEM (or --resume CHECKPOINT)")
    with _progress_bar() as progress:
        result = master.run(args.system, parameter_set=args.parameter_set,
                            stop_time=args.stop_time, overrides=pairs(args.set, "--set"),
                            algorithm=args.algorithm, output=args.output or master.DEFAULT_OUTPUT,
                            format=args.format, overwrite=args.overwrite,
                            record=args.record or (), progress=progress,
                            step_sizes=pairs(args.step_size, "--step-size"),
                            checkpoint_at=args.checkpoint_at or (), resume=args.resume,
                            input_file=args.input_file, interpolation=args.interpolation)
    print(_summary(result))
    return 0


def _plot(args):
    from fmurig.studies.plotting import plot_results

    def warn(message):
        print(f"fmurig: warning: {message}", file=sys.stderr)

    if args.variables or len(args.results) > 1:
        from fmurig.studies.plotting import plot_overlay

        print(f"wrote {plot_overlay(args.results, args.variables, args.output)}")
        return 0
    for path in plot_results(args.results[0], args.output, warn):
        print(f"wrote {path}")
    return 0


def _design(args):
    from fmurig.studies.tuning import (attitude_design, attitude_gains, attitude_parameters, design_table,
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
    from fmurig.studies.tuning import (tune_summary, write_parameter_set, ziegler_nichols_experiment,
                                     axis_gains)
    from fmurig.models.controllers.gains import ziegler_nichols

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
    from fmurig.studies.compare import compare, format_table

    algorithms, latencies = args.algorithm or ["feedthrough"], args.latency or [0.0]
    if len(algorithms) > 1 or len(latencies) > 1:
        from fmurig.studies.compare import format_robustness, robustness

        table, path = robustness(args.parameter_set, args.stop_time, args.output, algorithms=algorithms,
                                 latencies=latencies, overrides=pairs(args.set, "--set"))
        print(format_robustness(table))
        print(f"table: {path}")
        return 0
    table, table_path, figure = compare(args.parameter_set, args.stop_time, args.output,
                                        algorithm=algorithms[0], latency=latencies[0],
                                        overrides=pairs(args.set, "--set"))
    print(format_table(table))
    print(f"table: {table_path}\nplot:  {figure}")
    return 0


def _sweep(args):
    from fmurig.studies.sweep import Sweep, load_study

    study = load_study(args.study) if args.study else {}
    system = args.system or study.get("system")
    if not system:
        raise InputError("sweep: give SYSTEM or --study FILE")
    sweep = Sweep(system, parameter_set=args.parameter_set or study.get("parameter_set"),
                  variations=(args.vary or []) + ([] if args.vary else study.get("vary", [])),
                  samples=args.samples if args.samples is not None else study.get("samples", 1),
                  seed=args.seed if args.seed is not None else study.get("seed", 0),
                  metrics=args.metrics or study.get("metrics"),
                  stop_time=args.stop_time or study.get("stop_time"), output=args.output, traces=args.traces,
                  from_checkpoint=args.from_checkpoint or study.get("from_checkpoint"))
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


def _frequency_response(args):
    from pathlib import Path

    from fmurig import master
    from fmurig.studies.frequency_report import format_result
    from fmurig.studies.frequency_response import frequency_response

    folder = args.folder or master.RESULTS / Path(args.system).stem / "frequency_response"
    result = frequency_response(args.system, input=args.input, output=args.output, open_loop=args.open_loop,
                                frequencies=args.frequencies, amplitude=args.amplitude, at=args.at,
                                periods=args.periods, settle=args.settle, parameter_set=args.parameter_set,
                                start_values=pairs(args.set, "--set"), step_sizes=pairs(args.step_size, "--step-size"),
                                algorithm=args.algorithm, check_linearity=args.check_linearity, folder=folder,
                                overwrite=args.overwrite, workers=args.workers, scheduler=args.scheduler,
                                log=lambda *_: None)
    print(format_result(result))
    print(f"table: {Path(folder) / 'frequency_response.csv'}")
    for figure in result.figures:
        print(f"plot:  {figure}")
    return 0


def _plot_sweep(args):
    from fmurig.studies.plotting import plot_sweep

    mark = None
    if args.mark:
        value, _, label = args.mark.partition("=")
        try:
            mark = (float(value), label or f"x = {value}")
        except ValueError:
            raise InputError(f"--mark '{args.mark}': give X or X=LABEL, X a number") from None
    for path in plot_sweep(args.sweep, x=args.x, metrics=args.metrics, output=args.output, group=args.group,
                           log_y=args.log_y, mark=mark):
        print(f"wrote {path}")
    return 0


def _reproduce(args):
    from fmurig.studies.reproduce import quadrotor

    figures, csv_path, md_path = quadrotor(args.output)
    print(md_path.read_text(), end="")
    print("figures:\n" + "\n".join(f"  {f}" for f in figures) + f"\ntable: {csv_path}")
    return 0


class Terminated(BaseException):
    """SIGTERM or SIGHUP outside a run (a run defers them and stops at a tick boundary)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signal = signum


def _terminate(signum, frame):
    raise Terminated(signum)


def main(argv=None):
    from fmurig.arguments import parser

    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser(argv).parse_args(argv)
    args.run = globals()[f"_{args.run}"]
    previous = {signum: signal.signal(signum, _terminate) for signum in (signal.SIGTERM, signal.SIGHUP)}
    try:
        return args.run(args)
    except InputError as exc:   # toolchain.build's BuildError too
        print(f"fmurig: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:   # the reader went away (`fmurig list | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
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
