"""The core install (no extras) runs, exports and validates; a command that needs an extra
names it in one line. The extras' modules are hidden from the child processes by an import
hook, as if `pip install fmurig` had left them out."""
import os
import subprocess
import sys

import pytest

HIDDEN = ("pyarrow", "dask", "distributed", "matplotlib", "scipy", "libcosimpy", "control")
HOOK = f'''import sys

class _NotInstalled:
    """The extras' modules are missing here."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {HIDDEN!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None

sys.meta_path.insert(0, _NotInstalled())
'''


@pytest.fixture(scope="module")
def core_only(tmp_path_factory, fmu_dir):
    hook = tmp_path_factory.mktemp("core_only_hook")
    (hook / "sitecustomize.py").write_text(HOOK)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), os.environ.get("PYTHONPATH", "")]),
           "FMURIG_FMUS": str(fmu_dir)}

    def run(args, cwd):
        return subprocess.run([sys.executable, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=600)
    return run


def test_the_hook_hides_the_extras(core_only, tmp_path):
    done = core_only(["-c", "import pyarrow"], tmp_path)
    assert done.returncode == 1 and "No module named 'pyarrow'" in done.stderr


def test_the_core_runs_exports_and_validates(core_only, tmp_path, fmu_dir):
    ran = core_only(["-m", "fmurig", "run", "pantilt_sensors", "--stop-time", "0.1"], tmp_path)
    assert ran.returncode == 0 and "pantilt_sensors: completed" in ran.stdout, ran.stderr
    assert (tmp_path / "results" / "pantilt_sensors" / "nominal" / "PanTilt.csv").is_file()
    api = core_only(["-c", "import fmurig; r = fmurig.simulate('quadrotor_identified_pid', stop_time=0.05); "
                     "print(r.metadata['status'], len(r['Plant']['time']))"], tmp_path)
    assert api.returncode == 0 and api.stdout.split() == ["completed", "26"], api.stderr
    exported = core_only(["-m", "fmurig", "export", "quadrotor_identified_pid", "--output", tmp_path / "q.fmu"],
                         tmp_path)
    assert exported.returncode == 0 and (tmp_path / "q.fmu").is_file(), exported.stderr
    checked = core_only(["-m", "fmurig", "validate", tmp_path / "q.fmu"], tmp_path)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert "libcosim not tried: libcosimpy is not installed (pip install 'fmurig[peers]')" in checked.stdout


@pytest.mark.parametrize("args, extra", [
    (["run", "pantilt_sensors", "--stop-time", "0.1", "--format", "parquet", "--output", "p"], "parquet"),
    (["plot", "results/x"], "plots"),
    (["sweep", "pantilt_sensors", "--vary", "Camera.noise_level=0:0.01:2", "--stop-time", "0.1"], "sweep"),
    (["compare", "--stop-time", "0.1"], "plots"),
    (["reproduce", "quadrotor"], "plots"),
    (["frequency-response", "quadrotor_identified_pid", "--open-loop", "roll.u=Plant.u_roll", "--frequencies", "1", "2",
      "--amplitude", "0.1"], "control"),
], ids=lambda v: v if isinstance(v, str) else v[0])
def test_a_command_that_needs_an_extra_names_it_in_one_line(core_only, tmp_path, args, extra):
    (tmp_path / "results" / "x").mkdir(parents=True)
    (tmp_path / "results" / "x" / "run.json").write_text('{"step_sizes": {}}')
    done = core_only(["-m", "fmurig", *args], tmp_path)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'fmurig[{extra}]'" in lines[0] and "Traceback" not in done.stderr, lines
    assert not (tmp_path / "results" / "compare_ship").exists() and not (tmp_path / "p").exists()
