"""The multi-rate co-simulation master of SPEC §11.

Time is integer ticks of the base step h; component i steps every m_i ticks.

- **Jacobi stepping** (libcosim's fixed-step algorithm): at tick k every due component
  takes its inputs from the currently visible outputs and steps over [t_k, t_k + m_i·h];
  the outputs it reads right after the step become visible at tick k + m_i.
- **Direct feedthrough** (default): before stepping, due components with outputs that
  depend directly on inputs are visited in dependency order — set inputs, read
  outputs — and those outputs are visible at tick k already.

The master runs any FMI 2.0 co-simulation FMU through fmpy and imports no model code.
"""
import atexit
import hashlib
import math
import shutil
import tempfile
import time
from pathlib import Path

from fmpy.fmi1 import FMICallException

from orchestrator.archive import extract_zip
from orchestrator.errors import RunFailure
from orchestrator.fmi import CallFailed, FmuInstance
from orchestrator.plan import FEEDTHROUGH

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
            _UNPACKED["root"] = root
        folder = _UNPACKED["root"] / digest[:16]
        folder.mkdir()
        _UNPACKED[digest] = extract_zip(path, folder, what)
    return _UNPACKED[digest]


class _Slot:
    """A component at run time: its instance, visible outputs and input wiring, with the
    FMI calls of the loop prepared once (value-reference arrays, buffers)."""

    def __init__(self, plan, instance):
        self.plan = plan
        self.instance = instance
        self.m = plan.step_multiple
        self.visible = [None] * len(plan.outputs)
        self.pending = None
        groups = {}
        for position, variable in enumerate(plan.outputs):
            group = groups.setdefault(variable.type, ([], []))
            group[0].append(variable.vr)
            group[1].append(position)
        self.readers = [(instance.reader(typ, vrs), positions) for typ, (vrs, positions) in groups.items()]
        self.read_all = self.readers[0][0] if list(groups) == ["Real"] else None
        self.real_outputs = [(p, v.name) for p, v in enumerate(plan.outputs) if v.type == "Real"]
        self.input_groups = {}
        for variable, source, position in plan.inputs:
            group = self.input_groups.setdefault(variable.type, ([], []))
            group[0].append(variable.vr)
            group[1].append((source.index, position))
        self.writers = []
        self.step = instance.stepper()
        outputs = set(id(v) for v in plan.outputs)
        self.extra = [(i, v) for i, v in enumerate(plan.recorded) if id(v) not in outputs]
        self.record_positions = [plan.outputs.index(v) if id(v) in outputs else None
                                 for v in plan.recorded]
        self.records_outputs = not self.extra and self.record_positions == list(range(len(plan.outputs)))

    def wire(self, slots):
        """Bind the input groups to the source slots (once all slots exist)."""
        self.writers = [(self.instance.writer(typ, vrs), [(slots[s], p) for s, p in sources])
                        for typ, (vrs, sources) in self.input_groups.items()]


