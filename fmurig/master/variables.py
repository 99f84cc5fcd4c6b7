"""What an FMU declares, as the plan uses it: its model description (checked before it is
read), its variables (type, causality, unit, bounds, enumeration items) and which inputs
each output depends on directly.

FMI 2.0 and FMI 3.0 co-simulation FMUs are read alike: an FMI 3.0 variable gets the name of
the FMI 2.0 type the master moves it as (Float64 → Real, Int32 → Integer; Boolean and
String keep theirs), and the independent variable is not one the plan connects or sets.
The FMI 3.0 types and forms the master does not move (the other numeric types, Binary,
Clock, Enumeration, arrays) are refused, naming the variable."""
from dataclasses import dataclass

from fmurig.master.archive import read_entry
from fmurig.master.errors import InputError
from fmurig.master.files import plain_name
from fmurig.master.descriptions import read_model_description


FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


@dataclass
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: str = None
    minimum: float = None
    maximum: float = None
    items: dict = None        # an Enumeration's item names -> values


def model_description(component):
    """The checked FMI 2.0 co-simulation model description of a system's component."""
    try:
        data = read_entry(component.fmu, "modelDescription.xml", f"component '{component.name}'")
    except KeyError:
        raise InputError(f"component '{component.name}': the FMU has no modelDescription.xml") from None
    try:
        md = read_model_description(data, f"component '{component.name}': modelDescription.xml")
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"component '{component.name}': unreadable model description ({exc})") from None
    if md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None:
        raise InputError(f"component '{component.name}': not an FMI 2.0 or 3.0 co-simulation FMU")
    plain_name(md.coSimulation.modelIdentifier, f"component '{component.name}': modelIdentifier")
    if md.fmiVersion == "3.0":
        for v in md.modelVariables:
            if v.causality != "independent" and (v.type not in FMI3_TYPES or getattr(v, "dimensions", None)):
                raise InputError(f"component '{component.name}': variable '{v.name}' is an FMI 3.0 "
                                 f"{'array' if getattr(v, 'dimensions', None) else v.type}; the master moves "
                                 "scalar Float64, Int32, Boolean and String variables")
    return md


def number_or_none(text):
    """A number attribute of the model description, or None when absent or unreadable."""
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None


def _items(variable):
    if variable.type != "Enumeration" or variable.declaredType is None:
        return None
    return {item.name: int(item.value) for item in variable.declaredType.items}


def variables_of(md):
    """{name: Variable} of a model description (FMI 3.0 types by their FMI 2.0 names)."""
    return {v.name: Variable(v.name, v.valueReference, FMI3_TYPES.get(v.type, v.type), v.causality, v.variability,
                             getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType else None),
                             number_or_none(v.min), number_or_none(v.max), _items(v))
            for v in md.modelVariables if v.causality != "independent"}


def dependencies(md, variables):
    """(outputs exchanged, {output: [inputs it depends on directly]})."""
    depends = {}
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    listed = {u.variable.name: u for u in md.outputs}
    for v in outputs:
        unknown = listed.get(v.name)
        if unknown is None or unknown.dependencies is None:
            # FMI 2.0: without a dependencies attribute the output may depend on every input
            depends[v.name] = [n for n, x in variables.items() if x.causality == "input"]
        else:
            depends[v.name] = [d.name for d in unknown.dependencies if d.causality == "input"]
    # String outputs are neither exchanged nor recorded: the stepping loop moves numbers
    return [variables[v.name] for v in outputs if v.type != "String"], depends
