"""Results on disk, written as the run goes (docs/master_timing.md, "Recording").

Layout (a public interface): `<output>/<component>.csv` (or `.parquet`) with a `time`
column first and one column per recorded variable named as in the FMU, each row a
communication point of that component; `<output>/run.json` with the run's metadata,
written with status `running` when the run starts and rewritten when it ends.

Crash safety. Rows are flushed in blocks and at least every `FLUSH_SECONDS` of wall
time, so a long run never holds its history in memory and a killed process (SIGKILL)
leaves every table readable up to its last flush: a CSV table is appended to (its
header written at once); a Parquet table, whose footer exists only once its writer is
closed, is written as complete part files under `<output>/.parts/<component>/` and
joined into `<component>.parquet` when the run ends. `read_table` reads the parts of a
table whose run was killed before that.

A write error (a full disk, a file-size limit, an I/O error) stops the run with a
`RunFailure` naming the file: the table that failed keeps what its last complete flush
wrote (a CSV row cut short is dropped by `read_table`, Parquet parts are written whole),
the other tables are closed as usual. run.json is written with room to spare
(`RUN_JSON_RESERVE`), so that its final version can overwrite it in place when no new file
can be made.

One run per folder: a `Recorder` refuses a folder that holds anything unless told to
overwrite it, holds an exclusive lock on `<output>/.lock` for the run (the kernel releases
it when the process dies), and before writing removes the tables of the run that used the
folder before (those its run.json lists, and any parts). A `MemoryRecorder` keeps the
tables in memory instead.
"""
import csv
import json
import os
import shutil
import time
import warnings
from pathlib import Path

from fmurig.master.errors import InputError, RunFailure
from fmurig.master.extras import require
from fmurig.master.files import lock_folder, new_file, read_json, replace_atomically

FORMATS = ("csv", "parquet")
BLOCK_ROWS = 4096
FLUSH_SECONDS = 2.0
PARQUET_PART_ROWS = 65536
PARTS = ".parts"
RUN_JSON_RESERVE = 16384   # bytes run.json takes while the run goes


def write_error(path, error):
    """The RunFailure of a write to `path` that failed."""
    return RunFailure(f"cannot write {path}: {error.strerror or error}")


class _Table:
    """Rows arrive as arrays of doubles (time first; Integer and Boolean values exact)
    and are written once `block_rows` have gathered, or when flushed."""

    block_rows = BLOCK_ROWS

    def __init__(self, path, types):
        self.path = Path(path)
        self._types = types
        self._blocks, self._count = [], 0
        self.failed = False   # a write failed: the table keeps what it had written

    def append(self, rows):
        if self.failed:
            return
        self._blocks.append(rows)
        self._count += len(rows)
        if self._count >= self.block_rows:
            self.flush()

    def flush(self):
        if self._blocks and not self.failed:
            import numpy as np   # first imported here, once the first steps are made

            rows = np.concatenate(self._blocks)
            self._blocks, self._count = [], 0
            self._guarded(self._write, rows)

    def _guarded(self, write, *args):
        try:
            write(*args)
        except OSError as exc:
            self.failed = True
            raise write_error(self.path, exc) from None


