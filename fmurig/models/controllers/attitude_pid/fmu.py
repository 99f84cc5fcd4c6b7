"""`AttitudePID` FMU: one axis, Tustin integral, band-limited derivative, back-calculation."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.attitude.laws import AttitudePID as Law
from fmurig.fmu import NON_NEGATIVE, POSITIVE, Domain
from fmurig.fmu.sampling import SampledController


class AttitudePID(SampledController):
    """u = kp·E + ki·I − kd·D (Q4.20–4.25) every `sample_period` Ts, from the inputs at an
    instant, output at the next; saturated to ±u_limit."""

    description = "Single-axis attitude PID (Q4.14-4.25)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("kp", 100.0 / 48.0, "1/rad", "proportional gain (J·ωn², Q4.14)", domain=NON_NEGATIVE)
        self.parameter("ki", 3.84 / 48.0, "1/(rad.s)", "integral gain (3.84·J, Q6.11)", domain=NON_NEGATIVE)
        self.parameter("kd", 16.0 / 48.0, "s/rad", "derivative gain (2ζωn·J, Q4.15)", domain=NON_NEGATIVE)
        self.parameter("tau", 0.005, "s", "time constant of the band-limited derivative",
                       domain=NON_NEGATIVE)
        self.parameter("u_limit", 1.0, "1", "command saturation ±u_limit", domain=POSITIVE)
        self.parameter("use_rate", 0, None, "derivative source: 0 filtered angle, 1 the rate input",
                       type="Integer", domain=Domain(0, 1))
        self.input("ref", 0.1, "rad", "angle reference")
        self.input("angle", 0.0, "rad", "measured angle")
        self.input("rate", 0.0, "rad/s", "measured angular rate (used when use_rate = 1)")
        self.output("u", "1", "normalized command")
        self.declare_sample_period(0.002, "controller (Ts)")

    def build(self):
        self._law = Law(self.kp, self.ki, self.kd, self.tau, self.u_limit, bool(self.use_rate))

    def sample(self):
        self.u = self._law.update(self.ref, self.angle, self.rate, self.sample_period)
