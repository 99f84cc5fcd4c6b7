"""Stand-in controllers for the type-2 schedule test (the real controllers are tested elsewhere)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import Slave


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


class ThirdOrderLag(Slave):
    """y = K/(τs + 1)³ · u: ultimate gain kc = 8/K at ω = √3/τ (Tc = 2πτ/√3)."""

    description = "Third-order lag K/(tau*s+1)^3 with analytic ultimate gain and period"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("K", 1.0, "rad/V", "static gain")
        self.parameter("tau", 0.5, "s", "time constant of each of the three lags")
        self.input("u", 0.0, "V", "input")
        self.output("y", "rad", "output")
        self._x = [0.0, 0.0, 0.0]

    def _rates(self, x):
        return [(self.K * self.u - x[0]) / self.tau, (x[0] - x[1]) / self.tau, (x[1] - x[2]) / self.tau]

    def advance(self, current_time, step_size):
        h = step_size / 10
        x = self._x
        for _ in range(10):  # classical RK4, h·/τ = 2e-4: exact to rounding for this test
            k1 = self._rates(x)
            k2 = self._rates([a + h / 2 * b for a, b in zip(x, k1)])
            k3 = self._rates([a + h / 2 * b for a, b in zip(x, k2)])
            k4 = self._rates([a + h * b for a, b in zip(x, k3)])
            x = [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        self._x = x
        self.y = x[2]
