"""Every FMU in a host with no Python: the project's plain C FMI host loads
each FMU's binary in a clean environment, as C/C++ tools do, and the FMU starts its own
CPython. That its results equal FMPy's bit for bit is `fmurig validate`'s "hosts agree"
(tests/fmus/test_fmi_quality.py, every FMU); here: so with FMURIG_PYTHON set to a second CPython
install; several FMUs freed and unloaded in any order, and reloaded, stay safe; wrong
arguments to fmi2Instantiate give NULL with a reason; no FMU needs numpy."""
import math
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmurig.master import ssp
from fmurig.toolchain import fmi_host
from fmurig.toolchain.build import CATALOGUE, ROOT, build_fmu
from fmurig.master.plan import build_plan

NAMES = tuple(name for _, name in CATALOGUE)
PAIRS = (("PanTilt", "VisionPID"), ("VisionPID", "JointPID"), ("Signal", "Target"))


def _install(python):
    """(base prefix, has numpy) of a python executable, or None if it does not run."""
    try:
        out = subprocess.run([python, "-I", "-c", "import sys, importlib.util; print(sys.base_prefix); "
                              "print(importlib.util.find_spec('numpy') is not None)"],
                             capture_output=True, text=True, timeout=60)
    except OSError:
        return None
    if out.returncode:
        return None
    prefix, numpy = out.stdout.split()
    return os.path.realpath(prefix), numpy == "True"


def _second_python():
    """A CPython install other than the one running the tests, with a shared library."""
    ours = os.path.realpath(sys.base_prefix)
    for candidate in ("/usr/bin/python3", "/usr/local/bin/python3", *sorted(Path("/usr/bin").glob("python3.1*"))):
        candidate = str(candidate)
        found = _install(candidate) if os.access(candidate, os.X_OK) else None
        if found and found[0] != ours:
            probe = subprocess.run([candidate, "-I", "-c", "import sysconfig as s, os; "
                                    "print(os.path.isfile(os.path.join(s.get_config_var('LIBDIR') or '', "
                                    "s.get_config_var('INSTSONAME') or '')))"],
                                   capture_output=True, text=True, timeout=60)
            if probe.stdout.strip() == "True":
                return candidate
    return None


SECOND_PYTHON = _second_python()


@pytest.fixture(scope="module")
def unpacked(fmu_dir, tmp_path_factory):
    base = tmp_path_factory.mktemp("chost")
    return {name: fmi_host.unpack(fmu_dir / f"{name}.fmu", base / name) for name in NAMES}


@pytest.fixture(scope="module")
def fmpy_reference(fmu_dir):
    """fmpy's result on each FMU's DefaultExperiment, at its default step."""
    results = {}
    for name in NAMES:
        path = fmu_dir / f"{name}.fmu"
        step = float(read_model_description(str(path)).defaultExperiment.stepSize)
        results[name] = simulate_fmu(str(path), output_interval=step)
    return results


def _assert_bit_equal(columns, reference, name):
    assert len(columns["time"]) == len(reference), f"{name}: {len(columns['time'])} rows, fmpy {len(reference)}"
    for column in reference.dtype.names:
        ours = np.asarray(columns[column], dtype=reference[column].dtype)
        assert np.array_equal(ours, reference[column]), \
            f"{name}.{column}: max |Δ| {np.max(np.abs(ours - reference[column]))}"


@pytest.mark.skipif(SECOND_PYTHON is None, reason="no second CPython install with a shared library")
@pytest.mark.parametrize("name", NAMES)
def test_fmurig_python_selects_a_second_cpython(fmu_dir, fmpy_reference, tmp_path, name):
    columns, run = fmi_host.simulate(fmu_dir / f"{name}.fmu", tmp_path,
                                     env=fmi_host.clean_environment(python=SECOND_PYTHON, home=tmp_path))
    assert run.returncode == 0 and not run.failures(), run.describe()
    _assert_bit_equal(columns, fmpy_reference[name], name)


@pytest.mark.skipif(SECOND_PYTHON is None, reason="no second CPython install with a shared library")
def test_the_started_python_is_the_one_chosen(unpacked, tmp_path):
    fmu = unpacked["Encoder"]
    commands = fmu.load(0, debug_logging=True)
    prefix = _install(SECOND_PYTHON)[0]
    for python, expected in ((SECOND_PYTHON, prefix), (None, os.path.realpath(sys.base_prefix))):
        run = fmi_host.run_script(commands, env=fmi_host.clean_environment(python=python, home=tmp_path))
        started = [line for line in run.logs if "started Python" in line]
        assert started and f"(home {expected}" in started[0], run.logs
        assert ("FMURIG_PYTHON" in started[0]) == (python is not None)


