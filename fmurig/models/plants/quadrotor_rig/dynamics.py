"""Rigid-body attitude of the quadrotor on its bench (Q2.17–2.18, Q3.3).

The airframe turns about its geometric centre (the pivot) on a cross joint: roll and
pitch limited to ±angle_limit (inelastic stops), yaw free. With body rates (p, q, r):

    [φ̇, θ̇, ψ̇] = [[1, sφ·tθ, cφ·tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]·[p, q, r]   (Q2.17)
    ṗ = (Jy − Jz)/Jx·q·r + τφ/Jx,  q̇ = (Jz − Jx)/Jy·p·r + τθ/Jy,
    ṙ = (Jx − Jy)/Jz·p·q + τψ/Jz                                           (Q2.18)

with τ = motor torques (Q2 §2.3.4) − viscous damping c·ω + disturbances + the restoring
torque of the centre of mass a distance d_cg below the pivot, r_cg × m·g in body axes:
(−m·g·d_cg·sφ·cθ, −m·g·d_cg·sθ, 0). The pivot does not move, so the specific force
there is minus gravity in body axes: f = g·(sθ, −sφ·cθ, −cφ·cθ) (z down).

Small angles: Jx·φ̈ + c·φ̇ + m·g·d_cg·φ = ℓ·k1·(δl − δr), i.e. b̂/(s + a)² with
b̂ = ℓ·k1/Jx, 2a = c/Jx, a² = m·g·d_cg/Jx: the defaults give b̂ = 48, a = 1.5 (Q6.6).
"""
import math
from dataclasses import dataclass

from fmurig.models.plants.mixer.allocation import forces_and_torques
from fmurig.models.plants.ode import dopri5

GRAVITY = 9.80665


@dataclass(frozen=True)
class Bench:
    # a 0.5 kg, 0.1 m central sphere and four 0.1 kg motors at 0.25 m (Q2 §2.3.3):
    # Jx = Jy = 2MR²/5 + 2ℓ²m = 0.0145, Jz = 2MR²/5 + 4ℓ²m = 0.027 kg·m²
    Jx: float = 0.0145
    Jy: float = 0.0145
    Jz: float = 0.027
    k1: float = 2.784          # ℓ·k1/Jx = 48
    k2: float = 0.05
    ell: float = 0.25
    c_roll: float = 0.0435     # 2a·Jx with a = 1.5
    c_pitch: float = 0.0435
    c_yaw: float = 0.01
    m_total: float = 0.9
    d_cg: float = 2.25 * 0.0145 / (0.9 * GRAVITY)   # a²·Jx/(m·g)
    angle_limit: float = math.radians(45.0)


class QuadrotorBench:
    """State (φ, θ, ψ, p, q, r) and its integration over a step with held inputs."""

    def __init__(self, bench, state, rtol=1e-10, atol=1e-12):
        self.bench = bench
        self.state = list(state)
        self.rtol, self.atol = rtol, atol
        self._h = 1e-3
        self._torques = (0.0, 0.0, 0.0)

    def derivatives(self, t, x):
        b = self.bench
        phi, theta, _, p, q, r = x
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        tphi, ttheta, tpsi = self._torques
        restoring = b.m_total * GRAVITY * b.d_cg
        tau_phi = tphi - b.c_roll * p - restoring * sf * ct
        tau_theta = ttheta - b.c_pitch * q - restoring * st
        tau_psi = tpsi - b.c_yaw * r
        dp = (b.Jy - b.Jz) / b.Jx * q * r + tau_phi / b.Jx
        dq = (b.Jz - b.Jx) / b.Jy * p * r + tau_theta / b.Jy
        dr = (b.Jx - b.Jy) / b.Jz * p * q + tau_psi / b.Jz
        limit = b.angle_limit
        if (phi >= limit and dp > 0.0 and p >= 0.0) or (phi <= -limit and dp < 0.0 and p <= 0.0):
            dp = 0.0
        if (theta >= limit and dq > 0.0 and q >= 0.0) or (theta <= -limit and dq < 0.0 and q <= 0.0):
            dq = 0.0
        return [p + sf * st / ct * q + cf * st / ct * r, cf * q - sf * r,
                sf / ct * q + cf / ct * r, dp, dq, dr]

    def _project(self, x):
        """Inelastic cross-joint stops: clamp the angle, stop the outward rate."""
        limit = self.bench.angle_limit
        y, changed = list(x), False
        for angle, rate in ((0, 3), (1, 4)):
            if abs(y[angle]) > limit or (abs(y[angle]) == limit and y[angle] * y[rate] > 0.0):
                y[angle] = math.copysign(limit, y[angle])
                if y[angle] * y[rate] > 0.0:
                    y[rate] = 0.0
                changed = True
        return y if changed else None

    def step(self, t, dt, duties, disturbance):
        b = self.bench
        _, tau_phi, tau_theta, tau_psi = forces_and_torques(duties, b.k1, b.k2, b.ell)
        self._torques = (tau_phi + disturbance[0], tau_theta + disturbance[1], tau_psi + disturbance[2])
        self.state, self._h = dopri5(self.derivatives, t, self.state, t + dt, self._h, self.rtol,
                                     self.atol, project=self._project)


def specific_force(phi, theta):
    """Specific force at the fixed pivot in body axes (z down)."""
    return (GRAVITY * math.sin(theta), -GRAVITY * math.sin(phi) * math.cos(theta),
            -GRAVITY * math.cos(phi) * math.cos(theta))
