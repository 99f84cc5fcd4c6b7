"""Identified roll and pitch dynamics of the rig (Q6.6):

    G(s) = b̂/(s + a)²,   i.e.   φ̈ + 2a·φ̇ + a²·φ = b̂·(sat(u) + d)

with the command saturated to ±u_limit (Q §6.2) and the disturbance d added to the
saturated command (Fig. Q4.5). a = 0, b̂ = 1/J gives the double integrator 1/(J·s²) of
Q4 §4.4.1 and Q5 §5.5.1.
"""
from fmurig.models.plants.ode import dopri5


def saturate(u, limit):
    return limit if u > limit else -limit if u < -limit else u


class IdentifiedAxis:
    """One axis (angle, rate) of the identified model, integrated over held inputs."""

    def __init__(self, b_hat, a, limit, angle=0.0, rate=0.0, rtol=1e-11, atol=1e-13):
        if limit <= 0.0:
            raise ValueError("u_limit must be positive")
        self.b_hat, self.a, self.limit = b_hat, a, limit
        self.state = [angle, rate]
        self.rtol, self.atol = rtol, atol
        self._h = 1e-3
        self._drive = 0.0

    def _derivatives(self, t, x):
        return [x[1], -2.0 * self.a * x[1] - self.a * self.a * x[0] + self.b_hat * self._drive]

    def step(self, t, dt, command, disturbance):
        self._drive = saturate(command, self.limit) + disturbance
        self.state, self._h = dopri5(self._derivatives, t, self.state, t + dt, self._h,
                                     self.rtol, self.atol)
