"""`fmurig list`: the built systems, their parameter sets and variables and the shipped
studies, checked against the sources they are built from (the ssp/ folders, the study
files, the FMUs' model descriptions read here with lxml)."""
import io
import os
import subprocess
import sys
import zipfile
from pathlib import Path

from lxml import etree

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _list(fmu_dir, *arguments):
    result = subprocess.run([str(BIN / "fmurig"), "list", *arguments], capture_output=True, text=True,
                            env={**os.environ, "FMURIG_FMUS": str(fmu_dir)}, timeout=300)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_the_systems_are_the_ones_in_ssp_with_their_parameter_sets(fmu_dir):
    out = _list(fmu_dir)
    listed = [line.split(":")[0] for line in out.splitlines() if not line.startswith(" ")]
    sources = sorted(p.parent.name for p in (ROOT / "fmurig" / "systems").glob("*/SystemStructure.ssd"))
    assert listed == sources
    block = out.split("pantilt_vision_pid:")[1].split("\n")[1]
    sets = {p.stem for p in (ROOT / "fmurig" / "systems" / "pantilt_vision_pid").glob("*.ssv")}
    assert all(name in block for name in sets), block


def test_a_systems_parameter_sets_list_what_its_ssv_files_set(fmu_dir):
    out = _list(fmu_dir, "sets", "pantilt_vision_pid")
    for ssv in (ROOT / "fmurig" / "systems" / "pantilt_vision_pid").glob("*.ssv"):
        for parameter in etree.parse(str(ssv)).getroot().iter("{*}Parameter"):
            value = next(iter(parameter)).get("value")
            assert any(line.split()[0] == ssv.stem and f"{parameter.get('name')} = {value}" in line
                       for line in out.splitlines()), (ssv.stem, parameter.get("name"))


def test_a_systems_variables_are_its_fmus_variables(fmu_dir):
    out = _list(fmu_dir, "variables", "quadrotor_identified_pid").splitlines()
    with zipfile.ZipFile(fmu_dir / "quadrotor_identified_pid.ssp") as archive:
        ssd = etree.fromstring(archive.read("SystemStructure.ssd"))
        expected = 0
        for component in ssd.iter("{*}Component"):
            fmu = archive.read(component.get("source"))
            with zipfile.ZipFile(io.BytesIO(fmu)) as inner:
                md = etree.fromstring(inner.read("modelDescription.xml"))
            names = [v.get("name") for v in md.iter("ScalarVariable")]
            expected += len(names)
            assert all(any(line.startswith(f"{component.get('name')}.{n}") for line in out) for n in names)
    assert len(out) == expected
    assert any(line.startswith("Plant.phi [rad]: output Real") for line in out), out[:5]


def test_the_studies_are_the_shipped_study_files(fmu_dir):
    out = _list(fmu_dir, "studies")
    names = [line.split(":")[0] for line in out.splitlines() if not line.startswith(" ")]
    assert names == sorted(p.stem for p in (ROOT / "fmurig" / "systems" / "studies").glob("*.toml"))


def test_list_without_a_system_where_one_is_needed_is_one_line(fmu_dir):
    result = subprocess.run([str(BIN / "fmurig"), "list", "variables"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "needs a SYSTEM" in result.stderr
