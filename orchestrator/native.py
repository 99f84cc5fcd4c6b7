"""The project's C sources, compiled with the machine's C compiler.

Two libraries: the FMUs' status shim (compiled by the build into every FMU) and the
master's stepping loop (`stepping.c`, compiled on first use into a per-user cache,
keyed by the source's hash, so a fresh checkout or a Dask worker needs only gcc).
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


def compile_library(sources, target, flags=()):
    """Compile `sources` into the shared library `target` (replaced atomically)."""
    target = Path(target)
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    partial = target.with_name(f".{target.name}.{os.getpid()}")
    command = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Werror", *map(str, sources),
               "-o", str(partial), *flags]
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


def cached_library(source, flags=()):
    """`source` compiled into the user's cache (once per content) and loaded."""
    source = Path(source)
    digest = hashlib.sha256(source.read_bytes() + repr(flags).encode()).hexdigest()[:16]
    if digest not in _LOADED:
        target = _cache() / f"{source.stem}-{digest}.so"
        if not target.exists():
            compile_library([source], target, flags)
        _LOADED[digest] = ctypes.CDLL(str(target))
    return _LOADED[digest]
