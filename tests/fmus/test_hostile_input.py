"""No bad value passes silently: physical parameters outside their domain,
Integers beyond 32 bits, step sizes that are not finite or longer than the run, XML
declarations in any encoding, damaged archives and results, and malformed sweeps each
give one message naming the culprit and exit 2 (or fmi2Error from the FMU, exit 1)."""
import json
import re
import struct
import zipfile

import pyarrow.parquet as pq
import pytest
from fmpy import read_model_description

from fmurig import master
from fmurig.studies import sweep as sweep_module
from fmurig.toolchain import fmi_host
from fmurig.toolchain.build import CATALOGUE
from fmurig.cli import main
from fmurig.master.errors import InputError
from fmurig.studies.sweep import Sweep
from ssp_writer import ssd_text, write_archive

SENSORS = "pantilt_sensors"
QUAD = "quadrotor_double_integrator_pid"


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    captured = capsys.readouterr()
    return code, captured.err


def _run(capsys, fmu_dir, tmp_path, *options, system=SENSORS):
    return _cli(capsys, "run", fmu_dir / f"{system}.ssp", "--stop-time", "0.05", "--output", tmp_path / "out",
                *options)


def _one_message(err):
    assert "Traceback" not in err and err.count("\n") == 1, err


# -- physical parameters ----------------------------------------------------------------
REFUSED_BY_THE_PLAN = {
    "PanTilt.J1z=-1": "below the minimum 0 of 'J1z'",
    "PanTilt.J2x=-0.002": "below the minimum 0 of 'J2x'",
    "PanTilt.U_L=-12": "below the minimum 0 of 'U_L'",
    "PanTilt.b1=-0.001": "below the minimum 0 of 'b1'",
    "PanTilt.tc1=-0.1": "below the minimum 0 of 'tc1'",
    "PanTilt.beta_limit=2": "above the maximum 1.5708 of 'beta_limit'",
    "Camera.noise_type=3": "above the maximum 2 of 'noise_type'",
    "Camera.seed=-1": "below the minimum 0 of 'seed'",
}


@pytest.mark.parametrize("setting", sorted(REFUSED_BY_THE_PLAN))
def test_values_outside_the_fmus_bounds_are_refused_before_instantiation(fmu_dir, tmp_path, capsys, setting):
    code, err = _run(capsys, fmu_dir, tmp_path, "--set", setting)
    assert code == 2 and REFUSED_BY_THE_PLAN[setting] in err, err
    _one_message(err)
    assert not (tmp_path / "out").exists()


def test_a_negative_identified_gain_is_refused(fmu_dir, tmp_path, capsys):
    code, err = _run(capsys, fmu_dir, tmp_path, "--set", "Plant.b_hat=-48", system=QUAD)
    assert code == 2 and "below the minimum 0 of 'b_hat'" in err, err


@pytest.mark.parametrize("setting, named", [("PanTilt.J1x=0", "parameter 'J1x' = 0 must be > 0"),
                                            ("PanTilt.n2=0", "parameter 'n2' = 0 must be > 0"),
                                            ("PanTilt.L1=1e-308", "motor 1: R1/L1")])
def test_the_fmu_refuses_what_its_bounds_cannot_say(fmu_dir, tmp_path, capsys, setting, named):
    code, err = _run(capsys, fmu_dir, tmp_path, "--set", setting)
    assert code == 1 and "component 'PanTilt'" in err and named in err, err
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "failed"


def _domain_violations(fmu):
    """(name, value) per parameter with a min or max: a value just outside it."""
    for v in read_model_description(str(fmu)).modelVariables:
        if v.causality != "parameter":
            continue
        if v.min is not None:
            yield v, (float(v.min) - 1.0 if v.type == "Real" else int(v.min) - 1)
        if v.max is not None:
            yield v, (float(v.max) + 1.0 if v.type == "Real" else int(v.max) + 1)


