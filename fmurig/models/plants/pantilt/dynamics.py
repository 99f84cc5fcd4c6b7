"""Pan-tilt dynamics (docs/pantilt_dynamics.md; line of sight P3.5–3.7).

Frames: G inertial; 0 base (prescribed motion); 1 yoke, turned by α about z0 = z1;
2 camera body, turned by β about x1 = x2; the optical axis is y2. Bodies are
balanced about point b, so base translation and gravity exert no torque.

Angular velocities, in each body's own frame:

    ω1 = 1T0·ω0 + (0, 0, α̇)        ω2 = 2T1·ω1 + (β̇, 0, 0)

Equations of motion (Newton–Euler, diagonal mass matrix):

    (J2x + n2²Jr2)·β̈ = τ2 − (J2x + n2·Jr2)·ω̇1x − (J2z − J2y)·ω2y·ω2z
    J_az(β)·α̈ = τ1 − n1·Jr1·ω̇0z − [J1z·ω̇0z + (J1y − J1x)·ω1x·ω1y
                 + sβ·(J2y·(cβ ω̇1y + sβ ω̇0z + β̇ ω2z) + (J2x − J2z)·ω2z·ω2x)
                 + cβ·(J2z·(−sβ ω̇1y + cβ ω̇0z − β̇ ω2y) + (J2y − J2x)·ω2x·ω2y)
                 − ω1y·Jr2·(ω1x + n2·β̇)]
    J_az(β) = J1z + J2y·sβ² + J2z·cβ² + n1²·Jr1

with joint torques τk = nk·Ktk·ik − bk·q̇k − tck·tanh(q̇k/ω_c) and armatures

    Lk·dik/dt = sat(uk) − Rk·ik − Kek·nk·q̇k,    sat = clamp to ±U_L.

These equal Lagrange's equations for
T = ½ω1ᵀI1ω1 + ½ω2ᵀI2ω2 + ½Jr1(ω0z + n1α̇)² + ½Jr2(ω1x + n2β̇)²
(checked symbolically in tests/models/test_pantilt_dynamics.py).
"""
import math
from dataclasses import dataclass

from fmurig.models.plants import kinematics
from fmurig.models.plants.ode import ExponentialRK4, dopri5
from fmurig.models.plants.prescribed import Prescribed


@dataclass(frozen=True)
class Motor:
    """One geared DC motor: armature R, L; torque and back-EMF constants; gear ratio n;
    rotor inertia Jr; viscous b and Coulomb tc friction at the joint."""

    R: float = 2.0
    L: float = 1e-3
    Kt: float = 0.05
    Ke: float = 0.05
    n: float = 50.0
    Jr: float = 1e-5
    b: float = 1e-3
    tc: float = 0.0


@dataclass(frozen=True)
class Gimbal:
    """Mass properties, motors, supply limit and geometry of the pan-tilt."""

    J1x: float = 1e-3
    J1y: float = 1e-3
    J1z: float = 4e-3
    J2x: float = 2e-3
    J2y: float = 1.5e-3
    J2z: float = 2e-3
    motor1: Motor = Motor()
    motor2: Motor = Motor()
    U_L: float = 12.0
    beta_limit: float = math.radians(80.0)
    omega_c: float = 0.01
    d_ab: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        # the parameters, products and differences each equation below uses, formed once
        # with its operations in its order (the same values), unpacked there in one go
        m1, m2 = self.motor1, self.motor2
        object.__setattr__(self, "_torque_terms", (m1.n * m1.Kt, m2.n * m2.Kt, m1.b, m2.b, m1.tc, m2.tc,
                                                   self.omega_c))
        object.__setattr__(self, "_acceleration_terms", (
            self.J1z, self.J2y, self.J2z, m2.Jr, m2.n, self.J2x + m2.n * m2.Jr, self.J2z - self.J2y,
            self.J2x + m2.n * m2.n * m2.Jr, self.J1y - self.J1x, self.J2x - self.J2z, self.J2y - self.J2x,
            m1.n * m1.n * m1.Jr, m1.n * m1.Jr))
        object.__setattr__(self, "_armature_terms", (m1.R, m2.R, m1.L, m2.L, m1.Ke * m1.n, m2.Ke * m2.n,
                                                     self.beta_limit))


@dataclass(frozen=True)
class BaseMotion:
    """Prescribed motion of the base: position of point a in G and Euler angles."""

    x: Prescribed = Prescribed()
    y: Prescribed = Prescribed()
    z: Prescribed = Prescribed()
    roll: Prescribed = Prescribed()
    pitch: Prescribed = Prescribed()
    yaw: Prescribed = Prescribed()

    def pose(self, t):
        """(p_a in G, 0T^G) at time t."""
        position = (self.x.evaluate(t)[0], self.y.evaluate(t)[0], self.z.evaluate(t)[0])
        transform = kinematics.euler_transform(self.roll.evaluate(t)[0],
                                               self.pitch.evaluate(t)[0],
                                               self.yaw.evaluate(t)[0])
        return position, transform

    def rates(self, t):
        """(ω0, ω̇0) in frame 0 at time t (Q2.10 and its derivative)."""
        f, fd, fdd = self.roll.evaluate(t)
        th, thd, thdd = self.pitch.evaluate(t)
        _, psd, psdd = self.yaw.evaluate(t)
        return (kinematics.body_rates(f, th, fd, thd, psd),
                kinematics.body_rates_derivative(f, th, fd, thd, psd, fdd, thdd, psdd))

    @property
    def rotates(self):
        return not (self.roll.is_constant and self.pitch.is_constant and self.yaw.is_constant)


