"""`JointPID` FMU: type 2 inner loop (P3.31–3.34)."""
from pythonfmu import DefaultExperiment

from controllers.gains import ANGLE_ERROR_UNITS, declare_pid, pid_from
from fmucore import Slave


class JointPID(Slave):
    """u1 = PID(alpha_d − ᾱ), u2 = PID(beta_d − β̄) (P3.33–3.34) every Δ2, computed from
    the step's initial inputs and output at its end; out of view u = 0, sums reset."""

    description = "Type 2 inner loop: joint-angle PID (P3.31-3.34)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_pid(self, "1", "motor 1 (azimuth)", ANGLE_ERROR_UNITS, kp=80.0, ki=20.0, kd=0.0)
        declare_pid(self, "2", "motor 2 (elevation)", ANGLE_ERROR_UNITS, kp=80.0, ki=20.0, kd=0.0)
        self.parameter("U_L", 12.0, "V", "supply limit: commands saturate at ±U_L")
        self.input("alpha_d", 0.1, "rad", "azimuth set-point")
        self.input("beta_d", 0.05, "rad", "elevation set-point")
        self.input("alpha_meas", 0.0, "rad", "measured azimuth angle")
        self.input("beta_meas", 0.0, "rad", "measured elevation angle")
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
        self.u1 = self._pid1.update(self.alpha_d - self.alpha_meas, step_size)
        self.u2 = self._pid2.update(self.beta_d - self.beta_meas, step_size)
