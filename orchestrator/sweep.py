"""`fmurig sweep`: many runs of one system over varied parameters, on a Dask cluster.

A sweep is a system, a parameter set and variations `TARGETS=SPEC`. TARGETS is one or
more `component.variable` (a parameter or input start value) or `component@step` (the
component's communication step), comma-separated: they all take the same value. SPEC is

- a list: `[36, 64, 128]` or `36,64,128`;
- a range: `START:STOP:STEP` (STOP included) or `linspace(START, STOP, N)`;
- a distribution: `uniform(LOW, HIGH)` or `normal(MEAN, SD)`.

Lists and ranges span a grid (their cartesian product, in the order given); each grid
point is run `samples` times; run i = point·samples + sample. Run i's seed is derived from
the sweep seed and i alone (`numpy.random.SeedSequence([seed, i])`); it draws the
distribution values and the `seed` parameter of every noisy component (component k of the
system gets `SeedSequence([run seed, k])`), so a sweep is reproducible bit for bit.

Runs execute on a `dask.distributed` cluster: a local one sized to the machine (or
`workers`), an existing scheduler at `scheduler`, or in-process one after another
(`scheduler="serial"`). The archive travels to the workers with the tasks (scattered once);
workers need fmurig installed, not a shared filesystem. A run that fails is a row with its
message. Each finished row is saved to `<output>/rows/` as it arrives; the same sweep
pointed at the same output resumes and runs only what is missing. The table is
`<output>/sweep.parquet`: one row per run with `run`, `seed`, `status`, `message`, the
varied values and the metrics; `traces=True` also keeps every run's recorded tables under
`<output>/traces/run-NNNNN/`.
"""
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.errors import InputError, RunFailure, RunInterrupted, ValueRefused
from orchestrator.interrupts import DeferredSignals
from orchestrator.metrics import MetricSpec

SERIAL = "serial"
MAX_RUNS = 1_000_000
SCHEDULER_TIMEOUT = 30.0
POLL_SECONDS = 0.1
_NUMBER = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_CALL = re.compile(r"^\s*(uniform|normal|linspace)\s*\((.*)\)\s*$")
_RANGE = re.compile(rf"^{_NUMBER}:{_NUMBER}:{_NUMBER}$")
_TARGET = re.compile(r"^[A-Za-z_][\w.-]*(\.[A-Za-z_][\w\[\].]*|@step)$")


def _number(text):
    value = float(text)
    return int(value) if re.fullmatch(r"\s*[-+]?\d+\s*", text) else value


@dataclass(frozen=True)
class Variation:
    """TARGETS=SPEC: `values` for a list or range, else `distribution` and its parameters."""

    text: str
    targets: tuple
    values: tuple = ()
    distribution: str = None
    parameters: tuple = ()

    @property
    def is_grid(self):
        return self.distribution is None

    def draw(self, rng):
        a, b = self.parameters
        return float(rng.uniform(a, b) if self.distribution == "uniform" else rng.normal(a, b))


def parse_variation(text):
    targets_text, eq, spec = text.partition("=")
    targets = tuple(t.strip() for t in targets_text.split(",") if t.strip())
    if not eq or not targets or not spec.strip():
        raise InputError(f"--vary '{text}': expected TARGET[,TARGET...]=SPEC")
    for target in targets:
        if not _TARGET.match(target):
            raise InputError(f"--vary '{text}': '{target}' is not component.variable or component@step")
    spec = spec.strip()
    try:
        call = _CALL.match(spec)
        if call:
            name, args = call.group(1), [a for a in call.group(2).split(",")]
            numbers = [float(a) for a in args]
            if not all(map(math.isfinite, numbers)):
                raise ValueError(f"{name} needs finite numbers")
            if name == "linspace":
                if len(numbers) != 3:
                    raise ValueError("linspace needs START, STOP, N")
                start, stop, count = numbers
                if count < 1 or not float(count).is_integer():
                    raise ValueError("linspace needs a whole number of points")
                if count > MAX_RUNS:
                    raise ValueError(f"linspace with {count:.0f} points: a sweep has at most {MAX_RUNS} runs")
                return Variation(text, targets, tuple(float(v) for v in np.linspace(start, stop, int(count))))
            if len(numbers) != 2 or (name == "normal" and numbers[1] < 0) or (
                    name == "uniform" and numbers[1] < numbers[0]):
                raise ValueError(f"{name} needs two parameters" + (" with LOW <= HIGH" if name == "uniform"
                                                                    else " with SD >= 0"))
            return Variation(text, targets, distribution=name, parameters=tuple(numbers))
        step = _RANGE.match(spec)
        if step:
            start, stop, increment = (float(g) for g in step.groups())
            if not all(map(math.isfinite, (start, stop, increment))):
                raise ValueError("a range needs finite numbers")
            if increment <= 0 or stop < start:
                raise ValueError("a range needs STEP > 0 and STOP >= START")
            count = math.floor((stop - start) / increment + 1e-9) + 1
            if count > MAX_RUNS:
                raise ValueError(f"the range has {count} values: a sweep has at most {MAX_RUNS} runs")
            integral = all(re.fullmatch(r"[-+]?\d+", g.strip()) for g in step.groups())
            values = [start + k * increment for k in range(count)]
            return Variation(text, targets, tuple(int(round(v)) if integral else round(v, 12) for v in values))
        items = [item for item in spec.strip("[]").split(",") if item.strip()]
        if not items:
            raise ValueError("an empty list")
        values = tuple(_number(item) for item in items)
        if not all(map(math.isfinite, values)):
            raise ValueError("the values must be finite numbers")
        return Variation(text, targets, values)
    except ValueError as exc:
        raise InputError(f"--vary '{text}': {exc}") from None


