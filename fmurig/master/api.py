"""The Python API of the orchestrator; `fmurig run` is its command-line mirror."""
import hashlib
import json
import math
import os
import platform
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from fmurig.master import ssp
from fmurig.master.checkpoints import file_name, read_checkpoint, write_checkpoint
from fmurig.master.errors import InputError, RunFailure, RunInterrupted
from fmurig.master.extras import require
from fmurig.master.files import plain_name
from fmurig.master.inputs import file_digest, read_input_file
from fmurig.master.interrupts import DeferredSignals, remove_on_forced_stop
from fmurig.master.master import Master
from fmurig.master.plan import FEEDTHROUGH, build_plan
from fmurig.master.recording import FORMATS, MemoryRecorder, Recorder, write_metadata
from fmurig.master.result import Result
from fmurig.master.values import changeable, parse_value

RESULTS = Path("results")   # default results folder, relative to the current folder
FORCED_STOP_WAIT = 0.5      # s a forced stop waits for rows being moved to the recorder


def built_systems_folder():
    """Where `fmurig build` put the systems: $FMURIG_FMUS, or ./fmus (its --dest default)."""
    return Path(os.environ.get("FMURIG_FMUS") or "fmus")


class _DefaultOutput:
    """`output=DEFAULT_OUTPUT`: results/<system>/<parameter set> (…_from_<T> for a resumed run)."""

    def __repr__(self):
        return "DEFAULT_OUTPUT"


DEFAULT_OUTPUT = _DefaultOutput()


def default_output(system, parameter_set, resumed_at=None):
    """`fmurig run`'s folder when none is named: one per system and parameter set."""
    name = Path(str(parameter_set)).stem if str(parameter_set).endswith(".ssv") else str(parameter_set)
    name = plain_name(name, "parameter set")
    return RESULTS / system / (name if resumed_at is None else f"{name}_from_{file_name(resumed_at)}")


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
    built = sorted(p.stem for p in folder.glob("*.ssp"))
    raise InputError(f"{system}: no such system archive or folder (built systems in {folder}: "
                     + (", ".join(built) + ")" if built else "none: run 'fmurig build' first)"))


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


def run(system, *, parameter_set=None, stop_time=None, overrides=None, algorithm=FEEDTHROUGH,
        output=None, format="csv", record=(), progress=None, step_sizes=None, checkpoint_at=(), resume=None,
        overwrite=False, input_file=None, interpolation="linear"):
    """Run `system` and return its `Result`.

    `output`: the results folder (refused if it holds results already, unless `overwrite`),
    `DEFAULT_OUTPUT` for `default_output`'s, or None to keep the tables in memory only.

    `overrides` maps 'COMPONENT.VARIABLE' to a start value, `step_sizes` a component to its
    communication step [s]. `checkpoint_at`: times [s] at which the whole system is saved
    into `<output>/checkpoints/<T>`; `resume`: a checkpoint file to continue from (its
    archive, parameter set, overrides, step sizes, records and algorithm are the run's;
    `system` may be None), writing tables from the checkpoint's time on; `overrides` then
    are changes made at that time, to tunable parameters and open inputs only.

    Raises `InputError` for malformed input (nothing is instantiated, nothing written),
    `RunFailure` when the run stops early (what was recorded is on disk, and run.json
    says why) and `RunInterrupted` when SIGINT, SIGTERM or SIGHUP stopped it (every
    table complete up to the tick run.json names, status `interrupted`); a second signal
    ends the process at once, during a step, after writing the same (`interrupts`).
    run.json is written with status `running` as the run starts, so a killed run can be
    recognized.
    """
    if format not in FORMATS:
        raise InputError(f"--format '{format}': choose one of {', '.join(FORMATS)}")
    if format == "parquet" and output is not None:
        require("pyarrow", "--format parquet")
    checkpoint = read_checkpoint(resume) if resume is not None else None
    if checkpoint is not None:
        system = system if system is not None else checkpoint.header["archive"]
        header = checkpoint.header
        changes, overrides = overrides, header["overrides"]
        parameter_set, algorithm = header["parameter_set"], header["algorithm"]
        record, step_sizes = header["record"], header["step_sizes"]
        stop_time = stop_time if stop_time is not None else header["stop_time"]
        if input_file is not None:
            raise InputError("--input-file with --resume: the checkpoint's run had its own (or none); it is used")
        interpolation = (header.get("input_file") or {}).get("interpolation", interpolation)
    path = resolve_system(system)
    # from here on a signal is noted, and answered at the next safe point
    with DeferredSignals() as signals, tempfile.TemporaryDirectory(prefix="fmurig_run_") as workdir:
        remove_on_forced_stop(workdir)
        try:
            return _run(path, signals, workdir, parameter_set, stop_time, overrides, algorithm, output,
                        format, record, progress, step_sizes, checkpoint_at, checkpoint,
                        changes if checkpoint is not None else None, overwrite, input_file, interpolation)
        finally:
            remove_on_forced_stop(workdir, keep=False)


