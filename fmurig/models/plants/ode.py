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
from operator import mul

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


def _product(a, b):
    """a·b of two square matrices given as lists of rows (each entry summed left to
    right, as a generator of the products would be, at a third of its cost)."""
    columns = list(zip(*b))
    return [[sum(map(mul, row, column)) for column in columns] for row in a]


def _identity(n):
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def phi_functions(matrix, h):
    """(e^{hA}, φ1(hA), φ2(hA), φ3(hA)) of a small square matrix A (lists of rows), with
    φ1(z) = (e^z − 1)/z, φ2(z) = (e^z − 1 − z)/z², φ3(z) = (e^z − 1 − z − z²/2)/z³
    (defined for singular A too): the exponential of the block matrix
    [[hA, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] holds them in its first block
    row (Sidje 1998, Thm. 1), computed by scaling and squaring a Taylor series.
    """
    n = len(matrix)
    size = 4 * n
    block = [[0.0] * size for _ in range(size)]
    for i in range(n):
        for j in range(n):
            block[i][j] = h * matrix[i][j]
        for k in range(3):
            block[k * n + i][(k + 1) * n + i] = 1.0
    norm = max(sum(abs(x) for x in row) for row in block)
    squarings = max(0, math.ceil(math.log2(max(norm, 1e-300) / 0.25)))
    scale = 2.0 ** -squarings
    scaled = [[x * scale for x in row] for row in block]
    result, term = _identity(size), _identity(size)
    for k in range(1, 20):
        term = [[x / k for x in row] for row in _product(term, scaled)]
        result = [[r + t for r, t in zip(rr, tr)] for rr, tr in zip(result, term)]
    for _ in range(squarings):
        result = _product(result, result)
    return tuple([row[k * n:(k + 1) * n] for row in result[:n]] for k in range(4))


def _blocks(matrix):
    """The index sets of the diagonal blocks of `matrix` (states coupled by its nonzero
    entries, in either direction), each sorted."""
    n = len(matrix)
    owner = list(range(n))

    def root(i):
        while owner[i] != i:
            i = owner[i]
        return i

    for i in range(n):
        for j in range(n):
            if matrix[i][j] != 0.0:
                owner[root(i)] = root(j)
    groups = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values())


def _terms(row, operand):
    """The row's products with the operand's entries, as one expression summed left to
    right; `operand` names a list, or gives the expression of entry c (`operand(c)`)."""
    entry = operand if callable(operand) else (lambda c: f"{operand}[{c}]")
    return " + ".join(f"{x!r} * {entry(c)}" for c, x in row) or "0.0"


def _twice_less(c):
    """Entry c of 2·Nb − Ny, as the ETDRK4's third stage forms it."""
    return f"(2.0 * nb[{c}] - ny[{c}])"


def _function(arguments, entries):
    """A function of `arguments` returning the list of the `entries` expressions.

    The products are written out as one Python expression per row (coefficients by their
    exact repr): for a handful of states this is several times faster than looping over
    the nonzeros, and faster than numpy; fusing a product with what is done to it next
    (a sum, a difference) saves a list and a loop, with the same arithmetic."""
    namespace = {}
    exec(f"def apply({arguments}):\n    return [{', '.join(entries)}]\n", namespace)
    return namespace["apply"]


def _block_rows(n, blocks, matrices, width=1):
    """The rows, as ((column, coefficient), ...) of the nonzeros, of the map of `width`
    stacked n-vectors to an n-vector whose block `blocks[b]` is `matrices[b]` applied to
    that block's states of each stacked vector."""
    rows = [()] * n
    for indices, matrix in zip(blocks, matrices):
        columns = [k * n + j for k in range(width) for j in indices]
        for i, row in zip(indices, matrix):
            rows[i] = tuple((c, x) for c, x in zip(columns, row) if x != 0.0)
    return rows


