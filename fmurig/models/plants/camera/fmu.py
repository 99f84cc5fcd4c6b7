"""`Camera` FMU: vision sensor with field of view, errors and optional latency."""
from collections import deque

from pythonfmu import DefaultExperiment

from fmurig.fmu import ACUTE_ANGLE, NON_NEGATIVE, ModelError
from fmurig.fmu.sampling import SampledSensor
from fmurig.models.plants import noise
from fmurig.models.plants.camera.vision import angular_errors

_NOT_SEEN = (0.0, 0.0, False)


class Camera(SampledSensor):
    """e_az, e_el (P3.3–3.4) and in_view (P3.2) from the line of sight, plus bias and
    noise (P3.55–3.58) on each angle while the target is in view.

    One frame every `sample_period` Δ1 (25 Hz), on the camera's own clock. With
    `extra_latency` = 0 a frame shows the line of sight set at its instant (direct
    feedthrough) and is held until the next frame; otherwise it shows the frame taken
    `extra_latency` seconds earlier (nothing seen before then).
    """

    description = "Vision sensor: field of view and angular errors (P3.1-3.4, 3.55-3.58)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("rho_az", 0.3, "rad", "field-of-view half-angle in azimuth", domain=ACUTE_ANGLE)
        self.parameter("rho_el", 0.3, "rad", "field-of-view half-angle in elevation", domain=ACUTE_ANGLE)
        self.parameter("extra_latency", 0.0, "s",
                       "processing latency added to the frame, a multiple of sample_period",
                       domain=NON_NEGATIVE)
        noise.declare(self, "rad", "angular error")
        self.input("los_x", 0.5, "m", "line of sight to the target, x2 component")
        self.input("los_y", 10.0, "m", "line of sight to the target, y2 (optical axis)")
        self.input("los_z", -0.3, "m", "line of sight to the target, z2 component")
        los = ("los_x", "los_y", "los_z")
        self.output("e_az", "rad", "azimuth error atan(dx/dy) (P3.3)", depends_on=los,
                    getter=lambda: self.reading_now(0))
        self.output("e_el", "rad", "elevation error atan(dz/dy) (P3.4)", depends_on=los,
                    getter=lambda: self.reading_now(1))
        self.output("in_view", None, "target inside the field of view (P3.2)",
                    depends_on=los, type="Boolean", getter=lambda: self.reading_now(2))
        self.declare_sample_period(0.04, "camera (frame period Δ1)")

    def build(self):
        frames = self.extra_latency / self.sample_period
        self._frames = round(frames)
        if abs(frames - self._frames) > 1e-9 * max(1.0, frames):
            raise ModelError(f"extra_latency {self.extra_latency:g} s is not a multiple "
                             f"of the frame period {self.sample_period:g} s")
        self._error = noise.sampled(self, 2)
        self._history = deque(maxlen=self._frames or None)

    def _frame(self):
        e_az, e_el, seen = angular_errors((self.los_x, self.los_y, self.los_z),
                                          self.rho_az, self.rho_el)
        if not seen:
            return _NOT_SEEN
        bias_az, bias_el = self._error.errors
        return e_az + bias_az, e_el + bias_el, True

    def reading(self):
        if not self._frames:
            return self._frame()
        if len(self._history) < self._frames:
            return _NOT_SEEN
        return self._history[0]

    def take_sample(self):
        if self._frames:
            self._history.append(self._frame())
        self._error.next_sample()
