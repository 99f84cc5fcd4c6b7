"""What a run may set, and how a user's text becomes a value of the variable's FMI type:
parameter-set values, `--set COMPONENT.VARIABLE=VALUE` and `--step-size COMPONENT=SECONDS`,
checked against the variable's causality, type, min/max and FMI's 32-bit Integers.

Numbers are read in the XML Schema syntax that FMI and SSP use (xs:double, xs:int,
xs:boolean, surrounding white space allowed): Python's own `float` would also take
`1_000`, `infinity` or non-ASCII digits."""
import math
import re

from fmurig.master.errors import InputError, ValueRefused
from fmurig.master.units import convert, fmu_definitions

INT32 = (-2 ** 31, 2 ** 31 - 1)
_XSD_DOUBLE = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?", re.ASCII)
_XSD_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_XSD_SPACE = " \t\n\r"
DIMENSIONLESS = ((0,) * 8, 1.0, 0.0)


def xsd_double(text):
    """The finite float an xs:double text gives, or None (INF and NaN are not finite)."""
    if not isinstance(text, str) or not _XSD_DOUBLE.fullmatch(text.strip(_XSD_SPACE)):
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def _within_bounds(variable, value, what):
    """`value`, if the FMU's min/max admit it."""
    if variable.minimum is not None and value < variable.minimum:
        raise ValueRefused(f"{what}: {value} is below the minimum {variable.minimum:g} of '{variable.name}'")
    if variable.maximum is not None and value > variable.maximum:
        raise ValueRefused(f"{what}: {value} is above the maximum {variable.maximum:g} of '{variable.name}'")
    return value


def _integer(text):
    if isinstance(text, str) and _XSD_INTEGER.fullmatch(text.strip(_XSD_SPACE)):
        return int(text)
    if isinstance(text, (int, float)) and not isinstance(text, bool) and float(text).is_integer():
        return int(text)
    raise ValueError


def parse_value(variable, text, what):
    """A parameter or override value of the variable's FMI type, within its min/max
    (and, for an Integer, within FMI's 32 bits)."""
    try:
        if variable.type == "Real":
            value = xsd_double(text) if isinstance(text, str) else float(text)
            if value is None or not math.isfinite(value):
                raise ValueError
            return _within_bounds(variable, value, what)
        if variable.type in ("Integer", "Enumeration"):
            value = _integer(text)
            if not INT32[0] <= value <= INT32[1]:
                raise ValueRefused(f"{what}: {value} does not fit an FMI Integer (32 bits: "
                                 f"{INT32[0]} … {INT32[1]})")
            return _within_bounds(variable, value, what)
        if variable.type == "Boolean":
            if isinstance(text, bool):
                return text
            lowered = str(text).strip(_XSD_SPACE)
            if lowered in ("true", "1"):
                return True
            if lowered in ("false", "0"):
                return False
            raise ValueError
        return str(text)
    except (TypeError, ValueError):
        raise InputError(f"{what}: '{text}' is not a valid {variable.type} value") from None


def bound_value(component, variable, value, what):
    """A parameter set's `BoundValue` as a value of `variable`: its SSV type must be the
    variable's, and a value in another unit is converted (or refused when it cannot be)."""
    if value.type != variable.type:
        raise InputError(f"{what}: given as ssv:{value.type}, but the variable is an FMI {variable.type}")
    text = value.text.strip(_XSD_SPACE)
    if variable.type == "Enumeration" and text in (variable.items or {}):
        return _within_bounds(variable, variable.items[text], what)
    if variable.type != "Real" or value.unit is None or value.unit == variable.unit:
        return parse_value(variable, value.text, what)
    number = xsd_double(value.text)
    if number is None:
        raise InputError(f"{what}: '{value.text}' is not a valid Real value")
    units = {"1": DIMENSIONLESS, **fmu_definitions(component.model), **value.units}
    converted = convert(number, value.unit, variable.unit or "1", units, what)
    return _within_bounds(variable, converted, what)


def settable(component, name, what):
    variable = component.variables.get(name)
    if variable is None:
        raise InputError(f"{what}: component '{component.name}' has no variable '{name}'")
    if variable.causality not in ("parameter", "input"):
        raise InputError(f"{what}: '{component.name}.{name}' is {variable.causality}, not a "
                         "parameter or input")
    if variable.variability == "constant":
        raise InputError(f"{what}: '{component.name}.{name}' is a constant")
    return variable


def changeable(component, name, what):
    """A variable a master may change after initialization (FMI 2.0.4 §4.2.4): a tunable
    parameter, or an input no connection drives."""
    variable = settable(component, name, what)
    if variable.causality == "input":
        if any(v.name == name for v, _, _ in component.inputs):
            raise InputError(f"{what}: '{component.name}.{name}' is driven by a connection")
        return variable
    if variable.variability != "tunable":
        raise InputError(f"{what}: '{component.name}.{name}' is a {variable.variability} parameter; after "
                         "initialization FMI lets a master change only tunable parameters and inputs")
    return variable


def parse_override(text):
    """'component.variable=value' -> (component, variable, value text)."""
    target, sep, value = text.partition("=")
    component, dot, variable = target.strip().partition(".")
    if not sep or not dot or not component or not variable or not value.strip():
        raise InputError(f"--set '{text}': expected component.variable=value")
    return component, variable.strip(), value.strip()


def parse_step_size(text):
    """'component=seconds' → (component, seconds)."""
    component, eq, value = text.partition("=")
    try:
        seconds = float(value)
    except ValueError:
        seconds = None
    if not eq or not component or seconds is None:
        raise InputError(f"--step-size '{text}': expected COMPONENT=SECONDS")
    if not math.isfinite(seconds) or seconds <= 0:
        raise InputError(f"--step-size '{text}': the step must be a positive number of seconds")
    return component.strip(), seconds
