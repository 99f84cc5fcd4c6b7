"""What an FMI host relies on, for every shipped FMU and two exported systems,
noise on: FMPy's reuse pattern (reset, then simulate the same instance) equals a fresh
instance bit for bit; a saved FMU state replays every output bit for bit, in this process
and serialized into another; damaged or foreign state bytes are refused; every function of
the FMI 2.0 co-simulation table answers fmi2OK where the standard allows it and fmi2Error
elsewhere, in FMPy and in the plain C host; Python starts once however many threads
instantiate different FMUs at once; folders with spaces, '%20' and non-ASCII letters work
in a host without a locale; an exported FMU takes any TMPDIR and any number of start values.

The expected table is written here from the standard (FMI 2.0.4 §4.2.4), not taken from
the project's own masks."""
import json
import os
import struct
import subprocess
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.simulation import instantiate_fmu

from ssp_writer import ssd_text, write_archive
from fmurig.toolchain import fmi_host
from fmurig.toolchain.build import CATALOGUE
from fmurig.toolchain.export import export

FMUS = [name for _, name in CATALOGUE]
NOISY = {"Camera": {"noise_type": 2, "noise_level": 0.01},
         "IMU": {"noise_type": 2, "noise_level": 0.01, "gyro_noise_level": 0.02},
         "RateGyro": {"noise_type": 2, "noise_level": 0.01}}
EXPORTED = {"pantilt_gyro_fuzzy": ("noisy", 0.04), "quadrotor_identified_pid": ("disturbance", 0.01)}
STEPS = 24


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("exported")
    return {name: export(fmu_dir / f"{name}.ssp", parameter_set=parameter_set, output=folder / f"{name}.fmu")
            for name, (parameter_set, _) in EXPORTED.items()}


def _subject(name, fmu_dir, exported):
    """(FMU path, start values, communication step) of an FMU or exported system."""
    if name in EXPORTED:
        return exported[name], {}, EXPORTED[name][1]
    path = fmu_dir / f"{name}.fmu"
    return path, NOISY.get(name, {}), float(read_model_description(str(path)).defaultExperiment.stepSize)


def _assert_same(expected, actual):
    assert expected.dtype.names == actual.dtype.names
    for column in expected.dtype.names:
        assert np.array_equal(expected[column], actual[column], equal_nan=True), column


@pytest.mark.parametrize("name", FMUS + list(EXPORTED))
def test_fmpys_reuse_pattern_equals_a_fresh_instance(fmu_dir, exported, name):
    path, start, h = _subject(name, fmu_dir, exported)
    options = dict(start_values=start, stop_time=STEPS * h, output_interval=h)
    fresh = simulate_fmu(str(path), **options)
    description = read_model_description(str(path))
    folder = extract(str(path))
    instance = instantiate_fmu(folder, description, fmi_type="CoSimulation")
    try:
        first = simulate_fmu(folder, model_description=description, fmu_instance=instance, **options)
        instance.reset()
        again = simulate_fmu(folder, model_description=description, fmu_instance=instance, **options)
    finally:
        instance.freeInstance()
    _assert_same(fresh, first)
    _assert_same(fresh, again)


@pytest.mark.parametrize("name, start, stop, h", [
    ("Signal", {"offset": 5.0, "amp": 0.0}, 0.2, 0.01),
    ("PanTilt", {"u1": 3.0}, 1.0, 0.001),
])
def test_values_set_after_a_reset_are_those_of_a_fresh_instance(fmu_dir, name, start, stop, h):
    path = fmu_dir / f"{name}.fmu"
    description = read_model_description(str(path))
    folder = extract(str(path))
    instance = instantiate_fmu(folder, description, fmi_type="CoSimulation")
    try:
        simulate_fmu(folder, model_description=description, fmu_instance=instance, stop_time=stop,
                     output_interval=h)
        instance.reset()
        reused = simulate_fmu(folder, model_description=description, fmu_instance=instance, start_values=start,
                              stop_time=stop, output_interval=h)
    finally:
        instance.freeInstance()
    _assert_same(simulate_fmu(str(path), start_values=start, stop_time=stop, output_interval=h), reused)
    if name == "Signal":
        assert set(reused["y"]) == {5.0}
    else:   # the reused run starts at rest, as a fresh one
        assert reused["alpha"][0] == 0.0


