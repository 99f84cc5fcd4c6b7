"""Checkpoints: a running system saved between two ticks, resumed in another process
(docs/master_timing.md, "Checkpoints").

One file per checkpoint, `<output>/checkpoints/<T>`:

    FMURIG-CHECKPOINT\\n                the magic line
    8 bytes                             the header's length (little-endian)
    the header                          JSON: format, the archive's SHA-256 and path, the
                                        parameter set, overrides, step sizes, recorded
                                        variables, algorithm, seeds, start/stop time, base
                                        step, the time and tick, the components (name, GUID)
    the snapshot                        the master core's `loop_snapshot`: every component's
                                        serialized FMU state and the master's own state
    32 bytes                            SHA-256 of everything before

Reading parses JSON and compares digests: no code runs. The snapshot's bytes go only to
the FMUs' own fmi2DeSerializeFMUstate (fmurig FMUs read them as tagged JSON, never
executing code: fmucore/state.py). The digest finds damage and edits; it is not a
signature (someone who rewrites the digest too is refused by the FMUs' own checks, or
not at all).
"""
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

from orchestrator.errors import InputError, RunFailure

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
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(partial, "wb") as file:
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


def read_checkpoint(path):
    """The `Checkpoint` in `path`; raises InputError (one line naming the file) for a file
    that is not a whole, unaltered fmurig checkpoint of this format."""
    path = Path(path)

    def refuse(why):
        return InputError(f"--resume {path}: not a usable checkpoint ({why})")

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"--resume {path}: {exc.strerror or exc}") from None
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
    return Checkpoint(path, header, data[at + length:-_DIGEST])
