"""SSV values as SSP 1.0 and the XML Schema say: a `unit` converted through the
system's and the FMU's unit definitions or refused, the SSV type matching the variable's,
no parameter twice in one set, only xs:double / xs:int number syntax, a start time the
double can resolve, `source` URIs percent-decoded once. Expected values are worked out by
hand from the unit definitions (60 rpm = 1 Hz)."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmurig.master import InputError, build_plan, load_system
from ssp_writer import ssd_text

FMURIG = str(Path(sys.executable).parent / "fmurig")
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="given">
  <ssv:Parameters>
{parameters}  </ssv:Parameters>
  <ssv:Units>
    <ssc:Unit name="rpm"><ssc:BaseUnit s="-1" factor="0.016666666666666666"/></ssc:Unit>
    <ssc:Unit name="rad/s"><ssc:BaseUnit rad="1" s="-1"/></ssc:Unit>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
  </ssv:Units>
</ssv:ParameterSet>
"""
COMPONENTS = [("src", "Signal.fmu", None, [("y", "output", "Real")]),
              ("enc", "Encoder.fmu", None, [])]


def _system(tmp_path, fmu_dir, parameters, source="resources/given.ssv", ssv_name="given.ssv",
            fmu_source="resources/Signal.fmu", fmu_name="Signal.fmu", start_time=0.0, base_step=0.001):
    """An archive whose `src` (a Signal) takes its parameters from one SSV file."""
    ssd = ssd_text("given", COMPONENTS, [], base_step=base_step, stop_time=start_time + 0.01,
                   start_time=start_time)
    ssd = _bind(ssd.replace('source="resources/Signal.fmu"', f'source="{fmu_source}"'), "src",
                f'<ssd:ParameterBinding source="{source}"/>')
    lines = "".join(f'    <ssv:Parameter name="{name}"><ssv:{typ} value="{value}"'
                    + (f' unit="{unit}"' if unit else "") + "/></ssv:Parameter>\n"
                    for name, typ, value, unit in parameters)
    path = tmp_path / "given.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", ssd)
        archive.writestr(f"resources/{ssv_name}", SSV.format(parameters=lines))
        archive.write(fmu_dir / "Signal.fmu", f"resources/{fmu_name}")
        archive.write(fmu_dir / "Encoder.fmu", "resources/Encoder.fmu")
    return path


def _bind(ssd, component, binding):
    """The SSD with `binding` in the component's ParameterBindings (after its connectors)."""
    start = ssd.index(f'<ssd:Component name="{component}"')
    end = ssd.index("</ssd:Component>", start)
    return ssd[:end] + f"<ssd:ParameterBindings>{binding}</ssd:ParameterBindings>\n      " + ssd[end:]


def _values(tmp_path, fmu_dir, parameters, **options):
    system = load_system(_system(tmp_path, fmu_dir, parameters, **options), tmp_path / "work")
    return build_plan(system).components[0].start_values


def test_a_value_in_another_unit_is_converted_through_the_definitions(fmu_dir, tmp_path):
    values = _values(tmp_path, fmu_dir, [("freq", "Real", "30", "rpm"), ("amp", "Real", "2.5", None),
                                         ("rate", "Real", "0.5", "1/s")])
    assert values["freq"] == pytest.approx(0.5, rel=1e-15)   # 30 rpm = 0.5 Hz
    assert values["amp"] == 2.5
    assert values["rate"] == 0.5   # the FMU's own unit, given by name


