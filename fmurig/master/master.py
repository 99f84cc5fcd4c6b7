"""The multi-rate co-simulation master (docs/master_timing.md).

Time is integer ticks of the base step h; component i steps every m_i ticks.

- **Jacobi stepping** (libcosim's fixed-step algorithm): at tick k every due component
  takes its inputs from the currently visible outputs and steps over [t_k, t_k + m_i·h];
  the outputs it reads right after the step become visible at tick k + m_i.
- **Direct feedthrough** (default): before stepping, due components with outputs that
  depend directly on inputs are visited in dependency order — set inputs, read
  outputs — and those outputs are visible at tick k already.

The master runs any FMI 2.0 co-simulation FMU through FMI and imports no model code:
the master loads and instantiates the FMUs (`fmurig.master.fmi`); initialization, the ticks, termination and the
system's snapshots run in the master's C core (`fmurig.master.stepping`, the same core a
system exported as one FMU runs), which calls the FMUs' own FMI functions.
"""
import atexit
import hashlib
import shutil
import tempfile
import threading
import time
from pathlib import Path


from fmurig.master.archive import extract_zip
from fmurig.master.errors import CheckpointRefused, FmiCallError, RunFailure, RunInterrupted
from fmurig.master.fmi import FmuInstance
from fmurig.master.interrupts import remove_on_forced_stop
from fmurig.master.recording import BLOCK_ROWS
from fmurig.master.stepping import SteppingLoop, call_failure

_UNPACKED = {}
_RUN_FOLDERS = ("binaries/", "resources/")


