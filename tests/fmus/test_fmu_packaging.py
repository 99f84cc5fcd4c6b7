"""FMUs need only the Python standard library: every module an FMU bundles
imports the standard library, pythonfmu's runtime or the FMU's own bundled code, nothing
else; controller bundles hold no plant code."""
import ast
import sys

import pytest

from fmurig.toolchain.build import CATALOGUE
from fmurig.toolchain.bundle import PROJECT_PACKAGES, ROOT, bundle_files

ALLOWED = set(sys.stdlib_module_names) | {"pythonfmu"}


def _allowed(module):
    return module.split(".")[0] in ALLOWED or any(module == p or module.startswith(p + ".") for p in PROJECT_PACKAGES)


def _imports(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield node.module


@pytest.mark.parametrize("module, name", CATALOGUE, ids=[name for _, name in CATALOGUE])
def test_fmu_bundle_imports_only_the_standard_library(module, name):
    for rel in bundle_files(module):
        for imported in _imports(ROOT / rel):
            assert _allowed(imported), f"{name}: {rel} imports {imported}"


@pytest.mark.parametrize("module, name", [(m, c) for m, c in CATALOGUE if m.startswith("fmurig.models.controllers.")])
def test_controller_bundle_holds_no_plant(module, name):
    assert not any(str(f).startswith("fmurig/models/plants") for f in bundle_files(module))
