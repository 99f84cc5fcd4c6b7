"""`VisionPID` FMU: one P3.9 PID per motor on the camera's angular errors."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.camera_inputs import declare_camera_inputs
from fmurig.models.controllers.gains import ANGLE_ERROR_UNITS
from fmurig.models.controllers.pid_pair import PidPair


class VisionPID(PidPair):
    """u1 = PID(−ê_az), u2 = PID(ê_el) (P3.10–3.11), sampled every `sample_period` Δ
    (25 Hz, the camera's frame rate); computed from the inputs at an instant, output at
    the next. Out of view: u = 0 and the sums reset."""

    description = "Type 1 vision-only PID controller (P3.8-3.11)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare_pids(ANGLE_ERROR_UNITS, ("on −e_az", "on e_el"), kp=30.0, ki=5.0, kd=0.0)
        declare_camera_inputs(self, in_view=False)
        self.declare_commands()
        self.declare_sample_period(0.04, "controller (Δ)")

    def errors(self):
        return -self.e_az, self.e_el
