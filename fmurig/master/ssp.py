"""Reading an SSP 1.0 system: a zipped `.ssp` archive or an unpacked folder.

The SystemStructure.ssd, checked against SSP 1.0's schema, gives the components, their
connectors, the connections and the parameter sets (inline or `.ssv` by source); the Open
Simulation Platform annotations that libcosim honours give the rates (docs/master_timing.md,
"Rates"):

    component:  <ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint value="0.04"/>
    experiment: <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.001"/></osp:Algorithm>

Archives are checked entry by entry before extraction and XML is refused if it declares
a DTD or entities (`fmurig.master.archive`).
"""
import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from fmurig.master.archive import MAX_TOTAL_BYTES, check_xml, check_zip, extract_zip, parse_xml, read_entry
from fmurig.master.bindings import merged, read_bindings, schema_violations, source_path
from fmurig.master.errors import InputError
from fmurig.master.files import plain_name
from fmurig.master.values import xsd_double

SSD_NAME = "SystemStructure.ssd"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": OSP}
_XML_SUFFIXES = (".ssd", ".ssv", ".ssm", ".ssb")
# component names become result file names: no separators, no dot-only names, bounded
# `--set COMPONENT.VARIABLE` splits at the first dot: a dot in a name cannot be addressed
_COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,127}")


@dataclass
class Component:
    name: str
    source: str
    fmu: Path
    step_hint: float = None
    connectors: dict = field(default_factory=dict)   # name -> (kind, type, unit)


@dataclass
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self):
        start = f"{self.start_element}.{self.start_connector}" if self.start_element else f"system.{self.start_connector}"
        end = f"{self.end_element}.{self.end_connector}" if self.end_element else f"system.{self.end_connector}"
        return f"{start} -> {end}"


@dataclass
class SystemDescription:
    """What an SSP says: components, connections, rates and parameter sets."""

    name: str
    path: Path
    sha256: str
    base_step: float
    start_time: float
    stop_time: float
    components: dict
    connections: list
    parameter_sets: dict       # set name -> {(component, variable): bindings.BoundValue}
    default_parameter_set: str  # the one set SystemStructure.ssd binds, or None
    default_values: dict = field(default_factory=dict)   # every binding of SystemStructure.ssd, in order
    connectors: dict = field(default_factory=dict)   # the system's own: name -> (kind, type, unit)
    boundary: list = field(default_factory=list)     # connections with the system as one end


def _float(text, what):
    value = xsd_double(text)
    if value is None:
        raise InputError(f"{what}: '{text}' is not a finite number (xs:double)")
    return value


def archive_sha256(path):
    """The SHA-256 of an archive's bytes, or of an unpacked folder's names and files; an
    archive over the size limit of any archive (MAX_TOTAL_BYTES) is refused before it is read."""
    digest = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    if sum(item.stat().st_size for item in files) > MAX_TOTAL_BYTES:
        raise InputError(f"{path}: larger than the limit of {MAX_TOTAL_BYTES} bytes of a system")
    for item in files:
        if item != path:
            digest.update(str(item.relative_to(path)).encode())
        with open(item, "rb") as file:
            while chunk := file.read(1 << 20):
                digest.update(chunk)
    return digest.hexdigest()


def _annotations(root):
    """(step hints by component, base step or None) from the OSP annotations."""
    hints = {}
    for element in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        hint = element.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                            "/osp:StepSizeHint", NS)
        if hint is not None:
            name = element.get("name")
            hints[name] = _float(hint.get("value"), f"component '{name}': StepSizeHint")
    base = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation"
                     "[@type='com.opensimulationplatform']/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    base_step = None if base is None else _float(base.get("baseStepSize"), "FixedStepAlgorithm baseStepSize")
    return hints, base_step


def _connectors(element):
    """{connector: (kind, type, unit)} declared on an SSD element (system or component)."""
    found = {}
    for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
        kind_type, unit = None, None
        for child in connector:
            if isinstance(child.tag, str) and child.tag.startswith("{%s}" % NS["ssc"]):
                kind_type = etree.QName(child).localname
                unit = child.get("unit")
                break
        found[connector.get("name")] = (connector.get("kind"), kind_type, unit)
    return found


def _connector_types(root):
    """{component: {connector: (kind, type, unit)}} from the raw SSD."""
    return {element.get("name"): _connectors(element)
            for element in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)}


def _without_bindings(root):
    """The SSD as canonical XML, its parameter bindings left out: what variants share."""
    copy = etree.fromstring(etree.tostring(root))
    for bindings in list(copy.iter(f"{{{NS['ssd']}}}ParameterBindings")):
        bindings.getparent().remove(bindings)
    return etree.tostring(copy, method="c14n")


def _variants(folder, root, path):
    """{name: values} of the variant SSDs beside SystemStructure.ssd: NAME.ssd, the same
    system with other parameter bindings (how fmurig archives carry their other sets)."""
    variants = {}
    main = _without_bindings(root)
    for item in sorted(folder.glob("*.ssd")):
        if item.name == SSD_NAME:
            continue
        variant = parse_xml(item.read_bytes(), f"{path}:{item.name}")
        if _without_bindings(variant) != main:
            raise InputError(f"{path}: {item.name} describes another system than {SSD_NAME}: a variant "
                             "may differ from it only in its parameter bindings")
        variants[item.stem] = merged(read_bindings(folder, variant, f"{path}:{item.name}"))
    return variants


