"""An independent single-rate master on FMPy, for the portability tests.

It reads an SSP archive the way a tool that knows no OSP annotation does: every binding
of the SSD applies in document order (SSP 1.0), every component steps at the system's
base step, and each tick first visits the direct-feedthrough components in dependency
order (set inputs, read outputs), then sets the other inputs and steps everyone. It
shares no code with fmurig's master: only FMPy's FMI calls and lxml.
"""
import zipfile
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from lxml import etree

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
_PARSE = {"Real": float, "Integer": int, "Boolean": lambda t: t in ("true", "1")}


def strict_values(ssd_bytes):
    """{(component, variable): value} by SSP 1.0's rule: every ParameterBinding of every
    component applies, in document order, a later value replacing an earlier one."""
    root = etree.fromstring(ssd_bytes)
    values = {}
    for component in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for binding in component.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for parameter in binding.iterfind("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
                typed = parameter[0]
                values[(component.get("name"), parameter.get("name"))] = \
                    _PARSE[etree.QName(typed).localname](typed.get("value"))
    return values


class _Component:
    def __init__(self, name, fmu_path, folder):
        self.name = name
        self.md = read_model_description(str(fmu_path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]
        unknowns = {u.variable.name: u for u in self.md.outputs}
        has_inputs = any(v.causality == "input" for v in self.md.modelVariables)
        self.feedthrough = any(has_inputs if unknowns[o.name].dependencies is None else
                               any(d.causality == "input" for d in unknowns[o.name].dependencies)
                               for o in self.outputs)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu_path), str(folder)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.inputs = []          # (input variable, source component, source variable)

    def set(self, variable, value):
        getattr(self.fmu, f"set{variable.type}")([variable.valueReference], [value])

    def get(self, variable):
        return getattr(self.fmu, f"get{variable.type}")([variable.valueReference])[0]


def _pass_order(components):
    """Feedthrough components, each after the feedthrough components that feed it."""
    through = [c for c in components if c.feedthrough]
    feeds = {c.name: {s.name for _, s, _ in c.inputs if s.feedthrough and s is not c} for c in through}
    order = []
    while len(order) < len(through):
        ready = [c for c in through if c not in order and feeds[c.name] <= {o.name for o in order}]
        assert ready, "a cycle through feedthrough components"
        order.extend(ready)
    return order


def run_single_rate(archive, stop_time, work):
    """{component: {"time": [...], output: [...]}} at every base step t_k, k >= 0."""
    work = Path(work)
    with zipfile.ZipFile(archive) as z:
        z.extractall(work / "archive")
        ssd = z.read("SystemStructure.ssd")
    root = etree.fromstring(ssd)
    base = float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize"))
    start = float(root.find("ssd:DefaultExperiment", NS).get("startTime", "0"))
    components = {}
    for element in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        name = element.get("name")
        components[name] = _Component(name, work / "archive" / element.get("source"), work / name)
    for connection in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS):
        source, sink = components[connection.get("startElement")], components[connection.get("endElement")]
        sink.inputs.append((sink.variables[connection.get("endConnector")], source,
                            source.variables[connection.get("startConnector")]))
    values = {}                   # (component name, output name) -> visible value

    def write_inputs(c):
        for variable, source, output in c.inputs:
            c.set(variable, values[(source.name, output.name)])

    def read_outputs(c):
        for output in c.outputs:
            values[(c.name, output.name)] = c.get(output)

    bound = strict_values(ssd)
    for c in components.values():
        c.fmu.instantiate()
        c.fmu.setupExperiment(startTime=start)
        c.fmu.enterInitializationMode()
        for (owner, name), value in bound.items():
            if owner == c.name:
                c.set(c.variables[name], value)
    ordered = list(components.values())
    passes = _pass_order(ordered)
    for c in ordered:
        if not c.feedthrough:
            read_outputs(c)
    for c in passes:
        write_inputs(c)
        read_outputs(c)
    for c in ordered:
        write_inputs(c)
        c.fmu.exitInitializationMode()
    for c in ordered:
        read_outputs(c)
    samples = {c.name: {"time": [], **{o.name: [] for o in c.outputs}} for c in ordered}
    ticks = round((stop_time - start) / base)
    for k in range(ticks + 1):
        t = start + k * base
        for c in passes:
            write_inputs(c)
            read_outputs(c)
        for c in ordered:
            samples[c.name]["time"].append(t)
            for o in c.outputs:
                samples[c.name][o.name].append(float(values[(c.name, o.name)]))
        if k == ticks:
            break
        for c in ordered:
            if not c.feedthrough:
                write_inputs(c)
        for c in ordered:
            c.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=base)
        for c in ordered:
            if not c.feedthrough:
                read_outputs(c)
    for c in ordered:
        c.fmu.terminate()
        c.fmu.freeInstance()
    return samples
