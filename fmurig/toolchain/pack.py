"""Packing the system sources under `fmurig/systems/` into self-contained `.ssp` archives.

A source is `fmurig/systems/<system>/SystemStructure.ssd` (components with `source=
"resources/<FMU>.fmu"`, connectors, connections, OSP annotations) plus parameter sets
`fmurig/systems/<system>/<set>.ssv`, each one `ssv:ParameterSet` whose parameters are named
`<component>.<variable>`. The archive holds the FMUs under `resources/`, the SSD binding
the `nominal` set inline to each component it concerns, and for every other set a variant
SSD `<set>.ssd` binding that set alone: SSP 1.0 applies all bindings of an SSD, so each
file means exactly one set, in any tool. Every component gets its `type`, every Real
connector the unit of its FMU variable (defined in the SSD's `ssd:Units`).

Every SSD also carries OMSimulator's own annotation on the system (a fixed-step master at
the base step), which its importer requires and other tools ignore. OMSimulator refuses
any annotation inside a component, where the OSP step-size hints live, so each system is
also packed as `single-rate/<system>.ssp`: the same archive without the hints, every
component at the base step — the same system, since every sampled FMU keeps its own rate.
"""
import copy
from pathlib import Path

from lxml import etree

from fmpy import read_model_description

from fmurig.master.archive import check_xml, write_reproducible_zip
from fmurig.master.errors import InputError
from fmurig.master.ssp import NS, SSD_NAME
from fmurig.toolchain.model_description import BASE_UNITS

SSD = "{%s}" % NS["ssd"]
SSV = "{%s}" % NS["ssv"]
SSC = "{%s}" % NS["ssc"]
DEFAULT_SET = "nominal"
SINGLE_RATE = "single-rate"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_TAG = "{%s}" % OMS


def _parse(path):
    data = check_xml(path.read_bytes(), str(path))
    return etree.fromstring(data, etree.XMLParser(remove_blank_text=True, resolve_entities=False))


def parameter_sets(folder):
    """[(name, {component: [Parameter elements]})], the default set first."""
    sets = []
    for path in sorted(Path(folder).glob("*.ssv")):
        root = _parse(path)
        by_component = {}
        for parameter in root.findall("ssv:Parameters/ssv:Parameter", NS):
            component, dot, variable = parameter.get("name", "").partition(".")
            if not dot:
                raise InputError(f"{path}: parameter '{parameter.get('name')}' is not "
                                 "named component.variable")
            parameter.set("name", variable)
            by_component.setdefault(component, []).append(parameter)
        sets.append((root.get("name") or path.stem, by_component))
    sets.sort(key=lambda item: (item[0] != DEFAULT_SET, item[0]))
    return sets


def _bound(root, set_name, by_component):
    """A copy of the SSD `root` binding the one set `by_component` inline to every component
    (an empty binding where the set has nothing for it, so the set's name is always there;
    `set_name` None: no binding at all)."""
    root = copy.deepcopy(root)
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        component.set("type", "application/x-fmu-sharedlibrary")
        for existing in component.findall("ssd:ParameterBindings", NS):
            component.remove(existing)
        if set_name is None:
            continue
        parameters_of = by_component.get(component.get("name"), [])
        bindings = etree.Element(SSD + "ParameterBindings")
        binding = etree.SubElement(bindings, SSD + "ParameterBinding")
        values = etree.SubElement(binding, SSD + "ParameterValues")
        parameter_set = etree.SubElement(values, SSV + "ParameterSet", version="1.0", name=set_name)
        parameters = etree.SubElement(parameter_set, SSV + "Parameters")
        for parameter in parameters_of:
            parameters.append(copy.deepcopy(parameter))
        annotations = component.find("ssd:Annotations", NS)
        if annotations is not None:
            annotations.addprevious(bindings)
        else:
            component.append(bindings)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _with_units(root, fmu_dir):
    """Every Real connector of a component gets its FMU variable's unit, and the SSD the
    definitions of the units it uses (SSP 1.0: a connector's unit names one of `ssd:Units`)."""
    used = set()
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        description = read_model_description(str(Path(fmu_dir) / Path(component.get("source")).name), validate=False)
        units = {v.name: v.unit or (v.declaredType.unit if v.declaredType else None)
                 for v in description.modelVariables if v.type == "Real"}
        for connector in component.findall("ssd:Connectors/ssd:Connector", NS):
            real = connector.find("ssc:Real", NS)
            unit = units.get(connector.get("name"))
            if real is not None and unit:
                if real.get("unit") not in (None, unit):
                    raise InputError(f"connector {component.get('name')}.{connector.get('name')}: unit "
                                     f"'{real.get('unit')}' but the FMU variable is in '{unit}'")
                real.set("unit", unit)
    for real in root.iter(SSC + "Real"):
        if real.get("unit"):
            used.add(real.get("unit"))
    for existing in root.findall("ssd:Units", NS):
        root.remove(existing)
    if used:
        definitions = etree.Element(SSD + "Units")
        for name in sorted(used):
            if name not in BASE_UNITS:
                raise InputError(f"unit '{name}' has no entry in fmurig/toolchain/model_description.py")
            unit = etree.SubElement(definitions, SSC + "Unit", name=name)
            etree.SubElement(unit, SSC + "BaseUnit", {k: repr(v) if isinstance(v, float) else str(v)
                                                      for k, v in BASE_UNITS[name].items()})
        anchor = root.find("ssd:Enumerations", NS)
        (anchor if anchor is not None else root.find("ssd:System", NS)).addnext(definitions)
    return root


