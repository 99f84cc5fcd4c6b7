"""`RateStabilizer` FMU: type 3 inner loop (P3.35–3.38)."""
import math

from pythonfmu import DefaultExperiment

from fmurig.models.controllers.gains import RATE_ERROR_UNITS
from fmurig.models.controllers.pid_pair import PidPair
from fmurig.fmu import ACUTE_ANGLE


class RateStabilizer(PidPair):
    """u1 = PID(e1), u2 = PID(e2) every `sample_period` Δ2 (1 kHz) with

        e1 = (wd_z2 − ω̄_z2)/cos β̄      (P3.37)
        e2 = wd_x2 − ω̄_x2               (P3.38)

    Motor 1 turns body 1 about z1, which body 2 sees scaled by cos β (ω_z2 = cβ·ω1z − …),
    hence the division. The plant's elevation stop keeps |β| < 90°; should a measured β̄
    come closer, cos β̄ is held at cos(beta_max) rather than dividing by ~0. `in_view`
    does not stop it: with the target out of view FuzzyPursuit sets wd = 0 and this loop
    keeps running (P3 §3.4.3, after P3.38), holding the camera still against the base motion."""

    follows_view = False

    description = "Type 3 inner loop: gyro rate stabilization (P3.35-3.38)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare_pids(RATE_ERROR_UNITS, ("on the rate about z2", "on the rate about x2"),
                          kp=10.0, ki=100.0, kd=0.0)
        self.parameter("beta_max", math.radians(80.0), "rad",
                       "largest |β̄| used in the cos β correction (the plant's elevation stop)",
                       domain=ACUTE_ANGLE)
        self.input("wd_z2", 0.1, "rad/s", "desired rate about z2")
        self.input("wd_x2", 0.0, "rad/s", "desired rate about x2")
        self.input("w2z_meas", 0.0, "rad/s", "measured rate about z2 (gyro)")
        self.input("w2x_meas", 0.0, "rad/s", "measured rate about x2 (gyro)")
        self.input("beta_meas", 0.0, "rad", "measured elevation angle β̄")
        self.declare_commands()
        self.declare_sample_period(0.001, "controller (Δ2)")

    def errors(self):
        cos_beta = max(math.cos(self.beta_meas), math.cos(self.beta_max))
        return (self.wd_z2 - self.w2z_meas) / cos_beta, self.wd_x2 - self.w2x_meas
