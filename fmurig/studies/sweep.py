"""`fmurig sweep`: many runs of one system over varied parameters, on a Dask cluster.

A sweep is a system, a parameter set and variations `TARGETS=SPEC`, which span its runs
and their seeds (`fmurig.studies.variations`).

Runs execute on a `dask.distributed` cluster: a local one sized to the machine (or
`workers`), an existing scheduler at `scheduler`, or in-process one after another
(`scheduler="serial"`). The archive travels to the workers with the tasks (scattered once);
workers need fmurig installed, not a shared filesystem. A run that fails is a row with its
message. Each finished row is saved to `<output>/rows/` as it arrives; the same sweep
pointed at the same output resumes and runs only what is missing. The table is
`<output>/sweep.parquet`: one row per run with `run`, `seed`, `status`, `message`, the
varied values and the metrics; `traces=True` also keeps every run's recorded tables under
`<output>/traces/run-NNNNN/`.

A warm-start sweep (`from_checkpoint`) starts every run from one checkpoint of the system
(`fmurig run --checkpoint-at`): the transient before it is simulated once. Its variations
may only be what FMI lets a master change after initialization — tunable parameters and
open inputs — set at the checkpoint's time; the parameter set, overrides and seeds are the
checkpoint's, and the metrics cover the runs from the checkpoint's time on.
"""
import hashlib
import json
import os
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path


from fmurig.master import (DeferredSignals, InputError, RunInterrupted, ValueRefused, lock_folder,
                          own_folder, plain_name, read_json, replace_atomically, write_new)
from fmurig.studies.metrics import MetricSpec
from fmurig.studies.run_on_worker import execute_run
from fmurig.studies.variations import Variation, load_study, parse_variation, run_specs

__all__ = ["SERIAL", "Sweep", "completed_futures", "dask_client", "default_metrics", "execute_run", "load_study", "parse_variation",
           "run_specs"]

SERIAL = "serial"
SCHEDULER_TIMEOUT = 30.0
POLL_SECONDS = 0.1


