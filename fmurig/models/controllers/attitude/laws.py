"""The two single-axis attitude laws of the quadrotor thesis, discretized as in Q4 §4.5.

Common parts, with sample time Ts and E = ref − angle:

    I[n] = I[n−1] + Ts/2·(E[n] + E[n−1])                              Tustin (Q4.22)
    D[n] = (2τ − Ts)/(2τ + Ts)·D[n−1] + 2/(2τ + Ts)·(X[n] − X[n−1])    band-limited
                                                                       derivative (Q4.24)
    I ← I + (Ts/ki)·(u_sat − u_unsat)                                  back-calculation
                                                                       anti-windup (Q4 §4.5.4)

AttitudePID (Q4.20–4.21): u = kp·E + ki·I − kd·D.
AttitudeLyapunov (Q5.8, Q5.11): u = (J/p22)·(p11·E − D) + ki·I. Q5.8 is
u = (J/p22)(p11(r − x1) − x2): the law feeds back the output x1 and its derivative x2
(Q §5.6: "as realimentações utilizadas nesse controlador são da saída y e de sua
derivada ẏ"), so D is the derivative of the measured angle, as in the PID.
In both, X is the measured angle (or, with `use_rate`, D is replaced by the measured rate),
and the filters start from the first sample (X[−1] = X[0], E[−1] = E[0]).
With kp = J·p11/p22 and kd = J/p22 (Q6.14–6.15) the two laws are the same law, for every
reference, steps included.
"""


def saturate(u, limit):
    return limit if u > limit else -limit if u < -limit else u


class _Filters:
    """Tustin integrator and band-limited derivative state of one axis."""

    def __init__(self, tau, ki, limit):
        if tau < 0.0 or limit <= 0.0:
            raise ValueError("tau must be >= 0 and u_limit > 0")
        self.tau, self.ki, self.limit = tau, ki, limit
        self.integral = 0.0
        self.derivative = 0.0
        self._previous_error = None
        self._previous_x = None

    def update(self, error, x, dt):
        if self._previous_error is None:
            self._previous_error, self._previous_x = error, x
        self.integral += dt / 2.0 * (error + self._previous_error)
        a = (2.0 * self.tau - dt) / (2.0 * self.tau + dt)
        self.derivative = a * self.derivative + 2.0 / (2.0 * self.tau + dt) * (x - self._previous_x)
        self._previous_error, self._previous_x = error, x

    def finish(self, unsaturated, dt):
        """Saturate and wind the integral back (back-calculation)."""
        u = saturate(unsaturated, self.limit)
        if self.ki:
            self.integral += dt / self.ki * (u - unsaturated)
        return u


class _AxisLaw:
    """The common frame of both laws: the error, the filters, the derivative of the
    measured angle (or the rate input), the integral term and the saturation."""

    def __init__(self, ki, tau, limit, use_rate):
        self.ki, self.use_rate = ki, use_rate
        self._filters = _Filters(tau, ki, limit)

    def command(self, error, derivative):
        """The law's proportional-derivative part."""
        raise NotImplementedError

    def update(self, ref, angle, rate, dt):
        error = ref - angle
        f = self._filters
        f.update(error, angle, dt)
        derivative = rate if self.use_rate else f.derivative
        return f.finish(self.command(error, derivative) + self.ki * f.integral, dt)


class AttitudePID(_AxisLaw):
    """u = kp·E + ki·I − kd·D(angle) (Q4.20–4.25), saturated to ±u_limit."""

    def __init__(self, kp, ki, kd, tau, limit, use_rate=False):
        super().__init__(ki, tau, limit, use_rate)
        self.kp, self.kd = kp, kd

    def command(self, error, derivative):
        return self.kp * error - self.kd * derivative


class AttitudeLyapunov(_AxisLaw):
    """u = (J/p22)·(p11·E − D(angle)) + ki·I (Q5.8, Q5.11), saturated to ±u_limit."""

    def __init__(self, J, p11, p22, ki, tau, limit, use_rate=False):
        if p22 <= 0.0 or J <= 0.0:
            raise ValueError("J and p22 must be positive")
        super().__init__(ki, tau, limit, use_rate)
        self.J, self.p11, self.p22 = J, p11, p22

    def command(self, error, derivative):
        return self.J / self.p22 * (self.p11 * error - derivative)