# -- FMU state -----------------------------------------------------------------------------
class Driven:
    """An FMU instance driven through FMPy's FMI 2.0 functions, communication points
    t_k = k·h."""

    def __init__(self, path, start=None, name="instance"):
        self.description = read_model_description(str(path))
        self.folder = extract(str(path))
        self.messages = []
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=self.folder, instanceName=name,
                             modelIdentifier=self.description.coSimulation.modelIdentifier)
        self.fmu.instantiate(callbacks=None)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.outputs = [v.valueReference for v in self.description.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.start = start or {}

    def initialize(self):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in self.start.items():
            v = self.variables[name]
            setter = self.fmu.setInteger if v.type == "Integer" else self.fmu.setReal
            setter([v.valueReference], [int(value) if v.type == "Integer" else float(value)])
        self.fmu.exitInitializationMode()
        return self

    def run(self, h, first, last):
        rows = []
        for k in range(first, last):
            self.fmu.doStep(k * h, h)
            rows.append(self.fmu.getReal(self.outputs))
        return rows

    def close(self):
        self.fmu.freeInstance()


CONTINUE = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
results = {}
for name, path, h, first, last, state in json.load(sys.stdin):
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), instanceName="elsewhere",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    restored = fmu.deSerializeFMUstate(bytes.fromhex(state))
    fmu.setFMUstate(restored)
    fmu.freeFMUstate(restored)
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    rows = []
    for k in range(first, last):
        fmu.doStep(k * h, h)
        rows.append([x.hex() for x in fmu.getReal(outputs)])
    results[name] = rows
    fmu.terminate()
    fmu.freeInstance()