def _tick(plan, time, what):
    """The tick at `time`, a whole number of base steps after the start, before the stop."""
    if not math.isfinite(time):
        raise InputError(f"{what} {time:g}: not a finite time")
    span = (time - plan.start_time) / plan.base_step
    tick = round(span)
    if abs(span - tick) > 1e-9 * max(1.0, abs(span)):
        raise InputError(f"{what} {time:g}: not a whole number of base steps ({plan.base_step:g} s) after "
                         f"the start {plan.start_time:g} s")
    if not 0 < tick < plan.total_ticks:
        raise InputError(f"{what} {time:g}: not between the start {plan.start_time:g} s and the stop "
                         f"{plan.stop_time:g} s")
    return tick


def _check_resumable(plan, checkpoint, description):
    """A checkpoint of this archive and plan, at a tick this run reaches."""
    header = checkpoint.header
    components = [{"name": c.name, "guid": c.model.guid} for c in plan.components]
    if header["components"] != components or header["base_step"] != plan.base_step \
            or header["start_time"] != plan.start_time or header["tick"] != _tick(plan, header["time"], "--resume at"):
        raise InputError(f"--resume {checkpoint.path}: the checkpoint's components, base step or times are not this "
                         "system's")


def resume_changes(plan, changes):
    """[(component plan, variable, value)] of the changes made at a checkpoint's time:
    each a tunable parameter or an open input, its value of the variable's type."""
    by_name, found = {c.name: c for c in plan.components}, []
    for target, value in (changes or {}).items():
        what = f"--set '{target}={value}'"
        component, _, name = str(target).partition(".")
        if component not in by_name or not name:
            raise InputError(f"{what}: no component variable '{target}'")
        variable = changeable(by_name[component], name, f"{what} with --resume")
        found.append((by_name[component], variable, parse_value(variable, value, what)))
    return found


def _checkpointing(plan, times, output, given):
    """(ticks, on_checkpoint) of `checkpoint_at`, every component able to save its state."""
    ticks = {_tick(plan, float(time), "--checkpoint-at"): float(time) for time in times}
    if ticks:
        for component in plan.components:
            cs = component.model.coSimulation
            if not (cs.canGetAndSetFMUstate and cs.canSerializeFMUstate):
                raise InputError(f"--checkpoint-at: component '{component.name}' ({component.fmu.name}) cannot "
                                 "save its state (canGetAndSetFMUstate and canSerializeFMUstate are not both true)")

    def on_checkpoint(tick, snapshot):
        time = plan.start_time + tick * plan.base_step
        header = dict(given, time=time, tick=tick,
                      components=[{"name": c.name, "guid": c.model.guid} for c in plan.components])
        write_checkpoint(output / "checkpoints" / file_name(ticks.get(tick, time)), header, snapshot)

    return sorted(ticks), on_checkpoint


def _parameter_file(plan, parameter_set):
    """The parameter-set file a run used, by content ({name, sha256, text}), or None for a
    set of the system: a checkpoint resumed elsewhere reads the same values."""
    if parameter_set is None or not str(parameter_set).endswith(".ssv") or not Path(parameter_set).is_file():
        return None
    data = Path(parameter_set).read_bytes()
    return {"name": Path(parameter_set).name, "sha256": hashlib.sha256(data).hexdigest(),
            "text": data.decode("utf-8", "replace")}


def _copy_of(checkpoint, workdir, key, what):
    """The checkpoint's own copy of a file its run read (`key`: parameter_file, input_file),
    written into `workdir`, or None when it holds none."""
    copy = checkpoint.header.get(key)
    if copy is None:
        return None
    data = copy["text"].encode("utf-8")
    if hashlib.sha256(data).hexdigest() != copy["sha256"]:
        raise InputError(f"--resume {checkpoint.path}: its copy of the {what} {copy['name']} is damaged")
    target = Path(workdir) / key / plain_name(copy["name"], f"--resume {checkpoint.path}: {what}")
    target.parent.mkdir()
    target.write_bytes(data)
    return target


