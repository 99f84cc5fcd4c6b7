"""Values that used to end in a traceback or pass silently: each is one line and
exit 2 now, or handled — a sweep's row cut short is run again, repeated flags add up."""
import json

import pytest
from lxml import etree

from fmurig.cli import main
from ssp_writer import ssd_text, write_archive

QUAD = "quadrotor_double_integrator_pid"


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.out, captured.err


@pytest.mark.parametrize("argv, message", [
    (["sweep", "SYSTEM", "--seed", "-1", "--vary", "roll.kd=[1400]"], "--seed -1"),
    (["sweep", "SYSTEM", "--vary", "roll.kd=0:1e308:1e-308"], "--vary 'roll.kd=0:1e308:1e-308'"),
    (["design", "--kc", "0", "--tc", "0.5"], "--kc 0: must be a positive finite number"),
    (["design", "--rho", "0.3", "--outer-step", "0"], "--outer-step 0"),
    (["design", "pid", "--wn", "0", "--zeta", "0.8", "--b-hat", "48"], "--wn 0"),
    (["design", "lyapunov", "--wn", "10", "--zeta", "0.8", "--J", "-1"], "--J -1"),
])
def test_bad_values_are_one_line_and_exit_2(fmu_dir, tmp_path, capsys, argv, message):
    argv = [str(fmu_dir / f"{QUAD}.ssp") if a == "SYSTEM" else a for a in argv]
    code, _, err = _cli(capsys, *argv, *(["--output", tmp_path / "out", "--scheduler", "serial"]
                                         if argv[0] == "sweep" else []))
    assert code == 2 and message in err and err.count("\n") == 1, err


def test_design_writes_well_formed_xml_for_any_name_and_refuses_non_finite_gains(tmp_path, capsys):
    target = tmp_path / "mine.ssv"
    code, _, err = _cli(capsys, "design", "pid", "--wn", "10", "--zeta", "0.8", "--b-hat", "48",
                        "--write", target, "--name", 'a"b<c&d')
    assert code == 0, err
    assert etree.parse(str(target)).getroot().get("name") == 'a"b<c&d'
    code, _, err = _cli(capsys, "design", "pid", "--wn", "1e200", "--zeta", "0.8", "--b-hat", "1e-200",
                        "--write", tmp_path / "huge.ssv")
    assert code == 2 and "non-finite" in err and not (tmp_path / "huge.ssv").exists(), err


@pytest.mark.parametrize("damage", [{"step_sizes": "x"}, {"step_sizes": {"clock": "fast"}}, {"base_step": None}])
def test_plot_of_a_run_json_with_wrong_types_is_one_line(test_fmu_dir, tmp_path, capsys, damage):
    archive = write_archive(tmp_path / "c.ssp", ssd_text("c", [("clock", "Clock.fmu", None, [])], []),
                            [test_fmu_dir / "Clock.fmu"])
    assert _cli(capsys, "run", archive, "--stop-time", "0.01", "--output", tmp_path / "out")[0] == 0
    metadata = json.loads((tmp_path / "out" / "run.json").read_text())
    metadata.update(damage)
    (tmp_path / "out" / "run.json").write_text(json.dumps(metadata))
    code, _, err = _cli(capsys, "plot", tmp_path / "out")
    assert code == 2 and "run.json" in err and err.count("\n") == 1, err


def test_a_sweep_row_cut_short_is_run_again_on_resume(fmu_dir, tmp_path, capsys):
    argv = ["sweep", fmu_dir / f"{QUAD}.ssp", "--vary", "roll.kd=[1400, 1600]", "--stop-time", "0.2",
            "--scheduler", "serial", "--output", tmp_path / "sweep"]
    assert _cli(capsys, *argv)[0] == 0
    row = tmp_path / "sweep" / "rows" / "run-00001.json"
    complete = json.loads(row.read_text())
    row.write_text(row.read_text()[:15])            # killed while writing it
    code, _, err = _cli(capsys, *argv)
    assert code == 0, err
    assert json.loads(row.read_text()) == complete


def test_repeated_expose_flags_add_up(fmu_dir, tmp_path, capsys):
    from fmpy import read_model_description

    code, _, err = _cli(capsys, "export", fmu_dir / f"{QUAD}.ssp", "--expose", "roll.u", "--expose", "pitch.u",
                        "--output", tmp_path / "q.fmu", "--no-reference")
    assert code == 0, err
    names = {v.name for v in read_model_description(str(tmp_path / "q.fmu")).modelVariables if v.causality == "output"}
    assert {"roll.u", "pitch.u"} <= names


def test_plot_warns_naming_a_completed_runs_table_cut_short(test_fmu_dir, tmp_path, capsys):
    archive = write_archive(tmp_path / "c.ssp", ssd_text("c", [("clock", "Clock.fmu", None, []),
                                                               ("other", "Clock.fmu", None, [])], []),
                            [test_fmu_dir / "Clock.fmu"])
    assert _cli(capsys, "run", archive, "--stop-time", "0.1", "--output", tmp_path / "out")[0] == 0
    assert _cli(capsys, "plot", tmp_path / "out")[2] == "", "a whole run plots without a word"
    table = tmp_path / "out" / "clock.csv"
    table.write_text("".join(table.read_text().splitlines(keepends=True)[:51]))   # rows to t=0.049
    code, out, err = _cli(capsys, "plot", tmp_path / "out")
    assert code == 0 and "wrote" in out, err
    assert err == ("fmurig: warning: table 'clock' ends at t=0.049 s, but the run completed at t=0.1 s "
                   "(run.json): the table was cut short\n"), err


def test_two_sweeps_into_one_folder_the_second_is_refused(fmu_dir, tmp_path):
    import subprocess
    import sys
    import time
    from pathlib import Path

    fmurig = str(Path(sys.executable).parent / "fmurig")
    argv = [fmurig, "sweep", str(fmu_dir / f"{QUAD}.ssp"), "--vary", "roll.kd=linspace(1400, 1600, 40)",
            "--stop-time", "2", "--scheduler", "serial", "--output", str(tmp_path / "sweep")]
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list((tmp_path / "sweep" / "rows").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    first.terminate()
    first.communicate(timeout=120)
    assert second.returncode == 2, second.stderr
    assert second.stderr == f"fmurig: error: --output {tmp_path / 'sweep'}: another sweep is writing to this folder\n"


def test_run_json_has_each_columns_unit_and_plots_label_every_axis_with_it(fmu_dir, tmp_path, capsys, monkeypatch):
    import matplotlib.pyplot as plt

    from fmurig.studies import plotting

    assert _cli(capsys, "run", fmu_dir / f"{QUAD}.ssp", "--stop-time", "0.05", "--output", tmp_path / "out")[0] == 0
    units = json.loads((tmp_path / "out" / "run.json").read_text())["units"]
    assert units["Plant"]["phi"] == "rad" and units["Plant"]["time"] == "s"
    labels = {}

    def keep(fig, path):
        labels[path.stem] = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
        plt.close(fig)
        return path

    monkeypatch.setattr(plotting, "_save", keep)
    plotting.plot_results(tmp_path / "out")
    assert ("", "phi [rad]") in labels["Plant"] and labels["Plant"][-1][0] == "time [s]"
    for component, axes in labels.items():
        for _, ylabel in axes:
            column = ylabel.split(" [")[0]
            assert ylabel == f"{column} [{units[component][column]}]", (component, ylabel)
