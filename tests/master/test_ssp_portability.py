"""Archives every SSP tool reads as fmurig means them (parameter sets): SSP 1.0
applies *all* bindings of an SSD, later ones taking priority, so each shipped SSD binds
exactly one set — SystemStructure.ssd `nominal`, the variant NAME.ssd the set NAME — and a
strict reader of the standard's rule, written here, gives exactly the values `fmurig run
--parameter-set NAME` uses. Archives that are not fmurig's get the standard's rule too.
Units: every Real connector carries its FMU variable's unit, every connection joins equal
units (a Signal FMU exists per unit), and a mismatch is refused. OMSimulator: its
importer's rules, read from its sources, hold for the single-rate form of every archive,
which `fmurig run` runs exactly as the archive with hints."""
import zipfile

import numpy as np
import pytest
from lxml import etree

from fmurig.master import ssp
from fmurig.master.errors import InputError
from fmurig.master.plan import build_plan
from single_rate_host import strict_values
from ssp_writer import ssd_text, write_archive

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
FMU_TYPE = "application/x-fmu-sharedlibrary"


def _archives(fmu_dir):
    return sorted(fmu_dir.glob("*.ssp"))


def test_each_shipped_ssd_means_exactly_the_set_fmurig_runs(fmu_dir, tmp_path):
    checked = 0
    for archive in _archives(fmu_dir):
        system = ssp.load(archive, tmp_path / archive.stem)
        assert system.default_parameter_set == "nominal" and "nominal" in system.parameter_sets, archive.name
        with zipfile.ZipFile(archive) as zipped:
            files = {name: zipped.read(name) for name in zipped.namelist() if name.endswith(".ssd")}
        assert set(files) == {"SystemStructure.ssd"} | {f"{name}.ssd" for name in system.parameter_sets
                                                        if name != "nominal"}, archive.name
        for name in system.parameter_sets:
            ssd_bytes = files["SystemStructure.ssd" if name == "nominal" else f"{name}.ssd"]
            expected = strict_values(ssd_bytes)
            plan = build_plan(system, name)
            used = {(c.name, variable): value for c in plan.components for variable, value in c.start_values.items()}
            assert used == expected, f"{archive.name} {name}"
            checked += 1
        plain = build_plan(system)   # no set named: SystemStructure.ssd's bindings, i.e. nominal
        assert {(c.name, v): x for c in plain.components for v, x in c.start_values.items()} == \
            strict_values(files["SystemStructure.ssd"])
        for ssd_bytes in files.values():
            components = etree.fromstring(ssd_bytes).findall("ssd:System/ssd:Elements/ssd:Component", NS)
            assert components and all(c.get("type") == FMU_TYPE for c in components), archive.name
    assert checked >= 30


