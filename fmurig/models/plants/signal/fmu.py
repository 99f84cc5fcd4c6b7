"""`Signal` FMUs: y = offset + rate·t + amp·sin(2π·freq·t + phase) + step_amp·H(t − step_time) + u.

One class per unit, so that a connection joins equal units in any tool: `Signal` is
dimensionless, `AngleSignal` in rad (attitude references), `VoltageSignal` in V (armature
voltages), `TorqueSignal` in N·m (disturbance torques)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import Slave
from fmurig.models.plants import prescribed


class Signal(Slave):
    """A prescribed scalar signal and its analytic derivative, in the unit `unit` of the
    quantity it drives, plus the input `u` (0 unless a host drives it: a reference or a
    disturbance from outside). Like every input without feedthrough, `u` counts from the
    next communication point: `y` at the end of a step adds the `u` present at its start;
    in initialization mode, the `u` being set."""

    unit = "1"
    description = "Prescribed scalar signal: offset, ramp, sine and step"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        unit = type(self).unit
        prescribed.declare(self, "", unit, "signal", tunable=True, amp=1.0, freq=0.2)
        self.time = 0.0
        self.input("u", 0.0, unit, "added to the signal from the next communication point (driven from outside)")
        self._held = 0.0
        self.output("y", unit, "signal value at the communication point",
                    getter=lambda: self._signal.evaluate(self.time)[0] + (self._held if self._initialized else self.u),
                    initial_depends_on=("u",))
        self.output("y_dot", prescribed.parameter_unit("rate", unit),
                    "time derivative of the signal (the step excluded)",
                    getter=lambda: self._signal.evaluate(self.time)[1])

    def build(self):
        self._signal = prescribed.from_attributes(self, "")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time

    def exit_initialization_mode(self):
        super().exit_initialization_mode()
        self._held = self.u

    def advance(self, current_time, step_size):
        self._held = self.u
        self.time = current_time + step_size


class AngleSignal(Signal):
    """A prescribed angle, in rad (attitude and pointing references)."""

    unit = "rad"
    description = "Prescribed angle signal in rad: offset, ramp, sine and step"


class VoltageSignal(Signal):
    """A prescribed voltage, in V (armature voltages)."""

    unit = "V"
    description = "Prescribed voltage signal in V: offset, ramp, sine and step"


class TorqueSignal(Signal):
    """A prescribed torque, in N·m (disturbance torques)."""

    unit = "N.m"
    description = "Prescribed torque signal in N·m: offset, ramp, sine and step"
