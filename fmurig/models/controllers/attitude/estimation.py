"""Roll and pitch from an IMU: annex A's gravity-vector filter and annex B's Kalman filter.

Conventions. The accelerometer reads the specific force f in body axes (z down); at rest
f = −g_body, so the gravity direction in body axes is

    R = −f/|f| = (−sin θ, sin φ·cos θ, cos φ·cos θ)          (QA.30–A.32, normalized)

and the accelerometer-only angles are φ = atan2(Ry, Rz), θ = atan2(−Rx, √(Ry² + Rz²)).
In the annex's angles (QA.37) Ayz = atan2(Ry, Rz) = φ and Axz = atan2(Rx, Rz) ≈ −θ, whose
rates the gyro gives as RateAyz = p and RateAxz = −q (the annex's small-angle reading).

Both filters are sample-by-sample: `propose(acc, rates, dt)` returns the state after the
sample (acc [m/s²] and rates (p, q, r) [rad/s] at this sample, dt the time since the
previous one) without changing the filter, `accept(state)` commits it, and
`angles(state)` gives (φ̂, θ̂); `body_rates(state, rates)` the bias-corrected (p̂, q̂).
That split lets an FMU answer a feedthrough output before the step commits the sample.
"""
import math


def gravity_direction(acc):
    """R = −f/|f| (QA.31–A.32); raises ValueError in free fall (|f| = 0)."""
    norm = math.sqrt(acc[0] ** 2 + acc[1] ** 2 + acc[2] ** 2)
    if norm == 0.0:
        raise ValueError("the accelerometer reads zero: gravity direction undefined")
    return (-acc[0] / norm, -acc[1] / norm, -acc[2] / norm)


def tilt_of(direction):
    """(φ, θ) of a gravity direction R in body axes."""
    rx, ry, rz = direction
    return math.atan2(ry, rz), math.atan2(-rx, math.sqrt(ry * ry + rz * rz))


def accelerometer_angles(acc):
    """Roll and pitch from the accelerometer alone."""
    return tilt_of(gravity_direction(acc))


class GravityVectorFilter:
    """Annex A's estimator of the gravity direction R̂ (QA.34–A.67).

    Rest(0) = Racc(0) (A.34). At sample n, Axz(n−1) = atan2(RxEst, RzEst) (A.38) and Ayz
    likewise are advanced by the mean of the gyro rates at n−1 and n (A.40–A.42); Rgyro
    follows from A.53, A.54 and A.60 with the sign of RzEst(n−1) (A.61). When
    |RzEst(n−1)| < `rz_threshold` the gyro phase is skipped and Rgyro = Rest(n−1) (the
    annex's caveat: atan2 near Rz = 0 and tan(A) overflow). Then
    Rest(n) = (Racc + w_gyro·Rgyro)/(1 + w_gyro), normalized (A.64–A.67).
    State: (Rest, rates of the sample).
    """

    def __init__(self, w_gyro=10.0, rz_threshold=0.1):
        if w_gyro < 0.0 or not 0.0 <= rz_threshold < 1.0:
            raise ValueError("w_gyro must be >= 0 and rz_threshold in [0, 1)")
        self.w_gyro, self.rz_threshold = w_gyro, rz_threshold
        self.state = None

    def propose(self, acc, rates, dt):
        r_acc = gravity_direction(acc)
        if self.state is None:
            return r_acc, tuple(rates)
        estimate, previous_rates = self.state
        r_gyro = self._gyro_vector(estimate, previous_rates, rates, dt)
        w = self.w_gyro
        blended = [(a + w * g) / (1.0 + w) for a, g in zip(r_acc, r_gyro)]
        norm = math.sqrt(sum(c * c for c in blended))
        return tuple(c / norm for c in blended), tuple(rates)

    def _gyro_vector(self, estimate, previous_rates, rates, dt):
        rx, ry, rz = estimate
        if abs(rz) < self.rz_threshold:
            return estimate
        rate_axz = -(rates[1] + previous_rates[1]) / 2.0
        rate_ayz = (rates[0] + previous_rates[0]) / 2.0
        axz = math.atan2(rx, rz) + rate_axz * dt
        ayz = math.atan2(ry, rz) + rate_ayz * dt
        x = math.sin(axz) / math.sqrt(1.0 + math.cos(axz) ** 2 * math.tan(ayz) ** 2)
        y = math.sin(ayz) / math.sqrt(1.0 + math.cos(ayz) ** 2 * math.tan(axz) ** 2)
        z = math.copysign(math.sqrt(max(0.0, 1.0 - x * x - y * y)), rz)
        return x, y, z

    def accept(self, state):
        self.state = state

    @staticmethod
    def angles(state):
        return tilt_of(state[0])

    @staticmethod
    def body_rates(state, rates):
        return rates[0], rates[1]


