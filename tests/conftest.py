"""Shared fixtures: the FMUs are built once per test session from the working tree."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    from orchestrator.build import build_all

    dest = tmp_path_factory.mktemp("fmus")
    build_all(dest, log=lambda *_: None)
    return dest