@pytest.mark.parametrize("name", [c for _, c in CATALOGUE])
def test_every_fmu_itself_refuses_parameters_outside_their_domain(fmu_dir, tmp_path, name):
    """Through the C host, bypassing the master's checks: fmi2ExitInitializationMode
    answers fmi2Error and the log names the parameter."""
    fmu = fmi_host.unpack(fmu_dir / f"{name}.fmu", tmp_path / name)
    cases = list(_domain_violations(fmu_dir / f"{name}.fmu"))
    commands = [f"load 0 {fmu.folder} {name}"]
    for case, (variable, value) in enumerate(cases):
        commands += [f"instantiate 0 case{case} {fmu.guid} {fmu.resource_uri}",
                     *fmu.set_commands(0, {variable.name: value}), "simulate 0 0 0.01 0.01", "free 0"]
    run = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=tmp_path))
    assert run.returncode == 0, run.describe()
    assert run.lines.count("status 0 fmi2ExitInitializationMode 3") == len(cases), run.lines
    assert "ok 0 simulate" not in run.lines, "a value outside its domain was accepted"
    for case, (variable, value) in enumerate(cases):
        assert any(f"case{case} " in log and f"parameter '{variable.name}'" in log for log in run.logs), \
            (variable.name, value, run.logs)
    if name in ("PanTilt", "QuadrotorRig", "QuadrotorRigIdentified", "Camera", "IMU", "AttitudePID"):
        assert cases, f"{name} declares no parameter bounds"


# -- Integers and step sizes -------------------------------------------------------------
@pytest.mark.parametrize("setting", ["Camera.noise_type=4294967298", "enc_alpha.nf=4294967297",
                                     f"Camera.seed={2 ** 64}"])
def test_integers_beyond_32_bits_are_refused(fmu_dir, tmp_path, capsys, setting):
    code, err = _run(capsys, fmu_dir, tmp_path, "--set", setting)
    assert code == 2 and "does not fit an FMI Integer (32 bits" in err, err
    _one_message(err)


@pytest.mark.parametrize("step, expected", [("1e300", "longer than the run"), ("nan", "positive number"),
                                            ("inf", "positive number"), ("-0.04", "positive number")])
def test_step_sizes_that_are_not_finite_or_longer_than_the_run_are_refused(fmu_dir, tmp_path, capsys, step,
                                                                           expected):
    code, err = _run(capsys, fmu_dir, tmp_path, "--step-size", f"Camera={step}")
    assert code == 2 and expected in err, err
    _one_message(err)


def test_a_step_size_hint_of_1e300_is_refused(fmu_dir, test_fmu_dir, tmp_path, capsys):
    path = write_archive(tmp_path / "huge.ssp", ssd_text("huge", [("clock", "Clock.fmu", 1e300, [])], []),
                         [test_fmu_dir / "Clock.fmu"])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "component 'clock': step size 1e+300 s is longer than the run" in err, err


def test_a_component_name_with_a_dot_is_refused_at_load(test_fmu_dir, tmp_path, capsys):
    path = write_archive(tmp_path / "dot.ssp", ssd_text("dot", [("Cam.era", "Clock.fmu", None, [])], []),
                         [test_fmu_dir / "Clock.fmu"])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "component name 'Cam.era' is not usable" in err and "no '.'" in err, err


# -- XML -------------------------------------------------------------------------------------
ENTITY_SSD_HEAD = '<?xml version="1.0" encoding="UTF-16"?>\n<!DOCTYPE x [<!ENTITY e "0.25">]>\n'


def test_an_entity_in_a_utf16_ssd_is_refused(test_fmu_dir, tmp_path, capsys):
    text = ssd_text("evil", [("clock", "Clock.fmu", None, [])], [])
    text = ENTITY_SSD_HEAD + text.split("\n", 1)[1]
    path = write_archive(tmp_path / "evil.ssp", "", [test_fmu_dir / "Clock.fmu"])
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", text.encode("utf-16"))
        archive.write(test_fmu_dir / "Clock.fmu", "resources/Clock.fmu")
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "DTD or entity declaration is not accepted" in err, err