class TiltKalmanFilter:
    """Annex B's continuous–discrete Kalman filter (Table B.4) for roll and pitch.

    Per axis the state is x = (angle, gyro bias b) with ẋ = (ω − b, 0) + ξ, where ω is the
    Euler-angle rate of Q2.17 computed from the bias-corrected gyro rates (mean of this
    and the previous sample, as A.40) and the current estimate:

        φ̇ = p' + tan θ·(sin φ·q' + cos φ·r),   θ̇ = cos φ·q' − sin φ·r.

    The measurement is the accelerometer-only angle, y = angle + η, C = (1, 0). Between
    samples x̂ is propagated and Ṗ = AP + PAᵀ + Q is integrated exactly for
    A = [[0, −1], [0, 0]] and Q = diag(q_angle, q_bias):

        P ← ΦPΦᵀ + [[q_angle·T + q_bias·T³/3, −q_bias·T²/2], [−q_bias·T²/2, q_bias·T]],
        Φ = [[1, −T], [0, 1]];

    at a sample L = PCᵀ(R + CPCᵀ)⁻¹, x̂ ← x̂ + L(y − Cx̂), P ← (I − LC)P. The first sample
    sets the angles from the accelerometer, the biases to 0 and P = diag(r_angle,
    p0_bias). State: (per-axis ((angle, bias), P) for roll and pitch, rates of the sample).
    """

    def __init__(self, q_angle=1e-3, q_bias=1e-5, r_angle=1e-3, p0_bias=2.5e-3):
        if min(q_angle, q_bias, p0_bias) < 0.0 or r_angle <= 0.0:
            raise ValueError("q_angle, q_bias and p0_bias must be >= 0 and r_angle > 0")
        self.q_angle, self.q_bias, self.r_angle, self.p0_bias = q_angle, q_bias, r_angle, p0_bias
        self.state = None

    def propose(self, acc, rates, dt):
        measured = accelerometer_angles(acc)
        if self.state is None:
            covariance = ((self.r_angle, 0.0), (0.0, self.p0_bias))
            return tuple(((a, 0.0), covariance) for a in measured), tuple(rates)
        axes, previous_rates = self.state
        (phi, b_p), _ = axes[0]
        (theta, b_q), _ = axes[1]
        p = (rates[0] + previous_rates[0]) / 2.0 - b_p
        q = (rates[1] + previous_rates[1]) / 2.0 - b_q
        r = (rates[2] + previous_rates[2]) / 2.0
        euler_rates = (p + math.tan(theta) * (math.sin(phi) * q + math.cos(phi) * r),
                       math.cos(phi) * q - math.sin(phi) * r)
        return tuple(self._axis(axis, rate, y, dt)
                     for axis, rate, y in zip(axes, euler_rates, measured)), tuple(rates)

    def _axis(self, axis, rate, measured, dt):
        (angle, bias), ((p00, p01), (_, p11)) = axis
        angle += rate * dt
        p00 += -2.0 * dt * p01 + dt * dt * p11 + self.q_angle * dt + self.q_bias * dt ** 3 / 3.0
        p01 += -dt * p11 - self.q_bias * dt * dt / 2.0
        p11 += self.q_bias * dt
        innovation_variance = self.r_angle + p00
        gain = (p00 / innovation_variance, p01 / innovation_variance)
        innovation = measured - angle
        angle += gain[0] * innovation
        bias += gain[1] * innovation
        p00, p01, p11 = (1.0 - gain[0]) * p00, (1.0 - gain[0]) * p01, p11 - gain[1] * p01
        return (angle, bias), ((p00, p01), (p01, p11))

    def accept(self, state):
        self.state = state

    @staticmethod
    def angles(state):
        return state[0][0][0][0], state[0][1][0][0]

    @staticmethod
    def body_rates(state, rates):
        return rates[0] - state[0][0][0][1], rates[1] - state[0][1][0][1]
