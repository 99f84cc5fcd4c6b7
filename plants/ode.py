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


def phi_functions(matrix, h):
    """(e^{hA}, φ1(hA), φ2(hA), φ3(hA)) of a small square matrix A, with
    φ1(z) = (e^z − 1)/z, φ2(z) = (e^z − 1 − z)/z², φ3(z) = (e^z − 1 − z − z²/2)/z³
    (defined for singular A too): the exponential of the block matrix
    [[hA, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] holds them in its first block
    row (Sidje 1998, Thm. 1), computed by scaling and squaring a Taylor series.
    """
    import numpy as np

    a = np.asarray(matrix, float)
    n = a.shape[0]
    block = np.zeros((4 * n, 4 * n))
    block[:n, :n] = h * a
    for k in range(3):
        block[k * n:(k + 1) * n, (k + 1) * n:(k + 2) * n] = np.eye(n)
    squarings = max(0, int(np.ceil(np.log2(max(np.abs(block).sum(axis=1).max(), 1e-300) / 0.25))))
    scaled = block / 2.0 ** squarings
    result, term = np.eye(4 * n), np.eye(4 * n)
    for k in range(1, 20):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return tuple(result[:n, k * n:(k + 1) * n] for k in range(4))


class ExponentialRK4:
    """Cox & Matthews' ETDRK4 (J. Comput. Phys. 176, 2002) for y' = A·y + N(t, y), with
    N = f − A·y: the linear part (stiff electrical modes, say) is integrated exactly and
    only the non-stiff remainder by the fourth-order stages. In φ-function form, with
    E = e^{hA}, E2 = e^{hA/2} and P = (h/2)·φ1(hA/2):

        a = E2·y + P·N(t, y)            b = E2·y + P·N(t + h/2, a)
        c = E2·a + P·(2N(t + h/2, b) − N(t, y))
        y⁺ = E·y + h·[(φ1 − 3φ2 + 4φ3)·Ny + 2(φ2 − 2φ3)·(Na + Nb) + (4φ3 − φ2)·Nc]

    Steps of at most `max_step` cover each call's interval.
    """

    def __init__(self, f, linear, max_step):
        import numpy as np

        if max_step <= 0.0:
            raise ValueError("max_step must be positive")
        self.f, self.A, self.max_step = f, np.asarray(linear, float), max_step
        self._coefficients = {}

    def _for(self, h):
        key = round(h, 15)
        if key not in self._coefficients:
            e, p1, p2, p3 = phi_functions(self.A, h)
            e2, q1, _, _ = phi_functions(self.A, h / 2.0)
            import numpy as np

            # the update as one product with the stacked (y, Ny, Na + Nb, Nc)
            update = np.hstack([e, h * (p1 - 3 * p2 + 4 * p3), 2.0 * h * (p2 - 2 * p3), h * (4 * p3 - p2)])
            self._coefficients[key] = (e2, (h / 2.0) * q1, update)
        return self._coefficients[key]

    def _remainder(self, t, y):
        import numpy as np

        derivative = self.f(t, y.tolist())
        if not all(map(math.isfinite, derivative)):
            raise IntegrationFailure("the state became non-finite")
        return np.array(derivative) - self.A @ y

    def integrate(self, t, y, t_end, project=None):
        """y(t_end) from y(t), as a list."""
        import numpy as np

        y = np.array(y, float)
        count = max(1, int(np.ceil((t_end - t) / self.max_step - 1e-9)))
        h = (t_end - t) / count
        e2, p, update = self._for(h)
        for step in range(count):
            t0 = t + step * h
            n_y = self._remainder(t0, y)
            e2y = e2 @ y
            a = e2y + p @ n_y
            n_a = self._remainder(t0 + h / 2, a)
            b = e2y + p @ n_a
            n_b = self._remainder(t0 + h / 2, b)
            c = e2 @ a + p @ (2.0 * n_b - n_y)
            n_c = self._remainder(t0 + h, c)
            y = update @ np.concatenate((y, n_y, n_a + n_b, n_c))
            if not all(map(math.isfinite, y.tolist())):
                raise IntegrationFailure("the state became non-finite")
            if project is not None:
                projected = project(y.tolist())
                if projected is not None:
                    y = np.array(projected, float)
        return y.tolist()
