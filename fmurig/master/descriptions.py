"""Reading an FMU's modelDescription.xml (FMI 2.0 and FMI 3.0) into the objects the master
uses, with FMPy's names for them (`modelVariables`, `coSimulation`, `unitDefinitions`, …,
fmpy.model_description), so that any FMI tool's reader of the same file says the same.

The run path reads descriptions here, not with FMPy: importing FMPy imports numpy, which
alone is a third of a run's start-up. The reading follows FMI 2.0 §2.2 and FMI 3.0 §2.4:
a variable's `causality` defaults to local, its `variability` to continuous (FMI 3.0:
fixed for parameters, continuous for floats, discrete otherwise) and its `initial` to the
standard's default for the pair, a pair with no default being an error; FMI 2.0's
ModelStructure names variables by index from 1, FMI 3.0's by value reference; an FMI 3.0
alias is one more variable with its original's value reference. A description of another
standard (FMI 1.0) gives its version only. Errors are ValueError naming the variable or
place (or what int() and float() say of a malformed number)."""
from fmurig.master.archive import parse_xml

_INITIAL = {
    "constant": {"output": "exact", "local": "exact"},
    "fixed": {"structuralParameter": "exact", "parameter": "exact", "calculatedParameter": "calculated",
              "local": "calculated"},
    "tunable": {"structuralParameter": "exact", "parameter": "exact", "calculatedParameter": "calculated",
                "local": "calculated"},
    "discrete": {"input": "exact", "output": "calculated", "local": "calculated"},
    "continuous": {"input": "exact", "output": "calculated", "local": "calculated", "independent": None},
}
_FMI2_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_FMI3_TYPE_DEFINITIONS = {f"{name}Type" for name in (
    "Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
    "Boolean", "String", "Binary", "Enumeration")}
_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_PARAMETERS = {"parameter", "calculatedParameter", "structuralParameter"}


class Described:
    """Attributes by keyword: what one element of the description says."""

    def __init__(self, **attributes):
        self.__dict__.update(attributes)

    def __repr__(self):
        return f"{type(self).__name__}({getattr(self, 'name', '')!r})"


class ModelDescription(Described):
    pass


class ModelVariable(Described):
    pass


def _flag(element, name):
    return element.get(name) in ("true", "1")


def _co_simulation(root, fmi3):
    element = root.find("CoSimulation")
    if element is None:
        return None
    state = "FMUState" if fmi3 else "FMUstate"
    return Described(modelIdentifier=element.get("modelIdentifier"),
                     canHandleVariableCommunicationStepSize=_flag(element, "canHandleVariableCommunicationStepSize"),
                     canGetAndSetFMUstate=_flag(element, f"canGetAndSet{state}"),
                     canSerializeFMUstate=_flag(element, f"canSerialize{state}"),
                     providesDirectionalDerivative=_flag(element, "providesDirectionalDerivative"),
                     canBeInstantiatedOnlyOncePerProcess=_flag(element, "canBeInstantiatedOnlyOncePerProcess"),
                     canNotUseMemoryManagementFunctions=_flag(element, "canNotUseMemoryManagementFunctions"),
                     canInterpolateInputs=_flag(element, "canInterpolateInputs"),
                     maxOutputDerivativeOrder=int(element.get("maxOutputDerivativeOrder", "0")),
                     needsExecutionTool=_flag(element, "needsExecutionTool"))


def _default_experiment(root):
    """Its attributes as written (FMPy's form), or None."""
    element = root.find("DefaultExperiment")
    if element is None:
        return None
    return Described(**{name: element.get(name) for name in ("startTime", "stopTime", "tolerance", "stepSize")})


def _units(root):
    units = []
    for element in root.findall("UnitDefinitions/Unit"):
        base = element.find("BaseUnit")
        base_unit = None
        if base is not None:
            base_unit = Described(**{e: int(base.get(e, "0")) for e in _EXPONENTS},
                                  factor=float(base.get("factor", "1")), offset=float(base.get("offset", "0")))
        displays = [Described(name=d.get("name"), factor=float(d.get("factor", "1")),
                              offset=float(d.get("offset", "0"))) for d in element.findall("DisplayUnit")]
        units.append(Described(name=element.get("name"), baseUnit=base_unit, displayUnits=displays))
    return units