def test_a_utf16_model_description_with_a_dtd_is_refused(test_fmu_dir, tmp_path, capsys):
    evil = tmp_path / "Clock.fmu"
    with zipfile.ZipFile(test_fmu_dir / "Clock.fmu") as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode().split("\n", 1)[1]
                data = ('<?xml version="1.0" encoding="UTF-16"?>\n<!DOCTYPE fmiModelDescription>\n'
                        + text).encode("utf-16")
            dst.writestr(item, data)
    path = write_archive(tmp_path / "md.ssp", ssd_text("md", [("clock", "Clock.fmu", None, [])], []), [evil])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "modelDescription.xml: XML with a DTD" in err, err


def test_a_bound_parameter_source_of_any_name_is_checked(fmu_dir, tmp_path, capsys):
    """A parameter set bound from resources/evil.xml (not named .ssv) carrying an entity."""
    source = fmu_dir / f"{SENSORS}.ssp"
    evil = tmp_path / "evil.ssp"
    ssv = ('<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE p [<!ENTITY level "0.25">]>\n'
           '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
           'version="1.0" name="evil"><ssv:Parameters><ssv:Parameter name="noise_level">'
           '<ssv:Real value="&level;"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>\n')
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = re.sub(rb'(<ssd:Component name="Camera"[^>]*>)',
                              rb'\1<ssd:ParameterBindings><ssd:ParameterBinding source="resources/evil.xml"/>'
                              rb'</ssd:ParameterBindings>', data, count=1)
                assert b"evil.xml" in data
            dst.writestr(item, data)
        dst.writestr("resources/evil.xml", ssv)
    code, err = _cli(capsys, "run", evil, "--output", tmp_path / "out")
    assert code == 2 and "resources/evil.xml: XML with a DTD or entity declaration" in err, err


# -- damaged archives, folders and results -------------------------------------------------
def _stored_archive(test_fmu_dir, tmp_path):
    path = tmp_path / "stored.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr("SystemStructure.ssd", ssd_text("stored", [("clock", "Clock.fmu", None, [])], []))
        archive.write(test_fmu_dir / "Clock.fmu", "resources/Clock.fmu")
    return path


def test_an_entry_with_a_bad_crc_is_refused(test_fmu_dir, tmp_path, capsys):
    path = _stored_archive(test_fmu_dir, tmp_path)
    data = bytearray(path.read_bytes())
    at = data.index(b"<ssd:System name=")
    data[at + 1] = ord("S") if data[at + 1] != ord("S") else ord("T")
    path.write_bytes(bytes(data))
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "damaged" in err and "SystemStructure.ssd" in err, err
    _one_message(err)


