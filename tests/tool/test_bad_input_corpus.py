"""No traceback, ever: every subcommand driven with bad values and damaged files.
Each case must end with a clear message and a usage or failure exit (2, or argparse's 2,
or 1 for a run that started and failed) — never a traceback, never the catch-all's
"internal error" (exit 70), which would mean a defect reached the user."""
import shutil
import zipfile

import pytest

from fmurig.cli import main

QUAD = "quadrotor_double_integrator_pid"
PANTILT = "pantilt_vision_pid"


@pytest.fixture(scope="module")
def damaged(tmp_path_factory, fmu_dir):
    """Damaged files and folders, each named for what is wrong with it."""
    root = tmp_path_factory.mktemp("damaged")
    (root / "garbage.ssp").write_bytes(b"\x00\x01not a zip" * 50)
    (root / "garbage.fmu").write_bytes(b"PK\x03\x04" + b"\xff" * 200)
    with zipfile.ZipFile(root / "empty.fmu", "w") as archive:
        archive.writestr("readme.txt", "no model description")
    with zipfile.ZipFile(root / "no_ssd.ssp", "w") as archive:
        archive.writestr("resources/x.txt", "")
    with zipfile.ZipFile(root / "bad_xml.ssp", "w") as archive:
        archive.writestr("SystemStructure.ssd", "<ssd:SystemStructureDescription")
    with zipfile.ZipFile(fmu_dir / f"{QUAD}.ssp") as source, zipfile.ZipFile(root / "cut.ssp", "w") as archive:
        for item in source.infolist():
            data = source.read(item)
            archive.writestr(item, data[: len(data) // 2] if item.filename.endswith(".fmu") else data)
    (root / "a_file").write_text("not a folder")
    for name, content in {"run_not_json": "{", "run_array": "[1, 2]", "run_no_keys": "{}",
                          "run_null": "null"}.items():
        (root / name).mkdir()
        (root / name / "run.json").write_text(content)
    good = root / "run_good"
    assert main(["run", str(fmu_dir / f"{QUAD}.ssp"), "--stop-time", "0.05", "--output", str(good)]) == 0
    for name, damage in {"table_garbage": lambda t: t.write_bytes(b"\xff\xfe\x00garbage"),
                         "table_ragged": lambda t: t.write_text("time,phi\n0,1,2\n"),
                         "table_words": lambda t: t.write_text("time,phi\nzero,one\n"),
                         "table_missing": lambda t: t.unlink(),
                         "table_empty": lambda t: t.write_text("")}.items():
        shutil.copytree(good, root / name)
        damage(next((root / name).glob("Plant.csv")))
    sweep = root / "sweep_good"
    assert main(["sweep", str(fmu_dir / f"{QUAD}.ssp"), "--vary", "roll.kd=[1400, 1600]", "--stop-time", "0.1",
                 "--scheduler", "serial", "--output", str(sweep)]) == 0
    for name, content in {"sweep_garbage": b"PAR1garbage", "sweep_empty": b""}.items():
        shutil.copytree(sweep, root / name)
        (root / name / "sweep.parquet").write_bytes(content)
    shutil.copytree(sweep, root / "sweep_columns")
    import pyarrow as pa
    import pyarrow.parquet as pq
    pq.write_table(pa.table({"unrelated": [1.0, 2.0]}), root / "sweep_columns" / "sweep.parquet")
    shutil.copytree(sweep, root / "sweep_json")
    (root / "sweep_json" / "sweep.json").write_text("[]")
    (root / "reference.csv").write_text("time,y\n0,zero\n")
    (root / "reference_ragged.csv").write_text("time,y\n0\n")
    (root / "notes.toml").write_text("[study\nbroken")
    (root / "study_types.toml").write_text('system = 3\nsamples = "many"\n')
    return root


QUAD_SSP, PANTILT_SSP, D = "QUAD_SSP", "PANTILT_SSP", "DAMAGED/"
CORPUS = [
    # run
    ["run", "nosuch_system"], ["run", D + "garbage.ssp"], ["run", D + "no_ssd.ssp"], ["run", D + "bad_xml.ssp"],
    ["run", D + "cut.ssp"], ["run", D + "a_file"], ["run", QUAD_SSP, "--stop-time", "nan"],
    ["run", QUAD_SSP, "--stop-time", "inf"], ["run", QUAD_SSP, "--stop-time", "-1"],
    ["run", QUAD_SSP, "--stop-time", "1e300"], ["run", QUAD_SSP, "--set", "roll"],
    ["run", QUAD_SSP, "--set", "roll.kd=1_000"], ["run", QUAD_SSP, "--set", "roll.kd=nan"],
    ["run", QUAD_SSP, "--set", "nosuch.kd=1"], ["run", QUAD_SSP, "--set", "roll.nosuch=1"],
    ["run", QUAD_SSP, "--step-size", "roll=0"], ["run", QUAD_SSP, "--step-size", "roll=abc"],
    ["run", QUAD_SSP, "--step-size", "roll=0.0011"], ["run", QUAD_SSP, "--parameter-set", "nosuch"],
    ["run", QUAD_SSP, "--parameter-set", "../../x"], ["run", QUAD_SSP, "--record", "roll.nosuch"],
    ["run", QUAD_SSP, "--output", D + "a_file"], ["run", QUAD_SSP, "--format", "xml"],
    ["run", QUAD_SSP, "--algorithm", "gauss-seidel"], ["run", QUAD_SSP, "--stop-time", "1_0x"],
    # export
    ["export", "nosuch_system"], ["export", D + "garbage.ssp"], ["export", QUAD_SSP, "--expose", "nosuch.x"],
    ["export", QUAD_SSP, "--expose", "roll"], ["export", QUAD_SSP, "--parameter-set", "nosuch"],
    ["export", QUAD_SSP, "--output", D + "a_file/x.fmu"],
    # plot
    ["plot", D + "nosuch"], ["plot", D + "a_file"], ["plot", D + "run_not_json"], ["plot", D + "run_array"],
    ["plot", D + "run_no_keys"], ["plot", D + "run_null"], ["plot", D + "table_garbage"],
    ["plot", D + "table_ragged"], ["plot", D + "table_words"], ["plot", D + "table_missing"],
    ["plot", D + "table_empty"], ["plot", D + "run_good", "--output", D + "a_file"],
    # plot-sweep
    ["plot-sweep", D + "nosuch"], ["plot-sweep", D + "sweep_garbage"], ["plot-sweep", D + "sweep_empty"],
    ["plot-sweep", D + "sweep_columns"], ["plot-sweep", D + "sweep_json"],
    ["plot-sweep", D + "sweep_good", "--x", "nosuch"], ["plot-sweep", D + "sweep_good", "--metrics", "nosuch"],
    ["plot-sweep", D + "sweep_good", "--group", "nosuch"],
    # design
    ["design", "pid", "--wn", "nan", "--zeta", "0.8", "--b-hat", "48"],
    ["design", "pid", "--wn", "inf", "--zeta", "0.8", "--b-hat", "48"], ["design", "pid", "--wn", "10"],
    ["design", "lyapunov", "--wn", "10", "--zeta", "-0.8", "--J", "1"], ["design", "--kc", "nan", "--tc", "1"],
    ["design", "--rho", "inf", "--outer-step", "0.04"], ["design"],
    ["design", "pid", "--wn", "10", "--zeta", "0.8", "--b-hat", "48", "--write", D + "a_file/x.ssv"],
    # tune
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--measure", "Nosuch.alpha"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--measure", "PanTilt.nosuch"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--measure", "PanTilt"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--duration", "nan"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--duration", "-1"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--start-gain", "0"],
    ["tune", "ziegler-nichols", PANTILT_SSP, "--axis", "az", "--offset", "inf"],
    ["tune", "ziegler-nichols", D + "garbage.ssp", "--axis", "az"],
    ["tune", "ziegler-nichols", QUAD_SSP, "--axis", "az"],
    # compare
    ["compare", "--parameter-set", "nosuch"], ["compare", "--stop-time", "nan"],
    ["compare", "--latency", "0.013"], ["compare", "--latency", "nan"], ["compare", "--set", "Camera"],
    ["compare", "--output", D + "a_file"],
    # sweep
    ["sweep"], ["sweep", QUAD_SSP, "--vary", "roll.kd=[]"], ["sweep", QUAD_SSP, "--vary", "roll.kd"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1,"], ["sweep", QUAD_SSP, "--vary", "roll.kd=uniform(1)"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1,,2]"], ["sweep", QUAD_SSP, "--vary", "roll.kd=[1_000]"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=normal(0, -1)"], ["sweep", QUAD_SSP, "--vary", "roll.kd=linspace(0,1,-2)"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--samples", "0"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--workers", "0"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--seed", "99999999999999999999999"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--metrics", "nosuch"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--metrics", "rms:Nosuch.x"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--scheduler", "tcp://127.0.0.1:1"],
    ["sweep", QUAD_SSP, "--vary", "roll.kd=[1]", "--output", D + "a_file"],
    ["sweep", "--study", D + "notes.toml"], ["sweep", "--study", D + "study_types.toml"],
    ["sweep", "--study", D + "nosuch.toml"],
    # validate
    ["validate", D + "nosuch.fmu"], ["validate", D + "garbage.fmu"], ["validate", D + "empty.fmu"],
    ["validate", "FMU", "--stop-time", "-1"], ["validate", "FMU", "--step", "0"], ["validate", "FMU", "--step", "nan"],
    ["validate", "FMU", "--inputs", D + "nosuch.csv"], ["validate", "FMU", "--reference", D + "reference.csv"],
    ["validate", "FMU", "--reference", D + "reference_ragged.csv"], ["validate", "FMU", "--report", D + "a_file/r.md"],
    ["validate", "--dest", D + "nosuch"],
    # reproduce, demo, build
    ["reproduce", "quadrotor", "--output", D + "a_file"], ["reproduce", "helicopter"],
    ["demo", "--dest", D + "nosuch"], ["build", "NoSuchFMU", "--dest", D + "built"],
    ["build", "--dest", D + "a_file"],
]


def _argv(case, fmu_dir, damaged):
    replace = {QUAD_SSP: str(fmu_dir / f"{QUAD}.ssp"), PANTILT_SSP: str(fmu_dir / f"{PANTILT}.ssp"),
               "FMU": str(fmu_dir / "Signal.fmu")}
    return [replace.get(a) or (str(damaged / a[len(D):]) if a.startswith(D) else a) for a in case]


@pytest.mark.parametrize("case", CORPUS, ids=[" ".join(c) for c in CORPUS])
def test_no_bad_input_ends_in_a_traceback(fmu_dir, damaged, tmp_path, capsys, monkeypatch, case):
    monkeypatch.chdir(tmp_path)   # default output folders land here
    monkeypatch.setenv("FMURIG_FMUS", str(fmu_dir))
    try:
        code = main(_argv(case, fmu_dir, damaged))
    except SystemExit as exc:   # argparse: usage and one error line
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err
    assert code in (1, 2), f"exit {code}: {err}"
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith(("usage:", " "))]
    assert lines and lines[-1].startswith("fmurig"), err