def saturate(u, limit):
    return limit if u > limit else -limit if u < -limit else u


def joint_torques(g, i1, i2, alpha_dot, beta_dot):
    """τk = nk·Ktk·ik − bk·q̇k − tck·tanh(q̇k/ω_c)."""
    n_kt1, n_kt2, b1, b2, tc1, tc2, omega_c = g._torque_terms
    return (n_kt1 * i1 - b1 * alpha_dot - tc1 * math.tanh(alpha_dot / omega_c),
            n_kt2 * i2 - b2 * beta_dot - tc2 * math.tanh(beta_dot / omega_c))


def joint_accelerations(g, alpha, beta, alpha_dot, beta_dot, tau1, tau2, w0, w0_dot):
    """(α̈, β̈) from the Newton–Euler equations of the module docstring."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    w0x, w0y, w0z = w0
    d0x, d0y, d0z = w0_dot
    ad, bd = alpha_dot, beta_dot
    w1x = ca * w0x + sa * w0y
    w1y = -sa * w0x + ca * w0y
    w1z = w0z + ad
    d1x = ca * d0x + sa * d0y + ad * w1y
    d1y = -sa * d0x + ca * d0y - ad * w1x
    w2x = w1x + bd
    w2y = cb * w1y + sb * w1z
    w2z = -sb * w1y + cb * w1z
    j1z, j2y, j2z, jr2, n2, j2x_r, j2zy, j_el, j1yx, j2xz, j2yx, rotor_az, n_jr1 = g._acceleration_terms
    beta_ddot = (tau2 - j2x_r * d1x - j2zy * w2y * w2z) / j_el
    bracket = (j1z * d0z + j1yx * w1x * w1y
               + sb * (j2y * (cb * d1y + sb * d0z + bd * w2z) + j2xz * w2z * w2x)
               + cb * (j2z * (-sb * d1y + cb * d0z - bd * w2y) + j2yx * w2x * w2y)
               - w1y * jr2 * (w1x + n2 * bd))
    j_az = j1z + j2y * sb * sb + j2z * cb * cb + rotor_az
    alpha_ddot = (tau1 - n_jr1 * d0z - bracket) / j_az
    return alpha_ddot, beta_ddot


def body2_rates(alpha, beta, alpha_dot, beta_dot, w0):
    """ω2 in frame 2, what a rate gyro on the camera body measures."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    w1x = ca * w0[0] + sa * w0[1]
    w1y = -sa * w0[0] + ca * w0[1]
    w1z = w0[2] + alpha_dot
    return (w1x + beta_dot, cb * w1y + sb * w1z, -sb * w1y + cb * w1z)


def line_of_sight(g, alpha, beta, base_position, base_transform, target):
    """Target position relative to b in frame 2 (P3.5–3.7):

        los = 2T1·1T0·0T^G·(p_target − p_b),   p_b = p_a + (0T^G)ᵀ·d_ab
    """
    p_b = [a + d for a, d in zip(base_position,
                                 kinematics.apply_transposed(base_transform, g.d_ab))]
    relative = tuple(t - b for t, b in zip(target, p_b))
    in_base = kinematics.apply(base_transform, relative)
    in_yoke = kinematics.apply(kinematics.rot_z(alpha), in_base)
    return kinematics.apply(kinematics.rot_x(beta), in_yoke)


def pointing_error(los):
    """Angle between the optical axis y2 and the target: atan2(√(x² + z²), y)."""
    return math.atan2(math.hypot(los[0], los[2]), los[1])


def linear_part(g):
    """The constant linear part of the state equations at β = 0: the armature circuits
    with their back-EMF, the motor torques and viscous friction on the joint inertias
    J_az(0) and J2x + n2²·Jr2. Its fast electrical modes (R/L) are what makes the full
    equations stiff for an explicit method."""
    m1, m2 = g.motor1, g.motor2
    j_az = g.J1z + g.J2z + m1.n * m1.n * m1.Jr
    j_el = g.J2x + m2.n * m2.n * m2.Jr
    a = [[0.0] * 6 for _ in range(6)]
    a[0][2] = a[1][3] = 1.0
    a[2][2], a[2][4] = -m1.b / j_az, m1.n * m1.Kt / j_az
    a[3][3], a[3][5] = -m2.b / j_el, m2.n * m2.Kt / j_el
    a[4][2], a[4][4] = -m1.Ke * m1.n / m1.L, -m1.R / m1.L
    a[5][3], a[5][5] = -m2.Ke * m2.n / m2.L, -m2.R / m2.L
    return a


