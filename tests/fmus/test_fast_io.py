"""The shim keeps outputs and writes inputs in C (fmurig/fmu/fast_io.h): any sequence of
FMI calls through the built FMU in FMPy returns, bit for bit, what the same calls on the
FMU's Python class return through its own FMI methods (fmucore.Slave's set_real, get_real,
do_step, fmu_state: no value kept anywhere). Sequences mix sets of new and repeated values,
reads of any outputs and inputs, steps, saved and restored states, a non-finite input."""
import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmurig.models.controllers.rate_stabilizer.fmu import RateStabilizer
from fmurig.models.plants.camera.fmu import Camera
from fmurig.models.plants.encoder.fmu import Encoder
from fmurig.models.plants.imu.fmu import IMU
from fmurig.models.plants.pantilt.fmu import PanTilt
from fmurig.models.plants.rate_gyro.fmu import RateGyro

CLASSES = {"RateGyro": RateGyro, "Camera": Camera, "IMU": IMU, "RateStabilizer": RateStabilizer,
           "Encoder": Encoder, "PanTilt": PanTilt}
NOISY = {"RateGyro": {"noise_type": 2, "noise_level": 0.01}, "Camera": {"noise_type": 2, "noise_level": 0.01},
         "IMU": {"noise_type": 2, "noise_level": 0.01}}
KINDS = ("Real", "Integer", "Boolean")


class _Subject:
    """One FMU in FMPy (through the shim) and its class in this process, set up alike."""

    def __init__(self, name, fmu_dir, tmp):
        path = fmu_dir / f"{name}.fmu"
        self.description = read_model_description(str(path))
        self.step_size = float(self.description.defaultExperiment.stepSize)
        self.variables = self.description.modelVariables
        self.inputs = [v for v in self.variables if v.causality == "input"]
        self.outputs = [v for v in self.variables if v.causality == "output"]
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=extract(str(path), str(tmp)),
                             modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.name = name

    def start(self):
        """A fresh instance on both sides, initialized with the noise on."""
        self.fmu.reset()
        self.slave = CLASSES[self.name](instance_name=self.name, resources=".", visible=False, logger=None)
        by_name = {v.name: v for v in self.variables}
        self.fmu.setupExperiment(startTime=0.0)
        self.slave.setup_experiment(0.0, None, None)
        for name, value in NOISY.get(self.name, {}).items():
            variable = by_name[name]
            self._set(variable, value)
        self.fmu.enterInitializationMode()
        self.slave.enter_initialization_mode()
        self.fmu.exitInitializationMode()
        self.slave.exit_initialization_mode()
        self.time, self.saved, self.last = 0.0, None, {}

    def _set(self, variable, value):
        if variable.type == "Real":
            self.fmu.setReal([variable.valueReference], [float(value)])
            self.slave.set_real([variable.valueReference], [float(value)])
        elif variable.type == "Integer":
            self.fmu.setInteger([variable.valueReference], [int(value)])
            self.slave.set_integer([variable.valueReference], [int(value)])
        else:
            self.fmu.setBoolean([variable.valueReference], [bool(value)])
            self.slave.set_boolean([variable.valueReference], [bool(value)])

    def act(self, action):
        what = action[0]
        if what == "set":
            variables = [self.inputs[i % len(self.inputs)] for i in action[1]]
            for variable, value in zip(variables, action[2]):
                self._set(variable, value)
                self.last[variable.name] = (variable, value)
            return None
        if what == "again":        # the values set last, as a host does every step
            for variable, value in self.last.values():
                self._set(variable, value)
            return None
        if what == "get":
            readable = self.outputs + self.inputs    # an input read back takes the slow path
            asked = [readable[i % len(readable)] for i in action[1]]
            got = []
            for kind in KINDS:
                refs = [v.valueReference for v in asked if v.type == kind]
                if refs:
                    fmu = getattr(self.fmu, f"get{kind}")(refs)
                    ours = getattr(self.slave, f"get_{kind.lower()}")(refs)
                    got.append((kind, list(fmu), [float(x) if kind == "Real" else int(x) for x in ours]))
            return got
        if what == "step":
            try:
                self.fmu.doStep(self.time, self.step_size)
                fmu_ok = True
            except FMICallException:
                fmu_ok = False
            ours = self.slave.do_step(self.time, self.step_size)
            self.time += self.step_size
            return ("step", fmu_ok, ours)
        if what == "save":
            self.saved = (self.fmu.getFMUstate(), self.slave.fmu_state(), self.time)
            return None
        if what == "restore" and self.saved:
            self.fmu.setFMUstate(self.saved[0])
            assert self.slave.restore_fmu_state(self.saved[1])
            self.time = self.saved[2]
        return None


@pytest.fixture(scope="module")
def subjects(fmu_dir, tmp_path_factory):
    made = {name: _Subject(name, fmu_dir, tmp_path_factory.mktemp(name)) for name in CLASSES}
    yield made
    for subject in made.values():
        subject.fmu.freeInstance()


_values = st.one_of(st.sampled_from([0.0, 0.25, -1.5, 1.0]), st.floats(-3.0, 3.0, allow_nan=False))
_action = st.one_of(
    st.tuples(st.just("set"), st.lists(st.integers(0, 20), min_size=1, max_size=4),
              st.lists(_values, min_size=4, max_size=4)),
    st.tuples(st.just("get"), st.lists(st.integers(0, 30), min_size=1, max_size=6)),
    st.just(("step",)), st.just(("step",)), st.just(("again",)), st.just(("save",)), st.just(("restore",)))


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("name", list(CLASSES))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(_action, min_size=1, max_size=40))
def test_any_call_sequence_gives_what_the_class_gives(subjects, name, actions):
    subject = subjects[name]
    subject.start()
    for action in actions:
        result = subject.act(action)
        if result and result[0] == "step":
            assert result[1] == result[2], (action, result)
            if not result[1]:
                return
        elif result:
            for kind, fmu, ours in result:
                assert all(_same(float(x), float(y)) for x, y in zip(fmu, ours)), (kind, fmu, ours)


@pytest.mark.parametrize("name", ["RateGyro", "Camera"])
def test_the_same_values_set_after_a_step_give_the_new_instant_s_reading(subjects, name):
    # a sampled sensor: set after a step, the outputs are the reading of the new instant (its
    # next noise draw), not the held one, even when the values set are the old ones
    subject = subjects[name]
    subject.start()
    everything = ("get", list(range(len(subject.outputs))))
    subject.act(("set", [0, 1, 2], [0.05, 10.0, -0.02, 0.0]))      # in view
    before = subject.act(everything)
    subject.act(("step",))
    assert subject.act(everything) == before          # held until inputs come for the new instant
    subject.act(("again",))
    after = subject.act(everything)
    assert after != before
    for kind, fmu, ours in after:
        assert fmu == ours, kind


@pytest.mark.parametrize("name", ["RateGyro", "PanTilt"])
def test_a_non_finite_input_fails_the_step_after_kept_outputs(subjects, name):
    subject = subjects[name]
    subject.start()
    subject.act(("step",))
    subject.act(("get", list(range(len(subject.outputs)))))
    real = next(i for i, v in enumerate(subject.inputs) if v.type == "Real")
    subject.act(("set", [real], [math.nan] * 4))
    assert subject.act(("step",)) == ("step", False, False)
