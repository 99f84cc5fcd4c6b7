"""Error-controlled Dormand–Prince 5(4) integration in pure Python.

Small state vectors (a handful of floats) make numpy's per-call overhead dominate,
so the stages are plain list arithmetic. The embedded 4th-order solution gives a
local error estimate; the step is accepted when the scaled RMS error is ≤ 1
(Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4–II.5). The explicit method is
stable for a stiff but moderate mode (e.g. an armature with L/R ≈ 0.5 ms) because
the error controller keeps h·λ inside the stability region; it never needs to
know the time constant.
"""
import math

_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
# 5th-order weights minus embedded 4th-order weights.
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


class IntegrationFailure(ArithmeticError):
    """The state became non-finite, or the error controller needed a step below the floor."""


def dopri5(f, t, y, t_end, h, rtol, atol, project=None, h_min=1e-12):
    """Integrate y' = f(t, y) from t to t_end.

    `h` is the first trial step (the previous call's suggestion). `project`, if
    given, maps each accepted state to an admissible one (e.g. a mechanical stop).
    Returns (y(t_end), suggested next step).
    """
    n = len(y)
    y = list(y)
    k1 = f(t, y)
    while t_end - t > 1e-15 * max(1.0, abs(t_end)):
        h = min(h, t_end - t)
        last = (t_end - t) - h <= 1e-15 * max(1.0, abs(t_end))
        k = [k1]
        for stage in range(1, 7):
            a = _A[stage]
            yi = [y[i] + h * sum(a[j] * k[j][i] for j in range(stage)) for i in range(n)]
            k.append(f(t + _C[stage] * h, yi))
        y_new = yi
        err = 0.0
        for i in range(n):
            e = h * sum(_E[j] * k[j][i] for j in range(7))
            scale = atol + rtol * max(abs(y[i]), abs(y_new[i]))
            err += (e / scale) ** 2
        err = math.sqrt(err / n)
        if not math.isfinite(err):
            raise IntegrationFailure("the state became non-finite")
        if err <= 1.0 or h <= h_min:
            if err > 1.0:
                raise IntegrationFailure(f"step size fell below {h_min:g} s")
            t = t_end if last else t + h
            if project is not None:
                projected = project(y_new)
                if projected is not None:
                    y_new = projected
                    k[6] = f(t, y_new)
            y = y_new
            k1 = k[6]
            factor = 5.0 if err == 0.0 else min(5.0, 0.9 * err ** -0.2)
        else:
            factor = max(0.2, 0.9 * err ** -0.2)
        h = max(h * factor, h_min)
    return y, h
