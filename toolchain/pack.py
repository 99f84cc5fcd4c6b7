"""Packing the system sources under `ssp/` into self-contained `.ssp` archives.

A source is `ssp/<system>/SystemStructure.ssd` (components with `source=
"resources/<FMU>.fmu"`, connectors, connections, OSP annotations) plus parameter sets
`ssp/<system>/<set>.ssv`, each one `ssv:ParameterSet` whose parameters are named
`<component>.<variable>`. The archive holds the FMUs under `resources/` and the SSD
with every set bound inline to each component it concerns, `nominal` first: libcosim
applies each component's first binding by default, and fmpy reads inline sets.
"""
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


def pack_system(folder, fmu_dir, target):
    """Write the archive of the system source `folder` to `target`."""
    folder = Path(folder)
    root = _parse(folder / SSD_NAME)
    sets = parameter_sets(folder)
    sources = set()
    for component in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        name = component.get("name")
        sources.add(component.get("source"))
        for existing in component.findall("ssd:ParameterBindings", NS):
            component.remove(existing)
        if not sets:
            continue   # SSP 1.0 wants at least one binding inside ParameterBindings
        bindings = etree.Element(SSD + "ParameterBindings")
        for set_name, by_component in sets:
            binding = etree.SubElement(bindings, SSD + "ParameterBinding")
            values = etree.SubElement(binding, SSD + "ParameterValues")
            parameter_set = etree.SubElement(values, SSV + "ParameterSet", version="1.0", name=set_name)
            parameters = etree.SubElement(parameter_set, SSV + "Parameters")
            for parameter in by_component.get(name, []):
                parameters.append(parameter)
        annotations = component.find("ssd:Annotations", NS)
        if annotations is not None:
            annotations.addprevious(bindings)
        else:
            component.append(bindings)
    known = {c.get("name") for c in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)}
    for set_name, by_component in sets:
        for component in by_component:
            if component not in known:
                raise InputError(f"{folder}: parameter set '{set_name}' names unknown component '{component}'")
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    entries = {SSD_NAME: etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)}
    for source in sorted(sources):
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
