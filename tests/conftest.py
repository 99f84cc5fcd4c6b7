"""Shared fixtures: the FMUs are built from the working tree once per state of its sources,
for every test process alike (the xdist workers and the serial pass of `make test`)."""
import fcntl
import hashlib
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
SOURCES = ("fmurig/fmu", "fmurig/models", "fmurig/master", "fmurig/toolchain", "fmurig/systems", "tests/testmodels")
BUILDS = ROOT / ".pytest_cache" / "fmurig-builds"


def _sources_digest():
    digest = hashlib.sha256()
    for folder in SOURCES:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update(sys.executable.encode())
    return digest.hexdigest()[:16]


def shared_build(name, build):
    """The folder `build(folder)` filled, made once per source state: the first process
    builds it under an exclusive lock, the others wait for it and reuse it."""
    BUILDS.mkdir(parents=True, exist_ok=True)
    folder = BUILDS / f"{name}-{_sources_digest()}"
    with open(BUILDS / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / ".complete").exists():
            for stale in BUILDS.glob(f"{name}-*"):
                shutil.rmtree(stale, ignore_errors=True)
            partial = BUILDS / f".{name}.partial"
            shutil.rmtree(partial, ignore_errors=True)
            partial.mkdir()
            build(partial)
            (partial / ".complete").touch()
            partial.rename(folder)
    return folder


def _build_fmus(dest):
    """Every FMU and system, built into `dest` as `fmurig build` builds: starting from what
    `make build` left in fmus/, so that only what changed since is built again (the
    build's inputs are hashed; tests/fmus/test_fmi_quality.py checks that it is exact)."""
    import json

    from fmurig.toolchain.build import MANIFEST, build_all

    made = ROOT / "fmus"
    try:
        outputs = list(json.loads((made / MANIFEST).read_text()))
    except (OSError, ValueError):
        outputs = []
    for name in outputs:   # the build's own outputs only (not an exported FMU a user put there)
        source = made / name
        if source.is_file() and not source.is_symlink() and ".." not in Path(name).parts:
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    if outputs:
        shutil.copy2(made / MANIFEST, dest / MANIFEST)
    build_all(dest, log=lambda *_: None)


@pytest.fixture(scope="session")
def fmu_dir():
    return shared_build("fmus", _build_fmus)


def _build_test_models(base):
    from fmurig.toolchain.build import build_fmu

    root = base / "src"
    shutil.copytree(ROOT / "fmurig" / "fmu", root / "fmurig" / "fmu", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "tests" / "testmodels", root / "testmodels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    dest = base / "fmus"
    for name in ("Clock", "Sampler", "Gain", "FailAt", "Slow", "WarnAt"):
        build_fmu("testmodels.timing", name, dest, root=root)
    for name in ("OuterStandIn", "InnerStandIn", "ThirdOrderLag"):
        build_fmu("testmodels.standins", name, dest, root=root)


@pytest.fixture(scope="session")
def test_fmu_dir():
    """The purpose-built FMUs of tests/testmodels, built with the project's build."""
    return shared_build("testmodels", _build_test_models) / "fmus"


# module fixtures that take seconds to make: the tests using one run on one xdist worker
# (`--dist loadgroup`), so each is made once per session, not once per worker
SHARED_MODULE_FIXTURES = ("reproduction", "lagrange_residual", "damaged")


def pytest_collection_modifyitems(config, items):
    for item in items:
        shared = [name for name in SHARED_MODULE_FIXTURES if name in getattr(item, "fixturenames", ())]
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))