def unpacked_fmu(path, what):
    """The folder holding the FMU at `path`, unpacked once per process and content.

    Each unpacked copy of a pythonfmu FMU is a separate copy of its native library in
    the process; reusing one copy per FMU keeps repeated runs (sweeps, tests) from
    piling up libraries, and saves the extraction. What an instance uses is unpacked:
    the model description, the binaries and the resources (not documentation, sources
    or the layered standards' `extra/`, which only tools read).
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
        _UNPACKED[digest] = extract_zip(path, folder, what, folders=_RUN_FOLDERS)
    return _UNPACKED[digest]


class Master:
    """Runs a validated `Plan`, writing to a `Recorder`.

    Python instantiates the components; the core initializes them and runs the ticks, in
    chunks of at most `CHUNK` ticks and 0.1 s of wall time,
    after each of which the recorded rows go to the recorder, which flushes them at
    least every 2 s, and the progress callback is called. `signals` (an
    `interrupts.DeferredSignals`) is checked between phases and chunks: a signal stops
    the run at the next tick boundary with `RunInterrupted`. `stop_now` writes what was
    recorded from another thread while a step may still be running (a forced stop).

    `checkpoints`: ticks before which `on_checkpoint(tick, snapshot)` is called with the
    whole system's state (the rows up to the tick before are with the recorder);
    `resume`: a `Checkpoint` of this plan to continue from, restored after initialization,
    then `changes` [(component plan, variable, value)] set.
    """

    CHUNK = BLOCK_ROWS

    def __init__(self, plan, recorder, progress=None, signals=None, checkpoints=(), on_checkpoint=None,
                 resume=None, changes=()):
        self.plan = plan
        self.checkpoints = sorted(checkpoints)
        self.on_checkpoint = on_checkpoint
        self.resume = resume
        self.changes = changes
        self.recorder = recorder
        self.progress = progress
        self.signals = signals
        self.instances = []
        self.loop = None
        self.time = plan.start_time
        self.ticks_done = -1   # the last tick run (none yet)
        self.component_seconds = {}
        self.warnings = []     # "component: message" of the fmi2Warning answers, if any
        self.recording = threading.Lock()   # held while rows move to the recorder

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
        self.loop = SteppingLoop(plan.components, self.instances, plan.passes, plan.algorithm,
                                 plan.start_time, plan.base_step, self.CHUNK)

    def _initialize(self):
        self.loop.initialize(self.plan.start_time, self.plan.stop_time)
        if self.resume is not None:
            try:
                self.loop.restore(self.resume.snapshot)
            except RunFailure as exc:
                raise CheckpointRefused(f"--resume {self.resume.path}: the checkpoint does not restore: {exc}") from None
            for component, variable, value in self.changes:
                instance = self.instances[component.index]
                try:
                    instance.set(variable.type, [variable.vr], [value])
                except FmiCallError as exc:
                    raise call_failure(component.name, f"setting '{variable.name}' at resume", self.time, exc,
                                       instance.last_error()) from None
            self.ticks_done = self.loop.tick - 1
            self.time = self.loop.time_at(self.ticks_done)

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

    def _step(self, last=None):
        """Run the ticks up to `last` (default: the stop), recording as they go."""
        total, loop = self.plan.total_ticks if last is None else last, self.loop
        checkpoints = [tick for tick in self.checkpoints if tick > loop.tick]
        while loop.tick <= total:
            if checkpoints and loop.tick == checkpoints[0]:
                self.on_checkpoint(checkpoints.pop(0), loop.snapshot())
            until = min(loop.tick + self.CHUNK - 1, total, *(tick - 1 for tick in checkpoints[:1]))
            try:
                loop.run(until)
            finally:
                # the rows up to the last whole tick
                self.ticks_done = loop.tick - 1
                self.time = loop.time_at(max(self.ticks_done, 0))
                self._collect()
            self._check_signals()
            if self.progress is not None:
                self.progress(self.ticks_done, self.plan.total_ticks)

    def run(self):
        """Run to the stop time; raises RunFailure (results so far stay recorded) or
        RunInterrupted (every table complete up to `ticks_done`)."""
        with self:
            self._step()

    # -- a system stepped on request (the frequency-response study) -------------
    def __enter__(self):
        """Instantiate and initialize (the time then is the start, or the resumed one)."""
        self.started = time.perf_counter()
        try:
            self._instantiate()
            self._check_signals()
            self._initialize()
            self._check_signals()
        except BaseException as exc:
            self.__exit__(type(exc), exc, None)
            raise
        return self

    def advance(self, tick):
        """Run the ticks up to `tick` (inclusive), recording; RunFailure, RunInterrupted."""
        self._step(tick)

    def snapshot(self):
        """The whole system's state before the next tick (bytes)."""
        return self.loop.snapshot()

    def drive(self, index, times, values):
        """Replace driven input `index`'s table (plan.drives[index]), held between its times."""
        drive = self.plan.drives[index]
        self.loop.set_signal(index, times, values + drive.offset, linear=False, added=drive.on_connection)

    def restore(self, snapshot):
        """Back to a `snapshot` of this run; the recorded rows are kept."""
        self.loop.restore(snapshot)
        self.ticks_done = self.loop.tick - 1
        self.time = self.loop.time_at(max(self.ticks_done, 0))

    def __exit__(self, kind, exc, traceback):
        """Terminate and free the components (the rows so far stay with the recorder)."""
        if isinstance(exc, RunFailure) and not isinstance(exc, RunInterrupted):
            self.ticks_done = max(self.loop.tick - 1, 0) if self.loop is not None else 0
        self.wall_time = time.perf_counter() - self.started
        if self.loop is not None:
            self.component_seconds = {c.name: self.loop.seconds(c.index) for c in self.plan.components}
            warned = self.loop.warned()
            self.loop.terminate()
            with self.recording:
                self.loop.close()
        self.warnings = [f"{c.name}: {m}" for c, i in zip(self.plan.components, self.instances)
                         for m in i.warnings()]
        if self.loop is not None and warned and not self.warnings:
            self.warnings = ["a component answered fmi2Warning (without a message)"]
        for instance in self.instances:
            if self.loop is not None:
                instance.free()
            else:
                instance.close()
        return False