# -- the sweep ------------------------------------------------------------------------
def _reachable(scheduler):
    """InputError at once when nothing listens at a tcp:// scheduler's address (Dask would
    keep retrying until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    address = urlsplit(scheduler)
    if address.scheme != "tcp" or not address.hostname:
        return
    try:
        port = address.port
    except ValueError:
        raise InputError(f"--scheduler {scheduler}: not a host:port address") from None
    try:
        socket.create_connection((address.hostname, port or 8786), timeout=5).close()
    except OSError as exc:
        raise InputError(f"--scheduler {scheduler}: cannot connect ({exc.strerror or exc})") from None


def _units(plan, targets, metrics):
    """{column: unit} of the varied targets and of the metric columns measured in a
    variable's unit, as the FMUs declare them (the plots' axes)."""
    declared = {f"{c.name}.{v.name}": v.unit for c in plan.components for v in c.variables.values() if v.unit}
    units = {target: "s" if target.endswith("@step") else declared.get(target) for target in targets}
    for metric in metrics:
        if metric.kind == "step":
            units.update({f"{metric.args[0]}:{name}": declared.get(metric.args[0])
                          for name in ("steady_state_error", "rms_error")})
        elif metric.kind != "pantilt":
            units[metric.columns[0]] = declared.get(metric.args[0])
    return {column: unit for column, unit in units.items() if unit}


def _check_targets(plan, variations, warm=False):
    """Every target names a component and, for `component.variable`, a parameter or input;
    from a checkpoint (`warm`), one FMI lets a master change after initialization."""
    from fmurig.master import changeable, settable

    by_name = {c.name: c for c in plan.components}
    for variation in variations:
        for target in variation.targets:
            component, _, variable = target.partition("@" if target.endswith("@step") else ".")
            what = f"--vary '{variation.text}'"
            if component not in by_name:
                raise InputError(f"{what}: unknown component '{component}'")
            if target.endswith("@step") and warm:
                raise InputError(f"{what}: a communication step cannot change from a checkpoint (it is part of "
                                 "the checkpointed plan)")
            if not target.endswith("@step"):
                (changeable if warm else settable)(by_name[component], variable,
                                                   what + (" from a checkpoint" if warm else ""))


def _warm_start(checkpoint, sha256, parameter_set, stop_time):
    """(parameter set, stop time) of a sweep from `checkpoint`, which must be of its archive."""
    header = checkpoint.header
    if header["archive_sha256"] != sha256:
        raise InputError(f"--from-checkpoint {checkpoint.path}: a checkpoint of {header['system']}, not of the "
                         "sweep's archive (SHA-256 differs)")
    if parameter_set is not None and parameter_set != header["parameter_set"]:
        raise InputError(f"--from-checkpoint {checkpoint.path}: it fixes the parameter set "
                         f"'{header['parameter_set']}', not '{parameter_set}'")
    stop_time = stop_time if stop_time is not None else header["stop_time"]
    if not stop_time > checkpoint.time:
        raise InputError(f"--stop-time {stop_time:g}: not after the checkpoint's time {checkpoint.time:g} s")
    return header["parameter_set"], stop_time


class Sweep:
    """A validated sweep: its definition, its runs and its output folder."""

    def __init__(self, system, parameter_set=None, variations=(), samples=1, seed=0, metrics=None,
                 stop_time=None, output=None, traces=False, from_checkpoint=None):
        from fmurig.master import RESULTS, build_plan, load_system, read_checkpoint, require, resolve_system

        for module in ("dask", "distributed", "pyarrow"):
            require(module, "sweeps")
        if not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
            raise InputError(f"--seed {seed}: a sweep seed is a whole number from 0 to 2**63 - 1")
        self.archive = resolve_system(system)
        if not self.archive.is_file():
            raise InputError(f"{system}: a sweep needs a packed .ssp archive (it travels to the workers)")
        data = self.archive.read_bytes()
        self.sha256 = hashlib.sha256(data).hexdigest()
        self.variations = [v if isinstance(v, Variation) else parse_variation(v) for v in variations]
        self.checkpoint = read_checkpoint(from_checkpoint) if from_checkpoint is not None else None
        if self.checkpoint is not None:
            parameter_set, stop_time = _warm_start(self.checkpoint, self.sha256, parameter_set, stop_time)
        with tempfile.TemporaryDirectory(prefix="fmurig_sweep_") as workdir:
            description = load_system(self.archive, workdir)
            metrics = list(metrics) if metrics else default_metrics(description)
            try:
                self.metrics = [MetricSpec(m) for m in metrics]
            except ValueError as exc:
                raise InputError(str(exc)) from None
            records = sorted({r for m in self.metrics for r in m.records})
            if self.checkpoint is not None:
                header = self.checkpoint.header
                base = build_plan(description, parameter_set, header["overrides"], header["algorithm"], stop_time,
                                  header["record"], header["step_sizes"])
            else:
                base = build_plan(description, parameter_set, stop_time=stop_time, record=records)
            _check_targets(base, self.variations, warm=self.checkpoint is not None)
            units = _units(base, [t for v in self.variations for t in v.targets], self.metrics)
            if self.checkpoint is not None:
                recorded = {f"{c.name}.{v.name}" for c in base.components for v in c.recorded}
                missing = [r for r in records if r not in recorded]
                if missing:
                    raise InputError(f"--from-checkpoint: the metrics need {', '.join(missing)}, which the "
                                     "checkpointed run does not record (give it --record)")
            seeded = [c.name for c in base.components if self.checkpoint is None
                      and "seed" in c.variables and c.variables["seed"].causality == "parameter"]
            self.runs = run_specs(self.variations, samples, seed, seeded)
            # the first and last run's values, before any worker starts; a value the
            # variable does not admit is that run's failure, not the sweep's
            for spec in self.runs[:1] + self.runs[-1:] if self.checkpoint is None else ():
                try:
                    build_plan(description, parameter_set, spec.overrides, stop_time=stop_time,
                               step_sizes=spec.step_sizes, record=records)
                except ValueRefused:
                    pass
            self.name = description.name
        self.definition = {"system": self.name, "archive": str(self.archive), "archive_sha256": self.sha256,
                           "parameter_set": parameter_set, "variations": [v.text for v in self.variations],
                           "samples": samples, "seed": seed, "metrics": [m.text for m in self.metrics],
                           "stop_time": stop_time, "traces": bool(traces), "runs": len(self.runs),
                           "units": units}
        if self.checkpoint is not None:
            self.definition["from_checkpoint"] = {
                "path": str(self.checkpoint.path), "time": self.checkpoint.time,
                "sha256": hashlib.sha256(self.checkpoint.path.read_bytes()).hexdigest()}
        self.traces = bool(traces)
        self.output = Path(output) if output else RESULTS / f"sweep_{self.name}"
        self.columns = (["run", "seed", "status", "message"]
                        + list(dict.fromkeys(t for v in self.variations for t in v.targets))
                        + [c for m in self.metrics for c in m.columns])

    # -- persistence --
    def _prepare_output(self):
        try:
            self.output.mkdir(parents=True, exist_ok=True)
            own_folder(self.output / "rows")
        except (FileExistsError, NotADirectoryError):
            raise InputError(f"--output {self.output}: exists and is not a folder") from None
        except OSError as exc:
            raise InputError(f"--output {self.output}: cannot write there ({exc.strerror})") from None
        lock = lock_folder(self.output, "another sweep is writing to this folder")
        try:
            self._check_definition()
        except BaseException:
            lock.close()
            raise
        return lock

    def _check_definition(self):
        stored = self.output / "sweep.json"
        if stored.exists():
            try:
                previous = read_json(stored)
            except (OSError, ValueError) as exc:
                raise InputError(f"{stored}: unreadable ({exc}); choose another --output") from None
            if previous != self.definition:
                raise InputError(f"{self.output} holds a different sweep (sweep.json); choose another --output")
        else:
            replace_atomically(stored, json.dumps(self.definition, indent=2) + "\n")

    def _row_path(self, index):
        return self.output / "rows" / f"run-{index:05d}.json"

    def finished(self):
        """The runs whose row is on disk; a row file cut short (the process was killed while
        writing it, before rows were written atomically) is removed: that run runs again."""
        done = set()
        for spec in self.runs:
            path = self._row_path(spec.index)
            if path.is_symlink() or path.exists():
                if self._row(path, spec.index) is None:
                    path.unlink()       # cut short, planted or of another shape: the run runs again
                    continue
                done.add(spec.index)
        return done

    def _row(self, path, index):
        """The row stored for run `index`, or None unless it is a row this sweep wrote:
        a mapping of this sweep's columns to numbers, texts or None, for that run."""
        try:
            row = read_json(path) if not path.is_symlink() else None
        except (OSError, ValueError):
            return None
        if not isinstance(row, dict) or row.get("run") != index or not set(row) <= set(self.columns):
            return None
        if not all(v is None or isinstance(v, (int, float, str)) for v in row.values()):
            return None
        return row

    def _save(self, row, recorded):
        if recorded:
            folder = own_folder(own_folder(self.output / "traces") / f"run-{row['run']:05d}")
            for component, data in recorded.items():
                write_new(folder / f"{plain_name(component, 'recorded table')}.parquet", data)
        replace_atomically(self._row_path(row["run"]), json.dumps(row, allow_nan=True))

    def write_table(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = [self._row(self._row_path(i), i) for i in sorted(self.finished())]
        columns = {}
        for name in self.columns:
            values = [row.get(name) for row in rows]
            if name in ("run", "seed"):
                columns[name] = pa.array(values, pa.uint32() if name == "seed" else pa.int64())
            elif name in ("status", "message"):
                columns[name] = pa.array(values, pa.string())
            else:
                columns[name] = pa.array([float("nan") if v is None else float(v) for v in values], pa.float64())
        path = self.output / "sweep.parquet"
        pq.write_table(pa.table(columns), path)
        return path

    # -- execution --
    def run(self, scheduler=None, workers=None, progress=None, log=print):
        """Run what is missing; returns the table's path.

        SIGINT, SIGTERM or SIGHUP stops the sweep: the run in progress is not a row (resume runs
        it), the table of the finished rows is written, and RunInterrupted is raised."""
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise InputError(f"--workers {workers!r}: must be a whole number, at least 1")
        lock = self._prepare_output()
        try:
            return self._run(scheduler, workers, progress, log)
        finally:
            lock.close()

    def _run(self, scheduler, workers, progress, log):
        done = self.finished()
        pending = [spec for spec in self.runs if spec.index not in done]
        if done:
            log(f"resuming {self.output}: {len(done)} of {len(self.runs)} runs already finished")
        counts = {"done": 0, "failed": 0, "remaining": len(pending)}
        if progress:
            progress(counts)   # before the first run: a bar from the start

        def record(row, recorded):
            self._save(row, recorded)
            counts["done"] += 1
            counts["failed"] += row["status"] != "completed"
            counts["remaining"] -= 1
            if progress:
                progress(counts)

        try:
            with DeferredSignals(force=False) as signals:
                if scheduler == SERIAL:
                    for spec in pending:
                        record(*execute_run(self.archive, self.sha256, self.definition, spec, self.traces,
                                            self.checkpoint.path if self.checkpoint else None))
                        if signals.signal is not None:
                            raise RunInterrupted(f"sweep interrupted by {signals.name}", signals.signal)
                elif pending:
                    self._run_on_dask(pending, scheduler, workers, record, log, signals)
        except RunInterrupted as exc:
            table = self.write_table()
            raise RunInterrupted(f"{exc}: {counts['done']} runs finished now, {counts['remaining']} left "
                                 f"(run the same sweep again to resume); table: {table}", exc.signal) from None
        return self.write_table()

    def _run_on_dask(self, pending, scheduler, workers, record, log, signals):
        with dask_client(scheduler, workers) as client:
            futures = []
            try:
                log(f"dask: {len(client.scheduler_info()['workers'])} workers at {client.scheduler.address}")
                archive = client.scatter(self.archive.read_bytes(), broadcast=True)
                checkpoint = (client.scatter(self.checkpoint.path.read_bytes(), broadcast=True)
                              if self.checkpoint else None)
                futures[:] = [client.submit(execute_run, archive, self.sha256, self.definition, spec, self.traces,
                                            checkpoint, key=f"fmurig-{self.sha256[:12]}-run-{spec.index}", pure=False)
                              for spec in pending]
                lost = 0
                for future in completed_futures(futures, signals, "sweep"):
                    try:
                        row, recorded = future.result()
                    except RunInterrupted as exc:   # the worker itself was signalled
                        raise RunInterrupted(f"sweep interrupted: {exc}", exc.signal) from None
                    except Exception:   # a worker lost or killed: not the run's outcome
                        lost += 1
                        continue
                    record(row, recorded)
                if lost:
                    log(f"{lost} runs were lost with their workers; run the same sweep again to retry them")
            finally:
                for future in futures:
                    future.cancel()


def completed_futures(futures, signals, what):
    """Each of `futures` as it completes; RunInterrupted('<what> interrupted by …') when a
    signal arrives (polled in short waits, so it is answered while the workers run)."""
    from dask.distributed import as_completed

    completed = as_completed(futures)
    while not completed.is_empty():
        if signals.signal is not None:
            raise RunInterrupted(f"{what} interrupted by {signals.name}", signals.signal)
        batch = completed.next_batch(block=False)
        if not batch:
            time.sleep(POLL_SECONDS)
        yield from batch


@contextmanager
def dask_client(scheduler=None, workers=None):
    """A Dask client: of the cluster at `scheduler`, or of a local cluster of `workers`
    processes (default: one per core) closed with it."""
    from dask.distributed import Client

    cluster = None
    if scheduler:
        _reachable(scheduler)
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    else:
        cluster = _local_cluster(workers or os.cpu_count() or 1)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _local_cluster(count):
    """A local cluster whose worker processes ignore SIGINT and SIGHUP: a Ctrl-C or a closed
    terminal reaches the whole process group, and the sweep (not each worker, with a
    traceback) answers it. An ignored signal stays ignored in the processes started meanwhile.
    Dask's own messages are kept to critical ones: a worker whose heartbeat meets the
    scheduler already closing logs an error with a traceback, and a lost worker is
    reported by the sweep itself."""
    import logging
    import signal
    import threading

    from dask.distributed import LocalCluster

    main = threading.current_thread() is threading.main_thread()
    ignored = (signal.SIGINT, signal.SIGHUP)
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in ignored} if main else {}
    try:
        return LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.CRITICAL)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def default_metrics(description):
    names = set(description.components)
    if "PanTilt" in names:
        return ["pantilt"]
    if {"Plant", "ref_roll"} <= names:
        return ["step:Plant.phi:ref_roll.y"]
    raise InputError(f"{description.name}: no default metrics for this system; give --metrics")
