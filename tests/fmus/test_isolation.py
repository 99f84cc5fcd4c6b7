"""Code isolation (SPEC §1): FMUs run their own bundled code whatever else the host
process has imported — two builds of one FMU with different model code, side by side
in fmpy and in libcosim, and an FMU loaded beside a decoy `fmurig.models.plants` package."""
import math
import shutil
import subprocess
import sys
import textwrap

import pytest

from fmu_driver import open_instance
from fmurig.toolchain.build import ROOT, build_fmu

OFFSET = 100.0  # what the altered build adds to every reading


@pytest.fixture(scope="module")
def two_encoders(tmp_path_factory):
    base = tmp_path_factory.mktemp("isolation")
    built = {}
    for variant in ("original", "altered"):
        root = base / variant / "src"
        for package in ("fmu", "models"):
            shutil.copytree(ROOT / "fmurig" / package, root / "fmurig" / package,
                            ignore=shutil.ignore_patterns("__pycache__"))
        if variant == "altered":
            module = root / "fmurig" / "models" / "plants" / "encoder" / "quantization.py"
            source = module.read_text()
            module.write_text(source.replace("return counts * p if", f"return {OFFSET} + counts * p if"))
            assert module.read_text() != source
        built[variant] = build_fmu("fmurig.models.plants.encoder.fmu", "Encoder", base / variant, root=root)
    return built


def test_two_builds_side_by_side_in_fmpy(two_encoders):
    original = open_instance(two_encoders["original"], "a", nf=36)
    altered = open_instance(two_encoders["altered"], "b", nf=36)
    p = 2 * math.pi / 36
    for fmu in (original, altered):
        fmu.set(angle=0.3)
        fmu.step(0.0, 1e-3)
    assert original.get("angle_meas") == pytest.approx(math.trunc(0.3 / p) * p)
    assert altered.get("angle_meas") == pytest.approx(OFFSET + math.trunc(0.3 / p) * p)
    original.close()
    altered.close()


def test_two_builds_side_by_side_in_libcosim(two_encoders):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=1_000_000)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    indices = {variant: execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=variant))
               for variant, path in two_encoders.items()}
    for index in indices.values():
        execution.real_initial_value(index, 1, 0.3)  # vr 1: angle
    assert execution.step(3)
    reading = {v: observer.last_real_values(i, [2])[0] for v, i in indices.items()}
    assert reading["altered"] - reading["original"] == pytest.approx(OFFSET)
    assert reading["original"] == pytest.approx(0.2945243112740431)


def test_fmu_ignores_the_hosts_model_modules_and_decoys_on_sys_path(fmu_dir, tmp_path):
    """The host has fmurig's own encoder law replaced in sys.modules, and folders named as
    the bundle's inner packages (`models`, `fmu`) first on sys.path: the FMU uses neither."""
    decoy = tmp_path / "decoy"
    (decoy / "models" / "plants" / "encoder").mkdir(parents=True)
    (decoy / "fmu").mkdir()
    for folder in ("models", "models/plants", "models/plants/encoder"):
        (decoy / folder / "__init__.py").write_text("")
    (decoy / "models" / "plants" / "encoder" / "quantization.py").write_text(
        "def encoder_reading(angle, slots):\n    return -12345.0\n")
    (decoy / "fmu" / "__init__.py").write_text("raise ImportError('decoy fmu')\n")
    script = textwrap.dedent(f"""
        import sys, types
        sys.path.insert(0, {str(decoy)!r})
        sys.path.insert(0, {str(ROOT / 'tests')!r})
        from fmu_driver import open_instance
        import fmurig.models.plants.encoder.quantization as law
        stand_in = types.ModuleType(law.__name__)
        stand_in.encoder_reading = lambda angle, slots: -12345.0
        sys.modules[law.__name__] = stand_in
        fmu = open_instance({str(fmu_dir / 'Encoder.fmu')!r}, nf=1024)
        fmu.set(angle=0.3)
        fmu.step(0.0, 0.001)
        print(repr(fmu.get("angle_meas")))
        fmu.close()
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    p = 2 * math.pi / 1024
    assert float(result.stdout.strip()) == pytest.approx(math.trunc(0.3 / p) * p)
