"""Encoder quantization, literally as P3.59–3.61 write it.

    P = 2π/N_F                                         (P3.59)
    angle ≥ 0:  angle_meas = trunc(angle/P)·P          (P3.60)
    angle < 0:  angle_meas = trunc(angle/P)·P − P      (P3.61 form)

trunc rounds toward zero ("ParteInteira"). Taken literally, a negative exact
multiple of P reads one slot low (−P reads −2P): the thesis's rule, kept as written.
"""
import math


def slot_angle(slots):
    """P of P3.59 [rad]."""
    return 2.0 * math.pi / slots


def encoder_reading(angle, slots):
    """The angle an incremental encoder with `slots` slots reports (P3.60–3.61)."""
    p = slot_angle(slots)
    counts = math.trunc(angle / p)
    return counts * p if angle >= 0.0 else counts * p - p