def test_an_entry_larger_than_declared_is_refused(test_fmu_dir, tmp_path, capsys):
    path = _stored_archive(test_fmu_dir, tmp_path)
    data = bytearray(path.read_bytes())
    name = b"SystemStructure.ssd"
    for signature, size_at in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        start = 0
        while (start := data.find(signature, start)) >= 0:
            name_at = start + (30 if signature == b"PK\x03\x04" else 46)
            if data[name_at:name_at + len(name)] == name:
                declared = struct.unpack_from("<I", data, start + size_at)[0]
                struct.pack_into("<I", data, start + size_at, declared // 2)
            start += 4
    path.write_bytes(bytes(data))
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "SystemStructure.ssd" in err, err
    _one_message(err)


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_an_output_that_cannot_be_a_folder_is_refused(fmu_dir, tmp_path, capsys, command):
    occupied = tmp_path / "a-file"
    occupied.write_text("not a folder")
    system = fmu_dir / (f"{SENSORS}.ssp" if command == "run" else f"{QUAD}.ssp")
    extra = ["--stop-time", "0.05"] if command == "run" else ["--vary", "Plant.b_hat=[0.01]", "--scheduler",
                                                               "serial", "--stop-time", "0.1"]
    for output, expected in ((occupied, "exists and is not a folder"),
                             (occupied / "below", "exists and is not a folder"),
                             ("/proc/fmurig-results", "cannot write there")):
        code, err = _cli(capsys, command, system, *extra, "--output", output)
        assert code == 2 and expected in err, (output, err)
        assert "Traceback" not in err


@pytest.fixture
def finished_run(fmu_dir, tmp_path):
    return master.run(fmu_dir / f"{SENSORS}.ssp", stop_time=0.2, output=tmp_path / "done").output


def test_plot_reads_a_table_cut_short_by_a_kill(finished_run, capsys):
    table = finished_run / "PanTilt.csv"
    text = table.read_text()
    table.write_text(text[:len(text) // 2 + 7])
    code, err = _cli(capsys, "plot", finished_run)
    assert code == 0, err


@pytest.mark.parametrize("damage", ["bad json", "missing table", "binary table", "ragged table"])
def test_plot_on_damaged_results_names_the_file(finished_run, capsys, damage):
    if damage == "bad json":
        (finished_run / "run.json").write_text('{"step_sizes": {"PanTilt": 0.0')
        culprit = "run.json"
    elif damage == "missing table":
        (finished_run / "Camera.csv").unlink()
        culprit = "Camera.csv"
    elif damage == "binary table":
        (finished_run / "Camera.csv").write_bytes(bytes(range(256)) * 4)
        culprit = "Camera.csv"
    else:
        with open(finished_run / "Camera.csv", "a") as handle:
            handle.write("1.0,2.0\n3.0\n")
        culprit = "Camera.csv"
    code, err = _cli(capsys, "plot", finished_run)
    assert code == 2 and culprit in err, err
    _one_message(err)


# -- sweeps ----------------------------------------------------------------------------------
@pytest.mark.parametrize("options, expected", [
    (["--vary", "Plant.b_hat=uniform(nan,nan)"], "is not a finite number"),
    (["--vary", "Plant.b_hat=linspace(1,2,1e12)"], "at most 1000000 runs"),
    (["--vary", "Plant.b_hat=0:1e9:1"], "at most 1000000 runs"),
    (["--vary", "Plant.b_hat=[0.01]", "--samples", "0"], "--samples 0"),
    (["--vary", "Plant.b_hat=[0.01]", "--workers", "0"], "--workers 0"),
    (["--vary", "Plant.b_hat=[0.01]", "--metrics", "rms:Plant.nope"], "Plant.nope"),
    (["--vary", "Plant.nope=[1]"], "has no variable 'nope'"),
])
def test_malformed_sweeps_are_refused_before_any_run(fmu_dir, tmp_path, capsys, options, expected):
    code, err = _cli(capsys, "sweep", fmu_dir / f"{QUAD}.ssp", *options, "--scheduler", "serial",
                     "--output", tmp_path / "s")
    assert code == 2 and expected in err, err
    _one_message(err)
    assert not list((tmp_path / "s").glob("rows/*.json"))


@pytest.mark.parametrize("content, expected", [
    ('system = "quadrotor_double_integrator_pid"\nsamples = "ten"\n', "'samples' must be an integer"),
    ('system = "quadrotor_double_integrator_pid"\nvary = ["Plant.b_hat=[1]"]\n', "'vary' must be a table"),
    ('system = "quadrotor_double_integrator_pid"\n[vary]\n"Plant.b_hat" = 1\n', "every 'vary' entry"),
    (b'system = "quadrotor\xff"\n', "study"),
])
def test_malformed_studies_are_refused(tmp_path, capsys, content, expected):
    study = tmp_path / "study.toml"
    study.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, err = _cli(capsys, "sweep", "--study", study, "--scheduler", "serial")
    assert code == 2 and expected in err, err
    _one_message(err)


def test_an_unreachable_scheduler_is_an_input_error(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT", 2.0)
    sweep = Sweep(fmu_dir / f"{QUAD}.ssp", variations=["Plant.b_hat=[0.01]"], stop_time=0.1, output=tmp_path / "s")
    with pytest.raises(InputError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
        sweep.run("tcp://127.0.0.1:9")


def test_a_sweep_over_invalid_values_gives_failed_rows_naming_the_parameter(fmu_dir, tmp_path):
    sweep = Sweep(fmu_dir / f"{QUAD}.ssp", variations=["Plant.b_hat=[-0.01, 0.0, 0.01]"], stop_time=1.0,
                  output=tmp_path / "s")
    table = pq.read_table(sweep.run("serial")).to_pydict()
    assert table["status"] == ["failed", "failed", "completed"], table["message"]
    assert "below the minimum 0 of 'b_hat'" in table["message"][0]
    assert "parameter 'b_hat' = 0 must be > 0" in table["message"][1]
