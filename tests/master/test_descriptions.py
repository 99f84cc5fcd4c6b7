"""The master's own model-description reader (fmurig/master/descriptions.py) says what
FMPy's reader says, in every attribute the master and the exporter use, on every FMU the
project builds (FMI 2.0 and 3.0), the tests' purpose-built ones, the conformance corpus and
the FMI 3.0 Reference FMUs' descriptions; a description the standard does not allow is
refused naming its culprit; and a run reaches its first step with neither FMPy nor numpy
imported."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description as fmpy_reader
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from conformance_fmus.corpus import MODELS, model_description as corpus_description
from fmurig.master.errors import InputError
from fmurig.master.descriptions import read_model_description
from fmurig.master.variables import dependencies, model_description, variables_of

TESTS = Path(__file__).parents[1]
REFERENCE_XML = sorted((TESTS / "reference_fmus").glob("*/FMI3.xml"))
CO_SIMULATION = ("modelIdentifier", "canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate", "canBeInstantiatedOnlyOncePerProcess")
VARIABLE = ("name", "valueReference", "type", "causality", "variability", "initial", "start", "min", "max",
            "description")


def _attribute(variable, name):
    # FMPy leaves out the bounds of unsigned integers (which the master does not move)
    return None if name in ("min", "max") and variable.type.startswith("UInt") else getattr(variable, name)


def _said(md):
    """What a reader says, as plain data, in the attributes the master uses."""
    def declared(v):
        t = v.declaredType
        return None if t is None else (t.name, getattr(t, "unit", None), [(i.name, int(i.value)) for i in t.items])

    def unit(u):
        base = u.baseUnit
        return (u.name, None if base is None else tuple(getattr(base, e) for e in
                                                        ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor",
                                                         "offset")),
                [(d.name, d.factor, d.offset) for d in u.displayUnits])

    experiment = md.defaultExperiment
    return {
        "header": (md.fmiVersion, md.guid, md.modelName),
        "co-simulation": tuple(getattr(md.coSimulation, a) for a in CO_SIMULATION),
        "experiment": None if experiment is None else
        tuple(getattr(experiment, a) for a in ("startTime", "stopTime", "tolerance", "stepSize")),
        "units": [unit(u) for u in md.unitDefinitions],
        "variables": [tuple(_attribute(v, a) for a in VARIABLE) + (getattr(v, "unit", None), declared(v),
                                                                   bool(getattr(v, "dimensions", None)))
                      for v in md.modelVariables],
        "outputs": [(u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies])
                    for u in md.outputs],
    }


def _fmus(fmu_dir, test_fmu_dir):
    found = [*sorted(fmu_dir.glob("*.fmu")), *sorted((fmu_dir / "fmi3").glob("*.fmu")),
             *sorted(test_fmu_dir.glob("*.fmu"))]
    assert len(found) > 20 and any("fmi3" in str(p) for p in found)
    return found


def test_every_built_fmu_reads_as_fmpy_reads_it(fmu_dir, test_fmu_dir):
    for fmu in _fmus(fmu_dir, test_fmu_dir):
        with zipfile.ZipFile(fmu) as archive:
            data = archive.read("modelDescription.xml")
        assert _said(read_model_description(data)) == _said(fmpy_reader(str(fmu), validate=False)), fmu.name


@pytest.mark.parametrize("xml", REFERENCE_XML, ids=lambda p: p.parent.name)
def test_the_reference_fmus_descriptions_read_as_fmpy_reads_them(xml):
    assert _said(read_model_description(xml.read_bytes())) == _said(fmpy_reader(str(xml), validate=False))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_conformance_corpus_reads_as_fmpy_reads_it(tmp_path, name):
    xml = tmp_path / "modelDescription.xml"
    xml.write_text(corpus_description(name, "{guid}"))
    assert _said(read_model_description(xml.read_bytes())) == _said(fmpy_reader(str(xml), validate=False))


def _fmu_with(tmp_path, description):
    path = tmp_path / "bad.fmu"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", description)
    return type("Component", (), {"name": "bad", "fmu": path})()


HEAD = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="g">'
        '<CoSimulation modelIdentifier="m"/>')


@pytest.mark.parametrize("body, culprit", [
    ('<ModelVariables><ScalarVariable name="x" valueReference="0" causality="input" variability="constant">'
     '<Real start="1"/></ScalarVariable></ModelVariables>', 'causality="input" and variability="constant"'),
    ('<ModelVariables><ScalarVariable name="x" valueReference="0"><Real declaredType="T"/></ScalarVariable>'
     '</ModelVariables>', 'declaredType="T"'),
    ('<ModelVariables><ScalarVariable name="x" valueReference="0" causality="output"><Real/></ScalarVariable>'
     '</ModelVariables><ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>',
     "names a variable that does not exist"),
    ('<ModelVariables><ScalarVariable name="x" valueReference="zero"><Real/></ScalarVariable></ModelVariables>',
     "zero"),
    ('<ModelVariables><ScalarVariable name="x" valueReference="0"/></ModelVariables>', '"x" has no type'),
])
def test_a_description_the_standard_does_not_allow_is_refused_naming_it(tmp_path, body, culprit):
    with pytest.raises(InputError) as info:
        model_description(_fmu_with(tmp_path, HEAD + body + "</fmiModelDescription>"))
    assert "component 'bad'" in str(info.value) and culprit in str(info.value)


def test_an_fmi1_fmu_is_named_as_not_fmi2_or_3(tmp_path):
    component = _fmu_with(tmp_path, '<fmiModelDescription fmiVersion="1.0" modelIdentifier="m" guid="g"/>')
    with pytest.raises(InputError, match="not an FMI 2.0 or 3.0 co-simulation FMU"):
        model_description(component)


# what is imported when the stepping loop first runs, written to stderr
_AT_FIRST_STEP = """
import json, sys
from fmurig.cli import main
from fmurig.master import stepping
run = stepping.SteppingLoop.run
def noting(self, until):
    if not hasattr(stepping, "noted"):
        stepping.noted = True
        sys.stderr.write("imported " + json.dumps(sorted({m.split('.')[0] for m in sys.modules})) + "\\n")
    return run(self, until)
