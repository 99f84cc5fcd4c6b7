"""Scalar metrics of recorded responses, shared by `reproduce` and sweeps.

Step metrics follow the usual definitions (Ogata; python-control's `step_info`): for a
step of the reference from `initial` to `reference` at `step_time`,

- overshoot [%] = 100·(peak − reference)/|reference − initial| (0 when never exceeded),
  the peak taken in the step's direction;
- settling time = time after the step of the last sample outside reference ± threshold·
  |reference − initial| (2 % by default, Q4.18); NaN when the last sample is outside;
- steady-state error = reference − mean of the last `tail` fraction of the samples.
"""
import math

import numpy as np


def step_metrics(time, response, reference, initial=0.0, step_time=0.0, threshold=0.02,
                 tail=0.05):
    time, response = np.asarray(time, float), np.asarray(response, float)
    after = time >= step_time - 1e-12
    t, y = time[after] - step_time, response[after]
    size = reference - initial
    if size == 0.0:
        raise ValueError("the reference does not step")
    direction = math.copysign(1.0, size)
    peak = y.max() if direction > 0 else y.min()
    overshoot = max(0.0, 100.0 * direction * (peak - reference) / abs(size))
    outside = np.nonzero(np.abs(y - reference) > threshold * abs(size))[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(y) - 1:
        settling = float("nan")
    else:
        settling = float(t[outside[-1] + 1])
    count = max(1, int(round(tail * len(y))))
    return {"settling_time_s": settling, "overshoot_pct": float(overshoot),
            "steady_state_error": float(reference - y[-count:].mean())}


def rms(values):
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values ** 2)))


def recovery_time(time, error, band, start_time=0.0):
    """Time after `start_time` from which |error| stays within `band` (NaN if never)."""
    time, error = np.asarray(time, float), np.asarray(error, float)
    after = time >= start_time - 1e-12
    t, e = time[after], error[after]
    outside = np.nonzero(np.abs(e) > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(e) - 1:
        return float("nan")
    return float(t[outside[-1] + 1] - start_time)