class Master:
    """Runs a validated `Plan`, writing to a `Recorder`."""

    def __init__(self, plan, recorder, progress=None):
        self.plan = plan
        self.recorder = recorder
        self.progress = progress
        self.slots = []
        self.time = plan.start_time
        self.ticks_done = 0

    # -- FMI calls with failures named ------------------------------------------
    def _call(self, slot, what, function, *args):
        try:
            return function(*args)
        except FMICallException as exc:
            detail = slot.instance.last_error()
            raise RunFailure(f"component '{slot.plan.name}': {what} failed at t={self.time:.9g} s "
                             f"({exc})" + (f": {detail}" if detail else "")) from None

    def _read_outputs(self, slot):
        if slot.read_all is not None:
            values = slot.read_all()
        else:
            values = [None] * len(slot.visible)
            for read, positions in slot.readers:
                for position, value in zip(positions, read()):
                    values[position] = value
        reals = values if slot.read_all is not None else [values[p] for p, _ in slot.real_outputs]
        if not all(map(math.isfinite, reals)):
            position, name = next((p, n) for p, n in slot.real_outputs if not math.isfinite(values[p]))
            raise RunFailure(f"component '{slot.plan.name}': output '{name}' is "
                             f"{values[position]} at t={self.time:.9g} s")
        return values

    def _set_inputs(self, slot):
        for write, sources in slot.writers:
            write([source.visible[p] for source, p in sources])

    # -- phases -----------------------------------------------------------------
    def _instantiate(self):
        for component in self.plan.components:
            folder = unpacked_fmu(component.fmu, f"component '{component.name}' ({component.fmu.name})")
            try:
                instance = FmuInstance(component.model, folder, component.name)
            except Exception as exc:
                raise RunFailure(f"component '{component.name}': instantiation failed ({exc})") from None
            self.slots.append(_Slot(component, instance))
        for slot in self.slots:
            slot.wire(self.slots)

    def _initialize(self):
        start, stop = self.plan.start_time, self.plan.stop_time
        for slot in self.slots:
            fmu = slot.instance.fmu
            self._call(slot, "setupExperiment", fmu.setupExperiment, None, start, stop)
            self._call(slot, "enterInitializationMode", fmu.enterInitializationMode)
            by_type = {}
            for name, value in slot.plan.start_values.items():
                variable = slot.plan.variables[name]
                group = by_type.setdefault(variable.type, ([], []))
                group[0].append(variable.vr)
                group[1].append(value)
            for typ, (vrs, values) in by_type.items():
                self._call(slot, f"set{typ} (parameters)", slot.instance.set, typ, vrs, values)
        for slot in self.slots:
            if not slot.plan.feedthrough:
                slot.visible = self._read_outputs(slot)
        order = self.plan.passes or [s.plan.index for s in self.slots if s.plan.feedthrough] * len(self.slots)
        for index in order:
            slot = self.slots[index]
            self._set_inputs(slot)
            slot.visible = self._read_outputs(slot)
        for slot in self.slots:
            self._set_inputs(slot)
            self._call(slot, "exitInitializationMode", slot.instance.fmu.exitInitializationMode)
        for slot in self.slots:
            slot.visible = self._read_outputs(slot)

    def _record(self, slot, time_now):
        if slot.records_outputs:
            self.recorder.write(slot.plan.index, time_now, slot.visible)
            return
        values = [slot.visible[p] if p is not None else None for p in slot.record_positions]
        for position, variable in slot.extra:
            values[position] = self._call(slot, f"get{variable.type}", slot.instance.get,
                                          variable.type, [variable.vr])[0]
        self.recorder.write(slot.plan.index, time_now, values)

    def _schedule(self):
        """Per tick phase (k mod the least common multiple of the steps): the due slots, the
        due feedthrough slots in pass order, and the due slots whose post-step outputs are
        needed. A feedthrough slot's inputs were set and its outputs are recomputed by the
        pass of every tick it is due at, so in feedthrough mode it is neither set again
        before its step nor read after it."""
        period = 1
        for slot in self.slots:
            period = period * slot.m // math.gcd(period, slot.m)
        if period > 100000:
            return None
        passes = self.plan.passes if self.plan.algorithm == FEEDTHROUGH else []
        in_passes = set(passes)
        schedule = []
        for phase in range(period):
            due = [slot for slot in self.slots if phase % slot.m == 0]
            schedule.append((due, [self.slots[i] for i in passes if phase % self.slots[i].m == 0],
                             [slot for slot in due if slot.plan.index not in in_passes]))
        return schedule

    def _tick(self, k, last):
        if self._waiting:
            still = []
            for slot in self._waiting:
                if slot.pending[0] == k:
                    slot.visible = slot.pending[1]
                    slot.pending = None
                else:
                    still.append(slot)
            self._waiting = still
        if self._phases is not None:
            due, passing, fresh = self._phases[k % len(self._phases)]
        else:
            due = [slot for slot in self.slots if k % slot.m == 0]
            passing = [self.slots[i] for i in self.plan.passes if k % self.slots[i].m == 0] \
                if self.plan.algorithm == FEEDTHROUGH else []
            fresh = [slot for slot in due if slot not in passing]
        for slot in passing:
            self._set_inputs(slot)
            slot.visible = self._read_outputs(slot)
        for slot in due:
            self._record(slot, self.time)
        if last:
            return
        total, h = self.total_ticks, self.plan.base_step
        for slot in fresh:
            if k + slot.m <= total:
                self._set_inputs(slot)
        for slot in due:
            if k + slot.m <= total:
                slot.step(self.time, slot.m * h)
        for slot in fresh:
            if k + slot.m <= total:
                slot.pending = (k + slot.m, self._read_outputs(slot))
                self._waiting.append(slot)

    def run(self):
        """Run to the stop time; raises RunFailure (results so far stay recorded)."""
        plan = self.plan
        self.total_ticks = plan.total_ticks
        started = time.perf_counter()
        try:
            self._instantiate()
            self._initialize()
            self._phases, self._waiting = self._schedule(), []
            for k in range(self.total_ticks + 1):
                self.time = plan.start_time + k * plan.base_step
                self._tick(k, k == self.total_ticks)
                self.ticks_done = k
                if self.progress is not None and k % 100 == 0:
                    self.progress(k, self.total_ticks)
        except CallFailed as exc:
            detail = exc.instance.last_error()
            raise RunFailure(f"component '{exc.instance.name}': {exc.what} failed at t={self.time:.9g} s "
                             f"({FMICallException.__str__(exc)})" + (f": {detail}" if detail else "")) from None
        except KeyboardInterrupt:
            raise RunFailure(f"interrupted at t={self.time:.9g} s") from None
        finally:
            self.wall_time = time.perf_counter() - started
            for slot in self.slots:
                slot.instance.close()
