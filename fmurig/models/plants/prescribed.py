"""Prescribed scalar signals (docs/signals_and_sensors.md).

    q(t) = offset + rate·t + amp·sin(2π·freq·t + phase) + step_amp·H(t − step_time)

with analytic first and second derivatives; the step contributes to q only (its
derivative is an impulse that a prescribed motion cannot carry).
"""
import math
from dataclasses import dataclass

FIELDS = ("offset", "rate", "amp", "freq", "phase", "step_amp", "step_time")


@dataclass(frozen=True)
class Prescribed:
    """One prescribed signal; `evaluate(t)` returns (q, q̇, q̈)."""

    offset: float = 0.0
    rate: float = 0.0
    amp: float = 0.0
    freq: float = 0.0
    phase: float = 0.0
    step_amp: float = 0.0
    step_time: float = 0.0

    def __post_init__(self):
        # ω and the derivatives' factors amp·ω and −amp·ω², formed once in the order
        # evaluate's products take them (the same values)
        w = 2.0 * math.pi * self.freq
        object.__setattr__(self, "_factors", (w, self.amp * w, -self.amp * w * w))

    def evaluate(self, t):
        w, amp_w, amp_w2 = self._factors
        arg = w * t + self.phase
        s = math.sin(arg)
        q = self.offset + self.rate * t + self.amp * s
        if self.step_amp and t >= self.step_time:
            q += self.step_amp
        return q, self.rate + amp_w * math.cos(arg), amp_w2 * s

    @property
    def is_constant(self):
        return self.rate == 0.0 and (self.amp == 0.0 or self.freq == 0.0) and self.step_amp == 0.0


def parameter_unit(field, unit):
    """Unit of a prescribed-signal parameter for a signal measured in `unit`."""
    if field == "freq":
        return "Hz"
    if field == "phase":
        return "rad"
    if field == "step_time":
        return "s"
    if field == "rate":
        return "1/s" if unit == "1" else f"{unit}/s"
    return unit


def declare(slave, prefix, unit, what, tunable=False, **defaults):
    """Declare the seven parameters of a prescribed signal `what` on an FMU (`tunable`:
    a host may change them between steps, on an FMU whose signals are all its model)."""
    head = f"{prefix}_" if prefix else ""
    texts = {"offset": "offset", "rate": "constant rate", "amp": "sine amplitude",
             "freq": "sine frequency", "phase": "sine phase", "step_amp": "step amplitude",
             "step_time": "step time"}
    for field in FIELDS:
        slave.parameter(head + field, float(defaults.get(field, 0.0)),
                        parameter_unit(field, unit), f"{what}: {texts[field]}", tunable=tunable)


def from_attributes(owner, prefix):
    """The `Prescribed` whose parameters are attributes `<prefix>_<field>` of owner."""
    head = f"{prefix}_" if prefix else ""
    return Prescribed(**{f: float(getattr(owner, head + f)) for f in FIELDS})
