"""`fmurig run --input-file`: open inputs driven by a CSV table (docs/master_timing.md,
"Driven inputs"). A run driven by the table equals the run in which a Signal FMU gives the
same values, bit for bit; `linear` and `hold` mean what they say; the same table drives the
system exported as one FMU through FMPy's input; bad tables are refused in one line."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fmurig
from ssp_writer import ssd_text, write_archive

ROOT = Path(__file__).resolve().parents[2]
STEP = 0.002


def _fmurig(*args, cwd):
    return subprocess.run([sys.executable, "-m", "fmurig", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def systems(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("inputs")
    plant = [("Plant", "QuadrotorRigIdentified.fmu", STEP, [])]
    write_archive(folder / "plant.ssp", ssd_text("plant", plant, [], base_step=STEP, stop_time=1.0),
                  [fmu_dir / "QuadrotorRigIdentified.fmu"])
    signal = [("signal", {"sig": [("amp", "Real", 0.02), ("freq", "Real", 3.0), ("step_amp", "Real", -0.01),
                                  ("step_time", "Real", 0.31)]})]
    write_archive(folder / "driven.ssp",
                  ssd_text("driven", plant + [("sig", "Signal.fmu", STEP, [])], [("sig", "y", "Plant", "u_roll")],
                           base_step=STEP, stop_time=1.0, parameter_sets=signal),
                  [fmu_dir / "QuadrotorRigIdentified.fmu", fmu_dir / "Signal.fmu"])
    return folder


def _write(path, header, rows):
    path.write_text("\n".join([",".join(header)] + [",".join(repr(float(v)) for v in row) for row in rows]) + "\n")
    return path


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
def test_a_table_equals_a_signal_fmu_giving_the_same_values(systems, tmp_path, interpolation):
    by_fmu = fmurig.simulate(systems / "driven.ssp", parameter_set="signal")
    sig = by_fmu["sig"]
    table = _write(tmp_path / "u.csv", ["time", "Plant.u_roll [1]"], zip(sig["time"].tolist(), sig["y"].tolist()))
    by_table = fmurig.simulate(systems / "plant.ssp", input_file=table, interpolation=interpolation)
    for column in by_fmu["Plant"]:
        assert np.array_equal(by_table["Plant"][column], by_fmu["Plant"][column]), column
    assert by_table.metadata["input_file"]["inputs"] == ["Plant.u_roll"]
    assert by_table.metadata["input_file"]["interpolation"] == interpolation


def test_linear_and_hold_between_the_table_times(systems, tmp_path):
    """The value an FMU takes at tick t_k (recorded at t_k+1, after the step it drove)."""
    table = _write(tmp_path / "ramp.csv", ["time", "Plant.u_roll"], [(0.0, 0.0), (0.1, 0.1), (0.2, -0.1)])
    linear = fmurig.simulate(systems / "plant.ssp", input_file=table, record=["Plant.u_roll"], stop_time=0.3)
    held = fmurig.simulate(systems / "plant.ssp", input_file=table, interpolation="hold", record=["Plant.u_roll"],
                           stop_time=0.3)
    t = linear["Plant"]["time"][:-1]
    applied_linear, applied_held = linear["Plant"]["u_roll"][1:], held["Plant"]["u_roll"][1:]
    assert np.allclose(applied_linear, np.interp(t, [0.0, 0.1, 0.2], [0.0, 0.1, -0.1]), rtol=0, atol=1e-15)
    assert np.array_equal(applied_held, np.where(t < 0.1 - 1e-9, 0.0, np.where(t < 0.2 - 1e-9, 0.1, -0.1)))


def test_the_exported_system_takes_the_same_table_through_fmpy(systems, tmp_path):
    """FMPy interpolates an input file's Real columns linearly at each communication point:
    the exported system driven by it follows `fmurig run --input-file`."""
    from fmpy import simulate_fmu

    times = np.arange(0.0, 1.0 + 1e-9, 0.05)
    values = 0.02 * np.sin(7.0 * times)
    table = _write(tmp_path / "u.csv", ["time", "Plant.u_roll"], zip(times.tolist(), values.tolist()))
    run = fmurig.simulate(systems / "plant.ssp", input_file=table)
    fmu = tmp_path / "plant.fmu"
    done = _fmurig("export", systems / "plant.ssp", "--expose", "Plant.u_roll", "Plant.phi", "--output", fmu,
                   "--no-reference", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    signal = np.array(list(zip(times, values)), dtype=[("time", float), ("Plant.u_roll", float)])
    rows = simulate_fmu(fmu, input=signal, output=["Plant.phi"], step_size=STEP, output_interval=STEP, stop_time=1.0)
    assert np.allclose(rows["time"], run["Plant"]["time"], rtol=0, atol=1e-12)
    assert np.allclose(rows["Plant.phi"], run["Plant"]["phi"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("lines, message", [
    (["time,Plant.phi", "0,1"], "column 'Plant.phi': names no input of a component"),
    (["time,Plant.nothing", "0,1"], "column 'Plant.nothing': names no input"),
    (["time,Plant.u_roll", "0,1", "0.2,1", "0.1,2"], "time does not increase at line 4"),
    (["time,Plant.u_roll", "0,1", "0,2"], "time does not increase at line 3"),
    (["t,Plant.u_roll", "0,1"], "the first column must be 'time'"),
    (["time,Plant.u_roll", "0,abc"], "line 2, column 'Plant.u_roll': 'abc' is not a finite number"),
    (["time,Plant.u_roll", "0,nan"], "is not a finite number"),
    (["time,Plant.u_roll,Plant.u_roll", "0,1,2"], "appears twice"),
    (["time,Plant.u_roll [V]", "0,1"], "unit 'V'"),
    (["time,Plant.u_roll", "0"], "line 2 has 1 values for 2 columns"),
])
def test_bad_tables_are_refused_in_one_line(systems, tmp_path, lines, message):
    table = tmp_path / "bad.csv"
    table.write_text("\n".join(lines) + "\n")
    done = _fmurig("run", systems / "plant.ssp", "--input-file", table, "--output", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "out").exists()


def test_a_connected_input_is_not_an_open_one(systems, tmp_path):
    table = _write(tmp_path / "u.csv", ["time", "Plant.u_roll"], [(0.0, 0.0)])
    done = _fmurig("run", systems / "driven.ssp", "--input-file", table, "--output", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "names no open input — the connection sig.y -> Plant.u_roll drives it" in done.stderr


def test_a_checkpoint_carries_its_input_file(systems, tmp_path):
    """Resumed, the run goes on with the table it started with (a copy in the checkpoint)."""
    table = _write(tmp_path / "u.csv", ["time", "Plant.u_roll"], [(0.0, 0.0), (0.5, 0.05), (1.0, -0.05)])
    whole = fmurig.simulate(systems / "plant.ssp", input_file=table, output=tmp_path / "whole", checkpoint_at=[0.4])
    table.unlink()
    resumed = fmurig.simulate(None, resume=tmp_path / "whole" / "checkpoints" / "0.4", output=tmp_path / "resumed")
    late = whole["Plant"]["time"] >= 0.4 - 1e-9
    assert np.array_equal(resumed["Plant"]["phi"], whole["Plant"]["phi"][late])


def test_a_pipe_a_folder_or_a_missing_file_is_refused(systems, tmp_path):
    import os as system

    pipe = tmp_path / "pipe.csv"
    system.mkfifo(pipe)
    for path, message in ((pipe, "not a regular file"), (tmp_path, "not a regular file"),
                          (tmp_path / "missing.csv", "no such file")):
        with pytest.raises(fmurig.InputError, match=message):
            fmurig.simulate(systems / "plant.ssp", input_file=path)


def test_any_text_is_read_or_refused_in_one_message(tmp_path):
    """Hostile tables: whatever the bytes, a list of signals or an InputError, nothing else."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from fmurig.master import InputError
    from fmurig.master.inputs import read_input_file

    cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=6),
                     st.sampled_from(["time", "Plant.u_roll", "Plant.u_roll [1]", "", "[", "]", "1e400", "-0"]))
    line = st.lists(cell, max_size=4).map(",".join)

    @settings(max_examples=150, deadline=None)
    @given(st.lists(line, max_size=6), st.binary(max_size=20))
    def check(lines, tail):
        table = tmp_path / "t.csv"
        table.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass") + tail)
        try:
            signals = read_input_file(table)
        except InputError:
            return
        assert signals and all(len(s.times) == len(s.values) for s in signals)

    check()
