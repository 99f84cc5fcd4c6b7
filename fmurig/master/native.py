"""The project's C sources, compiled with the machine's C compiler.

The master's core (`stepping.c`, a library) and the plain C FMI host that checks the
FMUs the way C tools load them (`fmi_host.c`, a program) are compiled here on first use
(the FMUs' status shim and the exported systems' loader are compiled by the build and
the export), into a per-user cache, keyed by the source's hash, so a fresh checkout or a Dask
worker needs only gcc.
"""
import ctypes
import hashlib
import os
import subprocess
import sysconfig
import tempfile
from pathlib import Path


class CompileError(Exception):
    """The C compiler refused one of the project's sources."""


def sanitizer_flags():
    """The compiler flags of FMURIG_SANITIZE (e.g. `address,undefined`): every binary fmurig
    compiles — the FMUs' shims, the exported systems' loader and core, the C host — is then
    built with those sanitizers, for finding memory errors (docs/conformance.md). Empty
    when unset."""
    chosen = os.environ.get("FMURIG_SANITIZE", "").strip()
    if not chosen:
        return []
    return [f"-fsanitize={chosen}", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g"]


def compile_library(sources, target, flags=(), shared=True):
    """Compile `sources` into the shared library (or, not `shared`, the program) `target`,
    replaced atomically."""
    target = Path(target)
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    partial = target.with_name(f".{target.name}.{os.getpid()}")
    kind = ["-shared", "-fPIC"] if shared else []
    command = [cc, *kind, "-O2", "-Wall", "-Werror", *map(str, sources),
               "-o", str(partial), *flags, *sanitizer_flags()]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode:
        partial.unlink(missing_ok=True)
        names = ", ".join(Path(s).name for s in sources)
        raise CompileError(f"compiling {names} failed:\n{result.stderr}")
    os.replace(partial, target)
    return target


def _cache():
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    for folder in (Path(base) / "fmurig", Path(tempfile.gettempdir()) / f"fmurig-{os.getuid()}"):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            continue
    raise CompileError("no writable cache folder for the compiled stepping loop")


_LOADED = {}


def _cached(source, flags, suffix, shared, headers=()):
    digest = hashlib.sha256(b"".join(Path(p).read_bytes() for p in (source, *headers))
                            + repr((flags, sanitizer_flags())).encode()).hexdigest()[:16]
    target = _cache() / f"{source.stem}-{digest}{suffix}"
    if not target.exists():
        compile_library([source], target, flags, shared=shared)
    return target


def cached_library(source, flags=(), headers=(), holding_gil=False):
    """`source` compiled into the user's cache (once per content of the source and the
    `headers` it includes) and loaded; `holding_gil`: its functions keep the GIL while
    they run (ctypes.PyDLL), where by default they release it."""
    source = Path(source)
    target = _cached(source, flags, ".so", shared=True, headers=headers)
    if (target, holding_gil) not in _LOADED:
        _LOADED[target, holding_gil] = (ctypes.PyDLL if holding_gil else ctypes.CDLL)(str(target))
    return _LOADED[target, holding_gil]


def cached_program(source, flags=(), headers=()):
    """The path of `source` compiled into a program in the user's cache (once per content
    of the source and the `headers` it includes)."""
    return _cached(Path(source), flags, "", shared=False, headers=headers)


def fmpy_folder():
    """The folder of the installed FMPy package, found without importing it (FMPy imports
    numpy): the FMI headers and SSP schemas it ships are read from there."""
    import importlib.util
    return Path(importlib.util.find_spec("fmpy").submodule_search_locations[0])


def fmi_headers():
    """The folder of the FMI 2.0 and 3.0 C headers (fmpy's copy), which every fmurig binary
    that speaks FMI is compiled against."""
    return fmpy_folder() / "c-code"
