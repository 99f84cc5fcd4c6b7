"""One room per concern: the import graph, read with ast (nothing executed),
points one way — models know nothing of the master, the studies or the toolchain; the
master imports no model code and no studies; the studies reach the master only through
its public API (the `fmurig.master` namespace); nothing but `fmurig` is a top-level
package."""
import ast
from pathlib import Path

import pytest

from fmurig.toolchain.build import PACKAGE, ROOT

MODELS = ("fmurig.models", "fmurig.fmu")
MASTER, STUDIES, TOOLCHAIN = "fmurig.master", "fmurig.studies", "fmurig.toolchain"
API = {MASTER}
ROOMS = (*MODELS, MASTER, STUDIES, TOOLCHAIN)


def _within(module, package):
    return module == package or module.startswith(package + ".")


def _cli(module):
    """The command line and the top-level API: `fmurig` itself and its modules outside the rooms."""
    return module == "fmurig" or (_within(module, "fmurig") and not any(_within(module, r) for r in ROOMS))


def _imports(package):
    """(file, imported module) for every import in the package, relative ones resolved."""
    for path in sorted(ROOT.joinpath(*package.split(".")).rglob("*.py")):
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
                if module == "fmurig":   # `from fmurig import master`: what is imported is fmurig.master
                    yield from ((path.relative_to(ROOT), f"fmurig.{a.name}") for a in node.names)
                else:
                    yield path.relative_to(ROOT), module


@pytest.mark.parametrize("package", MODELS)
def test_models_import_neither_the_master_nor_the_studies_nor_the_toolchain(package):
    bad = [(f, m) for f, m in _imports(package)
           if any(_within(m, p) for p in (MASTER, STUDIES, TOOLCHAIN)) or _cli(m)]
    assert not bad, bad


def test_the_master_imports_no_model_code_and_no_studies():
    bad = [(f, m) for f, m in _imports(MASTER)
           if any(_within(m, p) for p in (*MODELS, STUDIES, TOOLCHAIN)) or _cli(m)]
    assert not bad, bad


def test_the_studies_reach_the_master_only_through_its_api():
    bad = [(f, m) for f, m in _imports(STUDIES)
           if (_within(m, MASTER) and m not in API) or _within(m, TOOLCHAIN) or _cli(m)]
    assert not bad, bad


def test_the_toolchain_uses_no_studies_and_no_cli():
    bad = [(f, m) for f, m in _imports(TOOLCHAIN) if _within(m, STUDIES) or _cli(m)]
    assert not bad, bad


def test_fmurig_is_the_only_top_level_package():
    """What the wheel installs (pyproject's package list) and what the repository holds."""
    import tomllib

    found = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    assert found["include"] == ["fmurig", "fmurig.*"]
    tops = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())
    assert tops == ["benchmarks", "fmurig"], tops   # benchmarks: a clone's `python -m benchmarks`, not installed


def test_no_module_is_over_about_400_lines():
    long = [(str(p.relative_to(ROOT)), n) for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 420]
    assert not long, long


def test_the_api_namespace_offers_what_the_studies_use():
    from fmurig import master

    used = set()
    for path in (PACKAGE / "studies").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == MASTER:
                used.update(a.name for a in node.names)
    assert used and all(hasattr(master, name) for name in used), sorted(used)
    assert Path(master.__file__).parent == PACKAGE / "master"