@pytest.mark.skipif(SECOND_PYTHON is None, reason="no second CPython install with a shared library")
def test_a_preloaded_libpython_is_started_with_its_own_home(unpacked, tmp_path):
    """A host started with LD_PRELOAD=libpython3.x.so (the old workaround) has the C API
    but no interpreter: the FMU starts that library with that library's own stdlib."""
    library = subprocess.run([SECOND_PYTHON, "-I", "-c", "import sysconfig as s, os; print(os.path.join("
                              "s.get_config_var('LIBDIR'), s.get_config_var('INSTSONAME')))"],
                             capture_output=True, text=True, timeout=60).stdout.strip()
    fmu = unpacked["Target"]
    env = fmi_host.clean_environment(home=tmp_path, LD_PRELOAD=library, PYTHONHOME=tmp_path / "wrong")
    run = fmi_host.run_script(fmu.load(0, debug_logging=True) + fmu.record_commands(0, fmu.outputs())
                              + ["simulate 0 0 0.1 0.01"], env=env)
    assert run.returncode == 0 and not run.failures(), run.describe()
    assert any(f"(home {_install(SECOND_PYTHON)[0]})" in line and "loaded in this process" in line
               for line in run.logs), run.logs
    assert len(run.answers(0, "row")) == 11


def test_fmurig_python_may_be_a_command_name_on_path(unpacked, tmp_path):
    fmu = unpacked["Signal"]
    run = fmi_host.run_script(fmu.load(0, debug_logging=True),
                              env=fmi_host.clean_environment(python="python3", home=tmp_path))
    assert run.answers(0, "ok") == ["ok 0 load", "ok 0 instantiate"], run.describe()
    assert any("found through FMURIG_PYTHON" in line for line in run.logs), run.logs


def _lifecycle(first, second, free_first_loaded):
    """Both FMUs loaded and run; one freed and unloaded; the other steps on and is freed."""
    commands = first.load(0, "first") + second.load(1, "second")
    commands += ["simulate 0 0 0.04 0.001", "simulate 1 0 0.04 0.001"]
    gone, kept = (0, 1) if free_first_loaded else (1, 0)
    commands += [f"terminate {gone}", f"free {gone}", f"unload {gone}"]
    commands += [f"step {kept} 0.04 0.001", f"step {kept} 0.041 0.001",
                 f"terminate {kept}", f"free {kept}", f"unload {kept}"]
    return commands, kept


@pytest.mark.parametrize("free_first_loaded", (True, False), ids=("first-loaded-freed-first", "last-loaded-freed-first"))
@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: "+".join(p))
def test_two_fmus_freed_and_unloaded_in_either_order(unpacked, tmp_path, pair, free_first_loaded):
    commands, kept = _lifecycle(unpacked[pair[0]], unpacked[pair[1]], free_first_loaded)
    run = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=tmp_path))
    assert run.returncode == 0, run.describe()
    assert not run.failures(), run.describe()
    assert run.answers(kept, "ok")[-5:] == [f"ok {kept} {word}"
                                            for word in ("step", "step", "terminate", "free", "unload")]


@pytest.mark.parametrize("name", NAMES)
def test_load_run_free_unload_three_times(unpacked, tmp_path, name):
    fmu = unpacked[name]
    step = float(fmu.description.defaultExperiment.stepSize)
    commands = []
    for _ in range(3):
        commands += fmu.load(0) + fmu.record_commands(0, fmu.outputs())
        commands += [f"simulate 0 0 {(5 * step).hex()} {step.hex()}", "terminate 0", "free 0", "unload 0"]
    run = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=tmp_path))
    assert run.returncode == 0 and not run.failures(), run.describe()
    rows = run.answers(0, "row")
    assert len(rows) == 18
    assert rows[:6] == rows[6:12] == rows[12:]


