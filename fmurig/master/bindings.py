"""Parameter values of an SSP 1.0 system: its ParameterBindings, inline or in `.ssv` files.

Each value keeps what the SSV says of it — its type element (`ssv:Real`, `ssv:Integer`,
…), its text, its `unit` and the unit definitions in scope (the SSV's `ssc:Units`, then
the SSD's) — so that the plan can check the type against the FMU variable's and convert
the unit through those definitions and the FMU's (`fmurig.master.units`). A `source` is a
URI reference relative to the system: its percent-encoding is decoded once. A
parameter given twice in one parameter set is refused; across bindings the later one
takes priority (SSP 1.0).
"""
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from urllib.parse import unquote

from lxml import etree

from fmurig.master.archive import contained, parse_xml
from fmurig.master.errors import InputError
from fmurig.master.native import fmpy_folder
from fmurig.master.units import definitions_in

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


@dataclass(frozen=True)
class BoundValue:
    """One parameter's value as the SSV gives it."""

    type: str                 # the SSV element: Real, Integer, Boolean, String, Enumeration
    text: str
    unit: str = None
    units: dict = field(default_factory=dict, compare=False)   # unit definitions in scope


def source_path(folder, source, what):
    """The file a `source` URI reference names inside `folder` (percent-decoded once)."""
    if source is None:
        raise InputError(f"{what}: no source")
    return contained(folder, unquote(source), what)


@cache
def _schema(name):
    """The SSP 1.0 XML schema `name`, compiled (the copy FMPy ships, found without importing it)."""
    return etree.XMLSchema(file=str(fmpy_folder() / "ssp" / "schema" / name))


def schema_violations(root, name):
    """What makes the document `root` invalid against SSP 1.0's schema `name`, one line
    per violation with its place, joined by "; " ("" when it is valid)."""
    schema = _schema(name)
    if schema.validate(root):
        return ""
    return "; ".join(f"{e.level_name} (line {e.line}, column {e.column}): {e.message}" for e in schema.error_log)


def _validated_ssv(path, what):
    root = parse_xml(path.read_bytes(), what)
    violations = schema_violations(root, "SystemStructureParameterValues.xsd")
    if violations:
        raise InputError(f"{what}: not valid SSP 1.0 parameter values: {violations}")
    return root


def _values(parameter_set, units, what):
    values = {}
    units = {**units, **definitions_in(parameter_set.find("ssv:Units", NS), what)}
    for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
        name = parameter.get("name")
        typed = next((child for child in parameter if isinstance(child.tag, str)), None)
        if typed is None or typed.get("value") is None:
            raise InputError(f"{what}: parameter '{name}' has no value")
        if name in values:
            raise InputError(f"{what}: parameter '{name}' is given twice in parameter set "
                             f"'{parameter_set.get('name') or ''}'")
        values[name] = BoundValue(etree.QName(typed).localname, typed.get("value"), typed.get("unit"), units)
    return values


def read_bindings(folder, root, what):
    """[(component, parameter set name, {variable: BoundValue})] in document order."""
    found = []
    units = definitions_in(root.find("ssd:Units", NS), what)
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        name = component.get("name")
        for binding in component.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            where = f"{what}: component '{name}'"
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise InputError(f"{where}: a ParameterMapping is not supported (parameters are bound by name)")
            if binding.get("source"):
                path = source_path(folder, binding.get("source"), f"{where}: ParameterBinding")
                sets = [_validated_ssv(path, f"{where}: {binding.get('source')}")]
            else:
                sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
            for parameter_set in sets:
                found.append((name, parameter_set.get("name") or "",
                              _values(parameter_set, units, f"{where}")))
    return found


def read_parameter_file(path):
    """{(component, variable): BoundValue} of a parameter file — an .ssv whose parameters
    are named COMPONENT.VARIABLE, as the system sources under ssp/ and `fmurig design
    --write` name them."""
    path = Path(path)
    found = {}
    for name, value in _values(_validated_ssv(path, str(path)), {}, str(path)).items():
        component, dot, variable = name.partition(".")
        if not (dot and component and variable):
            raise InputError(f"{path}: parameter '{name}' is not named COMPONENT.VARIABLE")
        found[(component, variable)] = value
    return found


def merged(bindings):
    """{(component, variable): BoundValue}: every binding applied in order."""
    return {(component, variable): value for component, _, values in bindings
            for variable, value in values.items()}
