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

FORMATS = ("csv", "parquet")
BLOCK_ROWS = 4096


class _CsvTable:
    """Rows kept as values and formatted per block: floats by `repr` (csv's str of a
    float is its repr), Booleans as 1/0."""

    def __init__(self, path, columns, types):
        self._file = open(path, "w", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")
        self._writer.writerow(columns)
        self._booleans = [i for i, t in enumerate(types) if t == "Boolean"]
        self._rows = []

    def append(self, row):
        self._rows.append(row)
        if len(self._rows) >= BLOCK_ROWS:
            self.flush()

    def flush(self):
        if self._booleans:
            for row in self._rows:
                for i in self._booleans:
                    row[i] = 1 if row[i] else 0
        self._writer.writerows(self._rows)
        self._rows.clear()
        self._file.flush()

    def close(self):
        self.flush()
        self._file.close()


class _ParquetTable:
    def __init__(self, path, columns, types):
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrow = {"Real": pa.float64(), "Integer": pa.int64(), "Enumeration": pa.int64(),
                 "Boolean": pa.bool_(), "String": pa.string()}
        self._pa = pa
        self._schema = pa.schema([(c, arrow[t]) for c, t in zip(columns, types)])
        self._writer = pq.ParquetWriter(str(path), self._schema)
        self._rows = []

    def append(self, row):
        self._rows.append(row)
        if len(self._rows) >= BLOCK_ROWS:
            self.flush()

    def flush(self):
        if self._rows:
            columns = zip(*self._rows)
            self._writer.write_table(self._pa.Table.from_arrays(
                [self._pa.array(c, type=f.type) for c, f in zip(columns, self._schema)],
                schema=self._schema))
            self._rows.clear()

    def close(self):
        self.flush()
        self._writer.close()


class Recorder:
    """One table per component; `write(index, time, values)` appends a row."""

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

    def write(self, index, time, values):
        self._tables[index].append([time, *values])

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
