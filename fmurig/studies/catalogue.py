"""`fmurig list`: what there is to run — the built systems, a system's parameter sets and
variables, the shipped studies — as rows of text, read from the archives and study files
themselves (nothing is run)."""
import tempfile
from pathlib import Path

from fmurig.master import built_systems_folder, load_system, resolve_system


def systems(folder=None):
    """[(name, components, parameter sets, base step [s], stop time [s])] of the systems
    built into `folder` (default: where `fmurig build` put them)."""
    folder = Path(folder) if folder is not None else built_systems_folder()
    rows = []
    for archive in sorted(folder.glob("*.ssp")):
        with tempfile.TemporaryDirectory(prefix="fmurig_list_") as workdir:
            description = load_system(archive, workdir)
        rows.append((archive.stem, ", ".join(description.components), ", ".join(_set_names(description)),
                     description.base_step, description.stop_time))
    return rows


def _set_names(description):
    names = list(description.parameter_sets)
    default = description.default_parameter_set
    return [f"{name} (default)" if name == default else name for name in names] or ["(its bindings)"]


def parameter_sets(system):
    """[(set, 'COMPONENT.VARIABLE', value as the set writes it, with its unit)] of every
    parameter set of `system`."""
    with tempfile.TemporaryDirectory(prefix="fmurig_list_") as workdir:
        description = load_system(resolve_system(system), workdir)
    return [(name, f"{component}.{variable}", bound.text + (f" {bound.unit}" if bound.unit else ""))
            for name, values in description.parameter_sets.items()
            for (component, variable), bound in values.items()]


def variables(system):
    """[(component, variable, causality, type, unit, start, description)] of every
    variable of every component of `system`, from its FMUs' model descriptions."""
    from fmurig.master import model_description

    rows = []
    with tempfile.TemporaryDirectory(prefix="fmurig_list_") as workdir:
        description = load_system(resolve_system(system), workdir)
        for name, component in description.components.items():
            md = model_description(component)
            for v in md.modelVariables:
                unit = getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType else None)
                rows.append((name, v.name, v.causality, v.type, unit or "", "" if v.start is None else v.start,
                             v.description or ""))
    return rows


def studies():
    """[(name, system, what varies, description)] of the studies shipped with fmurig."""
    import tomllib
    from importlib.resources import files

    rows = []
    for path in sorted(Path(str(files("fmurig.systems") / "studies")).glob("*.toml")):
        study = tomllib.loads(path.read_text(encoding="utf-8"))
        rows.append((path.stem, study.get("system", ""), ", ".join(study.get("vary", {})),
                     study.get("description", "")))
    return rows