def test_libcosim_applies_the_variant_it_is_given(fmu_dir, tmp_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    with zipfile.ZipFile(fmu_dir / "quadrotor_rig_pid.ssp") as zipped:
        zipped.extractall(tmp_path)
    seen = {}
    for ssd_name in ("SystemStructure.ssd", "disturbance.ssd"):
        execution = CosimExecution.from_ssp_file(ssp_path=str(tmp_path / ssd_name))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        index = next(i.index for i in execution.slave_infos() if i.name == b"disturbance")
        reference = next(v.reference for v in execution.slave_variables(index) if v.name == b"step_amp")
        assert execution.step(1)
        seen[ssd_name] = observer.last_real_values(index, [reference])[0]
    expected = strict_values((tmp_path / "disturbance.ssd").read_bytes())[("disturbance", "step_amp")]
    assert seen["disturbance.ssd"] == expected == 0.0348
    assert seen["SystemStructure.ssd"] != expected


def _foreign(tmp_path, fmu_dir, sets, variant=None):
    components = [("src", "Signal.fmu", None, [("y", "output", "Real")])]
    ssd = ssd_text("foreign", components, [], base_step=0.01, stop_time=0.1, parameter_sets=sets)
    extra = [(f"{variant[0]}.ssd", variant[1])] if variant else []
    return write_archive(tmp_path / "foreign.ssp", ssd, [fmu_dir / "Signal.fmu"], extra=extra)


def test_an_archive_binding_several_named_sets_gets_the_standards_rule(fmu_dir, tmp_path):
    archive = _foreign(tmp_path, fmu_dir, [("A", {"src": [("offset", "Real", 1.0), ("amp", "Real", 0.5)]}),
                                           ("B", {"src": [("offset", "Real", 2.0)]})])
    system = ssp.load(archive, tmp_path / "work")
    merged = build_plan(system).components[0].start_values
    assert merged == {"offset": 2.0, "amp": 0.5}   # both bindings, B's later value wins
    assert build_plan(system, "A").components[0].start_values == {"offset": 1.0, "amp": 0.5}
    assert build_plan(system, "B").components[0].start_values == {"offset": 2.0}   # the OSP convention


def test_a_variant_that_describes_another_system_is_refused(fmu_dir, tmp_path):
    other = ssd_text("foreign", [("elsewhere", "Signal.fmu", None, [("y", "output", "Real")])], [],
                     base_step=0.01, stop_time=0.1).encode()
    archive = _foreign(tmp_path, fmu_dir, [("nominal", {"src": [("offset", "Real", 1.0)]})], ("odd", other))
    with pytest.raises(InputError, match="odd.ssd describes another system"):
        ssp.load(archive, tmp_path / "work")


# -- units ---------------------------------------------------------------------------------
def test_every_connection_of_every_archive_joins_equal_declared_units(fmu_dir, tmp_path):
    from fmpy import read_model_description

    from fmurig.toolchain.model_description import BASE_UNITS

    SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
    joined = 0
    for archive in _archives(fmu_dir):
        with zipfile.ZipFile(archive) as zipped:
            root = etree.fromstring(zipped.read("SystemStructure.ssd"))
            units = {}
            for component in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
                with zipped.open(component.get("source")) as fmu_file:
                    (tmp_path / "c.fmu").write_bytes(fmu_file.read())
                variables = {v.name: v for v in read_model_description(str(tmp_path / "c.fmu")).modelVariables}
                for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
                    real = connector.find(SSC + "Real")
                    if real is not None:
                        key = (component.get("name"), connector.get("name"))
                        units[key] = real.get("unit")
                        assert units[key] == variables[key[1]].unit, (archive.name, key)
        defined = {u.get("name"): {k: float(v) for k, v in u[0].attrib.items()}
                   for u in root.iterfind("ssd:Units/" + SSC + "Unit", NS)}
        assert set(defined) == {u for u in units.values() if u}, archive.name
        for name, base in defined.items():
            assert base == {k: float(v) for k, v in BASE_UNITS[name].items()}, name
        for connection in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS):
            start = (connection.get("startElement"), connection.get("startConnector"))
            end = (connection.get("endElement"), connection.get("endConnector"))
            if start in units and end in units:
                assert units[start] and units[start] == units[end], (archive.name, start, end)
                joined += 1
    assert joined > 100


def test_a_dimensionless_signal_into_an_angle_input_is_refused(fmu_dir, tmp_path):
    components = [("ref", "Signal.fmu", 0.002, [("y", "output", "Real")]),
                  ("ctrl", "AttitudePID.fmu", 0.002, [("ref", "input", "Real")])]
    archive = write_archive(tmp_path / "mismatch.ssp",
                            ssd_text("mismatch", components, [("ref", "y", "ctrl", "ref")], base_step=0.002),
                            [fmu_dir / "Signal.fmu", fmu_dir / "AttitudePID.fmu"])
    with pytest.raises(InputError, match="unit mismatch, '1' output to 'rad' input"):
        build_plan(ssp.load(archive, tmp_path / "work"))