@dataclass(frozen=True)
class RunSpec:
    index: int
    seed: int
    values: dict          # target → value
    overrides: tuple      # 'comp.var=value'
    step_sizes: tuple     # 'comp=seconds'


def run_seed(sweep_seed, index):
    return int(np.random.SeedSequence([sweep_seed, index]).generate_state(1)[0])


def _text(value):
    return repr(value) if isinstance(value, float) else str(value)


def run_specs(variations, samples, sweep_seed, seeded_components):
    """Every run of the sweep, in order. `seeded_components`: names of the components with
    a `seed` parameter, in system order."""
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise InputError(f"--samples {samples!r}: must be a whole number, at least 1")
    grid = [v for v in variations if v.is_grid]
    drawn = [v for v in variations if not v.is_grid]
    count = samples * math.prod(len(v.values) for v in grid)
    if count > MAX_RUNS:
        raise InputError(f"the sweep would have {count} runs (at most {MAX_RUNS})")
    specs = []
    for point_index, point in enumerate(itertools.product(*[v.values for v in grid])):
        for sample in range(samples):
            index = point_index * samples + sample
            seed = run_seed(sweep_seed, index)
            rng = np.random.Generator(np.random.PCG64(seed))
            values = {}
            for variation, value in zip(grid, point):
                values.update({t: value for t in variation.targets})
            for variation in drawn:
                value = variation.draw(rng)
                values.update({t: value for t in variation.targets})
            overrides = [f"{t}={_text(v)}" for t, v in values.items() if "@" not in t]
            steps = [f"{t.split('@')[0]}={_text(v)}" for t, v in values.items() if "@" in t]
            explicit = {t.split(".")[0] for t in values if t.endswith(".seed")}
            for k, component in enumerate(seeded_components):
                if component not in explicit:
                    component_seed = int(np.random.SeedSequence([seed, k]).generate_state(1)[0] >> 1)
                    overrides.append(f"{component}.seed={component_seed}")
            specs.append(RunSpec(index, seed, values, tuple(overrides), tuple(steps)))
    return specs


# -- one run, on a worker -------------------------------------------------------------
def _archive_on_worker(archive, sha256):
    """The archive as a local file: `archive` is its bytes (scattered) or a path."""
    if isinstance(archive, (str, Path)):
        return Path(archive)
    cached = Path(tempfile.gettempdir()) / f"fmurig-sweep-{sha256}.ssp"
    if not cached.exists():
        partial = cached.with_suffix(f".{os.getpid()}.part")
        partial.write_bytes(archive)
        os.replace(partial, cached)
    return cached


