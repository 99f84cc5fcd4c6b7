"""Gain design of the quadrotor thesis (docs/attitude_control.md).

    kp = J·ωn², kd = 2ζωn·J                       (Q4.14–4.15)
    J = 1/b̂ for an identified gain b̂             (Q6.9–6.10)
    ki = 3.84·J                                   (Q6.11)
    p11 = ωn/(2ζ), p22 = 1/(2ζωn)                 (Q5.9–5.10)
    kp = J·p11/p22, kd = J/p22                    (Q6.14–6.15, the PID equivalent)
    settling time 4/(ζωn) at 2 %, 3/(ζωn) at 5 %  (Q4.18–4.19)
"""


def inertia(J=None, b_hat=None):
    if (J is None) == (b_hat is None):
        raise ValueError("give exactly one of J and b_hat")
    return J if J is not None else 1.0 / b_hat


def pid_gains(wn, zeta, J):
    return {"kp": J * wn * wn, "kd": 2.0 * zeta * wn * J, "ki": 3.84 * J}


def lyapunov_gains(wn, zeta, J):
    p11, p22 = wn / (2.0 * zeta), 1.0 / (2.0 * zeta * wn)
    return {"p11": p11, "p22": p22, "ki": 3.84 * J, "kp_equivalent": J * p11 / p22,
            "kd_equivalent": J / p22}


def settling_times(wn, zeta):
    return {"2%": 4.0 / (zeta * wn), "5%": 3.0 / (zeta * wn)}
