"""Results on disk, written as the run goes (SPEC §11.4).

Layout (a public interface): `<output>/<component>.csv` (or `.parquet`) with a `time`
column first and one column per recorded variable named as in the FMU, each row a
communication point of that component; `<output>/run.json` with the run's metadata.
Rows are flushed in blocks, so a long run never holds its history in memory and a
failed run leaves what it recorded readable.
"""
import csv
import json
from pathlib import Path

import numpy as np

FORMATS = ("csv", "parquet")
BLOCK_ROWS = 4096


class _Table:
    """Rows arrive as arrays of doubles (time first; Integer and Boolean values exact)
    and are written once `BLOCK_ROWS` have gathered."""

    def __init__(self, types):
        self._types = types
        self._blocks, self._count = [], 0

    def append(self, rows):
        self._blocks.append(rows)
        self._count += len(rows)
        if self._count >= BLOCK_ROWS:
            self.flush()

    def flush(self):
        if self._blocks:
            self._write(np.concatenate(self._blocks))
            self._blocks, self._count = [], 0


class _CsvTable(_Table):
    """Reals as Python writes floats (repr), Integers as integers, Booleans as 1/0."""

    def __init__(self, path, columns, types):
        super().__init__(types)
        self._file = open(path, "w", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        self._writer.writerow(columns)
        self._whole = [i for i, t in enumerate(types) if t != "Real"]

    def _write(self, rows):
        if self._whole:
            rows = rows.astype(object)
            rows[:, self._whole] = rows[:, self._whole].astype(np.int64)
        self._writer.writerows(rows.tolist())
        self._file.flush()

    def close(self):
        self.flush()
        self._file.close()


class _ParquetTable(_Table):
    def __init__(self, path, columns, types):
        import pyarrow as pa
        import pyarrow.parquet as pq

        super().__init__(types)
        arrow = {"Real": pa.float64(), "Integer": pa.int64(), "Enumeration": pa.int64(), "Boolean": pa.bool_()}
        self._pa = pa
        self._schema = pa.schema([(c, arrow[t]) for c, t in zip(columns, types)])
        self._writer = pq.ParquetWriter(str(path), self._schema)

    def _write(self, rows):
        convert = {"Real": lambda c: c, "Integer": lambda c: c.astype(np.int64),
                   "Enumeration": lambda c: c.astype(np.int64), "Boolean": lambda c: c != 0.0}
        arrays = [self._pa.array(convert[t](rows[:, i])) for i, t in enumerate(self._types)]
        self._writer.write_table(self._pa.Table.from_arrays(arrays, schema=self._schema))

    def close(self):
        self.flush()
        self._writer.close()


class Recorder:
    """One table per component; `write_rows(index, rows)` appends rows (time first)."""

    def __init__(self, output, components, fmt="csv"):
        if fmt not in FORMATS:
            raise ValueError(fmt)
        self.output = Path(output)
        self.output.mkdir(parents=True, exist_ok=True)
        self.format = fmt
        self._tables = []
        for component in components:
            columns = ["time"] + [v.name for v in component.recorded]
            path = self.output / f"{component.name}.{fmt}"
            types = ["Real"] + [v.type for v in component.recorded]
            table = _CsvTable if fmt == "csv" else _ParquetTable
            self._tables.append(table(path, columns, types))

    def write_rows(self, index, rows):
        self._tables[index].append(rows)

    def close(self):
        for table in self._tables:
            table.close()


def write_metadata(output, metadata):
    path = Path(output) / "run.json"
    path.write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")
    return path


def read_table(path):
    """{column: numpy array} of a recorded table (CSV or Parquet)."""
    import numpy as np

    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq
        table = pq.read_table(path)
        return {name: table.column(name).to_numpy() for name in table.column_names}
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        columns = next(reader)
        rows = list(reader)
    data = np.array(rows, dtype=float) if rows else np.zeros((0, len(columns)))
    return {name: data[:, i] for i, name in enumerate(columns)}