def _with_omsimulator_information(root, where):
    """OMSimulator's system annotation, first on the system (its Model::getSystemType reads
    only the first): a weakly coupled system with the fixed-step master `oms-ma` at the
    base step."""
    base = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation"
                     "[@type='com.opensimulationplatform']/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    if base is None:
        raise InputError(f"{where}: no base step (osp:FixedStepAlgorithm baseStepSize)")
    system = root.find("ssd:System", NS)
    annotations = system.find("ssd:Annotations", NS)
    if annotations is None:
        annotations = etree.SubElement(system, SSD + "Annotations")
    annotation = etree.Element(SSC + "Annotation", type="org.openmodelica")
    annotations.insert(0, annotation)
    information = etree.SubElement(etree.SubElement(annotation, OMS_TAG + "Annotations", nsmap={"oms": OMS}),
                                   OMS_TAG + "SimulationInformation")
    etree.SubElement(information, OMS_TAG + "FixedStepMaster", description="oms-ma",
                     stepSize=base.get("baseStepSize"), relativeTolerance="0.0001")
    return root


def _without_step_hints(root):
    """A copy of `root` without component annotations (the OSP step-size hints)."""
    root = copy.deepcopy(root)
    for annotations in root.findall("ssd:System/ssd:Elements/ssd:Component/ssd:Annotations", NS):
        annotations.getparent().remove(annotations)
    return root


def pack_system(folder, fmu_dir, target, single_rate_target=None):
    """Write the archive of the system source `folder` to `target` (and its form without
    step-size hints to `single_rate_target`); returns the paths written."""
    folder = Path(folder)
    root = _with_omsimulator_information(_with_units(_parse(folder / SSD_NAME), fmu_dir), folder / SSD_NAME)
    sets = parameter_sets(folder)
    components = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    known = {c.get("name") for c in components}
    for set_name, by_component in sets:
        for component in by_component:
            if component not in known:
                raise InputError(f"{folder}: parameter set '{set_name}' names unknown component '{component}'")
    if sets and sets[0][0] != DEFAULT_SET:
        raise InputError(f"{folder}: no {DEFAULT_SET}.ssv: the set SystemStructure.ssd binds")
    for set_name, _ in sets[1:]:
        if set_name == SSD_NAME[:-4]:
            raise InputError(f"{folder}: a parameter set may not be named '{set_name}'")
    resources = {}
    for source in sorted({c.get("source") for c in components}):
        fmu = Path(fmu_dir) / Path(source).name
        if not source.startswith("resources/") or not fmu.is_file():
            raise InputError(f"{folder}: component source '{source}' is not a built FMU "
                             f"(looked for {fmu})")
        resources[source] = fmu.read_bytes()
    written = []
    forms = [(root, target)] + ([(_without_step_hints(root), single_rate_target)] if single_rate_target else [])
    for form, path in forms:
        entries = {SSD_NAME: _bound(form, DEFAULT_SET if sets else None, sets[0][1] if sets else {})}
        for set_name, by_component in sets[1:]:
            entries[f"{set_name}.ssd"] = _bound(form, set_name, by_component)
        entries.update(resources)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        written.append(write_reproducible_zip(Path(path), entries))
    return written
