"""Units: the conversion of a parameter value given in another unit (an SSV `unit`)
through the system's and the FMU's unit definitions (FMI 2.0 §2.2.2; the definitions an
fmurig FMU writes are fmurig/toolchain/model_description.py's)."""

from fmurig.master.errors import InputError

EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"


def _number(text, what):
    from fmurig.master.values import xsd_double

    value = xsd_double(text)
    if value is None:
        raise InputError(f"{what}: '{text}' is not a finite xs:double")
    return value


def definitions_in(units, what):
    """{name: (exponents, factor, offset)} of an SSP `Units` element (or None): a value v in
    the unit is factor·v + offset in SI base units."""
    found = {}
    for unit in [] if units is None else units.findall(f"{SSC}Unit"):
        base = unit.find(f"{SSC}BaseUnit")
        where = f"{what}: unit '{unit.get('name')}'"
        if base is None:
            raise InputError(f"{where}: no BaseUnit")
        exponents = tuple(int(_number(base.get(e, "0"), where)) for e in EXPONENTS)
        found[unit.get("name")] = (exponents, _number(base.get("factor", "1"), where),
                                   _number(base.get("offset", "0"), where))
    return found


def fmu_definitions(model):
    """The same for an FMU's UnitDefinitions (the model description, `fmurig.master.descriptions`), display units
    included: a display value d is (d − offset)/factor in its unit (FMI 2.0 §2.2.2)."""
    found = {}
    for unit in model.unitDefinitions:
        base = unit.baseUnit
        exponents = tuple(getattr(base, e) if base else 0 for e in EXPONENTS)
        factor, offset = (base.factor, base.offset) if base else (1.0, 0.0)
        found[unit.name] = (exponents, factor, offset)
        for display in unit.displayUnits:
            found.setdefault(display.name, (exponents, factor / display.factor,
                                            offset - factor * display.offset / display.factor))
    return found


def convert(value, unit, target, units, what):
    """`value` in `unit` expressed in `target`, both looked up in `units`; InputError
    naming them when a definition is missing or the dimensions differ."""
    if unit == target:
        return value
    missing = [u for u in (unit, target) if u not in units]
    if missing:
        raise InputError(f"{what}: unit '{missing[0]}' is not defined (neither by the system's nor by the "
                         "FMU's unit definitions): the value cannot be converted")
    (dimension, factor, offset), (to_dimension, to_factor, to_offset) = units[unit], units[target]
    if dimension != to_dimension:
        raise InputError(f"{what}: a value in '{unit}' cannot be given to a variable in '{target}' "
                         "(different dimensions)")
    return (factor * value + offset - to_offset) / to_factor
