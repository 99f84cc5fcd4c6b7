"""Base class of every fmurig FMU (pythonfmu `Fmi2Slave` underneath).

Conventions it enforces (docs/README.md, "Conventions of every FMU"):

- every variable is declared with a unit (Reals) and a description;
- each output names the inputs it depends on directly; that list becomes the
  output's ``dependencies`` in ModelStructure (empty = no direct feedthrough), and with
  the parameters and the inputs it reads in initialization mode, its InitialUnknowns entry;
- fixed parameters are refused after initialization (FMI 2.0 §2.2.7): the call
  logs an error and answers fmi2Error; a tunable one is taken, and the model is built
  again from the parameters before the next step or read (it acts at once);
- a parameter may declare its physical `Domain` (an inertia is positive, a friction
  non-negative): a value outside it makes initialization answer fmi2Error naming the
  parameter; the build writes the bounds as the variable's min/max;
- a non-finite input or parameter, or a non-finite output that depends on no input
  after a step, makes the call answer fmi2Error with a logged message naming the
  variable.

Recoverable errors are *logged* at error status and never raised: pythonfmu turns
a Python exception into fmi2Fatal and discards the instance (the shim's fast path
below answers one in set/get/doStep with fmi2Error, as a last resort), whereas the
build's status shim (``fmi_status_shim.c``) turns a logged error into fmi2Error.

Each new slave is filed under its thread in the module ``_fmurig_slaves``, where
the status shim takes it to call the slave without pythonfmu's C++ layer: it writes
inputs into the instance's attributes itself, steps with :meth:`Slave.step_and_read` and
keeps the outputs it returned until the next Python call (``fmurig/fmu/fast_io.h``).
"""
import sys
import threading
import types
from dataclasses import dataclass
from math import inf, isfinite, pi

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from fmurig.fmu import state

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CODES = {"Real": 0, "Integer": 1, "Boolean": 2}   # fast_path.h's REAL, INTEGER, BOOLEAN


def _filed_slaves():
    """{thread ident: newest slave}, shared by every FMU's copy of this module."""
    registry = sys.modules.get("_fmurig_slaves")
    if registry is None:
        registry = sys.modules.setdefault("_fmurig_slaves", types.ModuleType("_fmurig_slaves"))
        registry.by_thread = {}
    return registry.by_thread


class ModelError(Exception):
    """Raised by model code for a condition the FMU reports as fmi2Error."""


@dataclass(frozen=True)
class Domain:
    """The admissible values of a parameter: an interval, each end open or closed."""

    low: float = -inf
    high: float = inf
    low_open: bool = False
    high_open: bool = False

    def admits(self, value):
        return ((value > self.low if self.low_open else value >= self.low)
                and (value < self.high if self.high_open else value <= self.high))

    def __str__(self):
        if self.high == inf:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.low == -inf:
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        return (f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.high_open else ']'}")


POSITIVE = Domain(0.0, low_open=True)
NON_NEGATIVE = Domain(0.0)
ACUTE_ANGLE = Domain(0.0, pi / 2, low_open=True, high_open=True)


