"""The master's tick loop (`stepping.c`) for one run, bound with ctypes.

The loop calls each FMU's fmi2Get*/fmi2Set*/fmi2DoStep through the function pointers
of its loaded library, moves values along the connections and keeps each component's
recorded rows until they are collected, so a tick costs no Python. This module lays
the plan out for it (value indices, call groups per FMI type, recorded columns) and
turns its failures into `RunFailure` messages naming the component.
"""
from ctypes import (POINTER, Structure, byref, c_char_p, c_double, c_int, c_long, c_size_t, c_uint, c_void_p,
                    string_at)
from pathlib import Path

from fmurig.master import core_header
from fmurig.master.errors import FmiCallError, RunFailure
from fmurig.master.native import cached_library

STEPPING_SOURCE = Path(__file__).with_name("stepping.c")
_CONSTANTS = core_header.constants("")
_CODES = core_header.type_codes()
_FUNCTION_TYPE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
_OUTPUTS, _INPUTS, _EXTRAS = 0, 1, 2
_LIFECYCLE = {"FN_SETUP_EXPERIMENT": "fmi2SetupExperiment", "FN_ENTER_INITIALIZATION_MODE": "fmi2EnterInitializationMode",
              "FN_EXIT_INITIALIZATION_MODE": "fmi2ExitInitializationMode", "FN_TERMINATE": "fmi2Terminate",
              "FN_SET_REAL": "fmi2SetReal", "FN_SET_INTEGER": "fmi2SetInteger", "FN_SET_BOOLEAN": "fmi2SetBoolean",
              "FN_SET_STRING": "fmi2SetString", "FN_GET_FMU_STATE": "fmi2GetFMUstate",
              "FN_SET_FMU_STATE": "fmi2SetFMUstate", "FN_FREE_FMU_STATE": "fmi2FreeFMUstate",
              "FN_SERIALIZED_FMU_STATE_SIZE": "fmi2SerializedFMUstateSize",
              "FN_SERIALIZE_FMU_STATE": "fmi2SerializeFMUstate", "FN_DESERIALIZE_FMU_STATE": "fmi2DeSerializeFMUstate"}
_SCALARS = {"int": c_int, "long": c_long, "double": c_double, "size_t": c_size_t, "unsigned": c_uint}


class _Failure(Structure):
    """stepping.h's `Failure`."""
    _fields_ = [(name, _SCALARS[ctype]) for ctype, name in core_header.failure_fields()]


def _ctype(text, returned=False):
    """The ctypes type of a C type of stepping.h's prototypes."""
    base, stars = text.replace("const", " ").replace("*", " ").split(), text.count("*")
    base = " ".join(base)
    if not stars:
        return None if base == "void" else _SCALARS[base]
    if base == "Failure":
        return POINTER(_Failure)
    if base == "unsigned char":
        return c_void_p if returned else c_char_p
    if base in ("Loop", "void") and stars == 1:
        return c_void_p
    if base == "void":
        return POINTER(c_void_p)
    if base == "char":
        return c_char_p
    return POINTER(_SCALARS[base])


def _library(holding_gil=False):
    library = cached_library(STEPPING_SOURCE, ("-lm",), headers=core_header.HEADERS, holding_gil=holding_gil)
    if not hasattr(library, "_fmurig_bound"):
        for name, (returns, parameters) in core_header.prototypes().items():
            function = getattr(library, name)
            function.restype = _ctype(returns, returned=True)
            function.argtypes = [_ctype(p) for p in parameters]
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


ALGORITHM_CODES = {name: code for code, name in enumerate(core_header.algorithms())}
_GROUP_KINDS = {_CONSTANTS["FAILED_GET"]: _OUTPUTS, _CONSTANTS["FAILED_SET"]: _INPUTS,
                _CONSTANTS["FAILED_RECORD"]: _EXTRAS}
