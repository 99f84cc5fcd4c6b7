"""PID gain parameters shared by the controller FMUs, and the gain formulas of the pan-tilt thesis.

Ziegler–Nichols ultimate-gain rules (Table P3.1): P: kp = 0.5·kc; PI: kp = 0.4·kc,
ki = 0.5·kc/Tc; PID: kp = 0.6·kc, ki = 1.2·kc/Tc, kd = 0.075·kc·Tc.
Fuzzy gains (P3.46–3.54): ê_M = ρ, ė_M = ρ/(4Δ1), ωd_inc_M = ρ/(8Δ1); M1 = 1/ê_M,
M2 = 1/ė_M, M3 = ωd_inc_M.
"""
from fmurig.models.controllers.pid import DiscretePID
from fmurig.fmu import NON_NEGATIVE

ZIEGLER_NICHOLS = {"P": (0.5, 0.0, 0.0), "PI": (0.4, 0.5, 0.0), "PID": (0.6, 1.2, 0.075)}


def ziegler_nichols(kc, tc, kind="PID"):
    """(kp, ki, kd) of Table P3.1 from the ultimate gain kc and period tc."""
    a, b, c = ZIEGLER_NICHOLS[kind]
    return a * kc, (b * kc / tc if b else 0.0), c * kc * tc


def fuzzy_gains(rho, outer_step):
    """(M1, M2, M3) of P3.46–3.54 for a field-of-view half-angle ρ and outer step Δ1."""
    return 1.0 / rho, 4.0 * outer_step / rho, rho / (8.0 * outer_step)


ANGLE_ERROR_UNITS = ("V/rad", "V/(rad.s)", "V.s/rad")
RATE_ERROR_UNITS = ("V.s/rad", "V/rad", "V.s2/rad")


def declare_pid(slave, suffix, what, units, kp=0.0, ki=0.0, kd=0.0):
    """Parameters kp<suffix>, ki<suffix>, kd<suffix> of one PID channel with the units
    of (kp, ki, kd) for its error (ANGLE_ERROR_UNITS or RATE_ERROR_UNITS)."""
    for name, value, unit, text in zip(("kp", "ki", "kd"), (kp, ki, kd), units,
                                       ("proportional", "integral", "derivative")):
        slave.parameter(f"{name}{suffix}", value, unit, f"{what}: {text} gain", domain=NON_NEGATIVE)


def pid_from(slave, suffix):
    return DiscretePID(getattr(slave, f"kp{suffix}"), getattr(slave, f"ki{suffix}"),
                       getattr(slave, f"kd{suffix}"), slave.U_L)
