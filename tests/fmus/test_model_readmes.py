"""Each model folder's readme lists every variable of its FMU (Reference-FMU style)."""
import pytest
from fmpy import read_model_description

from fmurig.toolchain.build import CATALOGUE, ROOT


@pytest.mark.parametrize("module, name", CATALOGUE)
def test_readme_lists_every_variable_with_its_unit(fmu_dir, module, name):
    readme = (ROOT.joinpath(*module.split(".")[:-1]) / "README.md").read_text()
    if not readme.startswith(f"# {name}\n"):   # a variant of the folder's model: its own section
        assert f"\n## {name}\n" in readme, name
        readme = readme.split(f"\n## {name}\n", 1)[1].split("\n## ", 1)[0]
    for v in read_model_description(str(fmu_dir / f"{name}.fmu")).modelVariables:
        row = next((line for line in readme.splitlines() if line.startswith(f"| `{v.name}` |")), None)
        assert row is not None, f"{name}: {v.name} missing from the readme"
        assert f"| {v.unit or '—'} |" in row, f"{name}: unit of {v.name}"
        if v.causality in ("parameter", "input"):
            assert f"| {v.start} |" in row, f"{name}: start value of {v.name}"
