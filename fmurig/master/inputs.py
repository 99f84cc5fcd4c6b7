"""Inputs driven by tables of (time, value): `fmurig run --input-file` and the signals the
frequency-response study injects (docs/master_timing.md, "Driven inputs").

At each tick the master's core evaluates the table at the tick's time t: before the first
time its first value, after the last its last; between, the sample at or before t (`hold`)
or the straight line through the two samples around t (`linear`, FMPy's interpolation of
an input file for Real inputs). A driven open input takes that value; a signal `added` to
a connection's end is summed with what the connection carries (an injection).
"""
import csv
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

from fmurig.master.errors import InputError
from fmurig.master.units import convert, fmu_definitions
from fmurig.master.variables import number_or_none

INTERPOLATIONS = ("linear", "hold")
MAX_BYTES = 1 << 30   # an input file's size at most (its table is held in memory)
_HEADER = re.compile(r"^\s*([^\s\[\]]+)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")   # NAME or NAME [unit]


@dataclass
class InputSignal:
    """A table driving the input `target` ('COMPONENT.VARIABLE'): `values[i]` from
    `times[i]` on, in the variable's unit unless `unit` names another; `added`: summed
    with what the input would take otherwise — a connection's value, or an open input's
    start value (an injection); not added, the input must be open."""

    target: str
    times: object
    values: object
    interpolation: str = "linear"
    added: bool = False
    unit: str = ""
    source: str = "--input-file"   # what to name in messages


@dataclass
class Drive:
    """A signal as the core runs it: component input `variable` of `component` (a
    ComponentPlan), the table in the variable's unit, `on_connection` when it is added to
    a connection's value."""

    index: int
    component: object
    variable: object
    times: object             # numpy arrays of float64
    values: object
    linear: bool
    on_connection: bool
    offset: float = 0.0       # added to every value: an open input's start, for an injection


def read_input_file(path, interpolation="linear"):
    """The `InputSignal`s of a CSV file: a `time` column (s) and one column per input,
    headed `COMPONENT.VARIABLE` or `COMPONENT.VARIABLE [unit]`; times strictly increasing."""
    import numpy as np

    path = Path(path)
    what = f"--input-file {path}"
    if interpolation not in INTERPOLATIONS:
        raise InputError(f"--interpolation '{interpolation}': choose one of {', '.join(INTERPOLATIONS)}")
    if not path.is_file():   # a folder, a pipe or a device would hang or never end
        raise InputError(f"{what}: not a regular file" if path.exists() else f"{what}: no such file")
    if path.stat().st_size > MAX_BYTES:
        raise InputError(f"{what}: larger than {MAX_BYTES >> 20} MiB")
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [row for row in csv.reader(handle) if row and any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{what}: cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    if not rows:
        raise InputError(f"{what}: empty (a header 'time,COMPONENT.VARIABLE,…' and rows are needed)")
    header = [_HEADER.match(cell) for cell in rows[0]]
    if any(match is None for match in header):
        bad = next(cell for cell, match in zip(rows[0], header) if match is None)
        raise InputError(f"{what}: column '{bad}' is not 'COMPONENT.VARIABLE' or 'COMPONENT.VARIABLE [unit]'")
    names = [(match.group(1), match.group(2) or "") for match in header]
    if names[0][0] != "time" or names[0][1] not in ("", "s"):
        raise InputError(f"{what}: the first column must be 'time' (in s), not '{rows[0][0]}'")
    if len(names) < 2:
        raise InputError(f"{what}: no input columns after 'time'")
    seen = set()
    for name, _ in names[1:]:
        if name in seen:
            raise InputError(f"{what}: column '{name}' appears twice")
        seen.add(name)
    table = np.empty((len(rows) - 1, len(names)))
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(names):
            raise InputError(f"{what}: line {line} has {len(row)} values for {len(names)} columns")
        for column, cell in enumerate(row):
            value = number_or_none(cell.strip())
            if value is None or not math.isfinite(value):
                raise InputError(f"{what}: line {line}, column '{names[column][0]}': '{cell}' is not a finite number")
            table[line - 2, column] = value
    if len(table) == 0:
        raise InputError(f"{what}: a header but no rows")
    steps = np.diff(table[:, 0])
    if len(steps) and not np.all(steps > 0):
        line = int(np.argmax(steps <= 0)) + 3
        raise InputError(f"{what}: time does not increase at line {line} "
                         f"({table[line - 3, 0]:g} s, then {table[line - 2, 0]:g} s)")
    return [InputSignal(name, table[:, 0].copy(), table[:, column].copy(), interpolation, unit=unit, source=what)
            for column, (name, unit) in enumerate(names) if column]


def file_digest(path):
    """{name, sha256, text} of an input file, for run.json and checkpoints."""
    data = Path(path).read_bytes()
    return {"name": Path(path).name, "sha256": hashlib.sha256(data).hexdigest(), "text": data.decode("utf-8")}


def _start_value(component, variable):
    value = component.start_values.get(variable.name)
    if value is None:
        value = next(v.start for v in component.model.modelVariables if v.name == variable.name)
    if isinstance(value, str) and value.strip() in ("true", "false"):
        return float(value.strip() == "true")
    number = number_or_none(value) if not isinstance(value, (int, float)) else float(value)
    return 0.0 if number is None else float(number)


def resolve(signals, by_name, driven):
    """The `Drive`s of `signals` in a plan whose components are `by_name` and whose
    connection ends are `driven` ({(component, input): connection text}); each checked:
    an input of a component, not driven twice, a table in its unit and of its type."""
    if not signals:
        return []
    import numpy as np

    drives, seen = [], set()
    for signal in signals:
        what = f"{signal.source}: column '{signal.target}'" if signal.source.startswith("--input-file") \
            else f"{signal.source} '{signal.target}'"
        component_name, _, name = str(signal.target).partition(".")
        component = by_name.get(component_name)
        variable = component.variables.get(name) if component is not None else None
        if variable is None or variable.causality != "input":
            raise InputError(f"{what}: names no input of a component (inputs are 'COMPONENT.VARIABLE'"
                             + (f"; '{name}' of {component_name} is {variable.causality}" if variable else "") + ")")
        connection = driven.get((component_name, name))
        if not signal.added and connection is not None:
            raise InputError(f"{what}: names no open input — the connection {connection} drives it")
        if signal.target in seen:
            raise InputError(f"{what}: driven twice")
        seen.add(signal.target)
        if variable.type not in ("Real", "Integer", "Enumeration", "Boolean"):
            raise InputError(f"{what}: {variable.type} inputs cannot be driven by a table")
        linear = signal.interpolation == "linear" and variable.type == "Real"
        times = np.array(signal.times, dtype=float)
        values = np.array(signal.values, dtype=float)
        if signal.unit and signal.unit != (variable.unit or ""):
            if variable.type != "Real":
                raise InputError(f"{what}: a unit '{signal.unit}' for a {variable.type} input")
            values = np.array([convert(v, signal.unit, variable.unit, fmu_definitions(component.model), what)
                               for v in values])
        if variable.type != "Real" and not np.all(values == np.round(values)):
            raise InputError(f"{what}: {variable.type} input given values that are not whole numbers")
        offset = _start_value(component, variable) if signal.added and connection is None else 0.0
        drives.append(Drive(len(drives), component, variable, times, values + offset, linear, connection is not None,
                            offset))
    return drives
