"""A run's result: its tables (`result[component][column]`, numpy arrays), their units and
the run's metadata, held in memory or read from a results folder (docs/api.md)."""
from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from fmurig.master.errors import InputError
from fmurig.master.extras import require
from fmurig.master.files import plain_name, read_json
from fmurig.master.recording import FORMATS, Recorder, read_table, write_metadata


class Result(Mapping):
    """`result[component]` is {column: array} (time first, in s); `units[component]`
    {column: unit}; `metadata` what run.json holds (system, parameter set, step sizes,
    seeds, status, versions, ...); `output` the folder it was read from or saved to, or
    None for a result only in memory."""

    def __init__(self, metadata: dict[str, Any], tables: Mapping[str, Mapping[str, Any]] | None = None,
                 output: str | os.PathLike[str] | None = None):
        self.metadata = metadata
        self.output = Path(output) if output is not None else None
        self._tables = dict(tables) if tables is not None else {}

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> Result:
        """The result a run left in `folder` (its run.json and tables, read when used)."""
        folder = Path(folder)
        try:
            metadata = read_json(folder / "run.json")
            metadata["step_sizes"].items()
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise InputError(f"{folder}: not a results folder (run.json: {exc})") from None
        return cls(metadata, output=folder)

    @property
    def components(self) -> list[str]:
        return list(self.metadata["step_sizes"])

    @property
    def units(self) -> dict[str, dict[str, str]]:
        return self.metadata.get("units", {})

    def __getitem__(self, component: str) -> Mapping[str, Any]:
        if component not in self.metadata["step_sizes"]:
            raise KeyError(component)
        if component not in self._tables:
            self._tables[component] = self._read(component)
        return self._tables[component]

    def __iter__(self) -> Iterator[str]:
        return iter(self.components)

    def __len__(self) -> int:
        return len(self.components)

    def __repr__(self) -> str:
        where = f", output={str(self.output)!r}" if self.output is not None else ""
        return (f"<Result {self.metadata.get('system')} ({self.metadata.get('parameter_set')}), "
                f"{self.metadata.get('status')}, {len(self)} tables{where}>")

    def _read(self, component):
        if self.output is None:
            raise KeyError(component)
        plain_name(component, f"{self.output}/run.json: table")
        fmt = self.metadata.get("format")
        if fmt not in FORMATS:
            raise InputError(f"{self.output}/run.json: unknown table format {fmt!r}")
        return read_table(self.output / f"{component}.{fmt}")

    def save(self, folder: str | os.PathLike[str], *, format: str = "csv", overwrite: bool = False) -> Path:
        """Write the tables and run.json into `folder` (refused if it holds results
        already, unless `overwrite`); the layout of `fmurig run`'s folders."""
        if format not in FORMATS:
            raise InputError(f"format '{format}': choose one of {', '.join(FORMATS)}")
        if format == "parquet":
            require("pyarrow", "Parquet tables")
        components = [_Layout(name, self[name]) for name in self.components]
        recorder = Recorder(folder, components, format, overwrite=overwrite)
        try:
            for index, layout in enumerate(components):
                recorder.write_rows(index, layout.rows())
        finally:
            recorder.close()
        write_metadata(folder, dict(self.metadata, format=format))
        self.output = Path(folder)
        return self.output


class _Variable:
    def __init__(self, name, kind):
        self.name, self.type = name, kind


class _Layout:
    """A table as the recorder takes it: `name`, `recorded` variables, rows of doubles."""

    def __init__(self, name, table):
        import numpy as np

        self.name = name
        self._table = table
        kinds = {np.dtype(np.bool_): "Boolean", np.dtype(np.int64): "Integer"}
        self.recorded = [_Variable(column, kinds.get(np.asarray(values).dtype, "Real"))
                         for column, values in table.items() if column != "time"]

    def rows(self):
        import numpy as np

        columns = ["time"] + [v.name for v in self.recorded]
        return np.column_stack([np.asarray(self._table[c], dtype=float) for c in columns])
