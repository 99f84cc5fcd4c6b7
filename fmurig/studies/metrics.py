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


# -- metrics of a run, by name (sweeps) ------------------------------------------------
def _series(result, target):
    component, dot, variable = target.partition(".")
    table = result[component]
    if variable not in table:
        raise KeyError(f"{target} was not recorded")
    return table["time"], table[variable]


def _step_of(time, reference):
    """(step time, initial, final) of a recorded reference: its last change, or t0."""
    changes = np.nonzero(np.diff(reference) != 0.0)[0]
    if len(changes) == 0:
        return float(time[0]), None, float(reference[-1])
    k = changes[-1] + 1
    return float(time[k]), float(reference[k - 1]), float(reference[-1])


def _step(result, response, reference):
    t, y = _series(result, response)
    tr, r = _series(result, reference)
    step_time, initial, final = _step_of(tr, r)
    if initial is None:
        initial = float(y[0])
    if final == initial:
        values = {"settling_time_s": float("nan"), "overshoot_pct": float("nan"),
                  "steady_state_error": float(final - y[-1])}
    else:
        values = step_metrics(t, y, final, initial=initial, step_time=step_time)
    values["rms_error"] = rms(y - np.interp(t, tr, r))
    return {f"{response}:{name}": value for name, value in values.items()}


def _pantilt(result):
    from fmurig.studies.compare import metrics

    return metrics(result)


REDUCTIONS = {"rms": rms, "max": lambda v: float(np.max(np.abs(v))), "final": lambda v: float(v[-1]),
              "mean": lambda v: float(np.mean(v))}


_STEP_LABELS = {"settling_time_s": "settling time [s]", "overshoot_pct": "overshoot [%]",
                "steady_state_error": "steady-state error", "rms_error": "RMS error"}
_REDUCTION_LABELS = {"rms": "RMS of {}", "max": "max |{}|", "final": "final {}", "mean": "mean of {}"}
_PANTILT_LABELS = {"rms_error_rad": "RMS pointing error [rad]", "max_error_rad": "max pointing error [rad]",
                   "in_view_fraction": "fraction of time in view", "peak_voltage_V": "peak voltage [V]",
                   "energy_J": "electrical energy [J]"}


def label(column, units=None):
    """A sweep table's column as a plot label: what it measures, with its unit where the
    metric fixes one (`Plant.phi:settling_time_s` → `Plant.phi settling time [s]`,
    `Camera@step` → `Camera communication step [s]`) or `units` ({column: unit}, the
    sweep's record of the FMUs' declared units) gives it."""
    if column in _PANTILT_LABELS:
        return _PANTILT_LABELS[column]
    if column.endswith("@step"):
        return f"{column[:-len('@step')]} communication step [s]"
    variable, _, metric = column.rpartition(":")
    if variable and metric in _STEP_LABELS:
        text = f"{variable} {_STEP_LABELS[metric]}"
    elif variable and metric in _REDUCTION_LABELS:
        text = _REDUCTION_LABELS[metric].format(variable)
    else:
        text = column
    unit = (units or {}).get(column)
    return f"{text} [{unit}]" if unit and "[" not in text else text


class MetricSpec:
    """One metric request of a sweep: 'pantilt' (the comparison metrics of `fmurig compare`),
    'step:COMP.VAR:REFCOMP.VAR' (settling, overshoot, steady-state and RMS error of a
    response against its reference) or 'rms|max|final|mean:COMP.VAR'."""

    def __init__(self, text):
        self.text = text
        kind, _, rest = text.partition(":")
        self.kind, self.args = kind, tuple(a for a in rest.split(":") if a)
        wanted = {"pantilt": 0, "step": 2, **{name: 1 for name in REDUCTIONS}}
        if kind not in wanted or len(self.args) != wanted[kind] or not all("." in a for a in self.args):
            raise ValueError(f"metric '{text}': use pantilt, step:COMP.VAR:REFCOMP.VAR or "
                             f"{'|'.join(REDUCTIONS)}:COMP.VAR")

    @property
    def records(self):
        """Variables the run must record (the plan checks that they exist)."""
        return ("PanTilt.u1", "PanTilt.u2") if self.kind == "pantilt" else self.args

    @property
    def columns(self):
        if self.kind == "pantilt":
            from fmurig.studies.compare import COLUMNS

            return COLUMNS
        if self.kind == "step":
            return tuple(f"{self.args[0]}:{name}" for name in
                         ("settling_time_s", "overshoot_pct", "steady_state_error", "rms_error"))
        return (f"{self.args[0]}:{self.kind}",)

    def evaluate(self, result):
        if self.kind == "pantilt":
            return _pantilt(result)
        if self.kind == "step":
            return _step(result, *self.args)
        _, values = _series(result, self.args[0])
        return {self.columns[0]: REDUCTIONS[self.kind](values)}
