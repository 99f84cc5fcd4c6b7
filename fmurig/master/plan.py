"""From a system description to an executable plan, with load-time validation.

Everything that can be wrong with a system is found here, before any FMU is
instantiated: unknown components or connectors, type or unit mismatches across a
connection, an input driven twice, step hints that are not multiples of the base step,
parameters that do not exist, and algebraic loops through direct feedthrough (docs/master_timing.md).
"""
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from fmurig.master import core_header
from fmurig.master.bindings import read_parameter_file
from fmurig.master.errors import InputError
from fmurig.master.inputs import resolve
from fmurig.master.variables import dependencies, model_description, number_or_none, variables_of
from fmurig.master.values import bound_value, parse_override, parse_step_size, parse_value, settable

ALGORITHMS = core_header.algorithms()   # {name: what it does}, declared by the master core
FEEDTHROUGH, JACOBI = "feedthrough", "jacobi"   # the two the planner treats apart
SAMPLE_PERIOD = "sample_period"   # an FMU's own rate, when it declares one (docs/master_timing.md)
MIN_BASE_STEP = 1e-9      # libcosim's time resolution: finer steps cannot be exchanged
MAX_TICKS = 10 ** 10
TIME_RESOLUTION = 1e-3    # the spacing of doubles at the run's times, at most, in base steps


@dataclass
class ComponentPlan:
    index: int
    name: str
    fmu: object
    model: object
    step_multiple: int        # its communication step in base steps (see _rates)
    variables: dict
    outputs: list
    depends_on: dict          # output name -> [input names]
    recorded: list
    start_values: dict = field(default_factory=dict)   # variable name -> typed value
    inputs: list = field(default_factory=list)         # [(Variable, source component, source output position)]
    drives: list = field(default_factory=list)         # [inputs.Drive] of its driven inputs

    @property
    def feedthrough(self):
        return any(self.depends_on[o.name] for o in self.outputs)


@dataclass
class Plan:
    system: object
    components: list
    base_step: float
    start_time: float
    stop_time: float
    algorithm: str
    parameter_set: str
    overrides: dict
    passes: list              # component indices in feedthrough order (may repeat)
    total_ticks: int
    boundary: list = field(default_factory=list)   # [SystemConnection]: the system's own connectors
    drives: list = field(default_factory=list)     # [inputs.Drive]: inputs driven by tables


@dataclass
class SystemConnection:
    """A connector of the system itself and the component variable it is connected to: an
    input of the system drives a component input, an output of the system shows a
    component output. `fmurig run` leaves such inputs at their start values; an exported
    system makes both its own variables."""

    connector: str
    kind: str                 # "input" or "output"
    component: object         # ComponentPlan
    variable: object          # Variable


def _step_multiple(name, hint, base, total_ticks, what="step size hint"):
    if hint is None:
        return 1
    label = SAMPLE_PERIOD if what == SAMPLE_PERIOD else "step size"
    if not math.isfinite(hint) or hint <= 0:
        raise InputError(f"component '{name}': {label} {hint:g} s is not a positive number")
    ratio = hint / base
    if ratio > total_ticks:
        raise InputError(f"component '{name}': {label} {hint:g} s is longer than the run "
                           f"({total_ticks * base:g} s)")
    multiple = round(ratio)
    if multiple < 1 or abs(ratio - multiple) > 1e-9 * max(1.0, ratio):
        raise InputError(f"component '{name}': {what} {hint:g} s is not a multiple of "
                           f"the base step {base:g} s")
    return multiple


def _sample_period(component):
    """The component's `sample_period` parameter [s], or None if its FMU has none."""
    variable = component.variables.get(SAMPLE_PERIOD)
    if variable is None or variable.type != "Real" or variable.causality != "parameter" \
            or variable.unit != "s":
        return None
    return variable