@pytest.mark.parametrize("name", ("Encoder", "PanTilt", "FuzzyPursuit"))
def test_instantiate_refuses_a_foreign_guid_or_resource_location(unpacked, tmp_path, name):
    fmu, other = unpacked[name], unpacked["Signal"]
    env = fmi_host.clean_environment(home=tmp_path)
    run = fmi_host.run_script(fmu.load(0, guid="1234"), env=env)
    assert run.returncode == 0 and run.answers(0, "null") == ["null 0"]
    assert any("GUID '1234' is not this FMU's" in line for line in run.logs), run.logs
    for location in (other.resource_uri, (tmp_path / "nowhere").as_uri()):
        run = fmi_host.run_script([f"load 0 {fmu.folder} {fmu.identifier}",
                                   f"instantiate 0 x {fmu.guid} {location}"], env=env)
        assert run.answers(0, "null") == ["null 0"]
        assert any("does not hold this FMU's resources" in line for line in run.logs), run.logs
    spaced = tmp_path / "a folder with spaces"
    shutil.copytree(fmu.folder, spaced)
    run = fmi_host.run_script([f"load 0 {fmu.folder} {fmu.identifier}",
                               f"instantiate 0 x {fmu.guid} {(spaced / 'resources').as_uri()}"], env=env)
    assert run.answers(0, "ok") == ["ok 0 load", "ok 0 instantiate"], run.describe()


def test_an_unusable_fmurig_python_wins_and_is_reported(unpacked, tmp_path):
    fmu = unpacked["Signal"]
    for python in (tmp_path / "no-such-python", ROOT / "README.md", tmp_path / "libpython3.11.so"):
        run = fmi_host.run_script(fmu.load(0), env=fmi_host.clean_environment(python=python, home=tmp_path))
        assert run.returncode == 0 and run.answers(0, "null") == ["null 0"], run.describe()
        message = " ".join(run.logs)
        assert f"FMURIG_PYTHON: {python}" in message and "Set FMURIG_PYTHON" in message, message
        assert "built the FMU" not in message, "no fall-through past FMURIG_PYTHON"


def test_a_broken_python_install_is_refused_not_a_crash_of_the_host(unpacked, tmp_path):
    """An install whose os.py and encodings are empty passes every file check, and
    Py_InitializeEx would abort the host ("init_fs_encoding"): a trial start in a child
    process finds it, and fmi2Instantiate returns NULL saying why."""
    library = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    minor = sys.version_info.minor
    broken = tmp_path / "broken"
    (broken / "lib" / f"python3.{minor}" / "encodings").mkdir(parents=True)
    (broken / "lib" / f"python3.{minor}" / "os.py").write_text("")
    (broken / "lib" / f"python3.{minor}" / "encodings" / "__init__.py").write_text("")
    shutil.copy(library, broken / "lib" / library.name)
    fmu = unpacked["Signal"]
    run = fmi_host.run_script(fmu.load(0) + ["free 0"], timeout=120,
                              env=fmi_host.clean_environment(python=broken / "lib" / library.name, home=tmp_path))
    assert run.returncode == 2 and run.answers(0, "null") == ["null 0"], run.describe()    # 2: free without instance
    message = " ".join(run.logs)
    assert f"cannot start from the standard library in {broken}" in message, message


@pytest.mark.slow
@pytest.mark.parametrize("timeout, waited", [("1.5", 1.5), (None, 30.0)])
def test_a_fmurig_python_that_never_answers_is_given_up(unpacked, tmp_path, timeout, waited):
    """A 'python' that hangs: fmi2Instantiate returns NULL after FMURIG_PYTHON_TIMEOUT
    (default 30 s), naming it; the hung process is stopped. The host is a copy of the C
    host: the Python start is serialized per host executable, and the hung start must not
    hold up the other tests' hosts."""
    import shutil
    import time

    host = tmp_path / "fmi_host"
    shutil.copy2(fmi_host.host_program(), host)

    hung = tmp_path / "python3.11"
    hung.write_text(f"#!/bin/sh\necho $$ > {tmp_path}/pid\nexec sleep 600\n")
    hung.chmod(0o755)
    extra = {"FMURIG_PYTHON_TIMEOUT": timeout} if timeout else {}
    started = time.monotonic()
    run = fmi_host.run_script(unpacked["Signal"].load(0), program=host,
                              env=fmi_host.clean_environment(python=hung, home=tmp_path, **extra))
    took = time.monotonic() - started
    assert run.returncode == 0 and run.answers(0, "null") == ["null 0"], run.describe()
    message = " ".join(run.logs)
    assert f"FMURIG_PYTHON: {hung} did not answer within {waited:g} s (FMURIG_PYTHON_TIMEOUT)" in message, message
    assert waited <= took < waited + 20, took
    pid = int((tmp_path / "pid").read_text())
    assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()


