"""Malformed and unsafe input: exit status 2, one message naming the culprit, nothing
instantiated, nothing written outside the output folder."""
import stat
import zipfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from fmurig import master
from fmurig.master import archive as archive_module
from fmurig.master import master as master_module
from fmurig.cli import main
from fmurig.master.errors import InputError, RunFailure
from ssp_writer import ssd_text, write_archive, write_folder

CLOCK = [("t", "output", "Real")]
SAMPLER = [("u", "input", "Real"), ("seen", "output", "Real")]
GAIN = [("u", "input", "Real"), ("y", "output", "Real")]


@pytest.fixture
def no_instantiation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("an FMU was instantiated for invalid input")
    monkeypatch.setattr(master_module, "FmuInstance", refuse)


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    return code, capsys.readouterr().err


def _archive(tmp_path, fmu_dirs, components, connections, name="bad", **options):
    fmus = []
    for _, fmu, _, _ in components:
        for folder in fmu_dirs:
            if (folder / fmu).exists():
                fmus.append(folder / fmu)
                break
    return write_archive(tmp_path / f"{name}.ssp", ssd_text(name, components, connections, **options),
                         sorted(set(fmus)))


CASES = {
    "unknown component": (
        [("clock", "Clock.fmu", None, CLOCK), ("sink", "Sampler.fmu", None, SAMPLER)],
        [("clock", "t", "nobody", "u")], {}, "unknown component 'nobody'"),
    "unknown connector": (
        [("clock", "Clock.fmu", None, CLOCK + [("tick", "output", "Real")]), ("sink", "Sampler.fmu", None, SAMPLER)],
        [("clock", "tick", "sink", "u")], {}, "connector 'tick' is not a variable of its FMU"),
    "type mismatch": (
        [("cam", "Camera.fmu", None, [("in_view", "output", "Boolean")]), ("sink", "Sampler.fmu", None, SAMPLER)],
        [("cam", "in_view", "sink", "u")], {}, "type mismatch, Boolean output to Real input"),
    "unit mismatch": (
        [("clock", "Clock.fmu", None, CLOCK), ("gimbal", "PanTilt.fmu", None, [("u1", "input", "Real")])],
        [("clock", "t", "gimbal", "u1")], {}, "unit mismatch, 's' output to 'V' input"),
    "input driven twice": (
        [("a", "Clock.fmu", None, CLOCK), ("b", "Clock.fmu", None, CLOCK), ("sink", "Sampler.fmu", None, SAMPLER)],
        [("a", "t", "sink", "u"), ("b", "t", "sink", "u")], {}, "input 'sink.u' is driven twice"),
    "step hint not a multiple": (
        [("clock", "Clock.fmu", 0.0015, CLOCK)], [], {},
        "component 'clock': step size hint 0.0015 s is not a multiple of the base step 0.001 s"),
    "algebraic loop": (
        [("g1", "Gain.fmu", None, GAIN), ("g2", "Gain.fmu", None, GAIN)],
        [("g1", "y", "g2", "u"), ("g2", "y", "g1", "u")], {}, "algebraic loop through direct feedthrough: g"),
    "output driven as input": (
        [("clock", "Clock.fmu", None, CLOCK), ("c2", "Clock.fmu", None, CLOCK)],
        [("clock", "t", "c2", "t")], {}, "'c2.t' is output, not an input"),
    "base step too fine": (
        [("clock", "Clock.fmu", None, CLOCK)], [], {"base_step": 1e-12},
        "base step 1e-12 s is below 1e-09 s"),
    "run too long": (
        [("clock", "Clock.fmu", None, CLOCK)], [], {"base_step": 1e-9, "stop_time": 1e3},
        "the run would take 1e+12 base steps"),
    "stop time off the grid": (
        [("clock", "Clock.fmu", None, CLOCK)], [], {"stop_time": 0.0105},
        "stop time 0.0105 s is not a whole number of base steps"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_system_is_refused_with_the_culprit_named(case, tmp_path, capsys, fmu_dir,
                                                             test_fmu_dir, no_instantiation):
    components, connections, options, expected = CASES[case]
    path = _archive(tmp_path, [test_fmu_dir, fmu_dir], components, connections, **options)
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2
    assert expected in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def _good_ssd():
    return ssd_text("ok", [("clock", "Clock.fmu", None, CLOCK), ("sink", "Sampler.fmu", None, SAMPLER)],
                    [("clock", "t", "sink", "u")], stop_time=0.003,
                    parameter_sets=[("nominal", {"sink": [("u", "Real", 0.5)]})])


def _symlink_entry(name, target):
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target


UNSAFE = {
    "absolute path": ([("/tmp/evil.txt", b"x")], "entry '/tmp/evil.txt' has an absolute path"),
    "parent path": ([("resources/../../evil.txt", b"x")], "escapes the archive with '..'"),
    "symbolic link": ([_symlink_entry("resources/link", "/etc/passwd")], "entry 'resources/link' is a symbolic link"),
}


@pytest.mark.parametrize("case", sorted(UNSAFE))
def test_unsafe_archive_entries_are_refused_before_extraction(case, tmp_path, capsys, test_fmu_dir,
                                                              no_instantiation):
    extra, expected = UNSAFE[case]
    path = write_archive(tmp_path / "unsafe.ssp", _good_ssd(),
                         [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"], extra)
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and expected in err, err
    assert not (tmp_path / "out").exists() and not list(tmp_path.rglob("evil.txt"))


def test_oversized_archive_is_refused(tmp_path, capsys, test_fmu_dir, monkeypatch, no_instantiation):
    monkeypatch.setattr(archive_module, "MAX_TOTAL_BYTES", 100_000)
    path = write_archive(tmp_path / "big.ssp", _good_ssd(),
                         [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path)
    assert code == 2 and "exceed the limit of 100000" in err


def test_unsafe_entries_inside_an_fmu_are_refused(tmp_path, capsys, test_fmu_dir, no_instantiation):
    evil = tmp_path / "Clock.fmu"
    with zipfile.ZipFile(test_fmu_dir / "Clock.fmu") as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr("../../outside.txt", b"x")
    path = write_archive(tmp_path / "fmu.ssp", _good_ssd(), [evil, test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path)
    assert code == 2 and "component 'clock'" in err and "escapes the archive" in err


@pytest.mark.parametrize("declaration", ['<!DOCTYPE x [<!ENTITY e "boom">]>',
                                         '<!DOCTYPE x SYSTEM "file:///etc/passwd">'])
def test_xml_with_dtd_or_entities_is_refused(tmp_path, capsys, test_fmu_dir, declaration, no_instantiation):
    ssd = _good_ssd().replace("?>\n", "?>\n" + declaration + "\n", 1)
    path = write_archive(tmp_path / "dtd.ssp", ssd, [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path)
    assert code == 2 and "DTD or entity declaration" in err and "SystemStructure.ssd" in err


@pytest.mark.parametrize("name", ["../escape", "a/b", "x" * 200, ".."])
def test_component_names_that_cannot_name_a_results_file_are_refused(name, tmp_path, capsys, test_fmu_dir,
                                                                     no_instantiation):
    ssd = _good_ssd().replace('name="sink"', f'name="{name}"').replace('endElement="sink"', f'endElement="{name}"')
    path = write_archive(tmp_path / "n.ssp", ssd, [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and "is not usable" in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "escape.csv").exists()


def test_connector_unit_must_match_the_fmu(tmp_path, capsys, test_fmu_dir, no_instantiation):
    ssd = _good_ssd().replace('<ssd:Connector name="t" kind="output"><ssc:Real/>',
                              '<ssd:Connector name="t" kind="output"><ssc:Real unit="m"/>')
    assert 'unit="m"' in ssd
    path = write_archive(tmp_path / "u.ssp", ssd, [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path)
    assert code == 2 and "connector 't' is declared in 'm' but the FMU variable is in 's'" in err


def test_folder_component_source_may_not_leave_the_folder(tmp_path, capsys, test_fmu_dir, no_instantiation):
    ssd = _good_ssd().replace('source="resources/Clock.fmu"', 'source="../Clock.fmu"')
    folder = write_folder(tmp_path / "system", ssd, [test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", folder)
    assert code == 2 and "component 'clock': path '../Clock.fmu' leaves the system folder" in err


@pytest.mark.parametrize("argv, expected", [
    (["--parameter-set", "bogus"], "parameter set 'bogus' does not exist (available: nominal; or give the path of an .ssv file)"),
    (["--set", "sink.nope=1"], "component 'sink' has no variable 'nope'"),
    (["--set", "sink.u=abc"], "'abc' is not a valid Real value"),
    (["--set", "ghost.u=1"], "unknown component 'ghost'"),
    (["--set", "clock.t=1"], "'clock.t' is output, not a parameter or input"),
    (["--set", "nonsense"], "expected component.variable=value"),
    (["--record", "sink.ghost"], "--record 'sink.ghost': no such component variable"),
])
def test_bad_command_line_values_name_the_culprit(argv, expected, tmp_path, capsys, test_fmu_dir,
                                                  no_instantiation):
    path = write_archive(tmp_path / "ok.ssp", _good_ssd(), [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path, *argv, "--output", tmp_path / "out")
    assert code == 2 and expected in err, err
    assert not (tmp_path / "out").exists()


def test_missing_system_and_bad_parameter_in_a_set(tmp_path, capsys, test_fmu_dir, no_instantiation):
    code, err = _cli(capsys, "run", tmp_path / "nowhere.ssp")
    assert code == 2 and "nowhere.ssp: no such system archive or folder" in err
    ssd = _good_ssd().replace('<ssv:Parameter name="u">', '<ssv:Parameter name="gain">')
    path = write_archive(tmp_path / "p.ssp", ssd, [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path)
    assert code == 2 and "parameter set 'nominal': component 'sink' has no variable 'gain'" in err


# -- fuzzing: mutated SSDs end in success or a clear InputError, never a traceback --------

def _mutations():
    tree = etree.fromstring(_good_ssd().encode())
    elements = [e for e in tree.iter() if isinstance(e.tag, str)]
    paths = [tree.getroottree().getpath(e) for e in elements]
    attributes = sorted({(p, a) for p, e in zip(paths, elements) for a in e.attrib})
    garbage = st.sampled_from(["", " ", "-1", "0", "1e308", "nan", "x" * 300, "resources/../../x.fmu",
                               "/abs.fmu", "0.0015", "sink", "clock", "t", "u", "seen", "Real",
                               "\u00e9\u4e2d", "output", "input", "1e-300", "inf"])
    delete = st.tuples(st.just("delete"), st.sampled_from(attributes), st.none())
    change = st.tuples(st.just("set"), st.sampled_from(attributes), garbage)
    drop = st.tuples(st.just("drop"), st.sampled_from(paths[1:]), st.none())
    return st.lists(st.one_of(delete, change, drop), min_size=1, max_size=4)


def _apply(mutations):
    tree = etree.fromstring(_good_ssd().encode())
    for kind, target, value in mutations:
        path, attribute = (target, None) if kind == "drop" else target
        found = tree.getroottree().xpath(path, namespaces=tree.nsmap)
        if not found:
            continue
        element = found[0]
        if kind == "drop" and element.getparent() is not None:
            element.getparent().remove(element)
        elif kind == "delete":
            element.attrib.pop(attribute, None)
        elif kind == "set":
            element.set(attribute, value)
    return etree.tostring(tree, xml_declaration=True, encoding="UTF-8")


@pytest.mark.slow
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=_mutations())
def test_mutated_ssd_gives_success_or_a_clear_error(mutations, tmp_path_factory, test_fmu_dir):
    folder = tmp_path_factory.mktemp("fuzz")
    path = write_archive(folder / "m.ssp", _apply(mutations).decode(),
                         [test_fmu_dir / "Clock.fmu", test_fmu_dir / "Sampler.fmu"])
    try:
        master.run(path, output=folder / "out", stop_time=0.002)
    except (InputError, RunFailure) as exc:
        message = str(exc)
        assert message.strip() and "\n" not in message and "Traceback" not in message


def test_a_step_hint_that_contradicts_the_fmus_sample_period_is_refused(fmu_dir, tmp_path):
    """VisionPID samples every sample_period (0.04 s) on its own clock, which sets its step:
    an SSD hint of 0.02 s is not silently ignored."""
    ssd = ssd_text("hinted", [("pid", "VisionPID.fmu", 0.02, [])], [], base_step=0.01, stop_time=0.2)
    archive = write_archive(tmp_path / "hinted.ssp", ssd, [fmu_dir / "VisionPID.fmu"])
    with pytest.raises(InputError, match=r"StepSizeHint 0.02 s contradicts its sample_period 0.04 s"):
        master.run(archive, output=tmp_path / "out")
    agreeing = write_archive(tmp_path / "agreeing.ssp", ssd.replace('value="0.02"', 'value="0.04"'),
                             [fmu_dir / "VisionPID.fmu"])
    assert master.run(agreeing, output=tmp_path / "ok").metadata["status"] == "completed"
    chosen = master.run(archive, overrides={"pid.sample_period": 0.05}, output=tmp_path / "set")
    assert chosen.metadata["step_sizes"]["pid"] == pytest.approx(0.05)    # a period set by the user wins


@pytest.mark.parametrize("edit, expected", [
    (('startConnector="t" endElement="sink" endConnector="u"/>',
      'startConnector="t" endElement="sink" endConnector="u"><ssc:LinearTransformation factor="2"/>'
      '</ssd:Connection>'), "connection clock.t -> sink.u: its transformation is not supported"),
    (("</ssd:ParameterValues></ssd:ParameterBinding>",
      "</ssd:ParameterValues><ssd:ParameterMapping/></ssd:ParameterBinding>"),
     "component 'clock': a ParameterMapping is not supported"),
    (('endConnector="u"/>', 'endConnector="u" gain="2"/>'), "is not valid SSP 1.0: ERROR (line"),
])
def test_what_the_master_would_not_honour_is_refused_not_ignored(edit, expected, tmp_path, capsys, test_fmu_dir,
                                                                 no_instantiation):
    ssd = _good_ssd()
    assert edit[0] in ssd
    path = write_archive(tmp_path / "bad.ssp", ssd.replace(*edit), [test_fmu_dir / "Clock.fmu",
                                                                    test_fmu_dir / "Sampler.fmu"])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 2 and expected in err and err.count("\n") == 1, err


def test_an_fmu_without_this_platforms_binary_fails_naming_the_missing_library(tmp_path, capsys, test_fmu_dir):
    stripped = tmp_path / "Clock.fmu"
    with zipfile.ZipFile(test_fmu_dir / "Clock.fmu") as source, zipfile.ZipFile(stripped, "w") as copy:
        for item in source.infolist():
            if not item.filename.startswith("binaries/linux64/"):
                copy.writestr(item, source.read(item))
    ssd = ssd_text("bare", [("clock", "Clock.fmu", None, CLOCK)], [], stop_time=0.003)
    path = write_archive(tmp_path / "bare.ssp", ssd, [stripped])
    code, err = _cli(capsys, "run", path, "--output", tmp_path / "out")
    assert code == 1 and err.count("\n") == 1, err
    assert "component 'clock': instantiation failed" in err and "binaries/linux64/" in err


@pytest.mark.parametrize("folder", ["", "fmi3"])
def test_a_refused_set_is_the_masters_fmi_error_in_fmi2_and_fmi3_alike(fmu_dir, folder):
    """The master catches FmiCallError (a --resume change set into a component): an FMI 3.0
    instance, hosted through FMPy's FMU3Slave, must raise it too, not FMPy's exception."""
    from fmurig.master.descriptions import read_model_description
    from fmurig.master.errors import FmiCallError
    from fmurig.master.fmi import FmuInstance

    path = fmu_dir / folder / "Encoder.fmu"
    md = read_model_description(zipfile.ZipFile(path).read("modelDescription.xml"))
    instance = FmuInstance(md, master_module.unpacked_fmu(path, str(path)), "enc")
    try:
        if instance.version == 2:
            instance.fmu.setupExperiment(startTime=0.0)
        instance.fmu.enterInitializationMode()
        instance.fmu.exitInitializationMode()
        nf = next(v for v in md.modelVariables if v.name == "nf")
        with pytest.raises(FmiCallError, match=r"fmi[23]SetInt(eger|32) failed with status 3"):
            instance.set("Integer", [nf.valueReference], [1024])   # a fixed parameter after initialization
    finally:
        instance.close()