def _rates(components, system, hints, user_set, total_ticks):
    """Each component's step multiple: a --step-size, else the FMU's own sample_period
    (which a --step-size also sets, unless --set gives it), else the SSD's hint."""
    for c in components:
        period = _sample_period(c)
        if c.name in hints:
            c.step_multiple = _step_multiple(c.name, hints[c.name], system.base_step, total_ticks,
                                             "step size")
            if period is not None and (c.name, SAMPLE_PERIOD) not in user_set:
                c.start_values[SAMPLE_PERIOD] = hints[c.name]
        elif period is not None:
            value = c.start_values.get(SAMPLE_PERIOD)
            chosen = value is not None      # bound by the parameter set or --set: it wins over a hint
            if value is None:
                start = next(v.start for v in c.model.modelVariables if v.name == SAMPLE_PERIOD)
                value = number_or_none(start)
            if value is None:
                raise InputError(f"component '{c.name}': {SAMPLE_PERIOD} has no start value")
            hint = system.components[c.name].step_hint
            if not chosen and hint is not None and abs(hint - value) > 1e-9 * max(abs(hint), abs(value)):
                raise InputError(f"component '{c.name}': the SSD's StepSizeHint {hint:g} s contradicts its "
                                 f"{SAMPLE_PERIOD} {value:g} s, which sets its step: make them agree, or choose "
                                 f"one with --step-size {c.name}=SECONDS")
            c.step_multiple = _step_multiple(c.name, value, system.base_step, total_ticks, SAMPLE_PERIOD)
        else:
            c.step_multiple = _step_multiple(c.name, system.components[c.name].step_hint,
                                             system.base_step, total_ticks)


def _find_loop(components):
    """A cycle through feedthrough dependencies as a list of 'component.variable', or None."""
    graph = {}
    for c in components:
        for output, inputs in c.depends_on.items():
            for i in inputs:
                graph.setdefault((c.name, i), []).append((c.name, output))
        for variable, source, position in c.inputs:
            graph.setdefault((source.name, source.outputs[position].name), []).append((c.name, variable.name))
    state, stack = {}, []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(graph):
        if node not in state:
            found = visit(node)
            if found:
                return [f"{c}.{v}" for c, v in found]
    return None


def _feedthrough_passes(components):
    """Order in which the feedthrough pass visits components (each visit: set inputs,
    read outputs). A component whose feedthrough outputs feed another's comes first."""
    through = [c for c in components if c.feedthrough]
    after = {c.index: set() for c in through}
    for c in through:
        for variable, source, position in c.inputs:
            feeds_output = any(variable.name in c.depends_on[o.name] for o in c.outputs)
            source_changes = source.feedthrough and source.depends_on[source.outputs[position].name]
            if feeds_output and source_changes and source.index != c.index:
                after[c.index].add(source.index)
    order, done = [], set()
    while len(done) < len(through):
        ready = [c.index for c in through if c.index not in done and after[c.index] <= done]
        if not ready:
            # mutual component-level dependence without a variable-level loop: iterate
            remaining = [c.index for c in through if c.index not in done]
            order.extend(remaining * len(remaining))
            break
        order.extend(ready)
        done.update(ready)
    return order


def _mapping(value, what):
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{what} must be a mapping, not {type(value).__name__}")
    return value


