"""`fmurig export`: a whole multi-rate system as one FMI 2.0 co-simulation FMU.

The master's planner (`orchestrator.build_plan`) lays the system out — components, value
references, connections, step multiples, the feedthrough pass order, the chosen parameter
set's start values — and this module writes that plan as `resources/plan.txt` (one record
per line, reals as C99 hex floats, no XML to parse), unpacks every component's FMU under
`resources/fmus/<FMU>/`, and compiles the binary from the master's own tick loop
(`orchestrator/stepping.c`) and the loader `toolchain/export_loader.c`. The exported FMU
runs the system with the master's semantics; see docs/master_timing.md.

Its interface: the outputs named with `expose` (`COMP.VAR`; default: every component
output), inputs no connection drives when exposed, and, as parameters named `COMP.VAR`,
everything the system's parameter sets set, with the chosen set's values as starts.
Outputs change only in fmi2DoStep, so none depends directly on an input.
"""
import hashlib
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from orchestrator import FEEDTHROUGH, InputError, build_plan, load_system, resolve_system
from orchestrator.native import CompileError, compile_library
from orchestrator.archive import write_reproducible_zip
from toolchain.build import ROOT, SHIM_SOURCES, _dependencies, _fmi_headers, _indent, _unit_definitions, _version

LOADER_SOURCE = Path(__file__).with_name("export_loader.c")
STEPPING_SOURCE = ROOT / "orchestrator" / "stepping.c"
TYPE_CODES = {"Real": 0, "Integer": 1, "Enumeration": 1, "Boolean": 2}
FMI_TYPES = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}


def _hex(value, type_name):
    return float(value).hex() if type_name == "Real" else str(int(value))


def _start_of(component, name):
    variable = next(v for v in component.model.modelVariables if v.name == name)
    if variable.start is None:
        return 0.0
    if variable.type == "Boolean":
        return 1.0 if str(variable.start).lower() in ("true", "1") else 0.0
    return float(variable.start)


def _exposures(plan, expose):
    """[(component plan, variable, kind 'o' or 'i')] named by `expose` (or every output)."""
    by_name = {c.name: c for c in plan.components}
    driven = {(c.name, v.name) for c in plan.components for v, _, _ in c.inputs}
    if not expose:
        return [(c, v, "o") for c in plan.components for v in c.outputs]
    chosen = []
    for text in expose:
        component, dot, name = text.partition(".")
        if component not in by_name or name not in by_name[component].variables:
            raise InputError(f"--expose '{text}': no such component variable")
        variable = by_name[component].variables[name]
        if variable.causality == "output" and variable in by_name[component].outputs:
            chosen.append((by_name[component], variable, "o"))
        elif variable.causality == "input" and (component, name) not in driven:
            chosen.append((by_name[component], variable, "i"))
        else:
            raise InputError(f"--expose '{text}': only outputs and inputs that no connection drives "
                             f"can be exposed ('{name}' is {variable.causality}"
                             + (", driven by a connection" if (component, name) in driven else "") + ")")
    return chosen


def _plan_text(plan, exposures, parameters):
    offsets, total = {}, 0
    for c in plan.components:
        offsets[c.index] = total
        total += len(c.outputs)
    lines = ["fmurig-export 1", f"base_step {plan.base_step.hex()}", f"start_time {plan.start_time.hex()}"]
    extra = {}
    for c, v, kind in exposures:
        if kind == "i":
            extra[(c.index, v.name)] = total + len(extra)
    lines.append(f"components {len(plan.components)} {total + len(extra) + 1}")
    for c in plan.components:
        md = c.model
        lines.append(f"component {c.index} {c.name} {md.coSimulation.modelIdentifier} {md.guid} {c.step_multiple} "
                     f"{len(c.outputs)} {int(c.feedthrough)} fmus/{Path(c.fmu).stem}")
        for position, v in enumerate(c.outputs):
            lines.append(f"output {c.index} {TYPE_CODES[v.type]} {v.vr} {position} {v.name}")
        for v, source, position in c.inputs:
            lines.append(f"input {c.index} {TYPE_CODES[v.type]} {v.vr} {offsets[source.index] + position}")
        for name, place in ((n, p) for (i, n), p in extra.items() if i == c.index):
            v = c.variables[name]
            lines.append(f"input {c.index} {TYPE_CODES[v.type]} {v.vr} {place}")
        starts = dict(c.start_values)
        starts.update({v.name: value for (comp, v, value) in parameters if comp is c and v.name not in starts})
        for name, value in starts.items():
            v = c.variables[name]
            lines.append(f"start {c.index} {TYPE_CODES[v.type]} {v.vr} {_hex(value, 'Real')}")
    passes = plan.passes if plan.algorithm == FEEDTHROUGH else []
    lines.append(f"passes {len(passes)} " + " ".join(map(str, passes)))
    vr = 0
    variables = []
    for c, v, kind in exposures:
        place = offsets[c.index] + c.outputs.index(v) if kind == "o" else extra[(c.index, v.name)]
        start = _start_of(c, v.name)
        lines.append(f"exposed {kind} {vr} {TYPE_CODES[v.type]} {place} {float(start).hex()} {c.index} {v.vr}")
        variables.append((vr, kind, c, v, start))
        vr += 1
    for c, v, value in parameters:
        lines.append(f"exposed p {vr} {TYPE_CODES[v.type]} -1 {float(value).hex()} {c.index} {v.vr}")
        variables.append((vr, "p", c, v, value))
        vr += 1
    return "\n".join(lines) + "\n", variables