def _run(path, signals, workdir, parameter_set, stop_time, overrides, algorithm, output, format, record,
         progress, step_sizes, checkpoint_at=(), checkpoint=None, changes=None, overwrite=False, input_file=None,
         interpolation="linear"):
    if checkpoint is not None:   # before the archive is parsed: a checkpoint names it, the user may not have
        sha256 = ssp.archive_sha256(path)
        if checkpoint.header["archive_sha256"] != sha256:
            raise InputError(f"--resume {checkpoint.path}: a checkpoint of {checkpoint.header['system']} (archive "
                             f"SHA-256 {checkpoint.header['archive_sha256'][:12]}…), not of {path} ({sha256[:12]}…)")
        copied = _copy_of(checkpoint, workdir, "parameter_file", "parameter set")
        parameter_set = str(copied) if copied is not None else checkpoint.header["parameter_set"]
        input_file = _copy_of(checkpoint, workdir, "input_file", "input file")
    description = ssp.load(path, workdir)
    driving = read_input_file(input_file, interpolation) if input_file is not None else ()
    plan = build_plan(description, parameter_set, overrides, algorithm, stop_time, record, step_sizes, driving)
    if checkpoint is not None:
        _check_resumable(plan, checkpoint, description)
        if checkpoint.tick >= plan.total_ticks:
            raise InputError(f"--stop-time {plan.stop_time:g}: not after the checkpoint's time {checkpoint.time:g} s")
        changes = resume_changes(plan, changes)
    if signals.signal is not None:
        raise RunInterrupted(f"interrupted by {signals.name} before the run started", signals.signal)
    if output is DEFAULT_OUTPUT:
        output = default_output(description.name, plan.parameter_set, checkpoint.time if checkpoint else None)
    elif output is not None:
        output = Path(output)
    if output is None and checkpoint_at:
        raise InputError("--checkpoint-at: a run kept in memory has no folder for its checkpoints (give an output)")
    metadata = {
        "system": description.name, "archive": str(path), "archive_sha256": description.sha256,
        "parameter_set": plan.parameter_set, "overrides": plan.overrides,
        "seeds": _seeds(plan), "algorithm": plan.algorithm, "base_step": plan.base_step,
        "step_sizes": {c.name: c.step_multiple * plan.base_step for c in plan.components},
        "units": {c.name: {"time": "s", **{v.name: v.unit for v in c.recorded if v.unit}} for c in plan.components},
        "types": {c.name: {v.name: v.type for v in c.recorded} for c in plan.components},
        "start_time": plan.start_time, "stop_time": plan.stop_time, "format": format if output else None,
        "versions": _versions(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if input_file is not None:
        digest = file_digest(input_file)
        metadata["input_file"] = {"path": str(input_file), "sha256": digest["sha256"], "interpolation": interpolation,
                                  "inputs": [d.component.name + "." + d.variable.name for d in plan.drives]}
    if checkpoint is not None:
        metadata["resumed_from"] = {"checkpoint": str(checkpoint.path), "time": checkpoint.time,
                                    "changes": {f"{c.name}.{v.name}": value for c, v, value in changes}}
    given = {key: metadata[key] for key in ("system", "archive", "archive_sha256", "overrides", "seeds",
                                            "algorithm", "base_step", "start_time", "stop_time")}
    given.update(archive=str(Path(path).resolve()), parameter_set=parameter_set, record=list(record),
                 step_sizes=dict(step_sizes or {}), parameter_file=_parameter_file(plan, parameter_set),
                 input_file=dict(file_digest(input_file), interpolation=interpolation) if input_file else None)
    ticks, on_checkpoint = _checkpointing(plan, [t for t in checkpoint_at if checkpoint is None
                                                 or t > checkpoint.time], output, given)
    recorder = Recorder(output, plan.components, format, overwrite) if output else MemoryRecorder(plan.components)
    master = Master(plan, recorder, progress, signals, ticks, on_checkpoint, checkpoint, changes)
    finished = []   # the run's outcome, once its tables are closed and run.json written

    def finish(failure, close_tables=True):
        """Close the tables and write run.json, once (with `recording` held)."""
        if finished:
            return False
        if close_tables:
            try:
                recorder.close()
            except RunFailure as exc:   # a table that could not be written
                failure = failure or exc
        finished.append(failure)
        status = "interrupted" if isinstance(failure, RunInterrupted) else "failed" if failure else "completed"
        metadata.update(status=status, message=str(failure) if failure else None,
                        wall_time=getattr(master, "wall_time", None),
                        component_wall_time=master.component_seconds, ticks=master.ticks_done,
                        warnings=master.warnings,
                        time=plan.start_time + max(master.ticks_done, 0) * plan.base_step)
        try:
            if output is not None:
                write_metadata(output, metadata)
        except OSError as exc:
            print(f"fmurig: cannot write {output / 'run.json'} ({exc.strerror or exc}): the run {status}"
                  + (f": {failure}" if failure else ""), file=sys.stderr)
        return True

    def stop_now():
        # rows being moved to the recorder are waited for; a recorder that stays busy
        # (a stalled disk) is left alone, its tables readable up to their last flush
        recording = master.recording.acquire(timeout=FORCED_STOP_WAIT)
        if finished:
            if recording:
                master.recording.release()
            return False
        if recording:
            master.stop_now()
        where = f"after t={master.time:.9g} s" if master.ticks_done >= 0 else "before the first step"
        return finish(RunInterrupted(f"interrupted by {signals.name} twice: stopped during a step {where}",
                                     signals.signal), close_tables=recording)

    signals.on_second_signal(stop_now)
    try:
        if output is not None:
            write_metadata(output, dict(metadata, status="running", pid=os.getpid()), reserve=True)
    except OSError as exc:
        recorder.close()
        raise InputError(f"--output {output}: cannot write there ({exc.strerror or exc}: run.json)") from None
    failure = None
    try:
        master.run()
    except RunFailure as exc:
        failure = exc
    finally:
        with master.recording:
            finish(failure)
    if output is not None:
        result = Result.load(output)
    else:   # the metadata as run.json would hold it
        result = Result(json.loads(json.dumps(metadata, sort_keys=True)), recorder.tables())
    if finished[0]:
        finished[0].result = result
        raise finished[0]
    return result
