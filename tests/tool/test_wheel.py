"""fmurig as a user installs it: a wheel built from the repository, installed
into a fresh virtual environment, builds the FMUs and packs the systems with
`fmurig build`, and runs a shipped system by name, from an empty folder."""
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from fmurig.toolchain.build import ROOT

pytestmark = pytest.mark.slow   # over ~20 s (make test runs it too)


def _run(command, cwd, timeout=900, env=None):
    result = subprocess.run([str(c) for c in command], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                            env=env)
    assert result.returncode == 0, f"{command}: {result.stdout[-1500:]}{result.stderr[-1500:]}"
    return result.stdout


def test_a_wheel_in_a_fresh_venv_builds_and_runs_from_an_empty_folder(tmp_path):
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", wheels, ROOT], ROOT)
    wheel = next(wheels.glob("fmurig-*.whl"))
    venv = tmp_path / "fresh"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", venv], tmp_path)
    # the dependencies come from the project's environment, fmurig itself only from the wheel
    purelib = Path(sysconfig.get_paths()["purelib"])
    fresh_purelib = next((venv / "lib").glob("python3.*")) / "site-packages"
    (fresh_purelib / "fmurig_dependencies.pth").write_text(f"{purelib}\n")
    _run([venv / "bin" / "python", "-m", "pip", "install", "--no-deps", "--quiet", wheel], tmp_path)
    empty = tmp_path / "user"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # exactly one top-level package, and a user's own folders of common names shadow nothing
    record = next(fresh_purelib.glob("fmurig-*.dist-info")) / "RECORD"
    tops = {line.split("/")[0] for line in record.read_text().splitlines() if "/" in line.split(",")[0]}
    assert {t for t in tops if not t.endswith(".dist-info") and t != ".."} == {"fmurig"}, tops
    (empty / "studies.py").write_text("raise SystemExit('the user studies.py ran')\n")
    (empty / "orchestrator.py").write_text("raise SystemExit('the user orchestrator.py ran')\n")
    for folder in ("plants", "toolchain", "ssp"):
        (empty / folder).mkdir()
        (empty / folder / "__init__.py").write_text(f"raise SystemExit('the user {folder} ran')\n")
    where = _run([venv / "bin" / "python", "-c", "from fmurig import master, systems; "
                  "print(master.__file__, systems.__file__)"], empty, env=env)
    assert str(fresh_purelib) in where and str(ROOT) not in where, where
    built = _run([venv / "bin" / "fmurig", "build"], empty, env=env)
    assert "packed" in built and (empty / "fmus" / "pantilt_sensors.ssp").is_file()
    assert (empty / "fmus" / "PanTilt.fmu").is_file()
    ran = _run([venv / "bin" / "fmurig", "run", "pantilt_sensors", "--stop-time", "0.1"], empty, env=env)
    assert "pantilt_sensors: completed" in ran
    assert (empty / "results" / "pantilt_sensors" / "nominal" / "PanTilt.csv").is_file()
    studies = _run([venv / "bin" / "python", "-m", "fmurig", "list", "studies"], empty, env=env)
    assert len(studies.split("\n")) >= 7, studies
    # the documentation comes with it, and runs a checkpointed system (stepping.h included)
    docs = venv / "share" / "fmurig" / "docs"
    assert (docs / "master_timing.md").is_file() and (docs / "README.md").is_file()
    assert (venv / "share" / "fmurig" / "README.md").is_file()
    _run([venv / "bin" / "fmurig", "run", "pantilt_sensors", "--stop-time", "0.1", "--checkpoint-at", "0.05",
          "--overwrite"],
         empty, env=env)
    resumed = _run([venv / "bin" / "fmurig", "run", "--resume", "results/pantilt_sensors/nominal/checkpoints/0.05",
                    "--output", "resumed"], empty, env=env)
    assert "pantilt_sensors: completed" in resumed
