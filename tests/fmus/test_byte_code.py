"""An FMU's Python starts without compiling (fmurig/toolchain/bundle.py, `byte_code`): every
source under resources/ comes with PEP 552 checked-hash byte code for the build's Python,
which that Python loads only while the source beside it is unchanged; the master unpacks
what an instance uses, nothing else."""
import importlib.util
import subprocess
import sys
import zipfile

import pytest

from fmurig.master.master import unpacked_fmu

# count the sources compiled while the FMU is instantiated from `folder` (sys.argv[1:])
_COUNT_COMPILED = """
import sys
import importlib._bootstrap_external as loading
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
compiled = []
original = loading.SourceLoader.source_to_code
def source_to_code(self, data, path, *args, **kwargs):
    compiled.append(path)
    return original(self, data, path, *args, **kwargs)
loading.SourceLoader.source_to_code = source_to_code
folder = sys.argv[1]
description = read_model_description(folder)
fmu = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                modelIdentifier=description.coSimulation.modelIdentifier, instanceName="a")
fmu.instantiate()
fmu.freeInstance()
print("\\n".join(p for p in compiled if p.startswith(folder)))
"""


def _compiled_sources(folder):
    answer = subprocess.run([sys.executable, "-c", _COUNT_COMPILED, str(folder)], capture_output=True, text=True,
                            check=True)
    return answer.stdout.split()


@pytest.mark.parametrize("name", ("PanTilt", "RateGyro", "FuzzyPursuit"))
def test_every_source_has_checked_hash_byte_code_of_its_own_text(fmu_dir, name):
    tag = sys.implementation.cache_tag
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as archive:
        entries = {item: archive.read(item) for item in archive.namelist()}
    sources = [item for item in entries if item.startswith("resources/") and item.endswith(".py")]
    assert len(sources) > 10
    for source in sources:
        folder, _, file = source.rpartition("/")
        pyc = entries[f"{folder}/__pycache__/{file[:-3]}.{tag}.pyc"]
        assert pyc[:4] == importlib.util.MAGIC_NUMBER
        assert int.from_bytes(pyc[4:8], "little") == 0b11, f"{source}: not checked-hash byte code"
        assert pyc[8:16] == importlib.util.source_hash(entries[source]), f"{source}: byte code of another text"


def test_an_instance_compiles_nothing_and_an_edited_source_is_compiled_again(fmu_dir, tmp_path):
    folder = unpacked_fmu(fmu_dir / "RateGyro.fmu", "RateGyro")
    assert _compiled_sources(folder) == []
    copy = tmp_path / "edited"
    with zipfile.ZipFile(fmu_dir / "RateGyro.fmu") as archive:
        archive.extractall(copy)
    module = next((copy / "resources").glob("_fmurig_RateGyro_*/models/plants/rate_gyro/gyro.py"))
    module.write_text(module.read_text() + "\nEDITED = True\n")
    assert _compiled_sources(copy) == [str(module)]


def test_the_master_unpacks_the_description_binaries_and_resources_only(fmu_dir):
    folder = unpacked_fmu(fmu_dir / "PanTilt.fmu", "PanTilt")
    assert sorted(p.name for p in folder.iterdir()) == ["binaries", "modelDescription.xml", "resources"]
    with zipfile.ZipFile(fmu_dir / "PanTilt.fmu") as archive:
        wanted = {n for n in archive.namelist() if n.startswith(("binaries/", "resources/", "modelDescription"))}
        assert {"extra", "documentation"} <= {n.split("/")[0] for n in archive.namelist()}
    assert {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()} == wanted


def test_a_short_run_from_the_command_line_never_imports_the_progress_bar(fmu_dir, tmp_path):
    script = ("import sys; from fmurig.cli import main; code = main(); "
              "print('tqdm' in sys.modules); sys.exit(code)")
    answer = subprocess.run([sys.executable, "-c", script, "run", str(fmu_dir / "quadrotor_double_integrator_pid.ssp"),
                             "--stop-time", "0.01", "--output", str(tmp_path / "run")],
                            capture_output=True, text=True)
    assert answer.returncode == 0, answer.stderr
    assert answer.stdout.strip().splitlines()[-1] == "False"


def test_the_carried_pythonfmu_imports_its_builder_only_when_asked(fmu_dir, tmp_path):
    with zipfile.ZipFile(fmu_dir / "Encoder.fmu") as archive:
        archive.extractall(tmp_path)
    script = (f"import sys; sys.path.insert(0, {str(tmp_path / 'resources')!r}); import pythonfmu; "
              "print('pythonfmu.builder' in sys.modules, pythonfmu.__file__); "
              "from pythonfmu import FmuBuilder, Fmi2Slave, DefaultExperiment; print(FmuBuilder.__module__)")
    answer = subprocess.run([sys.executable, "-I", "-c", script], capture_output=True, text=True, check=True)
    lazy, builder = answer.stdout.split("\n")[:2]
    assert lazy == f"False {tmp_path / 'resources' / 'pythonfmu' / '__init__.py'}"
    assert builder == "pythonfmu.builder"
