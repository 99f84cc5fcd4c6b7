"""Stand-in controllers for the type-2 schedule test (the real ones are issue 4's)."""
from pythonfmu import DefaultExperiment

from fmucore import Slave


class OuterStandIn(Slave):
    """Set-points from the camera errors and encoder angles, computed from the inputs at
    the start of the step and output at its end: α_d = ᾱ − ê_az, β_d = β̄ + ê_el."""

    description = "Outer-loop stand-in: alpha_d = alpha_meas - e_az, beta_d = beta_meas + e_el"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in ("e_az", "e_el", "alpha_meas", "beta_meas"):
            self.input(name, 0.0, "rad", name)
        self.input("in_view", False, None, "target in view", type="Boolean")
        self.output("alpha_d", "rad", "azimuth set-point")
        self.output("beta_d", "rad", "elevation set-point")

    def advance(self, current_time, step_size):
        if self.in_view:
            self.alpha_d, self.beta_d = self.alpha_meas - self.e_az, self.beta_meas + self.e_el
        else:
            self.alpha_d, self.beta_d = self.alpha_meas, self.beta_meas


class InnerStandIn(Slave):
    """u = clamp(kp·(set-point − measured), ±12 V), from the step's initial inputs."""

    description = "Inner-loop stand-in: saturated proportional joint control"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("kp", 20.0, "V/rad", "proportional gain")
        for name in ("alpha_d", "beta_d", "alpha_meas", "beta_meas"):
            self.input(name, 0.0, "rad", name)
        self.output("u1", "V", "azimuth voltage")
        self.output("u2", "V", "elevation voltage")

    def advance(self, current_time, step_size):
        def clamp(u):
            return max(-12.0, min(12.0, u))
        self.u1 = clamp(self.kp * (self.alpha_d - self.alpha_meas))
        self.u2 = clamp(self.kp * (self.beta_d - self.beta_meas))
