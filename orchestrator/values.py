"""What a run may set, and how a user's text becomes a value of the variable's FMI type:
parameter-set values, `--set COMPONENT.VARIABLE=VALUE` and `--step-size COMPONENT=SECONDS`,
checked against the variable's causality, type, min/max and FMI's 32-bit Integers."""
import math

from orchestrator.errors import InputError, ValueRefused

INT32 = (-2 ** 31, 2 ** 31 - 1)


def _within_bounds(variable, value, what):
    """`value`, if the FMU's min/max admit it."""
    if variable.minimum is not None and value < variable.minimum:
        raise ValueRefused(f"{what}: {value} is below the minimum {variable.minimum:g} of '{variable.name}'")
    if variable.maximum is not None and value > variable.maximum:
        raise ValueRefused(f"{what}: {value} is above the maximum {variable.maximum:g} of '{variable.name}'")
    return value


def _integer(text):
    if isinstance(text, str) and text.strip().lstrip("+-").isdigit():
        return int(text)
    if isinstance(text, (int, float)) and not isinstance(text, bool) and float(text).is_integer():
        return int(text)
    raise ValueError


def parse_value(variable, text, what):
    """A parameter or override value of the variable's FMI type, within its min/max
    (and, for an Integer, within FMI's 32 bits)."""
    try:
        if variable.type == "Real":
            value = float(text)
            if value != value or value in (float("inf"), float("-inf")):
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
            lowered = str(text).strip().lower()
            if lowered in ("true", "1"):
                return True
            if lowered in ("false", "0"):
                return False
            raise ValueError
        return str(text)
    except (TypeError, ValueError):
        raise InputError(f"{what}: '{text}' is not a valid {variable.type} value") from None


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