class _CsvTable(_Table):
    """Reals as Python writes floats (repr), Integers as integers, Booleans as 1/0."""

    def __init__(self, path, columns, types):
        super().__init__(path, types)
        self._file = new_file(path, newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        self._writer.writerow(columns)
        self._file.flush()
        self._whole = [i for i, t in enumerate(types) if t != "Real"]

    def _write(self, rows):
        if self._whole:
            import numpy as np

            rows = rows.astype(object)
            rows[:, self._whole] = rows[:, self._whole].astype(np.int64)
        self._writer.writerows(rows.tolist())
        self._file.flush()

    def close(self):
        try:
            self.flush()
        finally:
            try:
                self._file.close()
            except OSError as exc:   # what a failed write left in the buffer
                if not self.failed:
                    self.failed = True
                    raise write_error(self.path, exc) from None


def _arrow_schema(columns, types):
    import pyarrow as pa

    arrow = {"Real": pa.float64(), "Integer": pa.int64(), "Enumeration": pa.int64(), "Boolean": pa.bool_()}
    return pa.schema([(c, arrow[t]) for c, t in zip(columns, types)])


class _ParquetTable(_Table):
    """Complete part files while the run goes, one file at the end."""

    block_rows = PARQUET_PART_ROWS

    def __init__(self, path, columns, types):
        super().__init__(path, types)
        self._parts = self.path.parent / PARTS / self.path.stem
        self._parts.mkdir(parents=True, exist_ok=True)
        self._schema = _arrow_schema(columns, types)
        self._written = 0
        import numpy as np

        self._write(np.zeros((0, len(columns))))   # a readable, empty table at once

    def _write(self, rows):
        import numpy as np
        import pyarrow as pa
        import pyarrow.parquet as pq

        convert = {"Real": lambda c: c, "Integer": lambda c: c.astype(np.int64),
                   "Enumeration": lambda c: c.astype(np.int64), "Boolean": lambda c: c != 0.0}
        arrays = [pa.array(convert[t](rows[:, i])) for i, t in enumerate(self._types)]
        part = self._parts / f"part-{self._written:06d}.parquet"
        partial = part.with_suffix(".partial")
        try:
            with new_file(partial, binary=True) as handle:
                pq.write_table(pa.Table.from_arrays(arrays, schema=self._schema), handle, use_dictionary=False)
        except OSError:
            partial.unlink(missing_ok=True)
            raise
        os.replace(partial, part)   # a part is either absent or complete
        if self._written == 1 and len(rows):
            # the first rows replace the empty table written at the start
            (self._parts / "part-000000.parquet").unlink(missing_ok=True)
        self._written += 1

    def close(self):
        self.flush()
        if not self.failed:   # else the parts stay: read_table reads them
            self._guarded(self._join)

    def _join(self):
        import pyarrow.parquet as pq

        parts = sorted(self._parts.glob("part-*.parquet"))
        if len(parts) == 1:   # a short run: its one part is the table
            os.replace(parts[0], self.path)
        else:
            partial = self.path.with_name(f".{self.path.name}.partial")
            try:
                with new_file(partial, binary=True) as handle, \
                        pq.ParquetWriter(handle, self._schema, use_dictionary=False) as writer:
                    for part in parts:
                        table = pq.read_table(part)
                        if table.num_rows:
                            writer.write_table(table)
            except OSError:
                partial.unlink(missing_ok=True)
                raise
            os.replace(partial, self.path)
        shutil.rmtree(self._parts)
        if self._parts.parent.exists() and not any(self._parts.parent.iterdir()):
            self._parts.parent.rmdir()


def _previous_tables(output):
    """Files of the run that used `output` before: its tables (from its run.json) and parts."""
    found = [output / PARTS] if (output / PARTS).exists() else []
    try:
        previous = read_json(output / "run.json")
        names, fmt = list(previous["step_sizes"]), previous["format"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return found
    if fmt in FORMATS and all(isinstance(n, str) and "/" not in n and n not in ("", ".", "..") for n in names):
        found.extend(output / f"{name}.{fmt}" for name in names)
    return found


def typed_columns(columns, types, rows):
    """{column: array} of `rows` (doubles, time first) in their variables' types: Real as
    float64, Integer and Enumeration as int64, Boolean as bool (the Parquet tables' types)."""
    import numpy as np

    kinds = {"Integer": np.int64, "Enumeration": np.int64, "Boolean": np.bool_}
    return {name: rows[:, i].astype(kinds[kind]) if kind in kinds else rows[:, i].copy()
            for i, (name, kind) in enumerate(zip(columns, types))}


class MemoryRecorder:
    """A run's tables kept in memory, for a run with no output folder (`fmurig.simulate`)."""

    output = None

    def __init__(self, components):
        self._layout = [(c.name, ["time"] + [v.name for v in c.recorded], ["Real"] + [v.type for v in c.recorded])
                        for c in components]
        self._blocks = [[] for _ in components]

    def write_rows(self, index, rows):
        self._blocks[index].append(rows)

    def flush_if_due(self):
        pass

    def close(self):
        pass

    def tables(self):
        """{component: {column: array}} of every row recorded so far."""
        import numpy as np

        return {name: typed_columns(columns, types, np.concatenate(blocks) if blocks
                                    else np.zeros((0, len(columns))))
                for (name, columns, types), blocks in zip(self._layout, self._blocks)}

    def take(self):
        """`tables()`, then forget those rows."""
        tables = self.tables()
        self._blocks = [[] for _ in self._blocks]
        return tables


def _holds_results(folder):
    return folder.is_dir() and any(p.name != ".lock" for p in folder.iterdir())


class Recorder:
    """One table per component; `write_rows(index, rows)` appends rows (time first).

    Raises InputError when `output` cannot be a results folder (a file, unwritable),
    another run is writing to it, or it holds anything already and `overwrite` is false
    (results are never replaced without being asked to)."""

    def __init__(self, output, components, fmt="csv", overwrite=False):
        if fmt not in FORMATS:
            raise ValueError(fmt)
        self.output = Path(output)
        try:
            if not overwrite and _holds_results(self.output):
                raise InputError(f"--output {output}: holds results already (a folder of its own for each run, "
                                 "or --overwrite to replace them)")
            self.output.mkdir(parents=True, exist_ok=True)
            self._lock = lock_folder(self.output, "another run is writing to this folder")
        except (FileExistsError, NotADirectoryError):
            raise InputError(f"--output {output}: exists and is not a folder") from None
        except OSError as exc:
            raise InputError(f"--output {output}: cannot write there ({exc.strerror})") from None
        self.format = fmt
        self._tables = []
        self._flushed = time.monotonic()
        try:
            for stale in _previous_tables(self.output):
                if stale.is_dir() and not stale.is_symlink():
                    shutil.rmtree(stale)
                elif stale.exists() or stale.is_symlink():
                    stale.unlink()
            (self.output / "run.json").unlink(missing_ok=True)
            for component in components:
                columns = ["time"] + [v.name for v in component.recorded]
                path = self.output / f"{component.name}.{fmt}"
                types = ["Real"] + [v.type for v in component.recorded]
                table = _CsvTable if fmt == "csv" else _ParquetTable
                self._tables.append(table(path, columns, types))
        except OSError as exc:
            self._lock.close()
            raise InputError(f"--output {output}: cannot write there ({exc.strerror}: "
                             f"{exc.filename})") from None

    def write_rows(self, index, rows):
        self._tables[index].append(rows)

    def flush_if_due(self):
        """Write every table's pending rows if `FLUSH_SECONDS` passed since the last time."""
        if time.monotonic() - self._flushed >= FLUSH_SECONDS:
            for table in self._tables:
                table.flush()
            self._flushed = time.monotonic()

    def close(self):
        """Close every table (each one, even after another failed); raises the first
        table's RunFailure, if any."""
        failure = None
        try:
            for table in self._tables:
                try:
                    table.close()
                except RunFailure as exc:
                    failure = failure or exc
        finally:
            self._lock.close()
        if failure:
            raise failure


def write_metadata(output, metadata, reserve=False):
    """Write run.json atomically (a reader never sees half of it); with `reserve`, padded
    to `RUN_JSON_RESERVE` bytes. When no new file can be made (a full disk), the text
    overwrites the reserved file in place if it fits; OSError if even that fails."""
    path = Path(output) / "run.json"
    text = json.dumps(metadata, indent=2, sort_keys=True) + "\n"
    if reserve:
        try:
            return replace_atomically(path, text + " " * (RUN_JSON_RESERVE - len(text)))
        except OSError:
            pass   # a limit too tight for the reserve: the plain text then
    try:
        return replace_atomically(path, text)
    except OSError:
        data = text.encode()
        size = path.stat().st_size if path.is_file() and not path.is_symlink() else 0
        if size < len(data):
            raise
        with os.fdopen(os.open(path, os.O_WRONLY | os.O_NOFOLLOW | os.O_CLOEXEC), "wb") as handle:
            handle.write(data + b" " * (size - len(data)))
        path.with_name(f".{path.name}.partial").unlink(missing_ok=True)
        return path


def _read_parquet(path):
    require("pyarrow", f"{path.name}: reading Parquet tables")
    import pyarrow as pa
    import pyarrow.parquet as pq

    if path.exists():
        return pq.read_table(path)
    parts = sorted((path.parent / PARTS / path.stem).glob("part-*.parquet"))
    if not parts:
        raise FileNotFoundError(f"no such table (nor parts of one in {PARTS}/{path.stem})")
    return pa.concat_tables([pq.read_table(p) for p in parts])   # a killed run's parts


def _complete_lines(file):
    """The lines of `file` that end with a newline: a row cut short by a killed writer is
    the last line and has none."""
    for line in file:
        if line.endswith("\n"):
            yield line


def _bad_line(path, width):
    """Raise a ValueError naming the first line of the table at `path` that is not `width`
    numbers."""
    with open(path, encoding="utf-8", newline="") as file:
        for number, row in enumerate(csv.reader(_complete_lines(file)), start=1):
            if number > 1 and len(row) != width:
                raise ValueError(f"line {number} has {len(row)} fields, the header {width}")
            for field in row if number > 1 else ():
                try:
                    float(field)
                except ValueError:
                    raise ValueError(f"line {number}: {field[:40]!r} is not a number") from None


def _read_csv(path):
    """Parsed by numpy's C reader straight into floats: the flagship's 20 s table of the
    gimbal (20 001 rows, 5.6 MB of text) takes 2 MiB, not the 30 MiB of its rows as
    lists of strings."""
    import numpy as np

    with open(path, encoding="utf-8", newline="") as file:
        lines = _complete_lines(file)
        columns = next(csv.reader(lines), None)
        if not columns:
            raise ValueError("no header")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)   # numpy's note on a table of no rows
                data = np.loadtxt(lines, delimiter=",", dtype=float, comments=None, ndmin=2)
        except ValueError:
            _bad_line(path, len(columns))
            raise
    if not data.size:
        data = np.zeros((0, len(columns)))
    if data.shape[1] != len(columns):
        raise ValueError(f"the rows have {data.shape[1]} fields, the header {len(columns)}")
    return {name: data[:, i] for i, name in enumerate(columns)}


def read_table(path):
    """{column: numpy array} of a recorded table (CSV or Parquet); InputError naming the
    file if it is missing or damaged."""
    path = Path(path)
    try:
        if path.suffix == ".parquet":
            table = _read_parquet(path)
            return {name: table.column(name).to_numpy() for name in table.column_names}
        return _read_csv(path)
    except FileNotFoundError as exc:
        raise InputError(f"{path}: {exc.strerror or exc}") from None
    except (OSError, ValueError, csv.Error) as exc:   # what pyarrow, csv and numpy raise on damage
        raise InputError(f"{path}: not a readable table ({exc})") from None
