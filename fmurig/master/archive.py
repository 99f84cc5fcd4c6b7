"""Untrusted archives and XML: checked before anything is extracted or parsed.

SSP and FMU archives are zip files from anywhere. Before extraction every entry is
checked: no absolute path, no `..` component, no symbolic link, no device or other
special file, and bounded total size, entry count and compression ratio (zip bombs).
XML that declares a DTD or entities is refused before any other parser sees it
(entity expansion and external entities): the standard library's expat parses the
document, in whatever encoding it declares, and any document type declaration stops
it — decided on the parsed document, not by scanning bytes.
"""
import re
import stat
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from xml.parsers import expat

from fmurig.master.errors import InputError

MAX_TOTAL_BYTES = 2 * 1024 ** 3
MAX_ENTRIES = 20_000
MAX_RATIO = 200.0


class _Declaration(Exception):
    """A DTD or entity declaration met while parsing."""


def _refuse(*_):
    raise _Declaration()


def check_xml(data, what):
    """Refuse XML that is malformed or has a document type or entity declaration;
    returns `data`."""
    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = _refuse
    parser.EntityDeclHandler = _refuse
    parser.UnparsedEntityDeclHandler = _refuse
    try:
        parser.Parse(data, True)
    except _Declaration:
        raise InputError(f"{what}: XML with a DTD or entity declaration is not accepted") from None
    except (expat.ExpatError, ValueError, LookupError) as exc:
        raise InputError(f"{what}: malformed XML ({exc})") from None
    return data


def parse_xml(data, what):
    """The root element of checked XML (`check_xml`), parsed without entities or network."""
    from lxml import etree

    check_xml(data, what)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise InputError(f"{what}: malformed XML ({exc})") from None


def _entry_problem(info):
    name = info.filename
    if "\\" in name:
        return "has a backslash in its path"
    path = PurePosixPath(name)
    if path.is_absolute() or re.match(r"^[A-Za-z]:", name):
        return "has an absolute path"
    if ".." in path.parts:
        return "escapes the archive with '..'"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "is a symbolic link"
    kind = stat.S_IFMT(mode)
    if kind and kind not in (stat.S_IFREG, stat.S_IFDIR):
        return "is not a regular file"
    if info.file_size > 4096 and info.compress_size and info.file_size / info.compress_size > MAX_RATIO:
        return f"expands {info.file_size / info.compress_size:.0f}-fold (zip bomb?)"
    return None


def check_zip(path, what=None):
    """Check every entry of the zip at `path`; returns the list of ZipInfo."""
    what = what or str(path)
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{what}: not a readable zip archive ({exc})") from None
    if len(infos) > MAX_ENTRIES:
        raise InputError(f"{what}: {len(infos)} entries exceed the limit of {MAX_ENTRIES}")
    total = sum(info.file_size for info in infos)
    if total > MAX_TOTAL_BYTES:
        raise InputError(f"{what}: {total} bytes uncompressed exceed the limit of {MAX_TOTAL_BYTES}")
    for info in infos:
        problem = _entry_problem(info)
        if problem:
            raise InputError(f"{what}: entry '{info.filename}' {problem}")
    return infos


def read_entry(path, name, what=None):
    """The bytes of entry `name` of the zip at `path` (KeyError if absent); a damaged
    entry (bad CRC, truncated, not inflatable) is an InputError."""
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.read(name)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise InputError(f"{what or path}: entry '{name}' is damaged ({exc})") from None


def extract_zip(path, destination, what=None, folders=None):
    """Check, then extract the zip at `path` into `destination` (made if missing); with
    `folders` (names such as "resources/"), only the entries under those and the top-level files."""
    check_zip(path, what)
    destination = Path(destination).resolve()
    try:
        _extract(path, destination, what, folders)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
        raise InputError(f"{what or path}: damaged archive ({exc})") from None
    return destination


def _extract(path, destination, what, folders):
    destination.mkdir(parents=True, exist_ok=True)
    inside = {"": destination}   # folder of the archive -> its real path, checked once

    def folder(name, entry):
        if name not in inside:
            real = (destination / name).resolve()
            if destination != real and destination not in real.parents:
                raise InputError(f"{what or path}: entry '{entry}' escapes the archive")
            real.mkdir(parents=True, exist_ok=True)
            inside[name] = real
        return inside[name]

    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            if folders is not None and "/" in info.filename and not info.filename.startswith(folders):
                continue
            if info.is_dir():
                folder(info.filename.rstrip("/"), info.filename)
                continue
            parent, _, name = info.filename.rpartition("/")
            target = folder(parent, info.filename) / name
            if target.is_symlink():   # a link already in the destination, not one of ours
                raise InputError(f"{what or path}: entry '{info.filename}' escapes the archive")
            with archive.open(info) as src, open(target, "wb") as dst:
                remaining = info.file_size
                while chunk := src.read(1 << 20):
                    remaining -= len(chunk)
                    if remaining < 0:
                        raise InputError(f"{what or path}: entry '{info.filename}' is larger than declared")
                    dst.write(chunk)


ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)   # the earliest time a zip entry can carry


def write_reproducible_zip(target, entries):
    """Write {name: bytes} as a zip that depends on the content alone: entries in name
    order, each with the same timestamp and permissions, deflated. Replaced atomically."""
    target = Path(target)
    partial = target.with_name(f".{target.name}.partial")
    with zipfile.ZipFile(partial, "w") as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            # zlib's default level: level 9 took four times as long on a standalone FMU's
            # libpython (1.9 s against 0.5 s) for 0.4 % less
            archive.writestr(info, entries[name], compresslevel=6)
    partial.replace(target)
    return target


def contained(base, relative, what):
    """`base/relative`, refusing a path that leaves `base` (absolute, `..`, or a link)."""
    base = Path(base).resolve()
    if relative is None or not str(relative).strip():
        raise InputError(f"{what}: empty path")
    candidate = PurePosixPath(str(relative))
    if candidate.is_absolute() or ".." in candidate.parts or "\\" in str(relative):
        raise InputError(f"{what}: path '{relative}' leaves the system folder")
    try:
        target = (base / candidate).resolve()
        if base not in target.parents:
            raise InputError(f"{what}: path '{relative}' leaves the system folder")
        if not target.is_file():
            raise InputError(f"{what}: file '{relative}' not found")
    except OSError as exc:
        raise InputError(f"{what}: path '{relative}' is unusable ({exc.strerror})") from None
    return target
