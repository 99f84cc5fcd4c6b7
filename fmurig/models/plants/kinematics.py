"""Rotations and base kinematics shared by the plants (pure Python, 3×3 as tuples).

Coordinate transforms follow the thesis's convention (Q2 §2.3.1): `rot_x(φ)` maps
coordinates in a frame to those in the frame turned by φ about x, e.g.
`0T^G = Rx(φ0)·Ry(θ0)·Rz(ψ0)`. (The thesis's printed Rz in Q2 §2.3.1 swaps a column;
the standard matrix of P3.22 is used.)
"""
import math


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, s), (0.0, -s, c))


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return ((c, 0.0, -s), (0.0, 1.0, 0.0), (s, 0.0, c))


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))


def matmul(a, b):
    """a·b of 3×3 matrices, written out (this runs inside the plants' derivatives)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return ((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
             a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
             a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
             a20 * b02 + a21 * b12 + a22 * b22))


def apply(m, v):
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def apply_transposed(m, v):
    return (m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2])


def euler_transform(roll, pitch, yaw):
    """Body-from-inertial transform `Rx(roll)·Ry(pitch)·Rz(yaw)` (Q2 §2.3.1)."""
    return matmul(rot_x(roll), matmul(rot_y(pitch), rot_z(yaw)))


def body_rates(roll, pitch, roll_dot, pitch_dot, yaw_dot):
    """Body angular velocity from Euler rates (Q2.10):

        ω = [[1, 0, −sθ], [0, cφ, sφ·cθ], [0, −sφ, cφ·cθ]]·[φ̇, θ̇, ψ̇]
    """
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    return (roll_dot - st * yaw_dot,
            cf * pitch_dot + sf * ct * yaw_dot,
            -sf * pitch_dot + cf * ct * yaw_dot)


def body_rates_derivative(roll, pitch, roll_dot, pitch_dot, yaw_dot,
                          roll_ddot, pitch_ddot, yaw_ddot):
    """Exact time derivative of `body_rates` (Q2.10 differentiated)."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    return (roll_ddot - ct * pitch_dot * yaw_dot - st * yaw_ddot,
            -sf * roll_dot * pitch_dot + cf * pitch_ddot
            + cf * roll_dot * ct * yaw_dot - sf * st * pitch_dot * yaw_dot + sf * ct * yaw_ddot,
            -cf * roll_dot * pitch_dot - sf * pitch_ddot
            - sf * roll_dot * ct * yaw_dot - cf * st * pitch_dot * yaw_dot + cf * ct * yaw_ddot)
