"""Rotations and base kinematics shared by the plants (pure Python, 3×3 as tuples).

Coordinate transforms follow the seed's convention (Q2 §2.3.1): `rot_x(φ)` maps
coordinates in a frame to those in the frame turned by φ about x, e.g.
`0T^G = Rx(φ0)·Ry(θ0)·Rz(ψ0)`. (The seed's printed Rz in Q2 §2.3.1 swaps a column;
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
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3))
                 for i in range(3))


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
