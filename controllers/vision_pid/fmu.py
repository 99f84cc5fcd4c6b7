"""`VisionPID` FMU: one P3.9 PID per motor on the camera's angular errors."""
from pythonfmu import DefaultExperiment

from controllers.gains import ANGLE_ERROR_UNITS, declare_pid, pid_from
from fmucore import Slave


class VisionPID(Slave):
    """u1 = PID(−ê_az), u2 = PID(ê_el) (P3.10–3.11), sampled every communication step Δ;
    computed from the inputs at the start of the step, output at its end. Out of view:
    u = 0 and the sums reset."""

    description = "Type 1 vision-only PID controller (P3.8-3.11)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_pid(self, "1", "motor 1 (azimuth, on −e_az)", ANGLE_ERROR_UNITS, kp=30.0, ki=5.0, kd=0.0)
        declare_pid(self, "2", "motor 2 (elevation, on e_el)", ANGLE_ERROR_UNITS, kp=30.0, ki=5.0, kd=0.0)
        self.parameter("U_L", 12.0, "V", "supply limit: commands saturate at ±U_L")
        self.input("e_az", 0.05, "rad", "azimuth error from the camera")
        self.input("e_el", -0.03, "rad", "elevation error from the camera")
        self.input("in_view", True, None, "target inside the field of view", type="Boolean")
        self.output("u1", "V", "armature voltage command, motor 1")
        self.output("u2", "V", "armature voltage command, motor 2")

    def build(self):
        self._pid1 = pid_from(self, "1")
        self._pid2 = pid_from(self, "2")

    def advance(self, current_time, step_size):
        if not self.in_view:
            self._pid1.reset()
            self._pid2.reset()
            self.u1 = self.u2 = 0.0
            return
        self.u1 = self._pid1.update(-self.e_az, step_size)
        self.u2 = self._pid2.update(self.e_el, step_size)
