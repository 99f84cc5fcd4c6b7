"""`Target` FMU: a point moving on prescribed signals in frame G (P3.6)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import Slave
from fmurig.models.plants import prescribed


class Target(Slave):
    """Prescribed target point; x, y, z each `offset + rate·t + amp·sin(2π·freq·t + phase)
    + step`, parameters `x_*`, `y_*`, `z_*`, plus the inputs `x_shift y_shift z_shift`
    (0 unless a host drives them: the target moved from outside). Like every input without
    feedthrough, a shift counts from the next communication point: the outputs at the end
    of a step add the shifts present at its start; in initialization mode, the shifts
    being set (initial values may depend on start values)."""

    description = "Prescribed target point in frame G (P3.6)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        prescribed.declare(self, "x", "m", "target x in G", tunable=True, amp=2.0, freq=0.05)
        prescribed.declare(self, "y", "m", "target y in G", tunable=True, offset=10.0)
        prescribed.declare(self, "z", "m", "target z in G", tunable=True, amp=0.5, freq=0.1)
        self.time = 0.0
        for index, axis in enumerate("xyz"):
            self.input(f"{axis}_shift", 0.0, "m", f"added to the target's {axis} in G from the next communication point (driven from outside)")
        self._shifts = [0.0, 0.0, 0.0]
        for index, axis in enumerate("xyz"):
            self.output(axis, "m", f"target {axis} coordinate in G",
                        getter=lambda i=index: self._position[i] + self._shifts[i],
                        initial_depends_on=(f"{axis}_shift",))

    def build(self):
        self._motion = [prescribed.from_attributes(self, axis) for axis in "xyz"]
        self._evaluated_at = None

    def update_outputs(self, state_only=False):
        if not self._initialized:   # before the first step a shift set shows at once
            self._shifts = [self.x_shift, self.y_shift, self.z_shift]
        if self.time != self._evaluated_at:
            self._position = [signal.evaluate(self.time)[0] for signal in self._motion]
            self._evaluated_at = self.time

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time

    def exit_initialization_mode(self):
        super().exit_initialization_mode()
        self._shifts = [self.x_shift, self.y_shift, self.z_shift]

    def advance(self, current_time, step_size):
        self._shifts = [self.x_shift, self.y_shift, self.z_shift]
        self.time = current_time + step_size