@pytest.mark.parametrize("name, unit, rate", [("AngleSignal", "rad", "rad/s"), ("VoltageSignal", "V", "V/s"),
                                              ("TorqueSignal", "N.m", "N.m/s")])
def test_each_signal_variant_is_the_signal_in_its_unit(fmu_dir, name, unit, rate):
    from fmpy import read_model_description, simulate_fmu

    variables = {v.name: v for v in read_model_description(str(fmu_dir / f"{name}.fmu")).modelVariables}
    assert (variables["y"].unit, variables["y_dot"].unit, variables["amp"].unit, variables["rate"].unit) == \
        (unit, rate, unit, rate)
    start = {"offset": 0.3, "rate": 0.1, "amp": 0.5, "step_amp": 0.2, "step_time": 0.5}
    ours = simulate_fmu(str(fmu_dir / f"{name}.fmu"), start_values=start, stop_time=1.0, output_interval=0.01)
    plain = simulate_fmu(str(fmu_dir / "Signal.fmu"), start_values=start, stop_time=1.0, output_interval=0.01)
    assert ours.dtype.names == plain.dtype.names
    assert all(np.array_equal(ours[n], plain[n]) for n in ours.dtype.names)


OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"


def omsimulator_refusals(ssd_bytes):
    """What OMSimulator 3.0's C++ importer refuses in an SSD, rule by rule from its sources
    (Model::importFromSnapshot and getSystemType, System::importFromSnapshot,
    ComponentFMUCS::NewComponent), and what its Python API drops (utils.parseElements)."""
    root = etree.fromstring(ssd_bytes)
    refused = [f"wrong xml schema detected: {etree.QName(c).localname}" for c in root
               if etree.QName(c).localname not in ("System", "Units", "Enumerations", "DefaultExperiment")]
    system = root.find("ssd:System", NS)
    first = system.find("ssd:Annotations/ssc:Annotation", {**NS, "ssc": SSC})
    master = None if first is None or first.get("type") != "org.openmodelica" else \
        first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", {"oms": OMS})
    if master is None or master.get("description") != "oms-ma":
        refused.append("[NewSystem] internal error (no oms:SimulationInformation as the system's first annotation)")
    refused += [f"Wrong xml schema detected. Unexpected tag {etree.QName(c).localname} (system)" for c in system
                if etree.QName(c).localname not in ("ElementGeometry", "ParameterBindings", "Connections",
                                                    "Connectors", "Elements", "Annotations")]
    for component in system.iterfind("ssd:Elements/ssd:Component", NS):
        if component.get("type") != FMU_TYPE:
            refused.append(f"{component.get('name')}: dropped by the Python API (no type)")
        refused += [f"Wrong xml schema detected. Unexpected tag ssd:{etree.QName(c).localname} "
                    f"({component.get('name')})" for c in component
                    if etree.QName(c).localname not in ("Connectors", "ElementGeometry", "ParameterBindings")]
    return refused, None if master is None else float(master.get("stepSize"))


SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"


