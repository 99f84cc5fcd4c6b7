"""One room per concern: the import graph, read with ast (nothing executed),
points one way — models know nothing of the master, the studies or the toolchain; the
master imports no model code and no studies; the studies reach the master only through
its public API (the `orchestrator` namespace)."""
import ast
from pathlib import Path

import pytest

from toolchain.build import ROOT

MODELS = ("plants", "controllers", "fmucore")
API = {"orchestrator"}


def _imports(package):
    """(file, imported module) for every import in the package, relative ones resolved."""
    for path in sorted((ROOT / package).rglob("*.py")):
        dotted = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    yield path.relative_to(ROOT), alias.name
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = dotted.split(".")[:-node.level]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module
                yield path.relative_to(ROOT), module


def _top(module):
    return module.split(".")[0]


@pytest.mark.parametrize("package", MODELS)
def test_models_import_neither_the_master_nor_the_studies_nor_the_toolchain(package):
    bad = [(f, m) for f, m in _imports(package) if _top(m) in ("orchestrator", "studies", "toolchain", "fmurig")]
    assert not bad, bad


def test_the_master_imports_no_model_code_and_no_studies():
    bad = [(f, m) for f, m in _imports("orchestrator")
           if _top(m) in MODELS + ("studies", "toolchain", "fmurig")]
    assert not bad, bad


def test_the_studies_reach_the_master_only_through_its_api():
    bad = [(f, m) for f, m in _imports("studies")
           if (_top(m) == "orchestrator" and m not in API) or _top(m) in ("toolchain", "fmurig")]
    assert not bad, bad


def test_the_toolchain_uses_no_studies_and_no_cli():
    bad = [(f, m) for f, m in _imports("toolchain") if _top(m) in ("studies", "fmurig")]
    assert not bad, bad


def test_no_module_is_over_about_400_lines():
    long = [(str(p.relative_to(ROOT)), n) for package in ("orchestrator", "toolchain", "studies", "fmurig",
                                                          "fmucore", "plants", "controllers")
            for p in (ROOT / package).rglob("*.py") if (n := len(p.read_text().splitlines())) > 420]
    assert not long, long


def test_the_api_namespace_offers_what_the_studies_use():
    import orchestrator

    used = set()
    for path in (ROOT / "studies").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "orchestrator":
                used.update(a.name for a in node.names)
    assert used and all(hasattr(orchestrator, name) for name in used), sorted(used)
    assert Path(orchestrator.__file__).parent.name == "orchestrator"