def _parameters(plan, description):
    """(component plan, variable, start) for everything the system's parameter sets set."""
    by_name = {c.name: c for c in plan.components}
    names = []
    for values in description.parameter_sets.values():
        for key in values:
            if key not in names:
                names.append(key)
    found = []
    for component, name in names:
        c = by_name[component]
        value = c.start_values.get(name)
        found.append((c, c.variables[name], float(value) if value is not None else _start_of(c, name)))
    return found


def _model_description(system_name, guid, plan, variables):
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=system_name, guid=guid,
                      description=f"The system {system_name} as one FMU (fmurig export: every component at its "
                      f"own step, {plan.algorithm} semantics)", author="fmurig", version=_version(),
                      generationTool="fmurig export", variableNamingConvention="structured")
    ET.SubElement(root, "CoSimulation", modelIdentifier=system_name, needsExecutionTool="true",
                  canHandleVariableCommunicationStepSize="true", canBeInstantiatedOnlyOncePerProcess="false",
                  canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="false",
                  canSerializeFMUstate="false")
    units = {v.unit for _, _, _, v, _ in variables if v.type == "Real" and v.unit}
    root.append(_unit_definitions(units))
    ET.SubElement(root, "DefaultExperiment", startTime=repr(plan.start_time), stopTime=repr(plan.stop_time),
                  stepSize=repr(plan.base_step))
    model_variables = ET.SubElement(root, "ModelVariables")
    descriptions = {}
    for c in plan.components:
        for v in c.model.modelVariables:
            descriptions[(c.name, v.name)] = v.description or v.name
    for vr, kind, c, v, start in variables:
        causality = {"o": "output", "i": "input", "p": "parameter"}[kind]
        variability = "fixed" if kind == "p" else "continuous" if v.type == "Real" else "discrete"
        sv = ET.SubElement(model_variables, "ScalarVariable", name=f"{c.name}.{v.name}", valueReference=str(vr),
                           description=f"{c.name}: {descriptions[(c.name, v.name)]}", causality=causality,
                           variability=variability)
        element = ET.SubElement(sv, FMI_TYPES[v.type])
        if v.type == "Real" and v.unit:
            element.set("unit", v.unit)
        if kind != "o":
            element.set("start", repr(float(start)) if v.type == "Real" else
                        ("true" if start else "false") if v.type == "Boolean" else str(int(start)))
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    indices = [position for position, (_, kind, *_) in enumerate(variables, start=1) if kind != "o"]
    for position, (_, kind, *_) in enumerate(variables, start=1):
        if kind == "o":
            ET.SubElement(outputs, "Unknown", _dependencies(position, []))
            ET.SubElement(initial, "Unknown", _dependencies(position, indices))
    _indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def export(system, parameter_set=None, algorithm=FEEDTHROUGH, expose=(), output=None):
    """Write `system` as one FMU (default `fmus/<system>.fmu`); returns its path."""
    path = resolve_system(system)
    with tempfile.TemporaryDirectory(prefix="fmurig_export_") as temp:
        description = load_system(path, temp)
        plan = build_plan(description, parameter_set, algorithm=algorithm)
        exposures = _exposures(plan, expose)
        parameters = _parameters(plan, description)
        if not exposures:
            raise InputError(f"{description.name}: nothing to expose")
        plan_text, variables = _plan_text(plan, exposures, parameters)
        entries = {"resources/plan.txt": plan_text.encode()}
        for c in plan.components:
            with zipfile.ZipFile(c.fmu) as inner:
                for item in inner.infolist():
                    if not item.is_dir():
                        entries[f"resources/fmus/{Path(c.fmu).stem}/{item.filename}"] = inner.read(item)
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in (LOADER_SOURCE, STEPPING_SOURCE, *SHIM_SOURCES)))
        for name in sorted(entries):
            digest.update(name.encode() + b"\0" + entries[name])
        guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"fmurig-export:{description.name}:{digest.hexdigest()}"))
        identifier = description.name
        entries["modelDescription.xml"] = _model_description(identifier, guid, plan, variables)
        try:
            binary = compile_library([LOADER_SOURCE, STEPPING_SOURCE], Path(temp) / f"{identifier}.so",
                                     [f'-DEXPORT_GUID="{guid}"', f"-I{_fmi_headers()}", f"-I{ROOT / 'fmucore'}",
                                      "-ldl", "-lm"])
        except CompileError as exc:
            raise InputError(str(exc)) from None
        entries[f"binaries/linux64/{identifier}.so"] = binary.read_bytes()
        target = Path(output) if output else Path("fmus") / f"{identifier}.fmu"
        target.parent.mkdir(parents=True, exist_ok=True)
        return write_reproducible_zip(target, entries)