_CALLS = {   # kind -> group -> (FMI function, what failed)
    _CONSTANTS["FAILED_STEP"]: {0: ("fmi2DoStep", "doStep")},
    _CONSTANTS["FAILED_SETUP"]: {0: ("fmi2SetupExperiment", "setupExperiment")},
    _CONSTANTS["FAILED_ENTER"]: {0: ("fmi2EnterInitializationMode", "enterInitializationMode")},
    _CONSTANTS["FAILED_EXIT"]: {0: ("fmi2ExitInitializationMode", "exitInitializationMode")},
    _CONSTANTS["FAILED_SAVE"]: {1: ("fmi2GetFMUstate", "saving its FMU state")},
    _CONSTANTS["FAILED_RESTORE"]: {0: ("fmi2DeSerializeFMUstate", "reading its part of the state"),
                                   1: ("fmi2SetFMUstate", "restoring its state")},
}


def _ints(values):
    return (c_int * max(len(values), 1))(*values)


class SteppingLoop:
    """The tick loop of one run over instantiated components.

    `plans` are the components' `ComponentPlan`s and `instances` their `FmuInstance`s,
    in the same order; `passes` the feedthrough visiting order (empty for Jacobi);
    each component keeps at most `capacity` recorded rows between collections.
    """

    def __init__(self, plans, instances, passes, algorithm, start_time, base_step, capacity):
        self._lib = _library()
        self.plans, self.instances = plans, instances
        self._in_python = all(instance.runs_python for instance in instances)
        self.start_time, self.base_step, self.capacity = start_time, base_step, capacity
        offsets, total = [], 0
        for plan in plans:
            offsets.append(total)
            total += len(plan.outputs)
        self.offsets = offsets
        self.spare = total   # the value after the outputs, always 0
        self._handle = self._lib.loop_new(len(plans), total + 1, base_step, ALGORITHM_CODES[algorithm])
        if not self._handle:
            raise MemoryError("the master's loop")
        self._groups = []   # per component and kind: [(FMI function name, what)]
        self._starts = []   # (component, variable name) per start value, as the loop numbers them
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
                            plan.step_multiple, plan.feedthrough, len(plan.outputs), offsets[index],
                            len(columns), _ints(columns), self.capacity)
        functions = [instance.function(_LIFECYCLE[name], optional="STATE" in name or name == "FN_SET_STRING")
                     for name in sorted(_LIFECYCLE, key=_CONSTANTS.get)]
        self._lib.loop_functions(self._handle, index, (c_void_p * len(functions))(*functions))
        for name, value in plan.start_values.items():
            variable = plan.variables[name]
            text = value.encode() if variable.type == "String" else None
            number = 0.0 if text is not None else float(value)
            if self._lib.loop_start(self._handle, index, _CODES[variable.type], variable.vr, number, text) < 0:
                raise MemoryError("the master's start values")
            self._starts.append((plan.name, name))
        outputs, inputs = {}, {}
        # one call group per FMI function: Enumerations travel as Integers
        for position, variable in enumerate(plan.outputs):
            outputs.setdefault(_FUNCTION_TYPE[variable.type], []).append((variable.vr, position))
        for variable, source, position in plan.inputs:
            inputs.setdefault(_FUNCTION_TYPE[variable.type], []).append(
                (variable.vr, offsets[source.index] + position))
        connected = {id(variable) for variable, _, _ in plan.inputs}
        for drive in plan.drives:   # a driven open input reads the spare value (0), then its table
            if id(drive.variable) not in connected:
                inputs.setdefault(_FUNCTION_TYPE[drive.variable.type], []).append((drive.variable.vr, self.spare))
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
                if kind == _INPUTS:
                    self._drive(index, added, typ, plan, [vr for vr, _ in members])
        self._groups.append(groups)

    def _drive(self, index, group, typ, plan, vrs):
        """Registers the driven members of input group `group` (FMI type `typ`, `vrs`)."""
        for drive in plan.drives:
            if _FUNCTION_TYPE[drive.variable.type] == typ:
                member = vrs.index(drive.variable.vr)
                if self._lib.loop_drive(self._handle, index, group, member, drive.index) < 0:
                    raise MemoryError("the master's driven inputs")
                self.set_signal(drive.index, drive.times, drive.values, drive.linear, drive.on_connection)

    def set_signal(self, index, times, values, linear=True, added=False):
        """Replace driven input `index`'s table (plan.drives[index]) between two ticks."""
        import numpy as np

        times = np.ascontiguousarray(times, dtype=np.float64)
        values = np.ascontiguousarray(values, dtype=np.float64)
        if self._lib.loop_signal(self._handle, index, len(times), times.ctypes.data_as(POINTER(c_double)),
                                 values.ctypes.data_as(POINTER(c_double)), int(linear), int(added)) < 0:
            raise MemoryError("the master's driven inputs")

    # -- calls ------------------------------------------------------------------
    def initialize(self, start, stop):
        """Setup, initialization mode and the start values of every component, then the
        propagation at t0 (stepping.c); raises RunFailure."""
        if self._lib.loop_enter_initialization(self._handle, start, 1, stop) or \
                self._lib.loop_exit_initialization(self._handle):
            raise self.failure()

    @property
    def total(self):
        return self._lib.loop_total(self._handle)

    def warned(self):
        """Whether a call answered fmi2Warning since this was last asked."""
        return bool(self._lib.loop_warned(self._handle))

    def terminate(self):
        """fmi2Terminate on every component; the worst FMI status."""
        return self._lib.loop_terminate(self._handle)

    def snapshot(self):
        """The whole system's state between two ticks, as bytes; raises RunFailure."""
        size = c_size_t()
        pointer = self._lib.loop_snapshot(self._handle, byref(size))
        if not pointer:
            raise self.failure()
        try:
            return string_at(pointer, size.value)
        finally:
            self._lib.loop_free_snapshot(pointer)

    def restore(self, snapshot):
        """Restore a `snapshot` of this plan (the loop's own start and stop kept); raises
        RunFailure, the system unchanged unless the message says it is broken."""
        result = self._lib.loop_restore(self._handle, snapshot, len(snapshot), 1)
        if result:
            failure = self.failure()
            if result == -2:
                failure = RunFailure(f"{failure} (the other components were restored: the system is broken)")
            raise failure

    def run(self, until):
        """Run ticks up to `until` (inclusive), or fewer: the loop returns between two
        ticks after a time slice of 0.1 s or when a stop was requested. Returns whether
        `until` was reached; raises RunFailure (rows so far stay).

        When every component runs its model in this interpreter (pythonfmu's FMUs) the
        loop keeps the GIL: each FMI call then enters Python without taking it again
        (about 0.3 µs a call). The interpreter still hands the GIL to another thread
        (the signal watcher's) from inside the FMUs' Python code; a C FMU, which might
        block in C, is called with the GIL released."""
        library = _library(holding_gil=True) if self._in_python else self._lib
        status = library.loop_run(self._handle, until)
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
        import numpy as np   # imported by the first collection, after the first steps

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
        import numpy as np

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
        when = f"at t={self.time_at(failure.tick):.9g} s"
        kind = failure.kind
        if failure.slot < 0:
            what = "out of memory" if kind == _CONSTANTS["FAILED_MEMORY"] else \
                "the master's part of the snapshot does not fit this system"
            return RunFailure(f"the system's state: {what}")
        plan, instance = self.plans[failure.slot], self.instances[failure.slot]
        if kind == _CONSTANTS["NON_FINITE"]:
            name = plan.outputs[failure.position].name
            return RunFailure(f"component '{plan.name}': output '{name}' is {failure.value} {when}")
        if kind == _CONSTANTS["FAILED_SAVE"] and failure.group == 0:
            return RunFailure(f"component '{plan.name}': its FMU cannot save its state "
                              "(no fmi2GetFMUstate/fmi2SerializeFMUstate)")
        if kind == _CONSTANTS["FAILED_MEMORY"]:
            return RunFailure(f"component '{plan.name}': out of memory saving its state")
        if kind == _CONSTANTS["FAILED_START"]:
            function, what = "fmi2Set", f"setting the start value of '{self._starts[failure.group][1]}'"
        elif kind in _GROUP_KINDS:
            function, what = self._groups[failure.slot][_GROUP_KINDS[kind]][failure.group]
        else:
            function, what = _CALLS[kind][failure.group]
        return call_failure(plan.name, what, self.time_at(failure.tick),
                            FmiCallError(instance.function_name(function), failure.status), instance.last_error())

    @property
    def closed(self):
        return not self._handle

    def close(self):
        if self._handle:
            self._lib.loop_free(self._handle)
            self._handle = None
