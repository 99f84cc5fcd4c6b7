"""`AttitudeLyapunov` FMU: one axis, the Lyapunov law with integral action."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.attitude.laws import AttitudeLyapunov as Law
from fmurig.fmu import NON_NEGATIVE, POSITIVE, Domain
from fmurig.fmu.sampling import SampledController


class AttitudeLyapunov(SampledController):
    """u = (J/p22)·(p11·E − D) + ki·I (Q5.8, Q5.11), D the band-limited derivative of the
    measured angle (or the rate input with `use_rate`), every `sample_period` Ts, from the
    inputs at an instant, output at the next; saturated to ±u_limit."""

    description = "Single-axis Lyapunov attitude controller (Q5.8-5.11)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("J", 1.0 / 48.0, "s2/rad", "command per unit angular acceleration (1/b̂, Q6.9)",
                       domain=POSITIVE)
        self.parameter("p11", 6.25, "1/s", "Lyapunov weight p11 = ωn/(2ζ) (Q5.9)", domain=POSITIVE)
        self.parameter("p22", 0.0625, "s", "Lyapunov weight p22 = 1/(2ζωn) (Q5.10)", domain=POSITIVE)
        self.parameter("ki", 3.84 / 48.0, "1/(rad.s)", "integral gain (3.84·J, Q6.11)", domain=NON_NEGATIVE)
        self.parameter("tau", 0.005, "s", "time constant of the band-limited derivative",
                       domain=NON_NEGATIVE)
        self.parameter("u_limit", 1.0, "1", "command saturation ±u_limit", domain=POSITIVE)
        self.input("ref", 0.1, "rad", "angle reference")
        self.input("angle", 0.0, "rad", "measured angle")
        self.parameter("use_rate", 0, None, "derivative source: 0 filtered angle, 1 the rate input",
                       type="Integer", domain=Domain(0, 1))
        self.input("rate", 0.0, "rad/s", "measured angular rate (used when use_rate = 1)")
        self.output("u", "1", "normalized command")
        self.declare_sample_period(0.002, "controller (Ts)")

    def build(self):
        self._law = Law(self.J, self.p11, self.p22, self.ki, self.tau, self.u_limit, bool(self.use_rate))

    def sample(self):
        self.u = self._law.update(self.ref, self.angle, self.rate, self.sample_period)