def execute_run(archive, sha256, definition, spec, traces=False):
    """Run one sweep member; returns (row, traces {component: parquet bytes} or None)."""
    import orchestrator

    metrics = [MetricSpec(m) for m in definition["metrics"]]
    row = {"run": spec.index, "seed": spec.seed, "status": "completed", "message": None}
    row.update({target: float(value) for target, value in spec.values.items()})
    for metric in metrics:
        row.update({column: float("nan") for column in metric.columns})
    recorded = None
    workdir = Path(tempfile.mkdtemp(prefix="fmurig_sweep_run_"))
    try:
        path = _archive_on_worker(archive, sha256)
        records = sorted({r for m in metrics for r in m.records})
        try:
            result = orchestrator.run(path, parameter_set=definition["parameter_set"],
                                      stop_time=definition["stop_time"], overrides=spec.overrides,
                                      step_sizes=spec.step_sizes, record=records,
                                      output=workdir / "run", format="parquet")
        except RunInterrupted:
            raise   # not an outcome of the run: the sweep stops and resume runs it again
        except (InputError, RunFailure) as exc:
            row.update(status="failed", message=str(exc))
        else:
            for metric in metrics:
                try:
                    row.update(metric.evaluate(result))
                except (KeyError, ValueError) as exc:
                    row.update(status="failed", message=f"metric '{metric.text}': {exc}")
        if traces:
            recorded = {p.stem: p.read_bytes() for p in sorted((workdir / "run").glob("*.parquet"))}
    except RunInterrupted:
        raise
    except Exception as exc:            # isolate the sweep from anything a run raises
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return row, recorded


# -- the sweep ------------------------------------------------------------------------
def _check_targets(plan, variations):
    """Every target names a component and, for `component.variable`, a parameter or input."""
    from orchestrator.plan import settable

    by_name = {c.name: c for c in plan.components}
    for variation in variations:
        for target in variation.targets:
            component, _, variable = target.partition("@" if target.endswith("@step") else ".")
            if component not in by_name:
                raise InputError(f"--vary '{variation.text}': unknown component '{component}'")
            if not target.endswith("@step"):
                settable(by_name[component], variable, f"--vary '{variation.text}'")


