"""Writing small SSP systems for tests: an unpacked folder or a zipped .ssp."""
import shutil
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" name={name} version="1.0">
  <ssd:System name={name}>
"""
OSP = '<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">{}</ssc:Annotation></ssd:Annotations>'


def ssd_text(name, components, connections, base_step=0.001, stop_time=1.0, parameter_sets=(),
             start_time=0.0, system_connectors=()):
    """components: [(name, fmu file name, step hint or None, [(connector, kind, type)])];
    connections: [(start element, connector, end element, connector)], an element None
    for the system itself; parameter_sets: [(set name, {component: [(variable, type, value)]})];
    system_connectors: the system's own [(connector, kind, type, unit or None)]."""
    out = [HEAD.format(name=quoteattr(name))]
    if system_connectors:
        out += ["    <ssd:Connectors>\n"] + [
            f"      <ssd:Connector name={quoteattr(c)} kind=\"{kind}\"><ssc:{typ}"
            + (f" unit={quoteattr(unit)}" if unit else "") + "/></ssd:Connector>\n"
            for c, kind, typ, unit in system_connectors] + ["    </ssd:Connectors>\n"]
    out.append("    <ssd:Elements>\n")
    for comp, fmu, step, connectors in components:
        out.append(f'      <ssd:Component name={quoteattr(comp)} source="resources/{fmu}">\n')
        if connectors:
            out.append("        <ssd:Connectors>\n")
            for connector, kind, typ in connectors:
                out.append(f"          <ssd:Connector name={quoteattr(connector)} kind=\"{kind}\"><ssc:{typ}/></ssd:Connector>\n")
            out.append("        </ssd:Connectors>\n")
        if parameter_sets:
            out.append("        <ssd:ParameterBindings>\n")
            for set_name, by_component in parameter_sets:
                out.append(f'          <ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name={quoteattr(set_name)}><ssv:Parameters>\n')
                for variable, typ, value in by_component.get(comp, []):
                    out.append(f'            <ssv:Parameter name={quoteattr(variable)}><ssv:{typ} value={quoteattr(str(value))}/></ssv:Parameter>\n')
                out.append("          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>\n")
            out.append("        </ssd:ParameterBindings>\n")
        if step is not None:
            out.append("        " + OSP.format(f'<osp:StepSizeHint value="{step!r}"/>') + "\n")
        out.append("      </ssd:Component>\n")
    out.append("    </ssd:Elements>\n")
    if connections:
        out.append("    <ssd:Connections>\n")
        for a, b, c, d in connections:
            start = f"startElement={quoteattr(a)} " if a is not None else ""
            end = f"endElement={quoteattr(c)} " if c is not None else ""
            out.append(f"      <ssd:Connection {start}startConnector={quoteattr(b)} "
                       f"{end}endConnector={quoteattr(d)}/>\n")
        out.append("    </ssd:Connections>\n")
    out.append("  </ssd:System>\n")
    out.append(f'  <ssd:DefaultExperiment startTime="{start_time!r}" stopTime="{stop_time!r}">\n    '
               + OSP.format(f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{base_step!r}"/></osp:Algorithm>')
               + "\n  </ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n")
    return "".join(out)


def write_folder(folder, ssd, fmus):
    """An unpacked system: SystemStructure.ssd plus resources/<fmu>; fmus: paths."""
    folder = Path(folder)
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(ssd)
    for fmu in fmus:
        shutil.copy(fmu, folder / "resources" / Path(fmu).name)
    return folder


def write_archive(path, ssd, fmus, extra=()):
    """A zipped system; extra: [(ZipInfo or name, bytes)] added as they are."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", ssd)
        for fmu in fmus:
            archive.write(fmu, f"resources/{Path(fmu).name}")
        for info, data in extra:
            archive.writestr(info, data)
    return Path(path)
