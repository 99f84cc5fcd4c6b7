"""The master's tick loop (`stepping.c`) for one run, bound with ctypes.

The loop calls each FMU's fmi2Get*/fmi2Set*/fmi2DoStep through the function pointers
of its loaded library, moves values along the connections and keeps each component's
recorded rows until they are collected, so a tick costs no Python. This module lays
the plan out for it (value indices, call groups per FMI type, recorded columns) and
turns its failures into `RunFailure` messages naming the component.
"""
from ctypes import POINTER, Structure, byref, c_double, c_int, c_long, c_uint, c_void_p
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from orchestrator.errors import RunFailure
from orchestrator.native import cached_library

STEPPING_SOURCE = Path(__file__).with_name("stepping.c")
_CODES = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
_FUNCTION_TYPE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
_OUTPUTS, _INPUTS, _EXTRAS = 0, 1, 2
_FAILED_GET, _FAILED_SET, _FAILED_STEP, _NON_FINITE, _FAILED_RECORD = 1, 2, 3, 4, 5


class _Failure(Structure):
    """stepping.c's `Failure`."""
    _fields_ = [("slot", c_int), ("kind", c_int), ("group", c_int), ("status", c_int),
                ("position", c_int), ("tick", c_long), ("value", c_double)]


_SIGNATURES = {
    "loop_new": (c_void_p, [c_int, c_int, c_long, c_double, c_double]),
    "loop_slot": (None, [c_void_p, c_int, c_void_p, c_void_p, c_long, c_int, c_int, c_int,
                         POINTER(c_int), c_int]),
    "loop_group": (c_int, [c_void_p, c_int, c_int, c_int, c_void_p, c_int, POINTER(c_uint),
                           POINTER(c_int)]),
    "loop_passes": (None, [c_void_p, c_int, POINTER(c_int)]),
    "loop_write_inputs": (c_int, [c_void_p, c_int]),
    "loop_read_outputs": (c_int, [c_void_p, c_int]),
    "loop_run": (c_int, [c_void_p, c_long]),
    "loop_tick": (c_long, [c_void_p]),
    "loop_seconds": (c_double, [c_void_p, c_int]),
    "loop_failure": (POINTER(_Failure), [c_void_p]),
    "loop_rows": (POINTER(c_double), [c_void_p, c_int, POINTER(c_int)]),
    "loop_recorded_rows": (c_long, [c_void_p, c_int, POINTER(c_int)]),
    "loop_clear_rows": (None, [c_void_p, c_int]),
    "loop_free": (None, [c_void_p]),
}


def _library():
    library = cached_library(STEPPING_SOURCE, ("-lm",))
    if not hasattr(library, "_fmurig_bound"):
        for name, (restype, argtypes) in _SIGNATURES.items():
            function = getattr(library, name)
            function.restype, function.argtypes = restype, argtypes
        library._fmurig_bound = True
    return library


def request_stop(requested=True):
    """Make (or stop making) every running loop return before its next tick; safe to
    call from a signal handler."""
    c_int.in_dll(_library(), "stepping_stop_requested").value = int(requested)


def call_failure(component, what, time, error, detail):
    """The RunFailure of a failed FMI call, with the FMU's last error message."""
    return RunFailure(f"component '{component}': {what} failed at t={time:.9g} s ({error})"
                      + (f": {detail}" if detail else ""))


def _ints(values):
    return (c_int * max(len(values), 1))(*values)


