"""Packing the system sources under `ssp/` into self-contained `.ssp` archives.

A source is `ssp/<system>/SystemStructure.ssd` (components with `source=
"resources/<FMU>.fmu"`, connectors, connections, OSP annotations) plus parameter sets
`ssp/<system>/<set>.ssv`, each one `ssv:ParameterSet` whose parameters are named
`<component>.<variable>`. The archive holds the FMUs under `resources/`, the SSD binding
the `nominal` set inline to each component it concerns, and for every other set a variant
SSD `<set>.ssd` binding that set alone: SSP 1.0 applies all bindings of an SSD, so each
file means exactly one set, in any tool. Every component gets its `type`.
"""
import copy
from pathlib import Path

from lxml import etree

from orchestrator.archive import check_xml, write_reproducible_zip
from orchestrator.errors import InputError
from orchestrator.ssp import NS, SSD_NAME

SSD = "{%s}" % NS["ssd"]
SSV = "{%s}" % NS["ssv"]
DEFAULT_SET = "nominal"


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
    """A copy of the SSD `root` binding the one set `by_component` inline."""
    root = copy.deepcopy(root)
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        component.set("type", "application/x-fmu-sharedlibrary")
        for existing in component.findall("ssd:ParameterBindings", NS):
            component.remove(existing)
        parameters_of = by_component.get(component.get("name"), [])
        if not parameters_of:
            continue   # SSP 1.0 wants at least one parameter inside a binding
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


def pack_system(folder, fmu_dir, target):
    """Write the archive of the system source `folder` to `target`."""
    folder = Path(folder)
    root = _parse(folder / SSD_NAME)
    sets = parameter_sets(folder)
    components = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    known = {c.get("name") for c in components}
    for set_name, by_component in sets:
        for component in by_component:
            if component not in known:
                raise InputError(f"{folder}: parameter set '{set_name}' names unknown component '{component}'")
    if sets and sets[0][0] != DEFAULT_SET:
        raise InputError(f"{folder}: no {DEFAULT_SET}.ssv: the set SystemStructure.ssd binds")
    entries = {SSD_NAME: _bound(root, DEFAULT_SET, sets[0][1] if sets else {})}
    for set_name, by_component in sets[1:]:
        if set_name == SSD_NAME[:-4]:
            raise InputError(f"{folder}: a parameter set may not be named '{set_name}'")
        entries[f"{set_name}.ssd"] = _bound(root, set_name, by_component)
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    for source in sorted({c.get("source") for c in components}):
        fmu = Path(fmu_dir) / Path(source).name
        if not source.startswith("resources/") or not fmu.is_file():
            raise InputError(f"{folder}: component source '{source}' is not a built FMU "
                             f"(looked for {fmu})")
        entries[source] = fmu.read_bytes()
    return write_reproducible_zip(target, entries)


def pack_all(source_root, fmu_dir, log=print):
    """Pack every system under `source_root` into `fmu_dir/<system>.ssp`."""
    built = []
    for folder in sorted(p.parent for p in Path(source_root).glob(f"*/{SSD_NAME}")):
        built.append(pack_system(folder, fmu_dir, Path(fmu_dir) / f"{folder.name}.ssp"))
        log(f"packed {built[-1]}")
    return built