def test_the_single_rate_forms_pass_omsimulators_import_rules_the_hinted_fail_only_on_hints(fmu_dir, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    for archive in _archives(fmu_dir):
        single = fmu_dir / "single-rate" / archive.name
        system = ssp.load(archive, tmp_path / archive.stem)
        with zipfile.ZipFile(single) as zipped:
            files = {name: zipped.read(name) for name in zipped.namelist() if name.endswith(".ssd")}
        with zipfile.ZipFile(archive) as zipped:
            assert sorted(zipped.namelist()) == sorted(zipfile.ZipFile(single).namelist())
            hinted = zipped.read("SystemStructure.ssd")
        for name, ssd_bytes in files.items():
            refused, step = omsimulator_refusals(ssd_bytes)
            assert refused == [] and step == system.base_step, (archive.name, name, refused)
        refused, _ = omsimulator_refusals(hinted)
        assert refused and all("Unexpected tag ssd:Annotations" in r for r in refused), archive.name
        read_ssd(str(single), validate=True)      # the SSP 1.0 schemas
        read_ssd(str(archive), validate=True)


def test_fmurig_runs_the_single_rate_form_exactly_as_the_archive_with_hints(fmu_dir, tmp_path):
    from fmurig import master

    for name in ("pantilt_gyro_fuzzy", "quadrotor_rig_pid"):
        hinted = master.run(fmu_dir / f"{name}.ssp", parameter_set="noisy" if name.startswith("pantilt")
                            else None, stop_time=0.5, output=tmp_path / name)
        single = master.run(fmu_dir / "single-rate" / f"{name}.ssp", stop_time=0.5,
                            parameter_set="noisy" if name.startswith("pantilt") else None,
                            output=tmp_path / f"{name}-single")
        assert hinted.metadata["step_sizes"] == single.metadata["step_sizes"]
        for component in hinted.components:
            for column, values in hinted[component].items():
                assert np.array_equal(values, single[component][column]), (name, component, column)


TARGET_SHIFTS = {"Target.x_shift": 0.0, "Target.y_shift": 0.0, "Target.z_shift": 0.0}
RIG_OPEN = {"ref_roll.u": 0.0, "ref_pitch.u": 0.0, "disturbance.u": 0.0, "Plant.tau_dist_pitch": 0.0,
            "Plant.tau_dist_yaw": 0.0, "Mixer.F": 5.568, "Mixer.tau_phi": 0.0, "Mixer.tau_theta": 0.0,
            "Mixer.tau_psi": 0.0, "Mixer.u_yaw": 0.0}
UNCONNECTED_INPUTS = {   # every input no connection drives, with the value it keeps (reviewed)
    "pantilt_encoder_cascade": TARGET_SHIFTS, "pantilt_gyro_fuzzy": TARGET_SHIFTS, "pantilt_vision_pid": TARGET_SHIFTS,
    "pantilt_sensors": {**TARGET_SHIFTS, "u1_signal.u": 0.0, "u2_signal.u": 0.0},
    "quadrotor_double_integrator_lyapunov": {"ref_roll.u": 0.0, "disturbance.u": 0.0, "Plant.dist_pitch": 0.0,
                                             "pitch.ref": 0.0},
    "quadrotor_double_integrator_pid": {"ref_roll.u": 0.0, "disturbance.u": 0.0, "Plant.dist_pitch": 0.0,
                                        "pitch.ref": 0.0},
    "quadrotor_identified_lyapunov": {"ref_roll.u": 0.0, "ref_pitch.u": 0.0, "disturbance.u": 0.0,
                                      "Plant.dist_pitch": 0.0, "IMU.r": 0.0},
    "quadrotor_identified_pid": {"ref_roll.u": 0.0, "ref_pitch.u": 0.0, "disturbance.u": 0.0,
                                 "Plant.dist_pitch": 0.0, "IMU.r": 0.0},
    "quadrotor_rig_lyapunov": RIG_OPEN, "quadrotor_rig_pid": RIG_OPEN,
}


def test_every_unconnected_input_of_a_shipped_system_is_listed_with_its_value(fmu_dir, tmp_path):
    """No input is left undriven by accident: a hidden Mixer roll torque of 0.01 N·m and a
    pitch reference of 0.1 rad once were. Values are those of every parameter set."""
    found = {}
    for archive in sorted(fmu_dir.glob("*.ssp")):
        system = ssp.load(archive, tmp_path / archive.stem)
        for parameter_set in [None, *sorted(system.parameter_sets)]:
            plan = build_plan(system, parameter_set)
            values = {}
            for component in plan.components:
                connected = {variable.name for variable, _, _ in component.inputs}
                for variable in component.model.modelVariables:
                    if variable.causality == "input" and variable.name not in connected:
                        value = component.start_values.get(variable.name, variable.start)
                        values[f"{component.name}.{variable.name}"] = float(value)
            assert found.setdefault(archive.stem, values) == values, (archive.stem, parameter_set)
    assert found == UNCONNECTED_INPUTS