class Slave(Fmi2Slave):
    """An FMU whose variables carry units, descriptions and dependencies.

    Subclasses declare variables in ``__init__`` with :meth:`parameter`,
    :meth:`input` and :meth:`output`, build their model from the parameters in
    :meth:`build` and advance it in :meth:`advance`.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.units = {}
        self.domains = {}
        self.dependencies = {}
        self.initial_dependencies = {}
        self._fixed = set()
        self._tunable = set()
        self._parameters = []
        self._real_inputs = []
        self._real_outputs = []
        self._real_getters = {}        # value reference -> getter, every Real
        self._inputs = []              # (value reference, type code, attribute) of every input
        self._outputs = []             # (value reference, type code, depends on no input)
        self._output_getters = []      # their getters, in the same order
        self._state_getters = []       # the getters of the outputs that depend on no input
        self._input_names = {Real: {}, Integer: {}, Boolean: {}}   # type -> {vr: attribute}
        # most models compute each output in its getter: skip the empty hook on every read
        self._computes_outputs = type(self).update_outputs is not Slave.update_outputs
        # what every instance of the class shares or pythonfmu owns: never part of its state
        self._plumbing = frozenset(self.__dict__) | {"_plumbing"}
        self._initialized = False
        self._dirty = True
        self._failure = None
        self._from_inputs = None       # what a model computed from its inputs: any fmi2Set* on an input clears it
        _filed_slaves()[threading.get_ident()] = self

    # -- declarations -----------------------------------------------------
    def parameter(self, name, start, unit, description, type="Real", domain=None, tunable=False):
        """A fixed parameter (`tunable`: one a host may change between steps, for models
        whose `build` keeps no state); Integer parameters take no unit (FMI 2.0).
        `domain`: the values that make physical sense (checked at initialization)."""
        if domain is not None:
            if not domain.admits(start):
                raise ValueError(f"start value {start} of '{name}' is not {domain}")
            self.domains[name] = domain
        setattr(self, name, start)
        variability = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        var = _TYPES[type](name, causality=Fmi2Causality.parameter, variability=variability,
                           description=description)
        self._declare(var, unit)
        (self._tunable if tunable else self._fixed).add(var.value_reference)
        self._parameters.append(name)

    def input(self, name, start, unit, description, type="Real"):
        setattr(self, name, start)
        variability = Fmi2Variability.continuous if type == "Real" else Fmi2Variability.discrete
        var = _TYPES[type](name, causality=Fmi2Causality.input, variability=variability,
                           description=description)
        self._declare(var, unit)
        if type == "Real":
            self._real_inputs.append(name)
        self._input_names[_TYPES[type]][var.value_reference] = name
        self._inputs.append((var.value_reference, _CODES[type], name))

    def output(self, name, unit, description, depends_on=(), getter=None, type="Real", initial_depends_on=()):
        """An output; `depends_on` lists the inputs it depends on directly,
        `initial_depends_on` those it depends on only in initialization mode (an input
        that counts from the next communication point but is live while initializing)."""
        variability = Fmi2Variability.continuous if type == "Real" else Fmi2Variability.discrete
        if getter is None:
            setattr(self, name, False if type == "Boolean" else 0.0)
        var = _TYPES[type](name, causality=Fmi2Causality.output, variability=variability,
                           description=description, getter=getter)
        self._declare(var, unit)
        self.dependencies[name] = tuple(depends_on)
        self.initial_dependencies[name] = tuple(depends_on) + tuple(initial_depends_on)
        self._outputs.append((var.value_reference, _CODES[type], not depends_on))
        self._output_getters.append(var.getter)
        if not depends_on:
            self._state_getters.append(var.getter)
        if type == "Real" and not depends_on:
            # state outputs are checked after each step; feedthrough outputs change with
            # the inputs, and a host reading them checks what it reads
            self._real_outputs.append(var)

    def _declare(self, var, unit):
        if isinstance(var, Real) and not unit:
            raise ValueError(f"Real variable '{var.name}' needs a unit")
        self.register_variable(var)
        if isinstance(var, Real):
            self.units[var.name] = unit
            self._real_getters[var.value_reference] = var.getter

    # -- model hooks --------------------------------------------------------
    def build(self):
        """(Re)build the model from the current parameter values."""

    def advance(self, current_time, step_size):
        """Advance the model over [current_time, current_time + step_size]."""
        raise NotImplementedError

    def update_outputs(self, state_only=False):
        """Called before outputs are read: a model computing several outputs together
        does it here, once. `state_only`: only the outputs that depend on no input are
        read (the check after a step)."""

    # -- FMI behaviour --------------------------------------------------------
    def error(self, message):
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)

    def warning(self, message):
        """Log a warning: the call answers fmi2Warning (the computation goes on)."""
        self.log(f"{self.instance_name}: {message}", Fmi2Status.warning)

    def exit_initialization_mode(self):
        self._initialized = True
        self._refresh()

    def _refresh(self):
        if not self._dirty:
            return
        self._dirty = False
        self._failure = None
        for name in self._parameters:
            value = getattr(self, name)
            if isinstance(value, float) and not isfinite(value):
                self._failure = f"parameter '{name}' is not finite ({value})"
            elif name in self.domains and not self.domains[name].admits(value):
                self._failure = f"parameter '{name}' = {value:g} must be {self.domains[name]}"
            if self._failure is not None:
                self.error(self._failure)
                return
        try:
            self.build()
        except (ModelError, ValueError) as exc:
            self._failure = str(exc)
            self.error(self._failure)
        except ArithmeticError as exc:   # overflow: parameters beyond what floats represent
            self._failure = f"the parameters are out of the representable range ({exc})"
            self.error(self._failure)

    def do_step(self, current_time, step_size):
        return self.step_and_read(current_time, step_size) is not None

    def step_and_read(self, current_time, step_size):
        """The step, then the values of the outputs that depend on no input (in the order of
        `fast_io`), which the shim keeps; None when the step failed (an error logged)."""
        if self._dirty:
            self._refresh()
        if self._failure is not None:
            self.error(f"{self._failure}; cannot step at t={current_time:g} s")
            return None
        values = self.__dict__
        for name in self._real_inputs:   # a handful: a plain loop is the cheapest check
            if not isfinite(values[name]):
                self.error(f"input '{name}' is not finite ({values[name]}) at t={current_time:g} s")
                return None
        try:
            self.advance(current_time, step_size)
        except ModelError as exc:
            self.error(f"{exc} at t={current_time:g} s")
            return None
        except ArithmeticError as exc:
            self._failure = f"the model's arithmetic failed ({exc}) at t={current_time:g} s"
            self.error(self._failure)
            return None
        getters = self._state_getters
        if not getters:
            return []
        if self._computes_outputs:
            self.update_outputs(state_only=True)
        outputs = [getter() for getter in getters]
        for value in outputs:
            if not isfinite(value):
                return self._output_failed(current_time + step_size)
        return outputs

    def _output_failed(self, end):
        for var in self._real_outputs:
            value = var.getter()
            if not isfinite(value):
                self._failure = f"output '{var.name}' became non-finite ({value}) at t={end:g} s"
                self.error(self._failure)
                return None

    def outputs_now(self):
        """Every output's value now (in the order of `fast_io`), which the shim keeps."""
        if self._dirty:
            self._refresh()
        if self._computes_outputs:
            self.update_outputs()
        return [getter() for getter in self._output_getters]

    def fast_io(self):
        """What the shim needs to set inputs and keep outputs: ((value reference, type code,
        attribute) of each input, (value reference, type code, depends on no input) of each
        output), in the order of the values `step_and_read` and `outputs_now` return."""
        return (tuple(self._inputs), tuple(self._outputs))

    def _set(self, vrs, values, kind):
        for vr, value in zip(vrs, values):
            var = self.vars.get(vr)
            if not isinstance(var, kind):
                self.error(f"value reference {vr} is not a {kind.__name__} variable")
                return
            if var.setter is None:
                self.error(f"variable '{var.name}' ({var.causality.name}) cannot be set")
                return
            if vr in self._fixed:
                if self._initialized:
                    self.error(f"parameter '{var.name}' is fixed and cannot be set after "
                               "initialization")
                    return
                self._dirty = True
            elif vr in self._tunable:
                self._dirty = True
            var.setter(value)

    def _set_inputs(self, vrs, values, kind):
        # inputs, the values set every step, go straight to their attributes; anything
        # else (parameters, wrong references) takes the checked path
        names = self._input_names[kind]
        attributes = self.__dict__     # inputs are plain attributes (see `input`)
        attributes["_from_inputs"] = None
        try:
            for vr, value in zip(vrs, values):
                attributes[names[vr]] = value
        except KeyError:
            self._set(vrs, values, kind)

    def set_real(self, vrs, values):
        self._set_inputs(vrs, values, Real)

    def set_integer(self, vrs, values):
        self._set_inputs(vrs, values, Integer)

    def set_boolean(self, vrs, values):
        self._set_inputs(vrs, values, Boolean)

    def get_real(self, vrs):
        if self._dirty:
            self._refresh()
        if self._computes_outputs:
            self.update_outputs()
        getters = self._real_getters
        try:
            return [getters[vr]() for vr in vrs]
        except KeyError:
            return super().get_real(vrs)

    def get_integer(self, vrs):
        self._refresh()
        self.update_outputs()
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        self._refresh()
        self.update_outputs()
        return super().get_boolean(vrs)

    # -- FMU state (fmi2GetFMUstate / fmi2SetFMUstate, through the status shim) -----------
    def _state_packages(self):
        """Packages whose classes a state may hold: the FMU's bundle (docs/README.md, code
        isolation), or the project's packages when the class runs from its sources."""
        top = type(self).__module__.split(".")[0]
        return (top,) if top.startswith("_fmurig_") else ("fmurig.fmu", "fmurig.models")

    def fmu_state(self):
        """Every attribute that is not plumbing, as bytes (fmurig.fmu.state)."""
        fields = {name: value for name, value in self.__dict__.items() if name not in self._plumbing}
        return state.capture(fields, self._state_packages())

    def _refused_values(self, fields):
        """Why the values of a state to restore are not ones fmi2SetReal would take (a
        parameter outside its domain or not finite, a non-finite input or time, a value of
        another type), or None."""
        for name in self._parameters + self._real_inputs + ["time"]:
            if name not in fields or name not in self.__dict__:
                if name in self.__dict__:
                    return f"'{name}' is missing"
                continue
            value, kind = fields[name], type(self.__dict__[name])
            numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
            if kind is bool and not isinstance(value, bool) or kind is int and not numeric \
                    or kind is float and not numeric:
                return f"'{name}' is a {type(value).__name__}, not a {kind.__name__}"
            if kind is float and not isfinite(value):
                return f"'{name}' is not finite ({value})"
            if name in self.domains and not self.domains[name].admits(value):
                return f"parameter '{name}' = {value:g} must be {self.domains[name]}"
        return None

    def restore_fmu_state(self, data):
        """Replace this instance's state by one `fmu_state` made; False (an error logged)
        if `data` is not such a state, the instance then unchanged."""
        try:
            fields = state.restore(data, self._state_packages())
        except state.StateError as exc:
            self.error(f"fmi2SetFMUstate: {exc}")
            return False
        for name in fields:
            if name in self._plumbing or callable(getattr(type(self), name, None)):
                self.error(f"fmi2SetFMUstate: '{name}' is not part of this FMU's state")
                return False
        refused = self._refused_values(fields)
        if refused:
            self.error(f"fmi2SetFMUstate: {refused}; the state is not restored")
            return False
        for name in [n for n in self.__dict__ if n not in self._plumbing and n not in fields]:
            del self.__dict__[name]
        self.__dict__.update(fields)
        return True