def build_plan(system, parameter_set=None, overrides=None, algorithm=FEEDTHROUGH,
               stop_time=None, record=(), step_sizes=None, signals=()):
    """Validate `system` and the run's options; returns the `Plan`.

    `overrides` maps 'COMPONENT.VARIABLE' to a start value (a number, bool or str of the
    variable's type, or the text of one as the command line gives it); `step_sizes` maps
    a component to the seconds replacing its step size hint; `signals` are the
    `inputs.InputSignal`s driving inputs."""
    overrides, step_sizes = _mapping(overrides, "overrides"), _mapping(step_sizes, "step_sizes")
    if algorithm not in ALGORITHMS:
        raise InputError(f"--algorithm '{algorithm}': choose one of {', '.join(ALGORITHMS)}")
    if system.base_step is None:
        raise InputError(f"{system.path}: no base step (osp:FixedStepAlgorithm baseStepSize)")
    if not math.isfinite(system.start_time) or not math.isfinite(system.base_step) \
            or system.base_step < MIN_BASE_STEP:
        raise InputError(f"{system.path}: base step {system.base_step:g} s is below "
                         f"{MIN_BASE_STEP:g} s (or not positive)")
    stop = stop_time if stop_time is not None else system.stop_time
    if stop is None:
        raise InputError(f"{system.path}: no stop time (DefaultExperiment stopTime or --stop-time)")
    resolution = math.ulp(max(abs(system.start_time), abs(stop)))
    if resolution > TIME_RESOLUTION * system.base_step:
        raise InputError(f"start time {system.start_time:g} s, stop time {stop:g} s: a double there "
                         f"resolves only {resolution:g} s, too coarse for the base step "
                         f"{system.base_step:g} s (the time stamps would not advance by it); start nearer 0")
    if not stop > system.start_time:
        raise InputError(f"stop time {stop:g} s is not after the start time {system.start_time:g} s")
    span = (stop - system.start_time) / system.base_step
    if span > MAX_TICKS:
        raise InputError(f"the run would take {span:.3g} base steps (more than {MAX_TICKS:.0e}): "
                         "choose a larger base step or an earlier stop time")
    total_ticks = round(span)
    if abs(span - total_ticks) > 1e-9 * max(1.0, span):
        raise InputError(f"stop time {stop:g} s is not a whole number of base steps "
                         f"({system.base_step:g} s) after the start")
    hints = {}
    for component, seconds in step_sizes.items():
        text = f"{component}={seconds}"
        seconds = parse_step_size(text)[1]
        if component not in system.components:
            raise InputError(f"--step-size '{text}': unknown component '{component}'")
        hints[component] = seconds
    components, by_name = [], {}
    for index, spec in enumerate(system.components.values()):
        md = model_description(spec)
        variables = variables_of(md)
        outputs, depends = dependencies(md, variables)
        for connector, (kind, ctype, unit) in spec.connectors.items():
            variable = variables.get(connector)
            if variable is None:
                raise InputError(f"component '{spec.name}': connector '{connector}' is not a "
                                 "variable of its FMU")
            if ctype is not None and ctype != variable.type:
                raise InputError(f"component '{spec.name}': connector '{connector}' is declared "
                                 f"{ctype} but the FMU variable is {variable.type}")
            if unit and variable.unit and unit != variable.unit:
                raise InputError(f"component '{spec.name}': connector '{connector}' is declared in "
                                 f"'{unit}' but the FMU variable is in '{variable.unit}'")
            if kind in ("input", "output") and kind != variable.causality:
                raise InputError(f"component '{spec.name}': connector '{connector}' is declared "
                                 f"{kind} but the FMU variable is {variable.causality}")
        plan = ComponentPlan(index, spec.name, spec.fmu, md, 1, variables, outputs, depends,
                             list(outputs))
        components.append(plan)
        by_name[spec.name] = plan

    driven = {}
    for connection in system.connections:
        what = f"connection {connection}"
        (source, out), (sink, inp) = (_end(system, by_name, connection.start_element, connection.start_connector, what),
                                      _end(system, by_name, connection.end_element, connection.end_connector, what))
        if out.causality != "output":
            raise InputError(f"{what}: '{source.name}.{out.name}' is {out.causality}, not an output")
        if inp.causality != "input":
            raise InputError(f"{what}: '{sink.name}.{inp.name}' is {inp.causality}, not an input")
        if out.type != inp.type:
            raise InputError(f"{what}: type mismatch, {out.type} output to {inp.type} input")
        if out.type == "String":
            raise InputError(f"{what}: String connections are not supported")
        # units must agree where both ends declare one (a Signal FMU exists per unit)
        if out.type == "Real" and out.unit and inp.unit and out.unit != inp.unit:
            raise InputError(f"{what}: unit mismatch, '{out.unit}' output to '{inp.unit}' input")
        key = (sink.name, inp.name)
        if key in driven:
            raise InputError(f"input '{sink.name}.{inp.name}' is driven twice: by "
                             f"{driven[key]} and by {connection}")
        driven[key] = str(connection)
        sink.inputs.append((inp, source, source.outputs.index(out)))

    boundary = _system_connections(system, by_name, driven)

    # without a name, SystemStructure.ssd's bindings all apply in order (SSP 1.0); a name
    # picks a variant NAME.ssd or, in archives binding several named sets, that binding alone
    # a path to an .ssv file instead of a name: its values over the first set's
    chosen = parameter_set if parameter_set is not None else system.default_parameter_set
    if parameter_set is not None and parameter_set not in system.parameter_sets \
            and str(parameter_set).endswith(".ssv") and Path(parameter_set).is_file():
        bound = {**system.default_values, **read_parameter_file(parameter_set)}
    elif parameter_set is not None and chosen not in system.parameter_sets:
        available = ", ".join(sorted(system.parameter_sets)) or "none"
        raise InputError(f"parameter set '{chosen}' does not exist (available: {available}; or give "
                         "the path of an .ssv file)")
    else:
        bound = system.parameter_sets[parameter_set] if parameter_set is not None else system.default_values
    for (component, name), value in bound.items():
        what = f"parameter set '{chosen}'" if chosen is not None else "the parameter bindings"
        if component not in by_name:
            raise InputError(f"{what}: unknown component '{component}'")
        variable = settable(by_name[component], name, what)
        by_name[component].start_values[name] = bound_value(by_name[component], variable, value,
                                                            f"{what}: {component}.{name}")
    parsed_overrides = {}
    for target, value in overrides.items():
        text = f"{target}={value}"
        component, name, _ = parse_override(text)
        if component not in by_name:
            raise InputError(f"--set '{text}': unknown component '{component}'")
        variable = settable(by_name[component], name, f"--set '{text}'")
        by_name[component].start_values[name] = parse_value(variable, value, f"--set '{text}'")
        parsed_overrides[f"{component}.{name}"] = by_name[component].start_values[name]
    _rates(components, system, hints, {tuple(k.split(".", 1)) for k in parsed_overrides}, total_ticks)
    for text in record:
        component, dot, name = text.partition(".")
        if component not in by_name or name not in by_name[component].variables:
            raise InputError(f"--record '{text}': no such component variable")
        variable = by_name[component].variables[name]
        if variable.type == "String":
            raise InputError(f"--record '{text}': String variables are not recorded")
        if variable not in by_name[component].recorded:
            by_name[component].recorded.append(variable)

    drives = resolve(signals, by_name, driven)
    for drive in drives:
        drive.component.drives.append(drive)
    passes = []
    if algorithm == FEEDTHROUGH:
        loop = _find_loop(components)
        if loop:
            raise InputError("algebraic loop through direct feedthrough: " + " -> ".join(loop))
        passes = _feedthrough_passes(components)
    return Plan(system, components, system.base_step, system.start_time, stop, algorithm,
                chosen, parsed_overrides, passes, total_ticks, boundary, drives)