def test_soname_discovery_when_the_build_interpreter_is_gone(tmp_path, monkeypatch):
    """An FMU built by an interpreter that no longer exists, in a host whose PATH has no
    python3: the FMU finds libpython3.x.so.1.0 through the dynamic linker."""
    if not any(Path(d).glob("libpython3.1*.so.1.0") for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib", "/usr/local/lib")):
        pytest.skip("no libpython3.1x.so.1.0 in the linker's default folders")
    monkeypatch.setattr(sys, "executable", str(tmp_path / "gone" / "python3"))
    built = build_fmu("fmurig.models.plants.signal.fmu", "Signal", tmp_path / "built")
    fmu = fmi_host.unpack(built, tmp_path / "Signal")
    env = fmi_host.clean_environment(home=tmp_path)
    env["PATH"] = str(tmp_path / "empty")
    run = fmi_host.run_script(fmu.load(0, debug_logging=True) + fmu.record_commands(0, fmu.outputs())
                              + ["simulate 0 0 0.05 0.01"], env=env)
    assert run.returncode == 0 and not run.failures(), run.describe()
    assert any("found through soname libpython3." in line for line in run.logs), run.logs
    assert len(run.answers(0, "row")) == 6


def _poisoned_numpy(folder):
    """A PYTHONPATH entry whose numpy (and scipy) refuse to import."""
    for package in ("numpy", "scipy"):
        (folder / package).mkdir(parents=True)
        (folder / package / "__init__.py").write_text(
            f"raise ImportError('an FMU imported {package}: FMUs may use the standard library only')\n")
    return folder


def _systems(fmu_dir, workdir):
    for archive in sorted(fmu_dir.glob("*.ssp")):
        yield ssp.load(archive, workdir / archive.stem)


@pytest.mark.slow
def test_every_fmu_runs_without_numpy_with_the_shipped_parameter_sets(fmu_dir, tmp_path):
    """Each component of every shipped system, with each of its parameter sets, in the C
    host with a Python where numpy cannot be imported (the build's with numpy poisoned on
    PYTHONPATH; and a second install without numpy, with each system's first set); 20 of
    its own steps each."""
    poison = _poisoned_numpy(tmp_path / "poison")
    pythons = [dict(PYTHONPATH=poison)]
    if SECOND_PYTHON and not _install(SECOND_PYTHON)[1]:
        pythons.append(dict(python=SECOND_PYTHON))
    ran = set()
    for system in _systems(fmu_dir, tmp_path / "systems"):
        for number, set_name in enumerate(system.parameter_sets):
            plan = build_plan(system, set_name)
            for options in pythons[:1] if number else pythons:
                where = f"{system.name}/{set_name} ({options})"
                commands, names = [], {}
                for slot, component in enumerate(plan.components):
                    name = component.name
                    fmu = fmi_host.unpack(component.fmu, tmp_path / "unpacked" / system.name / name)
                    starts = component.start_values
                    step = component.step_multiple * plan.base_step
                    commands += fmu.load(slot, name) + fmu.set_commands(slot, starts)
                    commands += fmu.record_commands(slot, fmu.outputs())
                    commands += [f"simulate {slot} 0 {(20 * step).hex()} {step.hex()}"]
                    names[slot] = name
                    ran.add(fmu.identifier)
                env = fmi_host.clean_environment(home=tmp_path, **options)
                run = fmi_host.run_script(commands, env=env)
                assert run.returncode == 0 and not run.failures(), f"{where}: {run.describe()}"
                for slot, name in names.items():
                    rows = run.answers(slot, "row")
                    assert len(rows) == 21, f"{where}: {name} gave {len(rows)} rows"
                    assert all(math.isfinite(float.fromhex(w)) for r in rows for w in r.split()[2:] if "p" in w)
    assert ran == set(NAMES), sorted(set(NAMES) - ran)


def test_a_python_host_is_still_used_as_it_is(fmu_dir):
    """In a Python host the running interpreter runs the FMU: no second Python starts."""
    script = ("from fmpy import simulate_fmu\n"
              f"r = simulate_fmu({str(fmu_dir / 'Encoder.fmu')!r}, stop_time=0.01, debug_logging=True,\n"
              "                 logger=lambda *a: print(a[-1].decode() if isinstance(a[-1], bytes) else a[-1]))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "the host's Python runs the FMU" in result.stdout
    assert "started Python" not in result.stdout
