"""Controller FMUs need no numpy: their bundles hold plain Python only (issue 4)."""
import ast

import pytest

from orchestrator.build import CATALOGUE, ROOT, bundle_files

CONTROLLERS = [(m, c) for m, c in CATALOGUE if m.startswith("controllers.")]


@pytest.mark.parametrize("module, name", CONTROLLERS)
def test_controller_bundle_imports_no_numpy_and_no_plant(module, name):
    files = bundle_files(module)
    assert not any(str(f).startswith("plants") for f in files)
    for rel in files:
        for node in ast.walk(ast.parse((ROOT / rel).read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) else [])
            for imported in names:
                assert imported.split(".")[0] not in ("numpy", "scipy"), f"{rel} imports {imported}"
