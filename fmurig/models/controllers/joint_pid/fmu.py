"""`JointPID` FMU: type 2 inner loop (P3.31–3.34)."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.gains import ANGLE_ERROR_UNITS
from fmurig.models.controllers.pid_pair import PidPair


class JointPID(PidPair):
    """u1 = PID(alpha_d − ᾱ), u2 = PID(beta_d − β̄) (P3.33–3.34) every `sample_period` Δ2
    (1 kHz), computed from the inputs at an instant and output at the next; out of view
    u = 0, sums reset."""

    description = "Type 2 inner loop: joint-angle PID (P3.31-3.34)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare_pids(ANGLE_ERROR_UNITS, ("on alpha_d − alpha_meas", "on beta_d − beta_meas"),
                          kp=80.0, ki=20.0, kd=0.0)
        self.input("alpha_d", 0.1, "rad", "azimuth set-point")
        self.input("beta_d", 0.05, "rad", "elevation set-point")
        self.input("alpha_meas", 0.0, "rad", "measured azimuth angle")
        self.input("beta_meas", 0.0, "rad", "measured elevation angle")
        self.declare_commands()
        self.declare_sample_period(0.001, "controller (Δ2)")

    def errors(self):
        return self.alpha_d - self.alpha_meas, self.beta_d - self.beta_meas
