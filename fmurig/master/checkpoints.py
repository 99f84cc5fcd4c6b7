"""Checkpoints: a running system saved between two ticks, resumed in another process
(docs/master_timing.md, "Checkpoints").

One file per checkpoint, `<output>/checkpoints/<T>`:

    FMURIG-CHECKPOINT\\n                the magic line
    8 bytes                             the header's length (little-endian)
    the header                          JSON: format, the archive's SHA-256 and path, the
                                        parameter set (a file's by content: its name,
                                        SHA-256 and text), overrides, step sizes, recorded
                                        variables, algorithm, seeds, start/stop time, base
                                        step, the time and tick, the components (name, GUID)
    the snapshot                        the master core's `loop_snapshot`: every component's
                                        serialized FMU state and the master's own state
    32 bytes                            SHA-256 of everything before

Reading parses JSON and compares digests: no code runs. The snapshot's bytes go only to
the FMUs' own fmi2DeSerializeFMUstate (fmurig FMUs read them as tagged JSON, never
executing code: fmurig/fmu/state.py). The digest finds damage and edits; it is not a
signature (someone who rewrites the digest too is refused by the FMUs' own checks, or
not at all).
"""
import hashlib
import json
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from fmurig.master.errors import InputError, RunFailure
from fmurig.master.files import new_file, own_folder

MAGIC = b"FMURIG-CHECKPOINT\n"
FORMAT = 1
_DIGEST = 32
MAX_HEADER = 1 << 24


@dataclass
class Checkpoint:
    path: Path
    header: dict
    snapshot: bytes

    @property
    def time(self):
        return self.header["time"]

    @property
    def tick(self):
        return self.header["tick"]


def file_name(time):
    """The file name of a checkpoint at `time` s (its shortest exact decimal)."""
    return repr(float(time)).removesuffix(".0")


def write_checkpoint(path, header, snapshot):
    """Write a checkpoint file atomically (a partial file is never left under its name);
    raises RunFailure naming the file."""
    path = Path(path)
    body = json.dumps(dict(header, format=FORMAT), sort_keys=True).encode()
    data = MAGIC + len(body).to_bytes(8, "little") + body + snapshot
    data += hashlib.sha256(data).digest()
    partial = path.with_name(f".{path.name}.partial")
    try:
        own_folder(path.parent)
        with new_file(partial, binary=True) as file:     # a link planted there is removed, not followed
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(partial, path)
    except OSError as exc:
        try:
            partial.unlink(missing_ok=True)
        except OSError:
            pass
        raise RunFailure(f"cannot write the checkpoint {path}: {exc.strerror or exc}") from None
    return path


_FIELDS = {"archive_sha256": str, "archive": str, "system": str, "overrides": dict, "step_sizes": dict,
           "record": list, "algorithm": str, "start_time": float, "stop_time": float, "base_step": float,
           "time": float, "tick": int, "components": list}
MAX_FILE = 1 << 30          # bytes of a checkpoint file (its FMU states included)
MAX_TIME = 1e15             # s: beyond it a double no longer resolves a millisecond step
MAX_ITEMS = 100_000         # entries of one list or mapping in the header


def read_checkpoint(path):
    """The `Checkpoint` in `path`; raises InputError (one line naming the file) for a file
    that is not a whole, unaltered fmurig checkpoint of this format. The file's size is
    checked before it is read (a regular file of at most MAX_FILE bytes), the header's
    nesting and sizes before its values are used."""
    path = Path(path)

    def refuse(why):
        return InputError(f"--resume {path}: not a usable checkpoint ({why})")

    data = _read_bounded(path, refuse)
    if not data.startswith(MAGIC):
        raise refuse("not an fmurig checkpoint file")
    if len(data) < len(MAGIC) + 8 + _DIGEST or hashlib.sha256(data[:-_DIGEST]).digest() != data[-_DIGEST:]:
        raise refuse("damaged or altered: its SHA-256 does not match")
    at = len(MAGIC) + 8
    length = int.from_bytes(data[len(MAGIC):at], "little")
    if length > min(MAX_HEADER, len(data) - at - _DIGEST):
        raise refuse("its header's length is wrong")
    try:
        header = json.loads(data[at:at + length].decode())
    except (UnicodeDecodeError, ValueError):
        raise refuse("its header is not JSON") from None
    except RecursionError:
        raise refuse("its header is nested too deeply") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise refuse(f"format {header.get('format') if isinstance(header, dict) else '?'}, this fmurig "
                     f"reads format {FORMAT}")
    for name, kind in _FIELDS.items():
        value = header.get(name)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            header[name] = value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise refuse(f"its header's '{name}' is missing or not a {kind.__name__}")
    if not isinstance(header.get("parameter_set", 0), (str, type(None))):
        raise refuse("its header's 'parameter_set' is not a name")
    problem = _header_problem(header)
    if problem:
        raise refuse(f"its header's {problem}")
    return Checkpoint(path, header, data[at + length:-_DIGEST])


def _read_bounded(path, refuse):
    try:
        with open(path, "rb") as file:
            info = os.fstat(file.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise refuse("not a regular file")
            if info.st_size > MAX_FILE:
                raise refuse(f"{info.st_size} bytes, over the limit of {MAX_FILE} bytes")
            data = file.read(MAX_FILE + 1)
    except OSError as exc:
        raise InputError(f"--resume {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE:
        raise refuse(f"over the limit of {MAX_FILE} bytes")
    return data


def _scalar(value):
    return value is None or isinstance(value, (str, bool, int)) or isinstance(value, float) and math.isfinite(value)


def _header_problem(header):
    """What in a header's values is not of the shape a checkpoint writes, or None."""
    if not all(len(header[name]) <= MAX_ITEMS for name in ("overrides", "step_sizes", "record", "components")):
        return "lists or mappings are longer than a system has variables"
    if not all(isinstance(r, str) for r in header["record"]):
        return "'record' holds something other than variable names"
    if not all(isinstance(c, dict) and set(c) == {"name", "guid"} and all(isinstance(v, str) for v in c.values())
               for c in header["components"]):
        return "'components' are not (name, GUID) pairs"
    if not all(isinstance(k, str) and _scalar(v) for k, v in header["overrides"].items()):
        return "'overrides' are not names with numbers, Booleans or texts"
    if not all(isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool)
               and math.isfinite(v) and v > 0 for k, v in header["step_sizes"].items()):
        return "'step_sizes' are not names with positive numbers"
    if not all(math.isfinite(header[t]) and abs(header[t]) <= MAX_TIME
               for t in ("start_time", "stop_time", "base_step", "time")):
        return f"times are not finite or beyond {MAX_TIME:g} s"
    if not (header["base_step"] > 0 and header["start_time"] <= header["time"] <= header["stop_time"]
            and 0 <= header["tick"] <= 2 ** 53):
        return "time, tick or base step are out of their range"
    copy = header.get("parameter_file")
    if copy is not None and not (isinstance(copy, dict) and set(copy) == {"name", "sha256", "text"}
                                 and all(isinstance(v, str) for v in copy.values())):
        return "'parameter_file' is not a parameter-set file's name, SHA-256 and text"
    copy = header.get("input_file")
    if copy is not None and not (isinstance(copy, dict) and set(copy) == {"name", "sha256", "text", "interpolation"}
                                 and all(isinstance(v, str) for v in copy.values())):
        return "'input_file' is not an input file's name, SHA-256, text and interpolation"
    if len(header["archive_sha256"]) != 64 or any(c not in "0123456789abcdef" for c in header["archive_sha256"]):
        return "'archive_sha256' is not a SHA-256"
    return None
