"""The multi-rate co-simulation master (docs/master_timing.md).

Time is integer ticks of the base step h; component i steps every m_i ticks.

- **Jacobi stepping** (libcosim's fixed-step algorithm): at tick k every due component
  takes its inputs from the currently visible outputs and steps over [t_k, t_k + m_i·h];
  the outputs it reads right after the step become visible at tick k + m_i.
- **Direct feedthrough** (default): before stepping, due components with outputs that
  depend directly on inputs are visited in dependency order — set inputs, read
  outputs — and those outputs are visible at tick k already.

The master runs any FMI 2.0 co-simulation FMU through FMI and imports no model code:
fmpy loads, instantiates and initializes the FMUs, and the ticks run in the C loop of
`orchestrator.stepping`, which calls the FMUs' own fmi2Set*/fmi2DoStep/fmi2Get*.
"""
import atexit
import hashlib
import shutil
import tempfile
import threading
import time
from pathlib import Path

from fmpy.fmi1 import FMICallException

from orchestrator.archive import extract_zip
from orchestrator.errors import RunFailure, RunInterrupted
from orchestrator.fmi import FmuInstance
from orchestrator.interrupts import remove_on_forced_stop
from orchestrator.plan import FEEDTHROUGH
from orchestrator.recording import BLOCK_ROWS
from orchestrator.stepping import SteppingLoop, call_failure

_UNPACKED = {}


def unpacked_fmu(path, what):
    """The folder holding the FMU at `path`, unpacked once per process and content.

    Each unpacked copy of a pythonfmu FMU is a separate copy of its native library in
    the process; reusing one copy per FMU keeps repeated runs (sweeps, tests) from
    piling up libraries, and saves the extraction.
    """
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    if digest not in _UNPACKED:
        if not _UNPACKED:
            root = Path(tempfile.mkdtemp(prefix="fmurig_fmus_"))
            atexit.register(shutil.rmtree, root, True)
            remove_on_forced_stop(root)
            _UNPACKED["root"] = root
        folder = _UNPACKED["root"] / digest[:16]
        folder.mkdir()
        _UNPACKED[digest] = extract_zip(path, folder, what)
    return _UNPACKED[digest]


class Master:
    """Runs a validated `Plan`, writing to a `Recorder`.

    Python instantiates and initializes the components; the ticks run in the C loop of
    `orchestrator.stepping`, in chunks of at most `CHUNK` ticks and 0.1 s of wall time,
    after each of which the recorded rows go to the recorder, which flushes them at
    least every 2 s, and the progress callback is called. `signals` (an
    `interrupts.DeferredSignals`) is checked between phases and chunks: a signal stops
    the run at the next tick boundary with `RunInterrupted`. `stop_now` writes what was
    recorded from another thread while a step may still be running (a forced stop).
    """

    CHUNK = BLOCK_ROWS

    def __init__(self, plan, recorder, progress=None, signals=None):
        self.plan = plan
        self.recorder = recorder
        self.progress = progress
        self.signals = signals
        self.instances = []
        self.loop = None
        self.time = plan.start_time
        self.ticks_done = -1   # the last tick run (none yet)
        self.component_seconds = {}
        self.recording = threading.Lock()   # held while rows move to the recorder

    def _call(self, index, what, function, *args):
        try:
            return function(*args)
        except FMICallException as exc:
            raise call_failure(self.plan.components[index].name, what, self.time, exc,
                               self.instances[index].last_error()) from None

    # -- phases -----------------------------------------------------------------
    def _instantiate(self):
        for component in self.plan.components:
            folder = unpacked_fmu(component.fmu, f"component '{component.name}' ({component.fmu.name})")
            try:
                instance = FmuInstance(component.model, folder, component.name)
            except Exception as exc:
                raise RunFailure(f"component '{component.name}': instantiation failed ({exc})") from None
            self.instances.append(instance)
        plan = self.plan
        passes = plan.passes if plan.algorithm == FEEDTHROUGH else []
        self.loop = SteppingLoop(plan.components, self.instances, passes, plan.total_ticks,
                                 plan.start_time, plan.base_step, self.CHUNK)

    def _initialize(self):
        start, stop, loop = self.plan.start_time, self.plan.stop_time, self.loop
        components = self.plan.components
        for index, component in enumerate(components):
            instance = self.instances[index]
            self._call(index, "setupExperiment", instance.fmu.setupExperiment, None, start, stop)
            self._call(index, "enterInitializationMode", instance.fmu.enterInitializationMode)
            by_type = {}
            for name, value in component.start_values.items():
                variable = component.variables[name]
                group = by_type.setdefault(variable.type, ([], []))
                group[0].append(variable.vr)
                group[1].append(value)
            for typ, (vrs, values) in by_type.items():
                self._call(index, f"set{typ} (parameters)", instance.set, typ, vrs, values)
        for component in components:
            if not component.feedthrough:
                loop.read_outputs(component.index)
        order = self.plan.passes or [c.index for c in components if c.feedthrough] * len(components)
        for index in order:
            loop.write_inputs(index)
            loop.read_outputs(index)
        for index, instance in enumerate(self.instances):
            loop.write_inputs(index)
            self._call(index, "exitInitializationMode", instance.fmu.exitInitializationMode)
        for component in components:
            loop.read_outputs(component.index)

    def _collect(self):
        with self.recording:
            for index in range(len(self.plan.components)):
                rows = self.loop.collect_rows(index)
                if len(rows):
                    self.recorder.write_rows(index, rows)
            self.recorder.flush_if_due()

    def stop_now(self):
        """From another thread, holding `recording` (never released: the process ends):
        write the rows of every tick the loop has wholly recorded, even while the main
        thread is inside an FMU's step; `ticks_done` is that tick."""
        if self.loop is None or self.loop.closed:
            return
        tick, rows = self.loop.recorded_rows()
        for index, table in enumerate(rows):
            if len(table):
                self.recorder.write_rows(index, table)
        self.ticks_done = tick
        self.time = self.loop.time_at(max(tick, 0))

    def _check_signals(self):
        if self.signals is not None and self.signals.signal is not None:
            done = self.loop is not None and self.loop.tick > 0
            where = f"after t={self.time:.9g} s" if done else "before the first step"
            raise RunInterrupted(f"interrupted by {self.signals.name} {where}", self.signals.signal)

    def _step(self):
        total, loop = self.plan.total_ticks, self.loop
        while loop.tick <= total:
            until = min(loop.tick + self.CHUNK - 1, total)
            try:
                loop.run(until)
            finally:
                # the rows up to the last whole tick
                self.ticks_done = loop.tick - 1
                self.time = loop.time_at(max(self.ticks_done, 0))
                self._collect()
            self._check_signals()
            if self.progress is not None:
                self.progress(self.ticks_done, total)

    def run(self):
        """Run to the stop time; raises RunFailure (results so far stay recorded) or
        RunInterrupted (every table complete up to `ticks_done`)."""
        started = time.perf_counter()
        try:
            self._instantiate()
            self._check_signals()
            self._initialize()
            self._check_signals()
            self._step()
        except RunInterrupted:
            raise
        except RunFailure:
            self.ticks_done = max(self.loop.tick - 1, 0) if self.loop is not None else 0
            raise
        finally:
            self.wall_time = time.perf_counter() - started
            if self.loop is not None:
                self.component_seconds = {c.name: self.loop.seconds(c.index) for c in self.plan.components}
                with self.recording:
                    self.loop.close()
            for instance in self.instances:
                instance.close()