@pytest.mark.parametrize("unit, message", [
    ("rad/s", "a value in 'rad/s' cannot be given to a variable in 'Hz' (different dimensions)"),
    ("mm", "a value in 'mm' cannot be given to a variable in 'Hz'"),
    ("furlong", "unit 'furlong' is not defined"),
])
def test_a_value_in_an_incompatible_or_unknown_unit_is_refused(fmu_dir, tmp_path, unit, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        _values(tmp_path, fmu_dir, [("freq", "Real", "1.2566", unit)])


@pytest.mark.parametrize("component, name, typ, value, message", [
    ("src", "amp", "Integer", "2", "given as ssv:Integer, but the variable is an FMI Real"),
    ("enc", "nf", "Real", "1024.0", "given as ssv:Real, but the variable is an FMI Integer"),
    ("src", "amp", "Boolean", "true", "given as ssv:Boolean, but the variable is an FMI Real"),
])
def test_the_ssv_type_must_be_the_variables(fmu_dir, tmp_path, component, name, typ, value, message):
    archive = _system(tmp_path, fmu_dir, [])
    with zipfile.ZipFile(archive) as old:
        ssd = old.read("SystemStructure.ssd").decode()
    ssd = ssd.replace('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/given.ssv"/>'
                      '</ssd:ParameterBindings>', "")
    ssd = _bind(ssd, component, '<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
                f'name="nominal"><ssv:Parameters><ssv:Parameter name="{name}"><ssv:{typ} value="{value}"/>'
                '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>')
    _rewrite(archive, ssd)
    with pytest.raises(InputError, match=message):
        build_plan(load_system(archive, tmp_path / "work"))


def _rewrite(archive, ssd):
    with zipfile.ZipFile(archive) as old:
        entries = {name: old.read(name) for name in old.namelist()}
    entries["SystemStructure.ssd"] = ssd.encode()
    with zipfile.ZipFile(archive, "w") as new:
        for name, data in entries.items():
            new.writestr(name, data)


def test_a_parameter_given_twice_in_one_set_is_refused(fmu_dir, tmp_path):
    with pytest.raises(InputError, match="parameter 'amp' is given twice in parameter set 'given'"):
        _values(tmp_path, fmu_dir, [("amp", "Real", "1.0", None), ("amp", "Real", "2.0", None)])


@pytest.mark.parametrize("text", ["1_000", "infinity", "NaN", "INF", "0x10", "1e", "١٢", "1,5", ""])
def test_only_the_xml_schema_number_syntax_is_read(fmu_dir, tmp_path, text):
    with pytest.raises(InputError, match="is not a valid (Real )?value"):   # the schema's or ours
        _values(tmp_path, fmu_dir, [("amp", "Real", text, None)])


@pytest.mark.parametrize("text, value", [(" 1e3 ", 1000.0), ("+.5", 0.5), ("-2.", -2.0), ("7", 7.0)])
def test_xml_schema_numbers_are_read(fmu_dir, tmp_path, text, value):
    assert _values(tmp_path, fmu_dir, [("amp", "Real", text, None)])["amp"] == value


def test_an_integer_in_another_syntax_is_refused_on_the_command_line_too(fmu_dir, tmp_path):
    archive = _system(tmp_path, fmu_dir, [])
    run = subprocess.run([FMURIG, "run", str(archive), "--set", "enc.nf=1_024", "--output", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert "'1_024' is not a valid Integer value" in run.stderr


def test_a_start_time_the_double_cannot_resolve_is_refused(fmu_dir, tmp_path):
    with pytest.raises(InputError, match="resolves only 0.125 s, too coarse for the base step 0.001 s"):
        _values(tmp_path, fmu_dir, [], start_time=1e15, base_step=0.001)
    assert _values(tmp_path, fmu_dir, [], start_time=1e6, base_step=0.001) == {}   # 1.2e-10 s apart


@pytest.mark.parametrize("source, stored", [
    ("resources/My%20Signal.fmu", "My Signal.fmu"),     # percent-encoded, as a URI reference
    ("resources/My Signal.fmu", "My Signal.fmu"),       # a raw space, accepted alike
    ("resources/My%2520Signal.fmu", "My%20Signal.fmu"),  # decoded once, not twice
    ("resources/%C3%A9t%C3%A9.fmu", "été.fmu"),
])
def test_sources_are_uri_references_decoded_once(fmu_dir, tmp_path, source, stored):
    archive = _system(tmp_path, fmu_dir, [("amp", "Real", "0.25", None)], fmu_source=source, fmu_name=stored,
                      source="resources/given%2Essv")
    run = subprocess.run([FMURIG, "run", str(archive), "--output", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


def test_a_source_decoded_to_a_missing_file_is_named(fmu_dir, tmp_path):
    archive = _system(tmp_path, fmu_dir, [], fmu_source="resources/My%2520Signal.fmu", fmu_name="My Signal.fmu")
    run = subprocess.run([FMURIG, "run", str(archive), "--output", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "file 'resources/My%20Signal.fmu' not found" in run.stderr, run.stderr


def test_a_parameter_file_is_layered_over_the_first_set(fmu_dir, tmp_path):
    """`--parameter-set FILE.ssv`: the file's COMPONENT.VARIABLE values over the system's
    first set, as `fmurig design --write` makes them."""
    mine = tmp_path / "mine.ssv"
    design = subprocess.run([FMURIG, "design", "pid", "--wn", "10", "--zeta", "0.8", "--b-hat", "48",
                             "--write", str(mine)], capture_output=True, text=True, timeout=120)
    assert design.returncode == 0, design.stderr
    system = load_system(fmu_dir / "quadrotor_rig_pid.ssp", tmp_path / "work")
    layered = {c.name: c.start_values for c in build_plan(system, str(mine)).components}
    nominal = {c.name: c.start_values for c in build_plan(system).components}
    assert layered["roll"]["kp"] == pytest.approx(100 / 48) and layered["pitch"]["kd"] == pytest.approx(16 / 48)
    assert layered["ref_roll"] == nominal["ref_roll"] and layered["ref_roll"]["step_amp"] == 0.2
    assert layered["IMU"] == nominal["IMU"]
    (tmp_path / "odd.ssv").write_text(SSV.format(parameters='    <ssv:Parameter name="kp"><ssv:Real value="1"/>'
                                                            "</ssv:Parameter>\n"))
    with pytest.raises(InputError, match="parameter 'kp' is not named COMPONENT.VARIABLE"):
        build_plan(system, str(tmp_path / "odd.ssv"))
    with pytest.raises(InputError, match="or give the path of an .ssv file"):
        build_plan(system, str(tmp_path / "missing.ssv"))
