"""Names that become file names, and files written only where the user said.

One rule for every name a tool turns into a path — component, system, parameter-set and
table names, modelIdentifiers: a *plain name* is not empty, has no '/', '\\' or '..' and no
control character, so `folder / name` stays in `folder`. Files the tools write in an
output folder are created anew: whatever is there under that name — a file or a symbolic
link someone planted — is removed first, and the file is created exclusively, without
following links, so nothing is ever written through a link to another place; the same
holds for the folders they make inside it (`own_folder`).
"""
import fcntl
import json
import os
import stat
from pathlib import Path

from fmurig.master.errors import InputError


def plain_name(name, what):
    """`name`, or InputError naming `what` when it could leave the folder it is joined to."""
    if (not isinstance(name, str) or not name or name in (".", "..") or ".." in name or "/" in name
            or "\\" in name or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        shown = repr(name) if not isinstance(name, str) or len(name) <= 60 else repr(name[:60] + "…")
        raise InputError(f"{what} {shown} is not a plain name (it must be non-empty, without '/', '\\', "
                         "'..' or control characters): it would become a path")
    return name


def new_file(path, binary=False, newline=None):
    """`path` opened for writing as a new file: what was there under that name is removed
    (a link itself, never its target), then the file is created exclusively."""
    path = Path(path)
    if path.is_symlink() or path.is_file():
        path.unlink()
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    descriptor = os.open(path, flags, 0o644)
    return os.fdopen(descriptor, "wb" if binary else "w", newline=newline)


def write_new(path, data):
    """Write `data` (str or bytes) to `path` as a new file (`new_file`)."""
    with new_file(path, binary=isinstance(data, bytes)) as handle:
        handle.write(data)
    return Path(path)


def replace_atomically(path, data):
    """Write `data` to a new hidden file beside `path`, then rename it over `path`: a reader
    sees the old or the new content, and a link at `path` is replaced, not followed."""
    path = Path(path)
    partial = path.with_name(f".{path.name}.partial")
    write_new(partial, data)
    os.replace(partial, path)
    return path


MAX_JSON = 64 << 20        # bytes of a run.json, sweep.json or sweep row


def read_json(path, limit=MAX_JSON):
    """The JSON document in the regular file `path`, its size checked before it is read;
    ValueError (one line) for anything else: too large, not a file, not UTF-8, not JSON,
    nested too deeply."""
    with open(path, "rb") as file:
        info = os.fstat(file.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{path} is not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{path} has {info.st_size} bytes, over the limit of {limit}")
        data = file.read(limit + 1)
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not UTF-8 text") from None
    except RecursionError:
        raise ValueError(f"{path} is nested too deeply") from None


def own_folder(path):
    """`path` as a real folder to write in: made if missing; a link planted under its
    name is removed (never followed) and a folder made in its place."""
    path = Path(path)
    if path.is_symlink():
        path.unlink()
    path.mkdir(parents=True, exist_ok=True)
    return path


def lock_folder(folder, busy):
    """An exclusive lock on `folder` for this process (on `folder/.lock`; the kernel
    releases it when the process dies); InputError '--output FOLDER: <busy>' if another
    process holds it. Close the returned file to release it."""
    lock = Path(folder) / ".lock"
    if lock.is_symlink():
        lock.unlink()       # a planted link is replaced, never followed
    handle = os.fdopen(os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644), "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise InputError(f"--output {folder}: {busy}") from None
    return handle
