"""Bad input is an FMI error with a message naming the variable, never a crash or a
silent NaN; fixed parameters are refused after initialization."""
import math

import pytest
from fmpy.fmi2 import fmi2Error
from fmpy.fmi1 import FMICallException

from fmu_driver import Instance, open_instance
from fmurig.master.errors import FmiCallError
from fmurig.models.plants.encoder.fmu import Encoder
from fmurig.models.plants.pantilt.fmu import PanTilt


def _status(call):
    with pytest.raises((FMICallException, FmiCallError)) as info:   # FMPy's calls, or the master's host
        call()
    return info.value.status


def test_non_finite_input_makes_do_step_an_error_naming_it(fmu_dir):
    fmu = open_instance(fmu_dir / "PanTilt.fmu")
    fmu.step(0.0, 1e-3)
    fmu.set(u2=math.nan)
    assert _status(lambda: fmu.step(1e-3, 1e-3)) == fmi2Error
    assert any("input 'u2' is not finite" in m and "t=0.001" in m for _, m in fmu.messages)
    fmu.close()


def test_infinite_sensor_input_is_an_error(fmu_dir):
    cam = open_instance(fmu_dir / "Camera.fmu")
    cam.set(los_y=math.inf)
    assert _status(lambda: cam.step(0.0, 0.04)) == fmi2Error
    assert any("'los_y'" in m for _, m in cam.messages)
    cam.close()


def test_non_finite_parameter_is_an_error_at_initialization_and_step(fmu_dir):
    fmu = Instance(fmu_dir / "PanTilt.fmu")
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set(J1z=math.nan)
    assert _status(fmu.fmu.exitInitializationMode) == fmi2Error
    assert _status(lambda: fmu.step(0.0, 1e-3)) == fmi2Error
    assert any("parameter 'J1z' is not finite" in m for _, m in fmu.messages)
    fmu.close()


def test_fixed_parameter_is_refused_after_initialization(fmu_dir):
    enc = open_instance(fmu_dir / "Encoder.fmu", nf=8)
    enc.set(angle=1.0)
    before = enc.get("angle_meas")
    assert _status(lambda: enc.set(nf=1024)) == fmi2Error
    assert any("parameter 'nf' is fixed" in m for _, m in enc.messages)
    assert enc.get("nf") == 8 and enc.get("angle_meas") == before
    # FMI 2.0: after fmi2Error the instance is in the error state, where only getters,
    # fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance are allowed
    assert _status(lambda: enc.step(0.0, 1e-3)) == fmi2Error
    assert any("fmi2DoStep: not allowed in the state 'error'" in m for _, m in enc.messages), enc.messages
    enc.fmu.reset()
    enc.initialize(nf=8)
    enc.step(0.0, 1e-3)
    enc.close()


def test_setting_an_output_is_an_error(fmu_dir):
    enc = open_instance(fmu_dir / "Encoder.fmu")
    assert _status(lambda: enc.set(angle_meas=1.0)) == fmi2Error
    enc.close()


def test_invalid_parameter_value_is_an_error_naming_it(fmu_dir):
    fmu = Instance(fmu_dir / "PanTilt.fmu")
    fmu.fmu.setupExperiment(startTime=0.0)
    fmu.fmu.enterInitializationMode()
    fmu.set(beta_limit=2.0)
    assert _status(fmu.fmu.exitInitializationMode) == fmi2Error
    assert any("beta_limit" in m for _, m in fmu.messages)
    fmu.close()


def test_non_finite_output_is_an_error_naming_it():
    """The class itself (no FMU): an output that turns NaN fails the step."""
    slave = PanTilt(instance_name="direct")
    slave.exit_initialization_mode()
    slave._plant.state[0] = math.nan  # a state gone bad inside the model
    assert slave.do_step(0.0, 1e-3) is False
    assert "state became non-finite" in slave.log_queue[-1].msg
    assert slave.do_step(1e-3, 1e-3) is False  # stays failed


def test_slave_declarations_reject_a_real_without_unit():
    class Bad(Encoder):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.input("unitless", 0.0, None, "no unit")

    with pytest.raises(ValueError, match="unitless"):
        Bad(instance_name="bad")


def test_the_shim_calls_the_slave_directly_and_reports_its_exceptions_as_errors(fmu_dir):
    """The status shim's fast path (fmi2Set/Get* and fmi2DoStep straight to the slave's
    methods): it took the slave filed for this thread, values go through it, and a
    Python exception — here a Real read of an Integer parameter — answers fmi2Error
    with the exception's text instead of pythonfmu's fmi2Fatal."""
    import sys

    from fmurig.models.plants.encoder.quantization import encoder_reading

    fmu = open_instance(fmu_dir / "Encoder.fmu", nf=360)
    assert not sys.modules["_fmurig_slaves"].by_thread     # taken by the shim
    fmu.set(angle=0.7)
    fmu.step(0.0, 1e-3)
    assert fmu.get("angle_meas") == encoder_reading(0.7, 360)
    nf = fmu.vars["nf"].valueReference
    assert fmu.fmu.getInteger([nf]) == [360]
    assert _status(lambda: fmu.fmu.getReal([nf])) == fmi2Error
    assert any(status == "error" and "fmi2GetReal" in m and "not of type Real" in m
               for status, m in fmu.messages)
    fmu.close()