def _elements(root, path):
    """The Component elements of the system; any other element (a nested system, a signal
    dictionary reference) is refused."""
    listed = root.find("ssd:System/ssd:Elements", NS)
    elements = [e for e in (listed if listed is not None else ()) if isinstance(e.tag, str)]
    components = [e for e in elements if e.tag == f"{{{NS['ssd']}}}Component"]
    for element in elements:
        if element not in components:
            raise InputError(f"{path}: element '{element.get('name')}' is not a component "
                             "(nested systems are not supported)")
    return components


def _connections(root):
    found = []
    for element in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS):
        connection = Connection(element.get("startElement"), element.get("startConnector"),
                                element.get("endElement"), element.get("endConnector"))
        if any(isinstance(child.tag, str) and child.tag.endswith("Transformation") for child in element):
            raise InputError(f"connection {connection}: its transformation is not supported "
                             "(a connection carries the value unchanged)")
        found.append(connection)
    return found


def load(path, workdir):
    """Read the system at `path` (.ssp or folder); archives are extracted into `workdir`."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such system archive or folder")
    if path.is_dir():
        folder = path.resolve()
        if not (folder / SSD_NAME).is_file():
            raise InputError(f"{path}: no {SSD_NAME} in the folder")
        for item in folder.rglob("*"):
            if item.is_symlink():
                raise InputError(f"{path}: '{item.relative_to(folder)}' is a symbolic link")
        for item in folder.rglob("*"):
            if item.is_file() and item.suffix in _XML_SUFFIXES:
                check_xml(item.read_bytes(), str(item.relative_to(folder)))
    else:
        infos = check_zip(path, str(path))
        if SSD_NAME not in {i.filename for i in infos}:
            raise InputError(f"{path}: no {SSD_NAME} in the archive")
        for info in infos:
            if info.filename.endswith(_XML_SUFFIXES):
                check_xml(read_entry(path, info.filename, str(path)), f"{path}:{info.filename}")
        folder = extract_zip(path, Path(workdir) / "ssp", str(path))
    root = parse_xml((folder / SSD_NAME).read_bytes(), SSD_NAME)
    bindings = read_bindings(folder, root, f"{path}:{SSD_NAME}")   # bound files checked first
    violations = schema_violations(root, "SystemStructureDescription.xsd")
    if violations:
        raise InputError(f"{path}: {SSD_NAME} is not valid SSP 1.0: {violations}")
    hints, base_step = _annotations(root)
    connector_types = _connector_types(root)

    components = {}
    for element in _elements(root, path):
        name, source, kind = element.get("name"), element.get("source"), element.get("type")
        if not isinstance(name, str) or not _COMPONENT_NAME.fullmatch(name):
            shown = str(name)[:60] + ("…" if len(str(name)) > 60 else "")
            raise InputError(f"{path}: component name '{shown}' is not usable: it must start with "
                             "a letter or _, continue with letters, digits, _ or -, and have at "
                             "most 128 characters (no '.': COMPONENT.VARIABLE could not name it)")
        if name in components:
            raise InputError(f"{path}: component name '{name}' is used twice")
        if kind not in (None, "application/x-fmu-sharedlibrary"):
            raise InputError(f"component '{name}': type '{kind}' is not an FMU")
        fmu = source_path(folder, source, f"component '{name}'")
        check_zip(fmu, f"component '{name}' ({source})")
        components[name] = Component(name, source, fmu, hints.get(name), connector_types.get(name, {}))
    if not components:
        raise InputError(f"{path}: the system has no components")
    parameter_sets, order = {}, []
    for component, set_name, values in bindings:
        if set_name:
            plain_name(set_name, f"{path}: component '{component}': parameter set")
        if set_name not in order:
            order.append(set_name)
        parameter_sets.setdefault(set_name, {}).update({(component, v): value for v, value in values.items()})
    parameter_sets.update(_variants(folder, root, path))
    connections = _connections(root)
    # a connection end without an element is a connector of the system itself
    boundary = [c for c in connections if not c.start_element or not c.end_element]
    connections = [c for c in connections if c.start_element and c.end_element]
    system_element = root.find("ssd:System", NS)
    experiment = root.find("ssd:DefaultExperiment", NS)
    start = _float(experiment.get("startTime", "0"), "DefaultExperiment startTime") if experiment is not None else 0.0
    stop = None
    if experiment is not None and experiment.get("stopTime") is not None:
        stop = _float(experiment.get("stopTime"), "DefaultExperiment stopTime")
    name = plain_name(root.get("name") or path.stem, f"{path}: system name")
    return SystemDescription(name=name, path=path, sha256=archive_sha256(path),
                             base_step=base_step, start_time=start, stop_time=stop,
                             components=components, connections=connections,
                             parameter_sets=parameter_sets,
                             default_parameter_set=order[0] if len(order) == 1 else None,
                             default_values=merged(bindings),
                             connectors=_connectors(system_element), boundary=boundary)
