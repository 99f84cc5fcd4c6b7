"""`Signal` FMU: y = offset + rate·t + amp·sin(2π·freq·t + phase) + step_amp·H(t − step_time)."""
from pythonfmu import DefaultExperiment

from fmucore import Slave
from plants import prescribed


class Signal(Slave):
    """A prescribed scalar signal and its analytic derivative, in SI units of the
    quantity it drives (the unit is `1`: connect it to any Real input)."""

    description = "Prescribed scalar signal: offset, ramp, sine and step"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        prescribed.declare(self, "", "1", "signal", amp=1.0, freq=0.2)
        self.time = 0.0
        self.output("y", "1", "signal value at the communication point",
                    getter=lambda: self._signal.evaluate(self.time)[0])
        self.output("y_dot", "1", "time derivative of the signal (the step excluded)",
                    getter=lambda: self._signal.evaluate(self.time)[1])

    def build(self):
        self._signal = prescribed.from_attributes(self, "")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time

    def advance(self, current_time, step_size):
        self.time = current_time + step_size
