"""Shared fixtures: the FMUs are built once per test session from the working tree."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    from toolchain.build import build_all

    dest = tmp_path_factory.mktemp("fmus")
    build_all(dest, log=lambda *_: None)
    return dest


@pytest.fixture(scope="session")
def test_fmu_dir(tmp_path_factory):
    """The purpose-built FMUs of tests/testmodels, built with the project's build."""
    import shutil
    from toolchain.build import build_fmu

    base = tmp_path_factory.mktemp("testmodels")
    root = base / "src"
    for package in ("fmucore",):
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "tests" / "testmodels", root / "testmodels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    dest = base / "fmus"
    for name in ("Clock", "Sampler", "Gain", "FailAt", "Slow"):
        build_fmu("testmodels.timing", name, dest, root=root)
    for name in ("OuterStandIn", "InnerStandIn", "ThirdOrderLag"):
        build_fmu("testmodels.standins", name, dest, root=root)
    return dest