class PanTiltPlant:
    """State (α, β, α̇, β̇, i1, i2) of the gimbal and its integration over a step.

    `integrator` "exponential" (default): ETDRK4 with the exact exponential of
    `linear_part` and steps of at most `max_step`; "dopri5": the error-controlled
    Dormand–Prince with `rtol`, `atol`, which needs many small steps after every voltage
    change (the electrical time constant L/R) and is kept as the reference.

    The elevation stop is inelastic: a step that carries β past ±beta_limit ends on the
    stop with β̇ = 0. A step that starts on the stop with the joint pressed against it
    (β̈ outward) is integrated in the stopped mode, its own ETDRK4 with β and β̇ held: the
    free equations within the step would let β̇ grow until the end of the step, and its
    back-EMF would take the stall current below u/R (2.6 % at the 1 ms default step).
    """

    def __init__(self, gimbal, base, state, rtol=1e-9, atol=1e-11, integrator="exponential",
                 max_step=1e-3):
        if integrator not in ("exponential", "dopri5"):
            raise ValueError("integrator must be 'exponential' or 'dopri5'")
        self.gimbal = gimbal
        self.base = base
        self._base_rotates = base.rotates
        self.state = list(state)
        self.rtol = rtol
        self.atol = atol
        self._h = 1e-4
        self._u = (0.0, 0.0)
        self._rates_time = None
        self._exponential = self._stopped = None
        if integrator == "exponential":
            linear = linear_part(gimbal)
            self._exponential = ExponentialRK4(self.derivatives, linear, max_step)
            held = [[0.0] * 6 if row in (1, 3) else list(values) for row, values in enumerate(linear)]
            self._stopped = ExponentialRK4(self._stopped_derivatives, held, max_step)
        self.state = self._project(self.state) or self.state

    def derivatives(self, t, x):
        g = self.gimbal
        alpha, beta, ad, bd, i1, i2 = x
        w0, w0_dot = self._rates if t == self._rates_time else self.base_rates(t)
        tau1, tau2 = joint_torques(g, i1, i2, ad, bd)
        add, bdd = joint_accelerations(g, alpha, beta, ad, bd, tau1, tau2, w0, w0_dot)
        r1, r2, l1, l2, ke_n1, ke_n2, limit = g._armature_terms
        if (beta >= limit and bd >= 0.0 and bdd > 0.0) or (beta <= -limit and bd <= 0.0 and bdd < 0.0):
            bdd = 0.0  # the stop carries the load
        u1, u2 = self._u
        return [ad, bd, add, bdd, (u1 - r1 * i1 - ke_n1 * ad) / l1, (u2 - r2 * i2 - ke_n2 * bd) / l2]

    def _stopped_derivatives(self, t, x):
        derivative = self.derivatives(t, x)
        derivative[1] = derivative[3] = 0.0
        return derivative

    def _pressed_on_stop(self, t, x):
        """β on a stop, at rest, and the joint's acceleration pushing it into the stop."""
        g = self.gimbal
        alpha, beta, ad, bd, i1, i2 = x
        if bd != 0.0 or abs(beta) != g.beta_limit:
            return False
        w0, w0_dot = self.base_rates(t)
        tau1, tau2 = joint_torques(g, i1, i2, ad, bd)
        bdd = joint_accelerations(g, alpha, beta, ad, bd, tau1, tau2, w0, w0_dot)[1]
        return bdd * beta > 0.0

    def base_rates(self, t):
        """(ω0, ω̇0) at t, kept for the last time asked: the exponential stages evaluate
        t + h/2 twice, and the end of a step is where the outputs are read."""
        if t != self._rates_time:
            self._rates = self.base.rates(t) if self._base_rotates else ((0.0,) * 3, (0.0,) * 3)
            self._rates_time = t
        return self._rates

    def _project(self, x):
        """Inelastic elevation stop: clamp β to ±beta_limit, stop outward motion."""
        limit = self.gimbal.beta_limit
        beta, bd = x[1], x[3]
        if beta > limit or (beta == limit and bd > 0.0):
            return [x[0], limit, x[2], min(bd, 0.0), x[4], x[5]]
        if beta < -limit or (beta == -limit and bd < 0.0):
            return [x[0], -limit, x[2], max(bd, 0.0), x[4], x[5]]
        return None

    def step(self, t, dt, u1, u2):
        """Advance over [t, t + dt] with armature voltages u1, u2 held (within ±U_L)."""
        self._u = (saturate(u1, self.gimbal.U_L), saturate(u2, self.gimbal.U_L))
        if self._exponential is not None:
            mode = self._stopped if self._pressed_on_stop(t, self.state) else self._exponential
            self.state = mode.integrate(t, self.state, t + dt, project=self._project)
        else:
            self.state, self._h = dopri5(self.derivatives, t, self.state, t + dt, self._h,
                                         self.rtol, self.atol, project=self._project)