stepping.SteppingLoop.run = noting
sys.exit(main())
"""


def test_a_run_reaches_its_first_step_without_fmpy_or_numpy(fmu_dir, tmp_path):
    done = subprocess.run([sys.executable, "-c", _AT_FIRST_STEP, "run", str(fmu_dir / "pantilt_gyro_fuzzy.ssp"),
                           "--stop-time", "0.08", "--output", str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    imported = json.loads(next(line for line in done.stderr.splitlines() if line.startswith("imported "))[9:])
    assert "fmurig" in imported and not {"fmpy", "numpy", "pyarrow", "attr"} & set(imported)
    assert (tmp_path / "PanTilt.csv").read_text().count("\n") == 82


def _attribute_edits():
    """(attribute, new text) edits of a description's attributes: removed, emptied, garbage."""
    values = st.sampled_from(["", "x", "-1", "1e999", "nan", "0", "99999999999999999999", "true", "2.0", "3.0",
                              "input", "output", "parameter", "constant", "fixed", "calculated", "exact", "T"])
    return st.lists(st.tuples(st.integers(0, 10_000), st.one_of(st.none(), values)), min_size=1, max_size=4)


# types, enumeration items, display units and a dependency list, for the edits to damage
TYPED = (HEAD.replace('guid="g">', 'guid="g"><UnitDefinitions><Unit name="rad"><BaseUnit rad="1"/>'
                      '<DisplayUnit name="deg" factor="57.29577951308232"/></Unit></UnitDefinitions>'
                      '<TypeDefinitions><SimpleType name="Mode"><Enumeration><Item name="off" value="1"/>'
                      '<Item name="on" value="2"/></Enumeration></SimpleType>'
                      '<SimpleType name="Angle"><Real unit="rad" min="-1" max="1"/></SimpleType></TypeDefinitions>')
         + '<ModelVariables><ScalarVariable name="mode" valueReference="0" causality="input" variability="discrete">'
           '<Enumeration declaredType="Mode" start="1"/></ScalarVariable>'
           '<ScalarVariable name="u" valueReference="1" causality="input"><Real declaredType="Angle" start="0"/>'
           '</ScalarVariable><ScalarVariable name="y" valueReference="2" causality="output"><Real unit="rad"/>'
           '</ScalarVariable></ModelVariables><ModelStructure><Outputs><Unknown index="3" dependencies="1 2"/>'
           '</Outputs></ModelStructure></fmiModelDescription>')


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(source=st.sampled_from(["Encoder", "typed"]), edits=_attribute_edits())
def test_a_damaged_description_is_read_or_refused_never_a_crash(fmu_dir, tmp_path, source, edits):
    if source == "typed":
        root = etree.fromstring(TYPED.encode())
    else:
        with zipfile.ZipFile(fmu_dir / f"{source}.fmu") as archive:
            root = etree.fromstring(archive.read("modelDescription.xml"))
    attributes = [(element, name) for element in root.iter() if isinstance(element.tag, str)
                  for name in element.attrib]
    for index, value in edits:
        element, name = attributes[index % len(attributes)]
        if value is None:
            element.attrib.pop(name, None)
        else:
            element.set(name, value)
    component = _fmu_with(tmp_path, etree.tostring(root))
    try:
        md = model_description(component)
    except InputError as exc:
        assert str(exc).startswith("component 'bad': ")
        return
    variables = variables_of(md)
    dependencies(md, variables)
