"""The `fmurig` command line's arguments, one function per command.

Only the chosen command's arguments are built (`parser(argv)`); `fmurig --help` lists
the commands and their one-line help."""
import argparse
import os
from functools import partial
from pathlib import Path

from fmurig.master.core_header import algorithms


class _ShowDefaults(argparse.HelpFormatter):
    """Help that names each option's default, unless its text already does."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.option_strings and "default" not in text and action.default not in (None, False, argparse.SUPPRESS):
            text += " (default: %(default)s)"
        return text


def _number(text):
    """A finite number in the XML Schema syntax (xs:double) that FMI and SSP files use, for
    every numeric option (Python's float would also take `1_0`, `inf` or `nan`)."""
    from fmurig.master.values import xsd_double

    value = xsd_double(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number (xs:double syntax)")
    return value


def _seconds(text):
    """A duration: a finite xs:double above 0."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' is not a duration above 0 s")
    return value


def _algorithm_help():
    return "; ".join(f"{name}: {what}" for name, what in algorithms().items())


def _build(p):
    p.add_argument("names", nargs="*", help="build only these FMUs (default: all)")
    p.add_argument("--dest", default="fmus", help="output folder")
    p.add_argument("--force", action="store_true", help="build everything again, changed or not")
    p.add_argument("--standalone", action="store_true",
                   help="also build each FMU with its own CPython runtime into DEST/standalone/ "
                   "(docs/standalone.md)")


def _validate(p):
    p.add_argument("fmus", nargs="*", help="FMU files (default: every FMU in --dest)")
    p.add_argument("--dest", default=os.environ.get("FMURIG_FMUS") or "fmus", help="FMU folder ($FMURIG_FMUS or fmus)")
    p.add_argument("--reference", help="reference results CSV (default: the FMU's FMI-LS-REF layer)")
    p.add_argument("--inputs", help="inputs CSV for the reference run (default: the FMU's FMI-LS-REF layer)")
    p.add_argument("--stop-time", type=_number, help="stop time [s] (default: the reference's, the "
                   "DefaultExperiment's, or start + 1 s)")
    p.add_argument("--step", type=_seconds, help="communication step [s] (default: the reference's spacing, the "
                   "DefaultExperiment's, or 1/100 of the run)")
    p.add_argument("--timeout", type=_seconds, default=10.0,
                   help="seconds an fmi2 call may take before it counts as hanging (default 10)")
    p.add_argument("--budget", type=_seconds, default=240.0,
                   help="seconds for all the checks of one FMU; the rest are skipped after it (default 240)")
    p.add_argument("--strict", action="store_true", help="warnings fail the FMU too (exit status, JUnit)")
    p.add_argument("--host", metavar="PROGRAM",
                   help="run the plain C host through PROGRAM (for example a script that runs it in a container "
                   "or a namespace without Python): PROGRAM gets the host's commands on standard input and the "
                   "host's path in $FMURIG_HOST, and must run it (default: the host itself)")
    p.add_argument("--report", help="also write a Markdown report to this file")
    p.add_argument("--junit", help="also write a JUnit XML file (for CI) to this file")


def _run(p):
    p.add_argument("system", nargs="?", help="a .ssp archive, an unpacked folder or a built system's name")
    p.add_argument("--parameter-set", help="parameter set of the system (default: its first, nominal)")
    p.add_argument("--stop-time", type=_number, help="stop time [s] (default: the system's)")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter or input start value (repeatable)")
    p.add_argument("--algorithm", default=next(iter(algorithms())), choices=list(algorithms()),
                   help=_algorithm_help())
    p.add_argument("--step-size", action="append", metavar="COMPONENT=SECONDS",
                   help="replace a component's communication step (a multiple of the base step)")
    p.add_argument("--record", action="append", metavar="COMPONENT.VARIABLE",
                   help="record a variable besides the outputs (repeatable)")
    p.add_argument("--output", help="results folder (default: results/<system>/<parameter set>, "
                   "or results/<system>/<set>_from_<T> for --resume)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results in the output folder (without it a folder holding results is refused)")
    p.add_argument("--format", default="csv", choices=("csv", "parquet"), help="table format")
    p.add_argument("--checkpoint-at", nargs="+", action="extend", type=_number, metavar="T",
                   help="save the running system at these times [s] into OUTPUT/checkpoints/T")
    p.add_argument("--resume", metavar="CHECKPOINT",
                   help="continue a run from a checkpoint file (SYSTEM may be left out: the checkpoint names "
                   "its archive; parameter set, overrides, --step-size, --record and --algorithm come from it; "
                   "--set then changes tunable parameters and open inputs at the checkpoint's time)")
    p.add_argument("--input-file", metavar="FILE.csv",
                   help="drive open inputs from a table: a 'time' column [s] and one column per input, headed "
                   "COMPONENT.VARIABLE or 'COMPONENT.VARIABLE [unit]' (docs/master_timing.md, \"Driven inputs\")")
    p.add_argument("--interpolation", choices=("linear", "hold"), default="linear",
                   help="between the input file's times: the straight line through the two samples around the "
                   "tick's time (default, as FMPy interpolates a Real input), or the last sample held")


def _export(p):
    p.add_argument("system", help="a .ssp archive, an unpacked folder or a built system's name")
    p.add_argument("--parameter-set", help="the parameter set whose values are the FMU's starts")
    p.add_argument("--algorithm", default=next(iter(algorithms())), choices=list(algorithms()),
                   help="master algorithm of the exported FMU (as for run)")
    p.add_argument("--expose", nargs="+", action="extend", metavar="COMPONENT.VARIABLE",
                   help="outputs, and inputs no connection drives, to expose besides the system's own "
                   "connectors (default, when the system declares none: every output and open input)")
    p.add_argument("--output", help="the FMU's path (default fmus/SYSTEM.fmu)")
    p.add_argument("--no-reference", action="store_true",
                   help="skip the run of the system that gives the FMU its reference results (FMI-LS-REF)")
    p.add_argument("--fmi-version", choices=("2", "3"), default="2",
                   help="write an FMI 2.0 (default) or an FMI 3.0 co-simulation FMU (docs/fmi3.md)")
    p.add_argument("--standalone", action="store_true",
                   help="the FMU carries its own CPython runtime (docs/standalone.md)")


def _plot(p):
    p.add_argument("results", nargs="+", help="results folders (with run.json): one, or several to overlay")
    p.add_argument("--variables", nargs="+", action="extend", metavar="COMPONENT.VARIABLE",
                   help="overlay these variables of every run in one figure, a panel per unit (Booleans and "
                   "Integers as steps on their own); without it one run gives a figure per component")
    p.add_argument("--output", help="figure folder (default: the first RESULTS/plots)")


def _design(p):
    p.add_argument("law", nargs="?", choices=("pid", "lyapunov"),
                   help="quadrotor attitude law (omit for the pan-tilt formulas)")
    p.add_argument("--wn", type=_number, help="natural frequency [rad/s] (attitude)")
    p.add_argument("--zeta", type=_number, help="damping ratio (attitude)")
    p.add_argument("--J", type=_number, help="inertia, command per unit angular acceleration (attitude)")
    p.add_argument("--b-hat", type=_number, help="identified gain b_hat, J = 1/b_hat (attitude)")
    p.add_argument("--kc", type=_number, help="ultimate gain (Ziegler-Nichols)")
    p.add_argument("--tc", type=_number, help="ultimate period [s] (Ziegler-Nichols)")
    p.add_argument("--rho", type=_number, help="camera half-angle [rad] (fuzzy gains)")
    p.add_argument("--outer-step", type=_number, help="outer-loop step [s] (fuzzy gains)")
    p.add_argument("--write", metavar="FILE.ssv", help="write the attitude gains as a parameter set")
    p.add_argument("--name", default="design", help="name of the written parameter set")
    p.add_argument("--components", nargs="+", action="extend",
                   help="controller components the written set applies to (default: roll pitch)")


def _tune(p):
    p.add_argument("method", choices=("ziegler-nichols",), help="tuning experiment")
    p.add_argument("system", help="a pan-tilt system archive or built system's name")
    p.add_argument("--axis", required=True, choices=("az", "el"), help="azimuth or elevation loop")
    p.add_argument("--measure", help="COMPONENT.VARIABLE whose oscillation is measured "
                   "(default PanTilt.alpha or PanTilt.beta)")
    p.add_argument("--parameter-set", help="parameter set of the system (default: its first)")
    p.add_argument("--duration", type=_number, default=10.0, help="length of each trial [s]")
    p.add_argument("--start-gain", type=_number, default=1.0, help="proportional gain of the first trial")
    p.add_argument("--offset", type=_number, default=0.02, help="initial angle offset [rad]")
    p.add_argument("--write", metavar="FILE.ssv", help="write the gains as a parameter set")
    p.add_argument("--name", default="ziegler_nichols", help="name of the written parameter set")
    p.add_argument("--kind", default="PID", choices=("P", "PI", "PID"), help="controller the written gains are for")


def _compare(p):
    p.add_argument("--parameter-set", default="ship", help="parameter set of the three systems")
    p.add_argument("--stop-time", type=_number, help="stop time [s] (default: the systems')")
    p.add_argument("--output", help="folder for runs, table and plot (default results/compare_SET)")
    p.add_argument("--algorithm", nargs="+", action="extend", choices=list(algorithms()),
                   help="master algorithm(s) (default feedthrough); several give a robustness table")
    p.add_argument("--latency", nargs="+", action="extend", type=_number, metavar="SECONDS",
                   help="extra camera latency (Camera.extra_latency, a multiple of the 40 ms frame); "
                   "several give a robustness table")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter in every system (repeatable)")


def _sweep(p):
    p.add_argument("system", nargs="?", help="a .ssp archive or a built system's name")
    p.add_argument("--study", help="a study file (TOML) or a shipped study's name; options override it")
    p.add_argument("--parameter-set", help="parameter set of the system (default: its first)")
    p.add_argument("--vary", action="append", metavar="TARGET[,TARGET]=SPEC",
                   help="comp.var or comp@step = [a,b,...] | START:STOP:STEP | linspace(a,b,n) | "
                   "uniform(a,b) | normal(mean,sd) (repeatable)")
    p.add_argument("--samples", type=int, help="runs per grid point (default 1)")
    p.add_argument("--seed", type=int, help="sweep seed (default 0)")
    p.add_argument("--metrics", nargs="+", action="extend", help="pantilt | step:COMP.VAR:REF.VAR | rms|max|final|mean:COMP.VAR")
    p.add_argument("--stop-time", type=_number, help="stop time [s] (default: the system's)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler, or 'serial' for "
                   "in-process (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local cluster size (default: the number of cores)")
    p.add_argument("--output", help="sweep folder (default results/sweep_<system>)")
    p.add_argument("--traces", action="store_true", help="keep every run's recorded tables")
    p.add_argument("--from-checkpoint", metavar="CHECKPOINT",
                   help="start every run from this checkpoint of the system (fmurig run --checkpoint-at): "
                   "only tunable parameters and open inputs vary, the metrics cover the runs from its time on")


def _plot_sweep(p):
    p.add_argument("sweep", help="a sweep folder (with sweep.parquet)")
    p.add_argument("--x", help="varied parameter on the x axis (default: the first)")
    p.add_argument("--metrics", nargs="+", action="extend", help="metric columns (default: all)")
    p.add_argument("--group", help="a second varied parameter: one curve per value")
    p.add_argument("--log-y", action="store_true", help="logarithmic metric axis")
    p.add_argument("--mark", metavar="X[=LABEL]", help="a vertical line at this value of the x axis (for example "
                   "the shipped value: --mark 0.08=shipped)")
    p.add_argument("--output", help="figure folder (default SWEEP/plots)")


def _frequency_response(p):
    p.add_argument("system", help="a .ssp archive, an unpacked folder or a built system's name")
    p.add_argument("--input", metavar="COMPONENT.VARIABLE",
                   help="where the sinusoid is added: an open input, or the end of a connection (the loop stays closed)")
    p.add_argument("--output", metavar="COMPONENT.VARIABLE", help="the variable measured")
    p.add_argument("--open-loop", metavar="FROM=TO",
                   help="a connection COMP.OUTPUT=COMP.INPUT: inject at its end, measure at its start, report the "
                   "loop gain L(jω), the gain, phase and delay margins and the crossover frequencies")
    p.add_argument("--frequencies", nargs="+", action="extend", required=True, metavar="F",
                   help="frequencies [Hz], or START:STOP:N for N log-spaced ones (below the path's Nyquist frequency)")
    p.add_argument("--amplitude", type=_number,
                   help="sinusoid amplitude in the input's unit (default: 1 %% of its declared range)")
    p.add_argument("--at", type=_number, help="the operating point: the state at this time [s] (default: the "
                   "system's stop time)")
    p.add_argument("--periods", type=int, default=4, help="periods measured at each frequency (at least 2)")
    p.add_argument("--settle", type=_number, default=2.0,
                   help="seconds run at each frequency before measuring (the transient's decay)")
    p.add_argument("--check-linearity", action="store_true",
                   help="measure each frequency again at half the amplitude and report the difference")
    p.add_argument("--parameter-set", help="parameter set of the system (default: its first)")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="override a parameter or input start value (repeatable)")
    p.add_argument("--step-size", action="append", metavar="COMPONENT=SECONDS",
                   help="replace a component's communication step")
    p.add_argument("--algorithm", default=next(iter(algorithms())), choices=list(algorithms()),
                   help="master algorithm (as for run)")
    p.add_argument("--folder", help="results folder: table, JSON, Bode and Nyquist figures "
                   "(default results/<system>/frequency_response)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in the folder")
    p.add_argument("--workers", type=int, help="spread the frequencies over a local Dask cluster of this size")
    p.add_argument("--scheduler", help="or over the Dask cluster at this address")


def _reproduce(p):
    p.add_argument("thesis", choices=("quadrotor",), help="which thesis")
    p.add_argument("--output", help="folder for runs, figures and table (default results/quadrotor)")


def _demo(p):
    p.add_argument("--dest", default=os.environ.get("FMURIG_FMUS") or "fmus", help="FMU folder ($FMURIG_FMUS or fmus)")
    p.add_argument("--output", default=str(Path("results") / "demo"), help="folder for plots and tables")


def _list(p):
    p.add_argument("what", nargs="?", default="systems", choices=("systems", "sets", "studies", "variables"),
                   help="systems: the built ones; sets SYSTEM: its parameter sets; studies: the shipped ones; "
                   "variables SYSTEM: every component's variables")
    p.add_argument("system", nargs="?", help="the system, for 'sets' and 'variables'")


# (command, help, its arguments, the name of the cli function that runs it)
COMMANDS = [
    ('build', "build every FMU into fmus/", _build, 'build'),
    ('validate', "conformance test of any FMI 2.0 or 3.0 co-simulation FMU (docs/conformance.md)", _validate, 'validate'),
    ('list', "the built systems, a system's parameter sets or variables, the shipped studies", _list, 'list'),
    ('run', "run an SSP system (a .ssp, a folder, or a built system's name)", _run, 'run'),
    ('export', "write a system as one FMI 2.0 or 3.0 co-simulation FMU", _export, 'export'),
    ('plot', "write PNG figures of a results folder", _plot, 'plot'),
    ('design', "print gains from the theses' design formulas", _design, 'design'),
    ('tune', "run a tuning experiment on the FMUs", _tune, 'tune'),
    ('compare', "the three pan-tilt architectures on one parameter set", _compare, 'compare'),
    ('sweep', "many runs of a system over varied parameters, on a Dask cluster", _sweep, 'sweep'),
    ('plot-sweep', "figures of a sweep: metric vs. a parameter, histograms", _plot_sweep, 'plot_sweep'),
    ('frequency-response', "frequency response and loop margins of a system, by simulation "
     "(docs/frequency_response.md)", _frequency_response, 'frequency_response'),
    ('reproduce', "regenerate a thesis's simulation results as figures and a table", _reproduce, 'reproduce'),
    ('demo', "run the built FMUs and systems, write plots and tables to results/demo", _demo, 'demo'),
]


class _Version(argparse.Action):
    """--version, looked up only when asked (importlib.metadata costs a third of --help)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from importlib.metadata import PackageNotFoundError, version
        try:
            found = version("fmurig")
        except PackageNotFoundError:
            found = "(not installed)"
        print(f"fmurig {found}")
        parser.exit()


def parser(argv=()):
    """The parser of `fmurig`, with the arguments of the command `argv` names (all of them
    when it names none: for the docs and the tests)."""
    chosen = next((a for a in argv if not a.startswith("-")), None)
    p = argparse.ArgumentParser(prog="fmurig", description="FMI co-simulation of pan-tilt "
                                "tracking and quadrotor attitude control")
    p.add_argument("--version", action=_Version, help="show fmurig's version and exit")
    sub = p.add_subparsers(dest="command", required=True,
                           parser_class=partial(argparse.ArgumentParser, formatter_class=_ShowDefaults))
    for name, help, arguments, run in COMMANDS:
        command = sub.add_parser(name, help=help)
        command.set_defaults(run=run)
        if chosen in (name, None) or chosen not in {c[0] for c in COMMANDS}:
            arguments(command)
    return p