class SteppingLoop:
    """The tick loop of one run over instantiated components.

    `plans` are the components' `ComponentPlan`s and `instances` their `FmuInstance`s,
    in the same order; `passes` the feedthrough visiting order (empty for Jacobi);
    each component keeps at most `capacity` recorded rows between collections.
    """

    def __init__(self, plans, instances, passes, total_ticks, start_time, base_step, capacity):
        self._lib = _library()
        self.plans, self.instances = plans, instances
        self.start_time, self.base_step, self.capacity = start_time, base_step, capacity
        offsets, total = [], 0
        for plan in plans:
            offsets.append(total)
            total += len(plan.outputs)
        self.offsets = offsets
        self._handle = self._lib.loop_new(len(plans), total + 1, total_ticks, start_time, base_step)
        self._groups = []   # per component and kind: [(FMI function name, what)]
        for index, (plan, instance) in enumerate(zip(plans, instances)):
            self._add_component(index, plan, instance, offsets)
        self._lib.loop_passes(self._handle, len(passes), _ints(passes))

    def _add_component(self, index, plan, instance, offsets):
        positions = {id(v): p for p, v in enumerate(plan.outputs)}
        columns, extras = [], {}
        for column, variable in enumerate(plan.recorded):
            if id(variable) in positions:
                columns.append(positions[id(variable)])
            else:
                columns.append(-1)
                extras.setdefault(_FUNCTION_TYPE[variable.type], []).append((variable.vr, column))
        self._lib.loop_slot(self._handle, index, instance.component, instance.function("fmi2DoStep"),
                            plan.step_multiple, len(plan.outputs), offsets[index], len(columns),
                            _ints(columns), self.capacity)
        outputs, inputs = {}, {}
        # one call group per FMI function: Enumerations travel as Integers
        for position, variable in enumerate(plan.outputs):
            outputs.setdefault(_FUNCTION_TYPE[variable.type], []).append((variable.vr, position))
        for variable, source, position in plan.inputs:
            inputs.setdefault(_FUNCTION_TYPE[variable.type], []).append(
                (variable.vr, offsets[source.index] + position))
        groups = {}
        for kind, by_type, prefix in ((_OUTPUTS, outputs, "Get"), (_INPUTS, inputs, "Set"),
                                      (_EXTRAS, extras, "Get")):
            groups[kind] = []
            for typ, members in by_type.items():
                name = f"fmi2{prefix}{typ}"
                vrs = (c_uint * len(members))(*(vr for vr, _ in members))
                added = self._lib.loop_group(self._handle, index, kind, _CODES[typ], instance.function(name),
                                             len(members), vrs, _ints([p for _, p in members]))
                assert added == len(groups[kind]), "one group per FMI type"
                groups[kind].append((name, f"{prefix.lower()}{typ}"))
        self._groups.append(groups)

    # -- calls ------------------------------------------------------------------
    def write_inputs(self, index):
        if self._lib.loop_write_inputs(self._handle, index):
            raise self.failure()

    def read_outputs(self, index):
        if self._lib.loop_read_outputs(self._handle, index):
            raise self.failure()

    def run(self, until):
        """Run ticks up to `until` (inclusive), or fewer: the loop returns between two
        ticks after a time slice of 0.1 s or when a stop was requested. Returns whether
        `until` was reached; raises RunFailure (rows so far stay)."""
        status = self._lib.loop_run(self._handle, until)
        if status < 0:
            raise self.failure()
        return status == 0

    @property
    def tick(self):
        """The next tick to run (the failing one after a failure)."""
        return self._lib.loop_tick(self._handle)

    def seconds(self, index):
        """Wall time so far in the component's FMI calls while stepping."""
        return self._lib.loop_seconds(self._handle, index)

    def time_at(self, tick):
        return self.start_time + tick * self.base_step

    def collect_rows(self, index):
        """The rows recorded since the last collection, as an array (time first)."""
        count = c_int()
        pointer = self._lib.loop_rows(self._handle, index, byref(count))
        width = len(self.plans[index].recorded) + 1
        rows = np.ctypeslib.as_array(pointer, shape=(self.capacity * width,))[:count.value * width]
        self._lib.loop_clear_rows(self._handle, index)
        return rows.reshape(count.value, width).copy()

    def recorded_rows(self):
        """From another thread while `run` may be inside an FMU's step (a forced stop):
        (tick, rows) — the last tick whose rows every component has recorded, and each
        component's uncollected rows up to it. Nothing is cleared."""
        count, found = c_int(), []
        tick = self._lib.loop_recorded_rows(self._handle, 0, byref(count))
        until = self.time_at(tick) + 0.5 * self.base_step
        for index, plan in enumerate(self.plans):
            self._lib.loop_recorded_rows(self._handle, index, byref(count))
            width = len(plan.recorded) + 1
            pointer = self._lib.loop_rows(self._handle, index, byref(c_int()))
            rows = np.ctypeslib.as_array(pointer, shape=(self.capacity * width,))[:count.value * width]
            rows = rows.reshape(count.value, width).copy()
            found.append(rows[rows[:, 0] <= until])
        return tick, found

    def failure(self):
        """The RunFailure describing the loop's last failure."""
        failure = self._lib.loop_failure(self._handle).contents
        plan, instance = self.plans[failure.slot], self.instances[failure.slot]
        when = f"at t={self.time_at(failure.tick):.9g} s"
        if failure.kind == _NON_FINITE:
            name = plan.outputs[failure.position].name
            return RunFailure(f"component '{plan.name}': output '{name}' is {failure.value} {when}")
        if failure.kind == _FAILED_STEP:
            function, what = "fmi2DoStep", "doStep"
        else:
            kind = {_FAILED_GET: _OUTPUTS, _FAILED_SET: _INPUTS, _FAILED_RECORD: _EXTRAS}[failure.kind]
            function, what = self._groups[failure.slot][kind][failure.group]
        return call_failure(plan.name, what, self.time_at(failure.tick),
                            FMICallException(function, failure.status), instance.last_error())

    @property
    def closed(self):
        return not self._handle

    def close(self):
        if self._handle:
            self._lib.loop_free(self._handle)
            self._handle = None
