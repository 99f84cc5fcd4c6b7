"""The Python API of the orchestrator; `fmurig run` is its command-line mirror."""
import json
import os
import platform
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from orchestrator import ssp
from orchestrator.errors import InputError, RunFailure, RunInterrupted
from orchestrator.files import plain_name
from orchestrator.interrupts import DeferredSignals
from orchestrator.master import Master
from orchestrator.plan import FEEDTHROUGH, build_plan
from orchestrator.recording import FORMATS, Recorder, read_table, write_metadata

RESULTS = Path("results")   # default results folder, relative to the current folder


def built_systems_folder():
    """Where `fmurig build` put the systems: $FMURIG_FMUS, or ./fmus (its --dest default)."""
    return Path(os.environ.get("FMURIG_FMUS") or "fmus")


class RunResult:
    """What a run left in its output folder: `result[component]` gives {column: array}."""

    def __init__(self, output):
        self.output = Path(output)
        try:
            self.metadata = json.loads((self.output / "run.json").read_text())
            self.metadata["step_sizes"].items()
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise InputError(f"{self.output}: not a results folder (run.json: {exc})") from None

    @property
    def components(self):
        return list(self.metadata["step_sizes"])

    def __getitem__(self, component):
        if component not in self.metadata["step_sizes"]:
            raise KeyError(component)
        plain_name(component, f"{self.output}/run.json: table")
        fmt = self.metadata.get("format")
        if fmt not in FORMATS:
            raise InputError(f"{self.output}/run.json: unknown table format {fmt!r}")
        return read_table(self.output / f"{component}.{fmt}")


def resolve_system(system):
    """A path to an .ssp or folder, or the name of a system built into
    `built_systems_folder()`."""
    path = Path(system)
    if path.exists():
        return path
    folder = built_systems_folder()
    built = folder / f"{system}.ssp"
    if built.exists() and "/" not in str(system):
        return built
    raise InputError(f"{system}: no such system archive or folder (built systems in {folder}: "
                     f"{', '.join(sorted(p.stem for p in folder.glob('*.ssp'))) or 'none'})")


def _versions():
    found = {"python": platform.python_version()}
    for package in ("fmurig", "fmpy", "pythonfmu", "numpy", "libcosimpy"):
        try:
            found[package] = version(package)
        except PackageNotFoundError:
            found[package] = None
    return found


def _seeds(plan):
    seeds = {}
    for component in plan.components:
        variable = component.variables.get("seed")
        if variable is not None and variable.causality == "parameter":
            value = component.start_values.get("seed")
            if value is None:
                value = next(v.start for v in component.model.modelVariables if v.name == "seed")
            seeds[component.name] = int(value)
    return seeds


def run(system, parameter_set=None, stop_time=None, overrides=(), algorithm=FEEDTHROUGH,
        output=None, format="csv", record=(), progress=None, step_sizes=()):
    """Run `system` and return its `RunResult`.

    Raises `InputError` for malformed input (nothing is instantiated, nothing written),
    `RunFailure` when the run stops early (what was recorded is on disk, and run.json
    says why) and `RunInterrupted` when SIGINT or SIGTERM stopped it (every table
    complete up to the tick run.json names, status `interrupted`). run.json is written
    with status `running` as the run starts, so a killed run can be recognized.
    """
    if format not in FORMATS:
        raise InputError(f"--format '{format}': choose one of {', '.join(FORMATS)}")
    path = resolve_system(system)
    # from here on a signal is noted, and answered at the next safe point
    with DeferredSignals() as signals, tempfile.TemporaryDirectory(prefix="fmurig_run_") as workdir:
        description = ssp.load(path, workdir)
        plan = build_plan(description, parameter_set, overrides, algorithm, stop_time, record, step_sizes)
        if signals.signal is not None:
            raise RunInterrupted(f"interrupted by {signals.name} before the run started", signals.signal)
        output = Path(output) if output is not None else RESULTS / description.name
        recorder = Recorder(output, plan.components, format)
        master = Master(plan, recorder, progress, signals)
        metadata = {
            "system": description.name, "archive": str(path), "archive_sha256": description.sha256,
            "parameter_set": plan.parameter_set, "overrides": plan.overrides,
            "seeds": _seeds(plan), "algorithm": plan.algorithm, "base_step": plan.base_step,
            "step_sizes": {c.name: c.step_multiple * plan.base_step for c in plan.components},
            "start_time": plan.start_time, "stop_time": plan.stop_time, "format": format,
            "versions": _versions(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        failure = None
        try:
            write_metadata(output, dict(metadata, status="running", pid=os.getpid()))
            master.run()
        except RunFailure as exc:
            failure = exc
        finally:
            recorder.close()
            status = ("interrupted" if isinstance(failure, RunInterrupted)
                      else "failed" if failure else "completed")
            metadata.update(status=status, message=str(failure) if failure else None,
                            wall_time=getattr(master, "wall_time", None),
                            component_wall_time=master.component_seconds,
                            ticks=master.ticks_done,
                            time=plan.start_time + max(master.ticks_done, 0) * plan.base_step)
            write_metadata(output, metadata)
        if failure:
            raise failure
    return RunResult(output)