def _end(system, by_name, element, connector, what):
    """(component plan, variable) at one end of a connection, checked."""
    component = by_name.get(element)
    if component is None:
        raise InputError(f"{what}: unknown component '{element}'")
    variable = component.variables.get(connector)
    if variable is None:
        raise InputError(f"{what}: component '{element}' has no connector '{connector}'")
    if system.components[element].connectors and connector not in system.components[element].connectors:
        raise InputError(f"{what}: connector '{connector}' is not declared on component '{element}'")
    return component, variable


def _system_connections(system, by_name, driven):
    """The connections between the system's own connectors and its components, checked."""
    found, shown = [], set()
    for connection in system.boundary:
        what = f"connection {connection}"
        if not connection.start_element and not connection.end_element:
            raise InputError(f"{what}: connects the system to itself")
        inward = not connection.start_element
        name, element, connector = ((connection.start_connector, connection.end_element, connection.end_connector)
                                    if inward else
                                    (connection.end_connector, connection.start_element, connection.start_connector))
        kind = "input" if inward else "output"
        if name not in system.connectors:
            raise InputError(f"{what}: the system declares no connector '{name}'")
        declared_kind, declared_type, unit = system.connectors[name]
        if declared_kind != kind:
            raise InputError(f"{what}: system connector '{name}' is declared '{declared_kind}', "
                             f"but the connection makes it an {kind}")
        component, variable = _end(system, by_name, element, connector, what)
        if variable.causality != kind:
            raise InputError(f"{what}: '{element}.{connector}' is {variable.causality}, not an {kind}")
        if declared_type is not None and declared_type != variable.type:
            raise InputError(f"{what}: type mismatch, system connector '{name}' is {declared_type}, "
                             f"'{element}.{connector}' is {variable.type}")
        if variable.type == "String":
            raise InputError(f"{what}: String connections are not supported")
        if variable.type == "Real" and unit and variable.unit and unit != variable.unit:
            raise InputError(f"{what}: unit mismatch, system connector '{name}' in '{unit}', "
                             f"'{element}.{connector}' in '{variable.unit}'")
        if inward:
            key = (element, connector)
            if key in driven:
                raise InputError(f"input '{element}.{connector}' is driven twice: by {driven[key]} and by {connection}")
            driven[key] = str(connection)
        elif name in shown:
            raise InputError(f"{what}: system output '{name}' is connected twice")
        else:
            shown.add(name)
        found.append(SystemConnection(name, kind, component, variable))
    return found