print(json.dumps(results))
"""
HALF = STEPS // 2


@pytest.fixture(scope="module")
def continued_elsewhere(fmu_dir, exported):
    """{subject: rows} of every subject's state at HALF, serialized, deserialized into a
    fresh instance in one new process and run on to STEPS there."""
    jobs = []
    for name in FMUS + list(EXPORTED):
        path, start, h = _subject(name, fmu_dir, exported)
        driven = Driven(path, start).initialize()
        driven.run(h, 0, HALF)
        state = driven.fmu.getFMUstate()
        jobs.append([name, str(path), h, HALF, STEPS, bytes(driven.fmu.serializeFMUstate(state)).hex()])
        driven.fmu.freeFMUstate(state)
        driven.close()
    child = subprocess.run([sys.executable, "-c", CONTINUE], input=json.dumps(jobs), capture_output=True,
                           text=True, timeout=600)
    assert child.returncode == 0, child.stderr
    return {name: [[float.fromhex(x) for x in row] for row in rows] for name, rows in json.loads(child.stdout).items()}


@pytest.mark.parametrize("name", FMUS + list(EXPORTED))
def test_a_saved_state_replays_bit_for_bit_here_and_serialized_in_a_new_process(fmu_dir, exported,
                                                                              continued_elsewhere, name):
    path, start, h = _subject(name, fmu_dir, exported)
    assert read_model_description(str(path)).coSimulation.canGetAndSetFMUstate
    assert read_model_description(str(path)).coSimulation.canSerializeFMUstate
    fresh = Driven(path, start).initialize()
    reference = fresh.run(h, 0, STEPS)
    fresh.close()
    driven = Driven(path, start).initialize()
    assert driven.run(h, 0, HALF) == reference[:HALF]
    state = driven.fmu.getFMUstate()
    assert driven.run(h, HALF, STEPS) == reference[HALF:]
    driven.fmu.setFMUstate(state)
    assert driven.run(h, HALF, STEPS) == reference[HALF:]
    driven.fmu.setFMUstate(state)   # a state can be set again and again
    assert driven.run(h, HALF, HALF + 3) == reference[HALF:HALF + 3]
    driven.fmu.freeFMUstate(state)
    driven.close()
    assert continued_elsewhere[name] == reference[HALF:]


def _frame(guid, payload, version=1, machine=4, time=0.0):
    """A serialized state in the documented layout (docs/fmi_semantics.md)."""
    guid = guid.encode()
    body = (b"fmurigST" + struct.pack("<II", version, len(guid)) + guid
            + struct.pack("<IdQ", machine, time, len(payload)) + payload)
    return body + struct.pack("<I", zlib.crc32(body))


def _status(call):
    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def test_damaged_foreign_and_hostile_state_bytes_are_refused_and_change_nothing(fmu_dir):
    signal = Driven(fmu_dir / "Signal.fmu").initialize()
    signal.run(0.01, 0, 10)
    state = signal.fmu.getFMUstate()
    good = bytes(signal.fmu.serializeFMUstate(state))
    guid = signal.description.guid
    header = 8 + 8 + len(guid) + 20
    assert good[:8] == b"fmurigST" and good[16:16 + len(guid)] == guid.encode()
    assert struct.unpack("<I", good[-4:])[0] == zlib.crc32(good[:-4])
    payload = good[header:-4]
    target = Driven(fmu_dir / "Target.fmu").initialize()
    foreign = bytes(target.fmu.serializeFMUstate(target.fmu.getFMUstate()))
    flipped = bytearray(good)
    flipped[header + len(payload) // 2] ^= 0x20
    cases = {"altered": bytes(flipped), "truncated": good[:-9], "empty": b"", "another FMU's": foreign,
             "extended": good + b"\0", "a later format": _frame(guid, payload, version=2),
             "a wrong machine state": _frame(guid, payload, machine=3)}
    for what, data in cases.items():
        assert _status(lambda: signal.fmu.deSerializeFMUstate(data)) == 3, what
    # well framed, but a payload asking for code or for the slave's plumbing: refused at set
    hostile = [json.dumps([1, [["time", ["O", 0, "os:_wrap_close", []]]]]),
               json.dumps([1, [["time", ["P", "builtins:eval"]]]]),
               json.dumps([1, [["do_step", 1.0]]]),
               json.dumps([1, [["vars", ["D", 0, []]]]]),
               json.dumps([1, [["time", ["L", 0, [["@", 7]]]]]]),
               "not json", json.dumps([1, [["time", ["R", 0, [3, [1, 2], None]]]]])]
    messages = []
    for text in hostile:
        state_object = signal.fmu.deSerializeFMUstate(_frame(guid, text.encode()))
        assert _status(lambda: signal.fmu.setFMUstate(state_object)) == 3, text
        signal.fmu.freeFMUstate(state_object)
        messages.append(text)
    # the instance is in the error state now; its own state brings it back, values unchanged
    expected = [signal.fmu.getReal(signal.outputs)]
    restored = signal.fmu.deSerializeFMUstate(good)
    signal.fmu.setFMUstate(restored)
    assert [signal.fmu.getReal(signal.outputs)] == expected
    after = signal.run(0.01, 10, 14)
    reference = Driven(fmu_dir / "Signal.fmu").initialize()
    assert after == reference.run(0.01, 0, 14)[10:]
    for instance in (signal, target, reference):
        instance.close()


# -- the state machine -------------------------------------------------------------------------
STATES = ("instantiated", "initialization mode", "step complete", "terminated", "error")
# FMI 2.0.4 §4.2.4, co-simulation: the states in which each function may be called
# (fmi2DoStep is synchronous here, so there is no 'step in progress' and fmi2CancelStep
# is never allowed; no fmurig FMU answers fmi2Discard, so 'step failed' is not reached)
ALLOWED = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initialization mode"},
    "fmi2DoStep": {"step complete"},
    "fmi2Terminate": {"step complete"},
    "fmi2Reset": set(STATES),
    "fmi2GetReal": {"initialization mode", "step complete", "terminated", "error"},
    "fmi2SetReal": {"instantiated", "initialization mode", "step complete"},
    "fmi2GetFMUstate": {"instantiated", "initialization mode", "step complete", "terminated"},
    "fmi2SetFMUstate": set(STATES),
    "fmi2SerializedFMUstateSize": set(STATES),
    "fmi2SerializeFMUstate": set(STATES),
    "fmi2DeSerializeFMUstate": set(STATES),
    "fmi2FreeFMUstate": set(STATES),
    "fmi2SetDebugLogging": set(STATES),
    "fmi2CancelStep": set(),
    "fmi2GetRealStatus": {"step complete", "terminated"},
}
# subject: FMU, an output and an input (None: no input) and a fixed parameter set after
# initialization to reach the error state, its type and value
TABLE_SUBJECTS = {"Encoder": ("angle_meas", "angle", "nf", "i", 1024),
                  "quadrotor_identified_pid": (None, None, None, "r", 1.5)}


def _table_subject(name, fmu_dir, exported):
    path, _, h = _subject(name, fmu_dir, exported)
    description = read_model_description(str(path))
    variables = {v.name: v for v in description.modelVariables}
    output, input_, parameter, kind, value = TABLE_SUBJECTS[name]
    outputs = [v for v in description.modelVariables if v.causality == "output"]
    parameters = [v for v in description.modelVariables if v.causality == "parameter" and v.type == "Real"]
    output = variables[output] if output else outputs[0]
    parameter = variables[parameter] if parameter else parameters[0]
    input_ = variables[input_] if input_ else None
    return path, h, output.valueReference, input_.valueReference if input_ else None, \
        (kind, parameter.valueReference, value)


def _host_case(state, function, h, output, input_, error):
    """C host commands: a state saved and serialized while instantiated, the instance
    driven into `state`, then the call."""
    drive = {"instantiated": [], "initialization mode": ["call 0 fmi2SetupExperiment", "call 0 fmi2EnterInitializationMode"],
             "step complete": ["initialize 0 0 1"], "terminated": ["initialize 0 0 1", "terminate 0"],
             "error": ["initialize 0 0 1", f"set 0 {error[0]} {error[1]} {error[2]}"]}[state]
    arguments = {"fmi2DoStep": f" 0 {h!r}", "fmi2GetReal": f" {output}", "fmi2SetReal": f" {input_} 0.5"}
    return (["call 0 fmi2GetFMUstate", "call 0 fmi2SerializedFMUstateSize", "call 0 fmi2SerializeFMUstate"]
            + drive + [f"call 0 {function}{arguments.get(function, '')}"])


def _expected_table(input_):
    return {(state, function): 0 if state in allowed else 3
            for state in STATES for function, allowed in ALLOWED.items()
            if function != "fmi2SetReal" or input_ is not None}


@pytest.mark.parametrize("name", list(TABLE_SUBJECTS))
def test_every_call_of_the_co_simulation_table_in_the_c_host(fmu_dir, exported, tmp_path, name):
    path, h, output, input_, error = _table_subject(name, fmu_dir, exported)
    unpacked = fmi_host.unpack(path, tmp_path / "fmu")
    load, instantiate = unpacked.load(0)
    expected = _expected_table(input_)
    commands = [load]
    for state, function in expected:
        commands += [instantiate] + _host_case(state, function, h, output, input_, error) + ["free 0"]
    run = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=tmp_path))
    assert run.returncode == 0, run.describe()
    finals, last = [], None
    for line in run.lines:   # each case's last call is the one under test
        if line.startswith("called 0 "):
            last = line
        elif line == "ok 0 free":
            finals.append(last)
    assert finals == [f"called 0 {function} {code}" for (_, function), code in expected.items()]
    refused = [m for m in run.logs if "not allowed in the state" in m]
    assert len(refused) == sum(1 for code in expected.values() if code == 3)
    assert all("(FMI 2.0 co-simulation state machine)" in m for m in refused)


def _fmpy_call(fmu, function, h, output, input_, saved):
    calls = {
        "fmi2SetupExperiment": lambda: fmu.setupExperiment(startTime=0.0),
        "fmi2EnterInitializationMode": fmu.enterInitializationMode,
        "fmi2ExitInitializationMode": fmu.exitInitializationMode,
        "fmi2DoStep": lambda: fmu.doStep(0.0, h),
        "fmi2Terminate": fmu.terminate,
        "fmi2Reset": fmu.reset,
        "fmi2GetReal": lambda: fmu.getReal([output]),
        "fmi2SetReal": lambda: fmu.setReal([input_], [0.5]),
        "fmi2GetFMUstate": fmu.getFMUstate,
        "fmi2SetFMUstate": lambda: fmu.setFMUstate(saved["state"]),
        "fmi2SerializedFMUstateSize": lambda: fmu.fmi2SerializedFMUstateSize(
            fmu.component, saved["state"], saved["size"]),
        "fmi2SerializeFMUstate": lambda: fmu.serializeFMUstate(saved["state"]),
        "fmi2DeSerializeFMUstate": lambda: fmu.deSerializeFMUstate(saved["bytes"]),
        "fmi2FreeFMUstate": lambda: fmu.freeFMUstate(saved["state"]),
        "fmi2SetDebugLogging": lambda: fmu.setDebugLogging(False, []),
        "fmi2CancelStep": lambda: fmu.fmi2CancelStep(fmu.component),
        "fmi2GetRealStatus": lambda: fmu.getRealStatus(2),   # fmi2LastSuccessfulTime
    }
    return _status(calls[function])


@pytest.mark.parametrize("name", list(TABLE_SUBJECTS))
def test_every_call_of_the_co_simulation_table_in_fmpy(fmu_dir, exported, name, capsys):
    import ctypes
    path, h, output, input_, error = _table_subject(name, fmu_dir, exported)
    description = read_model_description(str(path))
    folder = extract(str(path))
    actual = {}
    for state, function in _expected_table(input_):
        fmu = FMU2Slave(guid=description.guid, unzipDirectory=folder, instanceName="table",
                        modelIdentifier=description.coSimulation.modelIdentifier)
        fmu.instantiate()
        saved = {"state": fmu.getFMUstate(), "size": ctypes.c_size_t()}
        saved["bytes"] = fmu.serializeFMUstate(saved["state"])
        if state != "instantiated":
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        if state in ("step complete", "terminated", "error"):
            fmu.exitInitializationMode()
        if state == "terminated":
            fmu.terminate()
        if state == "error":
            kind, vr, value = error
            setter = fmu.setInteger if kind == "i" else fmu.setReal
            assert _status(lambda: setter([vr], [value])) == 3
        actual[state, function] = _fmpy_call(fmu, function, h, output, input_, saved)
        fmu.freeInstance()
    assert actual == _expected_table(input_)
    printed = capsys.readouterr().out   # FMPy's logger prints every message it gets
    refused = [line for line in printed.splitlines() if "not allowed in the state" in line]
    assert len(refused) == sum(1 for code in actual.values() if code == 3)


# -- safe starts ---------------------------------------------------------------------------
def _together(unpacked, slots):
    return [f"together {' '.join(f'{slot} i{slot} {u.guid} {u.resource_uri}' for slot, u in zip(slots, unpacked))}"]


def test_different_fmus_instantiated_at_once_from_many_threads_start_python_once(fmu_dir, tmp_path):
    names = ("Signal", "Target", "Encoder", "RateGyro", "Camera", "JointPID", "Mixer", "Pointing")
    unpacked = [fmi_host.unpack(fmu_dir / f"{name}.fmu", tmp_path / name) for name in names]
    env = fmi_host.clean_environment(home=tmp_path)

    def two(_):
        commands = [f"load {slot} {u.folder} {u.identifier}" for slot, u in enumerate(unpacked[:2])]
        commands += _together(unpacked[:2], (0, 1)) + ["initialize 0 0 1", "step 0 0 0.01",
                                                       "initialize 1 0 1", "step 1 0 0.01"]
        return fmi_host.run_script(commands, env=env, timeout=120)

    with ThreadPoolExecutor(max_workers=4) as pool:
        runs = list(pool.map(two, range(100)))
    for run in runs:
        assert run.returncode == 0 and not run.failures(), run.describe()
        assert run.answers(0, "ok")[-1] == "ok 0 step" and run.answers(1, "ok")[-1] == "ok 1 step"
    commands = [f"load {slot} {u.folder} {u.identifier}" for slot, u in enumerate(unpacked)]
    for _ in range(10):
        commands += _together(unpacked, range(8)) + [f"free {slot}" for slot in range(8)]
    eight = fmi_host.run_script(commands, env=env)
    assert eight.returncode == 0 and not eight.failures(), eight.describe()
    assert len([line for line in eight.lines if line.endswith(" instantiate")]) == 80


FOLDERS = ("with space", "literal%20percent", "Área de Trabalho", "100%", "%41%2F")


@pytest.mark.parametrize("folder", FOLDERS)
def test_an_fmu_under_any_folder_name_runs_in_a_host_without_a_locale(fmu_dir, tmp_path, folder):
    expected = simulate_fmu(str(fmu_dir / "Camera.fmu"), stop_time=0.4, output_interval=0.04,
                            start_values=NOISY["Camera"])
    env = fmi_host.clean_environment(home=tmp_path)   # no LANG, no LC_*: the C locale
    assert not any(key.startswith(("LANG", "LC_")) for key in env)
    columns, run = fmi_host.simulate(fmu_dir / "Camera.fmu", tmp_path / folder, start_values=NOISY["Camera"],
                                     env=env, stop_time=0.4, step_size=0.04)
    assert run.returncode == 0 and not run.failures(), run.describe()
    for name in expected.dtype.names[1:]:
        assert np.array_equal(np.asarray(columns[name], float), expected[name].astype(float)), name
    script = ("import json, sys; from fmpy import simulate_fmu\n"
              "r = simulate_fmu(sys.argv[1], stop_time=0.4, output_interval=0.04, start_values="
              f"{NOISY['Camera']!r})\nprint(json.dumps({{n: r[n].astype(float).tolist() for n in r.dtype.names}}))")
    copied = tmp_path / folder / "copy" / "Camera.fmu"
    copied.parent.mkdir(parents=True)
    copied.write_bytes((fmu_dir / "Camera.fmu").read_bytes())
    python_env = {k: v for k, v in os.environ.items() if not k.startswith(("LANG", "LC_"))}
    child = subprocess.run([sys.executable, "-c", script, str(copied)], capture_output=True, text=True,
                           env={**python_env, "TMPDIR": str(tmp_path / folder)}, timeout=300)
    assert child.returncode == 0, child.stderr
    assert json.loads(child.stdout) == {n: expected[n].astype(float).tolist() for n in expected.dtype.names}


@pytest.mark.parametrize("tmpdir", ["with%20percent", "relative", "Área"])
def test_an_exported_fmu_takes_any_tmpdir(exported, tmp_path, tmpdir):
    fmu = exported["quadrotor_identified_pid"]
    expected = simulate_fmu(str(fmu), stop_time=0.1, output_interval=0.01)
    (tmp_path / tmpdir).mkdir()
    unpacked = fmi_host.unpack(fmu, tmp_path / "unpacked")
    outputs = unpacked.outputs()
    commands = (unpacked.load(0) + unpacked.record_commands(0, outputs) + ["simulate 0 0 0.1 0.01"])
    script = "\n".join(commands) + "\n"
    run = subprocess.run([str(fmi_host.host_program())], input=script, capture_output=True, text=True,
                         cwd=tmp_path, timeout=300,
                         env=fmi_host.clean_environment(home=tmp_path, TMPDIR=tmpdir if tmpdir == "relative"
                                                        else tmp_path / tmpdir))
    lines = run.stdout.splitlines()
    assert run.returncode == 0 and "ok 0 simulate" in lines, run.stdout[-2000:]
    columns = fmi_host.parse_rows(fmi_host.HostRun(0, lines), 0, unpacked, outputs)
    for v in outputs:
        assert np.array_equal(np.asarray(columns[v.name], float), expected[v.name].astype(float)), v.name
    assert list((tmp_path / tmpdir).iterdir()) == []   # the private copies are gone


def test_an_exported_system_of_600_components_keeps_every_start_value(fmu_dir, tmp_path):
    count = 600
    components = [(f"C{i}", "Signal.fmu", None, []) for i in range(count)]
    values = {f"C{i}": [("offset", "Real", float(i + 1)), ("amp", "Real", 0.0)] for i in range(count)}
    ssd = ssd_text("many", components, [], base_step=0.01, stop_time=0.02, parameter_sets=[("nominal", values)])
    archive = write_archive(tmp_path / "many.ssp", ssd, [fmu_dir / "Signal.fmu"])
    fmu = export(archive or tmp_path / "many.ssp", parameter_set="nominal", output=tmp_path / "many.fmu")
    result = simulate_fmu(str(fmu), stop_time=0.02, output_interval=0.01)
    for i in (0, 299, count - 1):
        assert list(result[f"C{i}.y"]) == [float(i + 1)] * 3


def test_the_worked_examples_of_the_docs_run(fmu_dir, tmp_path):
    page = (Path(__file__).resolve().parents[2] / "docs" / "fmi_semantics.md").read_text()
    blocks = [block.split("```", 1)[0].replace('"fmus/', f'"{fmu_dir}/') for block in page.split("```python\n")[1:]]
    assert len(blocks) == 2
    outputs = []
    for code in blocks:
        done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        outputs.append(done.stdout.split())
    assert outputs[0][-2:] == ["3.0", "1.1877268461838848"], outputs[0]   # the comment's 1.188 rad
    assert (tmp_path / "camera_at_1s.state").read_bytes()[:8] == b"fmurigST"


@pytest.mark.parametrize("name", ["Signal", "quadrotor_identified_pid"])
def test_null_arrays_and_foreign_state_pointers_answer_fmi2error_without_a_crash(fmu_dir, exported, name):
    import ctypes
    path, _, _ = _subject(name, fmu_dir, exported)
    driven = Driven(path).initialize()
    f, c, n = driven.fmu.dll, driven.fmu.component, ctypes.c_size_t(3)
    stranger = ctypes.create_string_buffer(64)   # not a state this FMU made
    statuses = [f.fmi2GetReal(c, None, n, None), f.fmi2SetReal(c, None, n, None),
                f.fmi2GetFMUstate(c, None), f.fmi2SetFMUstate(c, None), f.fmi2SetFMUstate(c, stranger),
                f.fmi2SerializeFMUstate(c, stranger, None, ctypes.c_size_t(0)),
                f.fmi2DeSerializeFMUstate(c, None, ctypes.c_size_t(10), None),
                f.fmi2GetRealStatus(c, 2, None)]
    assert statuses == [3] * len(statuses)
    driven.close()


@pytest.mark.parametrize("name", ["Camera", "quadrotor_identified_pid"])
def test_a_state_saved_by_a_c_host_continues_in_another_c_host(fmu_dir, exported, tmp_path, name):
    """No Python in either host's process: a state saved to a file by one C host, restored
    by another, continues the run bit for bit (the reference: one uninterrupted C host run)."""
    path, start, h = _subject(name, fmu_dir, exported)
    unpacked = fmi_host.unpack(path, tmp_path / "fmu")
    outputs = [v for v in unpacked.outputs() if v.type == "Real"]
    env = fmi_host.clean_environment(home=tmp_path)
    saved = tmp_path / "state.bin"
    head = unpacked.load(0) + unpacked.set_commands(0, start) + unpacked.record_commands(0, outputs)
    steps = [f"step 0 {(k * h)!r} {h!r}" for k in range(STEPS)]
    record = f"get 0 r {' '.join(str(v.valueReference) for v in outputs)}"
    whole = fmi_host.run_script(head + ["initialize 0 0 1"] + [c for s in steps for c in (s, record)], env=env)
    first = fmi_host.run_script(head + ["initialize 0 0 1"] + steps[:HALF] + [f"save 0 {saved}"], env=env)
    second = fmi_host.run_script(unpacked.load(0) + [f"restore 0 {saved}"]
                                 + [c for s in steps[HALF:] for c in (s, record)], env=env)
    for run in (whole, first, second):
        assert run.returncode == 0 and not run.failures(), run.describe()
    assert "ok 0 save" in first.lines and "ok 0 restore" in second.lines
    assert second.answers(0, "values") == whole.answers(0, "values")[HALF:]
