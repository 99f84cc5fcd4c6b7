"""The discrete PID of P3.9 with its anti-windup and out-of-view rules (docs/pantilt_control.md).

    u([t, t+Δ]) = kp·e(t−Δ) + ki·Σ e·Δ + kd·(e(t−Δ) − e(t−2Δ))/Δ        (P3.9)

saturated to ±U_L. Anti-windup (P3 §3.2.2): the sum stops accumulating while u is at its
upper limit with e > 0 or at its lower limit with e < 0 — here, when this sample's
candidate output saturates in the direction of its error, the sample is not added.
The derivative is zero on the first sample after a (re)start; out of view the output is
zero and the sum is reset (P3 §3.2.2).
"""


def saturate(u, limit):
    return limit if u > limit else -limit if u < -limit else u


class DiscretePID:
    """One P3.9 channel; `update(error, dt)` returns the saturated command."""

    def __init__(self, kp, ki, kd, limit):
        if limit <= 0.0:
            raise ValueError(f"the saturation limit must be positive, not {limit}")
        self.kp, self.ki, self.kd, self.limit = kp, ki, kd, limit
        self.reset()

    def reset(self):
        self.error_sum = 0.0
        self._previous = None

    def update(self, error, dt):
        derivative = 0.0 if self._previous is None else (error - self._previous) / dt
        total = self.error_sum + error
        u = self.kp * error + self.ki * total * dt + self.kd * derivative
        if (u > self.limit and error > 0.0) or (u < -self.limit and error < 0.0):
            total = self.error_sum
            u = self.kp * error + self.ki * total * dt + self.kd * derivative
        self.error_sum = total
        self._previous = error
        return saturate(u, self.limit)
