"""The Mamdani controller of docs/fuzzy_pursuit.md (P3 §3.4.3), evaluated exactly.

Inputs on the normalized universe [−1, 1]: the angular error x = M1·ê, its rate
xd = M2·ê̇ and the saturation level NiS (P3.42–3.43). Seven triangular sets NG…PG per
input and for the output (the outer ones saturate beyond ±1; the thesis's figure of the
shapes is missing, so the peaks are the project's choice, finer near zero for ê):

    ê:      (−1, −0.5, −0.2, 0, 0.2, 0.5, 1)
    ê̇, out: (−1, −2/3, −1/3, 0, 1/3, 2/3, 1)

NiS has sets N (1 below −0.95, 0 above −0.85), Z (1 on [−0.85, 0.85], 0 beyond ±0.95)
and P (mirror of N). Rules (Tables P3.2/P3.3), indices −3…3 for NG…PG:
out = clamp(r + c, −3, 3) for NiS = Z, max(0, ·) for NiS = N and min(0, ·) for NiS = P —
no increment pushing further into saturation.

Inference is max–min: a rule fires with the minimum of its memberships, clips its
output set at that level, the clipped sets are joined by max, and the centroid of the
result is the output. The aggregated membership is piecewise linear, so its centroid is
integrated exactly between breakpoints — no sampled universe.
"""
from itertools import product

LABELS = ("NG", "NM", "NP", "Z", "PP", "PM", "PG")
ERROR_PEAKS = (-1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0)
RATE_PEAKS = (-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0)
OUTPUT_PEAKS = RATE_PEAKS
SATURATION_EDGES = (0.85, 0.95)


def clamp_index(value):
    return max(-3, min(3, value))


def rule_output(row, column, saturation):
    """Output index of Tables P3.2/P3.3 for error row, rate column (−3…3) and NiS."""
    out = clamp_index(row + column)
    if saturation == "N":
        return max(0, out)
    if saturation == "P":
        return min(0, out)
    return out


def triangle(x, peaks, index):
    """Membership of x in set `index` of a 7-set partition with the given peaks."""
    peak = peaks[index]
    if x <= peak:
        if index == 0:
            return 1.0
        left = peaks[index - 1]
        return 0.0 if x <= left else (x - left) / (peak - left)
    if index == len(peaks) - 1:
        return 1.0
    right = peaks[index + 1]
    return 0.0 if x >= right else (right - x) / (right - peak)


def saturation_memberships(level, edges=SATURATION_EDGES):
    """(μ_N, μ_Z, μ_P) of the saturation level NiS."""
    inner, outer = edges

    def ramp(x):  # 0 at |x| <= inner, 1 at |x| >= outer
        return min(1.0, max(0.0, (abs(x) - inner) / (outer - inner)))

    high = ramp(level)
    return (high if level < 0 else 0.0, 1.0 - high, high if level > 0 else 0.0)


def firing_levels(x, xd, level, error_peaks=ERROR_PEAKS, rate_peaks=RATE_PEAKS):
    """Clip level of each output set: max over rules of the min of their memberships."""
    mu_e = [triangle(x, error_peaks, i) for i in range(7)]
    mu_r = [triangle(xd, rate_peaks, i) for i in range(7)]
    mu_s = dict(zip("NZP", saturation_memberships(level)))
    levels = [0.0] * 7
    for (i, e), (j, r) in product(enumerate(mu_e), enumerate(mu_r)):
        strength = min(e, r)
        if strength == 0.0:
            continue
        for saturation, s in mu_s.items():
            w = min(strength, s)
            k = rule_output(i - 3, j - 3, saturation) + 3
            if w > levels[k]:
                levels[k] = w
    return levels


def _aggregate(y, levels, peaks):
    return max(min(w, triangle(y, peaks, k)) for k, w in enumerate(levels) if w > 0.0)


def centroid(levels, peaks=OUTPUT_PEAKS):
    """Exact centroid on [−1, 1] of max_k min(levels[k], set_k(y)); 0 if nothing fires."""
    if not any(levels):
        return 0.0
    lo, hi = peaks[0], peaks[-1]
    points = set(peaks)
    for w in levels:
        if w <= 0.0:
            continue
        for j in range(7):  # where set j's edges cross the clip level w
            if j > 0:
                points.add(peaks[j - 1] + w * (peaks[j] - peaks[j - 1]))
            if j < 6:
                points.add(peaks[j + 1] - w * (peaks[j + 1] - peaks[j]))
    points.update(_edge_crossings(peaks))
    xs = sorted(p for p in points if lo <= p <= hi)
    area = moment = 0.0
    previous_x, previous_mu = xs[0], _aggregate(xs[0], levels, peaks)
    for x in xs[1:]:
        mu = _aggregate(x, levels, peaks)
        width = x - previous_x
        area += width * (previous_mu + mu) / 2.0
        moment += width / 6.0 * (previous_x * (2 * previous_mu + mu) + x * (previous_mu + 2 * mu))
        previous_x, previous_mu = x, mu
    return moment / area if area > 0.0 else 0.0


def _edge_crossings(peaks):
    """Where the falling edge of set j meets the rising edge of set j+1."""
    crossings = []
    for j in range(6):
        left, right = peaks[j], peaks[j + 1]
        crossings.append((left + right) / 2.0)  # both edges span [left, right]
    return crossings


def flc(x, xd, level):
    """The controller's normalized output in [−1, 1] for inputs x = M1·ê, xd = M2·ê̇, NiS."""
    return centroid(firing_levels(x, xd, level))


class PursuitAxis:
    """One axis of the pursuit: wd ← wd + sign·M3·FLC(M1·ê, M2·ê̇, NiS) each outer step
    (P3.39–3.45), the error rate by the backward difference of the errors."""

    def __init__(self, m1, m2, m3, sign):
        self.m1, self.m2, self.m3, self.sign = m1, m2, m3, sign
        self.reset()

    def reset(self):
        self.rate = 0.0
        self._previous = None

    def update(self, error, saturation, dt):
        error_rate = 0.0 if self._previous is None else (error - self._previous) / dt  # P3.44–3.45
        self._previous = error
        self.rate += self.sign * self.m3 * flc(self.m1 * error, self.m2 * error_rate, saturation)
        return self.rate
