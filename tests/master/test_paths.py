"""Nothing escapes its folder: names that become paths are plain names, and no
file is written through a symbolic link planted in an output folder."""
import json
import os
import zipfile

import pytest

from fmurig.cli import main
from ssp_writer import ssd_text, write_archive


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err


def _snapshot(folder):
    """{relative path: (kind, bytes or target)} of everything under `folder`."""
    found = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if os.path.islink(path):
                found[rel] = ("link", os.readlink(path))
            elif os.path.isfile(path):
                with open(path, "rb") as f:
                    found[rel] = ("file", f.read())
    return found


def _clock_archive(test_fmu_dir, path, name="clocked"):
    return write_archive(path, ssd_text(name, [("clock", "Clock.fmu", None, [])], []), [test_fmu_dir / "Clock.fmu"])


@pytest.mark.parametrize("name", ["../../escaped", "/abs/escaped", "a\\b", "tab\there", ".."])
def test_a_system_name_that_is_a_path_is_refused_by_run_and_export(test_fmu_dir, tmp_path, capsys, monkeypatch,
                                                                   name):
    work = tmp_path / "work"
    work.mkdir()
    archive = _clock_archive(test_fmu_dir, work / "x.ssp", name)
    before = _snapshot(tmp_path)
    monkeypatch.chdir(work)      # results/ and fmus/ relative to here, restored after the test
    code, err = _cli(capsys, "run", archive, "--stop-time", "0.01")
    assert code == 2 and "system name" in err and "not a plain name" in err and err.count("\n") == 1, err
    code, err = _cli(capsys, "export", archive)
    assert code == 2 and "system name" in err and "not a plain name" in err, err
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("table", ["../../loot", "/abs/elsewhere/loot", "a/b", ""])
def test_plot_refuses_table_names_from_run_json_that_are_paths(test_fmu_dir, tmp_path, capsys, table):
    archive = _clock_archive(test_fmu_dir, tmp_path / "c.ssp")
    assert _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", tmp_path / "out")[0] == 0
    metadata = json.loads((tmp_path / "out" / "run.json").read_text())
    metadata["step_sizes"] = {table: 0.001}
    (tmp_path / "out" / "run.json").write_text(json.dumps(metadata))
    (tmp_path / "loot.csv").write_text("time,x\n0,1\n")
    before = _snapshot(tmp_path)
    code, err = _cli(capsys, "plot", tmp_path / "out")
    assert code == 2 and "run.json: table" in err and "not a plain name" in err, err
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("planted", ["clock.csv", ".run.json.partial", "run.json", ".lock"])
def test_a_link_planted_in_the_output_folder_is_replaced_never_written_through(test_fmu_dir, tmp_path, capsys,
                                                                               planted):
    archive = _clock_archive(test_fmu_dir, tmp_path / "c.ssp")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / planted).symlink_to(victim)
    code, err = _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", out, "--overwrite")
    assert code == 0, err
    assert victim.read_text() == "precious\n"
    assert not (out / planted).is_symlink()
    assert json.loads((out / "run.json").read_text())["status"] == "completed"
    assert (out / "clock.csv").read_text().startswith("time")


def test_a_link_planted_where_a_parquet_table_goes_is_not_followed(test_fmu_dir, tmp_path, capsys):
    archive = _clock_archive(test_fmu_dir, tmp_path / "c.ssp")
    victim = tmp_path / "victim.bin"
    victim.write_bytes(b"precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "clock.parquet").symlink_to(victim)
    (out / ".clock.parquet.partial").symlink_to(victim)
    code, err = _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", out, "--format", "parquet",
                     "--overwrite")
    assert code == 0, err
    assert victim.read_bytes() == b"precious" and not (out / "clock.parquet").is_symlink()


def test_a_figure_is_not_written_through_a_link(test_fmu_dir, tmp_path, capsys):
    archive = _clock_archive(test_fmu_dir, tmp_path / "c.ssp")
    assert _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", tmp_path / "out")[0] == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (tmp_path / "out" / "plots").mkdir()
    (tmp_path / "out" / "plots" / "clock.png").symlink_to(victim)
    code, err = _cli(capsys, "plot", tmp_path / "out")
    assert code == 0, err
    assert victim.read_text() == "precious\n" and (tmp_path / "out" / "plots" / "clock.png").read_bytes()[:4] == b"\x89PNG"


def test_a_model_identifier_that_is_a_path_is_refused(test_fmu_dir, tmp_path, capsys):
    fmu = tmp_path / "Clock.fmu"
    with zipfile.ZipFile(test_fmu_dir / "Clock.fmu") as source, zipfile.ZipFile(fmu, "w") as copy:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'modelIdentifier="', b'modelIdentifier="../../', 1)
            copy.writestr(item, data)
    archive = write_archive(tmp_path / "m.ssp", ssd_text("m", [("clock", "Clock.fmu", None, [])], []), [fmu])
    code, err = _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", tmp_path / "out")
    assert code == 2 and "modelIdentifier" in err and "not a plain name" in err, err