def _types(root, fmi3):
    found = {}
    for element in root.findall("TypeDefinitions/*" if fmi3 else "TypeDefinitions/SimpleType"):
        if fmi3:
            if element.tag not in _FMI3_TYPE_DEFINITIONS:
                continue
            kind, attributes = element.tag[:-len("Type")], element
        else:
            attributes = next((child for child in element if isinstance(child.tag, str)), None)
            if attributes is None:
                raise ValueError(f"SimpleType '{element.get('name')}' has no type element")
            kind = attributes.tag
        items = [Described(name=i.get("name"), value=int(i.get("value"))) for i in attributes.findall("Item")]
        found[element.get("name")] = Described(name=element.get("name"), type=kind, unit=attributes.get("unit"),
                                               min=attributes.get("min"), max=attributes.get("max"), items=items)
    return found


def _variable(element, types, fmi3):
    name = element.get("name")
    if fmi3:
        value, kind = element, element.tag
    else:
        value = next((child for child in element if child.tag in _FMI2_TYPES), None)
        if value is None:
            raise ValueError(f'variable "{name}" has no type element')
        kind = value.tag
    declared = value.get("declaredType")
    if declared is not None and declared not in types:
        raise ValueError(f'variable "{name}" has declaredType="{declared}", which is not defined')
    causality = element.get("causality", "local")
    variability = element.get("variability")
    if variability is None:
        if not fmi3 or kind in ("Float32", "Float64"):
            variability = "fixed" if fmi3 and causality in _PARAMETERS else "continuous"
        else:
            variability = "fixed" if causality in _PARAMETERS else "discrete"
    initial = element.get("initial")
    if initial is None:
        try:
            initial = _INITIAL[variability][causality]
        except KeyError:
            raise ValueError(f'variable "{name}" has an illegal combination of causality="{causality}" and '
                             f'variability="{variability}"') from None
    start_element = element.find("Start") if fmi3 and kind in ("Binary", "String") else None
    numeric = kind in ("Real", "Enumeration") or kind.startswith(("Float", "Int", "UInt"))
    return ModelVariable(name=name, valueReference=int(element.get("valueReference")), type=kind,
                         description=element.get("description"), causality=causality, variability=variability,
                         initial=initial,
                         start=start_element.get("value") if start_element is not None else value.get("start"),
                         unit=value.get("unit") if kind in ("Real", "Float32", "Float64") else None,
                         min=value.get("min") if numeric else None, max=value.get("max") if numeric else None,
                         declaredType=types.get(declared), dimensions=element.findall("Dimension") if fmi3 else [])


def _aliases(variables, elements):
    found = []
    for variable, element in zip(variables, elements):
        for alias in element.findall("Alias"):
            found.append(ModelVariable(**{**variable.__dict__, "name": alias.get("name"),
                                          "description": alias.get("description") or variable.description}))
    return found


def _outputs(root, variables, fmi3):
    by_reference = {v.valueReference: v for v in variables}

    def named(text):
        return by_reference[int(text)] if fmi3 else variables[int(text) - 1]

    outputs = []
    for element in root.findall("ModelStructure/Output" if fmi3 else "ModelStructure/Outputs/Unknown"):
        listed = element.get("dependencies")
        try:
            variable = named(element.get("valueReference" if fmi3 else "index"))
            dependencies = None if listed is None else [named(d) for d in listed.split()]
        except (KeyError, IndexError, TypeError):
            raise ValueError(f"ModelStructure line {element.sourceline} names a variable that does not exist") from None
        outputs.append(Described(variable=variable, dependencies=dependencies))
    return outputs


def read_model_description(data, what="modelDescription.xml"):
    """The ModelDescription of modelDescription.xml's bytes (parsed by `archive.parse_xml`,
    which refuses DTDs and entities: check them first)."""
    root = parse_xml(data, what)
    version = root.get("fmiVersion") or ""
    fmi3 = version.startswith("3.")
    if version != "2.0" and not fmi3:   # another standard: only its version is read
        return ModelDescription(fmiVersion=version, coSimulation=None)
    types = _types(root, fmi3)
    listed = root.find("ModelVariables")
    elements = [e for e in (listed if listed is not None else ()) if e.get("name") is not None]
    variables = [_variable(element, types, fmi3) for element in elements]
    outputs = _outputs(root, variables, fmi3)   # by the variables themselves, not their aliases
    if fmi3:
        variables += _aliases(variables, elements)
    return ModelDescription(fmiVersion=version, modelName=root.get("modelName"),
                            guid=root.get("instantiationToken" if fmi3 else "guid"),
                            description=root.get("description"), coSimulation=_co_simulation(root, fmi3),
                            defaultExperiment=_default_experiment(root),
                            unitDefinitions=_units(root), typeDefinitions=list(types.values()),
                            modelVariables=variables, outputs=outputs)
