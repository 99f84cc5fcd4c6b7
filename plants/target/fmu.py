"""`Target` FMU: a point moving on prescribed signals in frame G (P3.6)."""
from pythonfmu import DefaultExperiment

from fmucore import Slave
from plants import prescribed


class Target(Slave):
    """Prescribed target point; x, y, z each `offset + rate·t + amp·sin(2π·freq·t + phase)
    + step`, parameters `x_*`, `y_*`, `z_*`."""

    description = "Prescribed target point in frame G (P3.6)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        prescribed.declare(self, "x", "m", "target x in G", amp=2.0, freq=0.05)
        prescribed.declare(self, "y", "m", "target y in G", offset=10.0)
        prescribed.declare(self, "z", "m", "target z in G", amp=0.5, freq=0.1)
        self.time = 0.0
        for index, axis in enumerate("xyz"):
            self.output(axis, "m", f"target {axis} coordinate in G",
                        getter=lambda i=index: self._position[i])

    def build(self):
        self._motion = [prescribed.from_attributes(self, axis) for axis in "xyz"]
        self._evaluated_at = None

    def update_outputs(self, state_only=False):
        if self.time != self._evaluated_at:
            self._position = [signal.evaluate(self.time)[0] for signal in self._motion]
            self._evaluated_at = self.time

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time

    def advance(self, current_time, step_size):
        self.time = current_time + step_size