class Sweep:
    """A validated sweep: its definition, its runs and its output folder."""

    def __init__(self, system, parameter_set=None, variations=(), samples=1, seed=0, metrics=None,
                 stop_time=None, output=None, traces=False):
        from orchestrator import ssp
        from orchestrator.api import ROOT, resolve_system
        from orchestrator.plan import build_plan

        self.archive = resolve_system(system)
        if not self.archive.is_file():
            raise InputError(f"{system}: a sweep needs a packed .ssp archive (it travels to the workers)")
        data = self.archive.read_bytes()
        self.sha256 = hashlib.sha256(data).hexdigest()
        self.variations = [v if isinstance(v, Variation) else parse_variation(v) for v in variations]
        with tempfile.TemporaryDirectory(prefix="fmurig_sweep_") as workdir:
            description = ssp.load(self.archive, workdir)
            metrics = list(metrics) if metrics else default_metrics(description)
            try:
                self.metrics = [MetricSpec(m) for m in metrics]
            except ValueError as exc:
                raise InputError(str(exc)) from None
            records = sorted({r for m in self.metrics for r in m.records})
            base = build_plan(description, parameter_set, stop_time=stop_time, record=records)
            _check_targets(base, self.variations)
            seeded = [c.name for c in base.components
                      if "seed" in c.variables and c.variables["seed"].causality == "parameter"]
            self.runs = run_specs(self.variations, samples, seed, seeded)
            # the first and last run's values, before any worker starts; a value the
            # variable does not admit is that run's failure, not the sweep's
            for spec in self.runs[:1] + self.runs[-1:]:
                try:
                    build_plan(description, parameter_set, spec.overrides, stop_time=stop_time,
                               step_sizes=spec.step_sizes, record=records)
                except ValueRefused:
                    pass
            self.name = description.name
        self.definition = {"system": self.name, "archive": str(self.archive), "archive_sha256": self.sha256,
                           "parameter_set": parameter_set, "variations": [v.text for v in self.variations],
                           "samples": samples, "seed": seed, "metrics": [m.text for m in self.metrics],
                           "stop_time": stop_time, "traces": bool(traces), "runs": len(self.runs)}
        self.traces = bool(traces)
        self.output = Path(output) if output else ROOT / "results" / f"sweep_{self.name}"
        self.columns = (["run", "seed", "status", "message"]
                        + list(dict.fromkeys(t for v in self.variations for t in v.targets))
                        + [c for m in self.metrics for c in m.columns])

    # -- persistence --
    def _prepare_output(self):
        try:
            self.output.mkdir(parents=True, exist_ok=True)
            (self.output / "rows").mkdir(exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise InputError(f"--output {self.output}: exists and is not a folder") from None
        except OSError as exc:
            raise InputError(f"--output {self.output}: cannot write there ({exc.strerror})") from None
        stored = self.output / "sweep.json"
        if stored.exists():
            try:
                previous = json.loads(stored.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(f"{stored}: unreadable ({exc}); choose another --output") from None
            if previous != self.definition:
                raise InputError(f"{self.output} holds a different sweep (sweep.json); choose another --output")
        else:
            stored.write_text(json.dumps(self.definition, indent=2) + "\n")

    def _row_path(self, index):
        return self.output / "rows" / f"run-{index:05d}.json"

    def finished(self):
        return {spec.index for spec in self.runs if self._row_path(spec.index).exists()}

    def _save(self, row, recorded):
        if recorded:
            folder = self.output / "traces" / f"run-{row['run']:05d}"
            folder.mkdir(parents=True, exist_ok=True)
            for component, data in recorded.items():
                (folder / f"{component}.parquet").write_bytes(data)
        path = self._row_path(row["run"])
        partial = path.with_suffix(".part")
        partial.write_text(json.dumps(row, allow_nan=True))
        os.replace(partial, path)

    def write_table(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = [json.loads(self._row_path(i).read_text()) for i in sorted(self.finished())]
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

        SIGINT or SIGTERM stops the sweep: the run in progress is not a row (resume runs
        it), the table of the finished rows is written, and RunInterrupted is raised."""
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise InputError(f"--workers {workers!r}: must be a whole number, at least 1")
        self._prepare_output()
        done = self.finished()
        pending = [spec for spec in self.runs if spec.index not in done]
        if done:
            log(f"resuming {self.output}: {len(done)} of {len(self.runs)} runs already finished")
        counts = {"done": 0, "failed": 0, "remaining": len(pending)}

        def record(row, recorded):
            self._save(row, recorded)
            counts["done"] += 1
            counts["failed"] += row["status"] != "completed"
            counts["remaining"] -= 1
            if progress:
                progress(counts)

        try:
            with DeferredSignals() as signals:
                if scheduler == SERIAL:
                    for spec in pending:
                        record(*execute_run(self.archive, self.sha256, self.definition, spec, self.traces))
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
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler:
            try:
                client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        else:
            count = workers or os.cpu_count() or 1
            cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        try:
            log(f"dask: {len(client.scheduler_info()['workers'])} workers at {client.scheduler.address}")
            archive = client.scatter(self.archive.read_bytes(), broadcast=True)
            futures = [client.submit(execute_run, archive, self.sha256, self.definition, spec, self.traces,
                                     key=f"fmurig-{self.sha256[:12]}-run-{spec.index}", pure=False)
                       for spec in pending]
            lost = 0
            completed = as_completed(futures)
            while not completed.is_empty():
                if signals.signal is not None:
                    raise RunInterrupted(f"sweep interrupted by {signals.name}", signals.signal)
                batch = completed.next_batch(block=False)
                if not batch:
                    time.sleep(POLL_SECONDS)   # short waits: a signal is answered while workers run
                for future in batch:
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
            for future in futures if "futures" in locals() else ():
                future.cancel()
            client.close()
            if cluster is not None:
                cluster.close()


def default_metrics(description):
    names = set(description.components)
    if "PanTilt" in names:
        return ["pantilt"]
    if {"Plant", "ref_roll"} <= names:
        return ["step:Plant.phi:ref_roll.y"]
    raise InputError(f"{description.name}: no default metrics for this system; give --metrics")


def load_study(path):
    """A study file (TOML): system, parameter_set, vary {TARGETS: SPEC}, samples, seed,
    metrics, stop_time."""
    import tomllib

    try:
        study = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:   # TOMLDecodeError and UnicodeDecodeError are ValueErrors
        raise InputError(f"study {path}: {exc}") from None
    known = {"system": str, "parameter_set": str, "vary": dict, "samples": int, "seed": int,
             "metrics": list, "stop_time": (int, float), "description": str}
    unknown = set(study) - set(known)
    if unknown or "system" not in study:
        raise InputError(f"study {path}: needs 'system'" + (f"; unknown keys {', '.join(sorted(unknown))}"
                                                             if unknown else ""))
    for key, value in study.items():
        if not isinstance(value, known[key]) or isinstance(value, bool):
            raise InputError(f"study {path}: '{key}' must be {_kind(known[key])}, not {value!r}")
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in study.get("vary", {}).items()):
        raise InputError(f"study {path}: every 'vary' entry must be \"TARGETS\" = \"SPEC\" (strings)")
    if not all(isinstance(m, str) for m in study.get("metrics", [])):
        raise InputError(f"study {path}: 'metrics' must be a list of strings")
    study["vary"] = [f"{targets}={spec}" for targets, spec in study.get("vary", {}).items()]
    return study


def _kind(types):
    names = {str: "a string", dict: "a table", int: "an integer", list: "a list", float: "a number"}
    return " or ".join(names[t] for t in (types if isinstance(types, tuple) else (types,)))
