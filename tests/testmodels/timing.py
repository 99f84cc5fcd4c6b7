"""Tiny FMUs whose outputs reveal when a master moves values."""
import time

from pythonfmu import DefaultExperiment

from fmurig.fmu import Slave


class Clock(Slave):
    """`t` is the end time of the last step (the start time before any step)."""

    description = "Clock: output is the time of the last communication point"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.output("t", "s", "end time of the last step")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t = start_time

    def advance(self, current_time, step_size):
        self.t = current_time + step_size


class Sampler(Slave):
    """`seen` is the input present at the start of the last step (no feedthrough)."""

    description = "Sampler: output is the input seen at the start of the last step"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.input("u", 0.0, "s", "value to sample")
        self.output("seen", "s", "input at the start of the last step")
        self.seen = -1.0

    def advance(self, current_time, step_size):
        self.seen = self.u


class Gain(Slave):
    """`y = k·u`, direct feedthrough."""

    description = "Gain: y = k*u, direct feedthrough"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("k", 2.0, "1", "gain")
        self.input("u", 0.0, "s", "input")
        self.output("y", "s", "k times the input", depends_on=("u",), getter=lambda: self.k * self.u)

    def advance(self, current_time, step_size):
        """Stateless."""


class FailAt(Slave):
    """`y = t` until `fail_time`, then a non-finite output: the FMU reports an error."""

    description = "FailAt: its output turns non-finite at fail_time"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("fail_time", 0.5, "s", "time at which the output becomes NaN")
        self.output("y", "s", "time, then NaN")

    def advance(self, current_time, step_size):
        end = current_time + step_size
        self.y = float("nan") if end > self.fail_time + 1e-12 else end


class Slow(Slave):
    """`t` is the end time of the last step; each step from `slow_from` on takes
    `step_seconds` of wall time (a model far slower than real time)."""

    description = "Slow: a clock whose steps from slow_from on take step_seconds of wall time"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("slow_from", 0.0, "s", "time from which steps are slow")
        self.parameter("step_seconds", 0.0, "s", "wall time each slow step takes")
        self.output("t", "s", "end time of the last step")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t = start_time

    def advance(self, current_time, step_size):
        if current_time >= self.slow_from - 1e-12:
            time.sleep(self.step_seconds)
        self.t = current_time + step_size


class WarnAt(Slave):
    """`y = t`; every step that ends after `warn_time` logs a warning (the step answers
    fmi2Warning), as a model outside its validity range would."""

    description = "WarnAt: a clock whose steps after warn_time answer fmi2Warning"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("warn_time", 0.5, "s", "time after which each step warns")
        self.output("y", "s", "time")

    def advance(self, current_time, step_size):
        self.y = current_time + step_size
        if self.y > self.warn_time + 1e-12:
            self.warning(f"t = {self.y:g} s is past warn_time")
