"""Bundling an FMU's model code: the project modules (`fmurig.fmu`, `fmurig.models`) a
class imports, found by reading their imports (nothing executed), copied under a package
name unique to their content (`_fmurig_<Name>_<hash>`) with the project imports rewritten
to it, so two FMUs (or two versions of one) loaded into one Python never share model code
through `sys.modules` (docs/README.md, code isolation)."""
import ast
import hashlib
from pathlib import Path

from fmurig.master.errors import InputError

ROOT = Path(__file__).resolve().parents[2]   # the folder holding the `fmurig` package
PACKAGE = ROOT / "fmurig"
PROJECT_PACKAGES = ("fmurig.fmu", "fmurig.models")   # what the FMUs carry
SHIM_SOURCE = PACKAGE / "fmu" / "fmi_status_shim.c"
SHIM_SOURCES = (SHIM_SOURCE, *(PACKAGE / "fmu" / name for name in
                              ("file_uri.h", "fmi_bindings.h", "fmi_message.h", "fmi_states.h", "fmu_state.h",
                               "fmu_state_functions.h", "python_start.h", "fast_path.h",
                               "fast_io.h")))


class BuildError(InputError):
    """The catalogue cannot be built as asked (the CLI's exit 2, like any bad input)."""


def _module_file(root, dotted):
    path = root.joinpath(*dotted.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return None


def _is_project(dotted):
    return any(dotted == package or dotted.startswith(package + ".") for package in PROJECT_PACKAGES)


def _project_imports(source, path):
    """(line number, module) of every project import in `source`."""
    found = []
    for node in ast.walk(ast.parse(source, str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _is_project(alias.name):
                    raise BuildError(f"{path}:{node.lineno}: write project imports as "
                                     f"'from {alias.name} import ...'")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise BuildError(f"{path}:{node.lineno}: relative imports are not bundled")
            if _is_project(node.module):
                found.append((node.lineno, node.module, [a.name for a in node.names]))
    return found


def bundle_files(module, root=ROOT):
    """Project files (relative paths) that `module` needs, including package inits
    (but `fmurig`'s own: the bundle replaces it)."""
    pending = [_module_file(root, module)]
    files = set()
    while pending:
        path = pending.pop()
        if path is None or path in files:
            continue
        files.add(path)
        rel = path.relative_to(root)
        for depth in range(1, len(rel.parts)):
            init = root.joinpath(*rel.parts[:depth], "__init__.py")
            if init.is_file() and rel.parts[:depth] != ("fmurig",):
                pending.append(init)
        for _, dotted, names in _project_imports(path.read_text(), path):
            pending.append(_module_file(root, dotted))
            pending.extend(_module_file(root, f"{dotted}.{name}") for name in names)
    return sorted(p.relative_to(root) for p in files)


def in_bundle(dotted):
    """`fmurig.models.plants.x` is `<bundle>.models.plants.x` inside the FMU."""
    return dotted.removeprefix("fmurig.")


def rewrite_imports(source, path, bundle):
    lines = source.splitlines(keepends=True)
    for lineno, dotted, _ in _project_imports(source, path):
        old = f"from {dotted} "
        index = lineno - 1
        if old not in lines[index]:
            raise BuildError(f"{path}:{lineno}: keep 'from {dotted} import' on one line")
        lines[index] = lines[index].replace(old, f"from {bundle}.{in_bundle(dotted)} ", 1)
    return "".join(lines)


def bundle_tag(files, root):
    digest = hashlib.sha256()
    for rel in files:
        digest.update(str(rel).encode())
        digest.update((root / rel).read_bytes())
    for source in SHIM_SOURCES:
        digest.update(source.read_bytes())
    return digest.hexdigest()[:12]


_COMPILE_ALL = """
import importlib.util, marshal, sys
from importlib._bootstrap_external import _code_to_hash_pyc
sources = marshal.load(sys.stdin.buffer)
compiled = {name: _code_to_hash_pyc(compile(text, name, "exec", dont_inherit=True),
                                    importlib.util.source_hash(text), checked=True)
            for name, text in sources.items()}
marshal.dump(compiled, sys.stdout.buffer)
"""


def byte_code(entries):
    """The `__pycache__` entries of the `.py` files among `entries` for the build's Python:
    checked-hash byte code (PEP 552), which that Python loads after comparing the hash of
    the source beside it (an edited source is compiled again) and other versions ignore.
    Compiled in a process with a fixed hash seed, so the same sources give the same bytes;
    the FMU's Python then compiles nothing when it starts (about 25 ms an FMU)."""
    import marshal
    import os
    import subprocess
    import sys

    sources = {name: data for name, data in entries.items() if name.endswith(".py")}
    # this Python, or the one its venv was made from (the same version) if it is gone
    python = next((p for p in (sys.executable, getattr(sys, "_base_executable", "")) if p and os.path.isfile(p)),
                  None)
    if python is None:
        raise BuildError("compiling the FMU's Python: neither this interpreter nor its base is on disk")
    answer = subprocess.run([python, "-I", "-c", _COMPILE_ALL], input=marshal.dumps(sources),
                            capture_output=True, env={**os.environ, "PYTHONHASHSEED": "0"})
    if answer.returncode:
        raise BuildError(f"compiling the FMU's Python failed: {answer.stderr.decode(errors='replace').strip()}")
    tag = sys.implementation.cache_tag
    return {f"{name.rpartition('/')[0]}/__pycache__/{name.rpartition('/')[2][:-3]}.{tag}.pyc": pyc
            for name, pyc in marshal.loads(answer.stdout).items()}