class ExponentialRK4:
    """Cox & Matthews' ETDRK4 (J. Comput. Phys. 176, 2002) for y' = A·y + N(t, y), with
    N = f − A·y: the linear part (stiff electrical modes, say) is integrated exactly and
    only the non-stiff remainder by the fourth-order stages. In φ-function form, with
    E = e^{hA}, E2 = e^{hA/2} and P = (h/2)·φ1(hA/2):

        a = E2·y + P·N(t, y)            b = E2·y + P·N(t + h/2, a)
        c = E2·a + P·(2N(t + h/2, b) − N(t, y))
        y⁺ = E·y + h·[(φ1 − 3φ2 + 4φ3)·Ny + 2(φ2 − 2φ3)·(Na + Nb) + (4φ3 − φ2)·Nc]

    A is split into its diagonal blocks (for the pan-tilt, one armature and joint per
    axis), whose φ-functions are computed apart; every product is with plain lists, which
    for a handful of states is faster than numpy. Steps of at most `max_step` cover each
    call's interval.
    """

    # the compiled products are derived from A and from the steps met so far (`_steps`,
    # each cache key's first step): an FMU state leaves them out and restore makes them
    # again (fmurig/fmu/state.py)
    transient_state = ("_linear", "_coefficients", "_last_step", "_last_coefficients")

    def __init__(self, f, linear, max_step):
        if max_step <= 0.0:
            raise ValueError("max_step must be positive")
        self.f, self.max_step = f, max_step
        self.A = [[float(x) for x in row] for row in linear]
        self._n = len(self.A)
        self._block_indices = _blocks(self.A)
        self._steps = {}
        self.restore_transient()

    def restore_transient(self):
        linear = _block_rows(self._n, self._block_indices,
                             [[[self.A[i][j] for j in b] for i in b] for b in self._block_indices])
        # N = f − A·y from the derivative d and the state v
        self._linear = _function("d, v", [f"d[{i}] - ({_terms(row, 'v')})" for i, row in enumerate(linear)])
        self._coefficients = {key: self._products(h) for key, h in self._steps.items()}
        self._last_step = self._last_coefficients = None

    def _for(self, h):
        if h == self._last_step:   # most calls step as the one before
            return self._last_coefficients
        key = round(h, 15)
        if key not in self._coefficients:
            self._steps[key] = h
            self._coefficients[key] = self._products(h)
        self._last_step, self._last_coefficients = h, self._coefficients[key]
        return self._last_coefficients

    def _products(self, h):
        halves, propagators, updates = [], [], []
        for b in self._block_indices:
            sub = [[self.A[i][j] for j in b] for i in b]
            e, p1, p2, p3 = phi_functions(sub, h)
            e2, q1, _, _ = phi_functions(sub, h / 2.0)
            halves.append(e2)
            propagators.append([[(h / 2.0) * x for x in row] for row in q1])
            # the update as one product with the stacked (y, Ny, Na + Nb, Nc)
            updates.append([
                list(re) + [h * (x1 - 3 * x2 + 4 * x3) for x1, x2, x3 in zip(r1, r2, r3)]
                + [2.0 * h * (x2 - 2 * x3) for x2, x3 in zip(r2, r3)]
                + [h * (4 * x3 - x2) for x2, x3 in zip(r2, r3)]
                for re, r1, r2, r3 in zip(e, p1, p2, p3)])
        n, blocks = self._n, self._block_indices
        half, propagator = _block_rows(n, blocks, halves), _block_rows(n, blocks, propagators)
        # the update's operands y, Ny, Na + Nb, Nc; the sums and P·(2Nb − Ny) formed where used
        stacked = ("y[{}]", "ny[{}]", "(na[{0}] + nb[{0}])", "nc[{}]")
        return (_function("v", [_terms(row, "v") for row in half]),                                # E2·y
                _function("e, v", [f"e[{i}] + ({_terms(row, 'v')})" for i, row in enumerate(propagator)]),
                _function("a, nb, ny", [f"({_terms(h_row, 'a')}) + ({_terms(p_row, _twice_less)})"  # E2·a + P·w
                                        for h_row, p_row in zip(half, propagator)]),
                _function("y, ny, na, nb, nc", [_terms(row, lambda c: stacked[c // n].format(c % n))
                                                for row in _block_rows(n, blocks, updates, width=4)]))

    def _remainder(self, t, y):
        derivative = self.f(t, y)
        if not all(map(math.isfinite, derivative)):
            raise IntegrationFailure("the state became non-finite")
        return self._linear(derivative, y)

    def integrate(self, t, y, t_end, project=None):
        """y(t_end) from y(t), as a list."""
        y = [float(x) for x in y]
        count = max(1, math.ceil((t_end - t) / self.max_step - 1e-9))
        h = (t_end - t) / count
        e2, shifted, third, update = self._for(h)
        for step in range(count):
            t0 = t + step * h
            n_y = self._remainder(t0, y)
            e2y = e2(y)
            a = shifted(e2y, n_y)                       # E2·y + P·Ny
            n_a = self._remainder(t0 + h / 2, a)
            b = shifted(e2y, n_a)
            n_b = self._remainder(t0 + h / 2, b)
            c = third(a, n_b, n_y)                      # E2·a + P·(2Nb − Ny)
            n_c = self._remainder(t0 + h, c)
            y = update(y, n_y, n_a, n_b, n_c)
            if not all(map(math.isfinite, y)):
                raise IntegrationFailure("the state became non-finite")
            if project is not None:
                projected = project(y)
                if projected is not None:
                    y = list(projected)
        return y
