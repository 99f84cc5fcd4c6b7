"""Recorded tables (fmurig/master/recording.py): a CSV table reads back as the text's
numbers, a row cut short by a killed writer is dropped, and a damaged line is named in
one message; a Parquet table is its rows whether written in one part or several."""
import math

import numpy as np

import pytest
from hypothesis import given, settings, strategies as st

from fmurig.master.errors import InputError
from fmurig.master.recording import PARTS, _ParquetTable, read_table

finite_or_not = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4).flatmap(lambda width: st.lists(st.lists(finite_or_not, min_size=width, max_size=width),
                                                        max_size=30).map(lambda rows: (width, rows))))
def test_the_columns_are_the_numbers_of_the_text(tmp_path_factory, table):
    width, rows = table
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    names = ["time"] + [f"y{k}" for k in range(1, width)]
    path.write_text("\n".join([",".join(names)] + [",".join(repr(x) for x in row) for row in rows]) + "\n")
    columns = read_table(path)
    assert list(columns) == names
    for k, name in enumerate(names):
        assert len(columns[name]) == len(rows)
        for row, value in zip(rows, columns[name]):
            assert value == row[k] or (math.isnan(value) and math.isnan(row[k]))


def test_a_row_cut_short_by_a_killed_writer_is_dropped(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,y\n0.0,1.5\n0.1,2.5\n0.2,3")
    assert read_table(path)["y"].tolist() == [1.5, 2.5]
    path.write_text("time,y\n")
    assert read_table(path)["y"].tolist() == []


@pytest.mark.parametrize("text, culprit", [("time,y\n0,1\n0.1\n", "line 3 has 1 fields, the header 2"),
                                           ("time,y\n0,1\n0.1,abc\n", "line 3: 'abc' is not a number"),
                                           ("", "no header")])
def test_a_damaged_table_is_one_message_naming_the_line(tmp_path, text, culprit):
    path = tmp_path / "t.csv"
    path.write_text(text)
    with pytest.raises(InputError) as error:
        read_table(path)
    assert str(error.value) == f"{path}: not a readable table ({culprit})"


@pytest.mark.parametrize("flushes", (0, 1, 3))
def test_a_parquet_table_is_its_rows_in_one_part_or_several(tmp_path, flushes):
    table = _ParquetTable(tmp_path / "t.parquet", ["time", "y", "n", "on"], ["Real", "Real", "Integer", "Boolean"])
    assert read_table(tmp_path / "t.parquet")["y"].tolist() == []   # readable from the start
    rows = [np.array([[k + 0.5 * j, -k * 1.25, k, k % 2] for j in range(3)], dtype=float) for k in range(flushes)]
    for block in rows:
        table.append(block)
        table.flush()
    table.close()
    assert not (tmp_path / PARTS).exists()
    read = read_table(tmp_path / "t.parquet")
    expected = np.concatenate(rows) if rows else np.zeros((0, 4))
    assert read["time"].tolist() == expected[:, 0].tolist() and read["y"].tolist() == expected[:, 1].tolist()
    assert read["n"].tolist() == expected[:, 2].astype(int).tolist()
    assert read["on"].tolist() == (expected[:, 3] != 0).tolist()
