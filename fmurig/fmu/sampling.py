"""Sampled FMUs: a sensor or controller that keeps its own sample clock in any host.

A sampled FMU has a parameter `sample_period` T and takes its samples at the instants
t0 + n·T (t0 the time of its first step), whatever communication steps the host makes
(docs/master_timing.md, "Rates inside the FMUs"):

- a step shorter than T holds the outputs until the next instant; a step over several
  instants takes each of them, in order, from the inputs held over the step;
- an instant within `TOLERANCE` of a period of a step's end belongs to the next step,
  so the rounding residue of a host's accumulated time (a last step of 1e-13 s) takes
  no sample;
- the law always integrates over T, never over the host's step.

Two shapes, the thesis's timing (P3 §3.3.1; Q4 for Ts):

- `SampledController`: the sample of instant n is computed from the inputs present at
  n and becomes the output at instant n + 1 — one sample of computation delay.
- `SampledSensor`: a direct-feedthrough reading. At an instant, once the host has set
  inputs there, the outputs are the reading of those inputs (the frame of that instant);
  the step commits the sample (draws the next noise value, fills the latency line), and
  until the next instant the outputs hold that reading.
"""
from math import ceil

from fmurig.fmu.slave import POSITIVE, ModelError, Slave

TOLERANCE = 1e-6        # of a period: instants this close to a step's end belong to the next step
MAX_SAMPLES_PER_STEP = 1_000_000    # a step asking for more never ends in practice: refused


class SampleClock:
    """The instants t0 + n·T of one FMU; `next` is the index of the first instant not
    taken, `landed` whether the last step ended on it."""

    def __init__(self, start, period):
        self.start, self.period, self.next, self.landed = start, period, 0, True

    def take(self, time, step):
        """How many instants lie in [time, time + step): each is taken, in order."""
        end = (time + step - self.start) / self.period
        tolerance = TOLERANCE + 1e-12 * abs(end)     # rounding grows with the position
        first = self.next
        if end - first > MAX_SAMPLES_PER_STEP:
            raise ModelError(f"a step of {step:g} s holds {end - first:.3g} samples of sample_period "
                             f"{self.period:g} s (at most {MAX_SAMPLES_PER_STEP:,})")
        self.next = max(first, ceil(end - tolerance))
        self.landed = abs(end - self.next) <= tolerance
        return self.next - first


class _Sampled(Slave):
    """The clock and the `sample_period` parameter shared by both shapes."""

    def declare_sample_period(self, period, what):
        self.parameter("sample_period", period, "s",
                       f"sample period of the {what}: the FMU samples every sample_period "
                       "on its own clock, whatever steps the host makes", domain=POSITIVE)

    def _refresh(self):
        rebuilt = self._dirty
        super()._refresh()
        if rebuilt:
            self._clock = None
            self._restart()

    def _restart(self):
        """Forget every sample: the parameters were (re)applied."""

    def _start_clock(self, current_time):
        self._clock = SampleClock(current_time, self.sample_period)
        return self._clock


class SampledController(_Sampled):
    """A discrete law whose outputs are attributes: `sample()` computes them from the
    current inputs over one sample period and assigns them; the base shows them one
    instant later."""

    def sample(self):
        raise NotImplementedError

    def _restart(self):
        self._pending = None
        self._shown = tuple(var.name for var in self._real_outputs)

    def advance(self, current_time, step_size):
        clock = self._clock or self._start_clock(current_time)
        if self._pending is None and clock.landed and step_size == clock.period:
            clock.next += 1               # a host stepping at the period: shown at the step's end
            self.sample()
            return
        values = self.__dict__
        for _ in range(clock.take(current_time, step_size)):
            if self._pending is not None:       # instant n: the output of n − 1 appears
                values.update(self._pending)
            shown = {name: values[name] for name in self._shown}
            self.sample()
            self._pending = {name: values[name] for name in self._shown}
            values.update(shown)
        if self._pending is not None and clock.landed:
            values.update(self._pending)
            self._pending = None


class SampledSensor(_Sampled):
    """A feedthrough sensor: `reading()` is the tuple of its outputs for the current inputs
    at the instant about to be taken (no side effect); `take_sample()` commits that
    instant. Output getters call `reading_now(i)`."""

    def reading(self):
        raise NotImplementedError

    def take_sample(self):
        """Commit the instant just read (next noise draw, latency line)."""

    def _restart(self):
        self._held = None
        self._at_instant = True          # the FMU's time is its next instant
        # self._from_inputs: the reading of the inputs set at the current instant, None
        # before it is read, False when no input was set since the last step

    def reading_now(self, index=0):
        """Output `index` at the FMU's current time."""
        live = self._from_inputs
        if self._held is not None and (live is False or not self._at_instant):
            return self._held[index]
        if not live:
            live = self._from_inputs = self.reading()
        return live[index]

    def advance(self, current_time, step_size):
        clock = self._clock or self._start_clock(current_time)
        # the first instant is the one a host may have read already: the same reading
        live = self._from_inputs
        if clock.landed and step_size == clock.period:
            clock.next += 1               # a host stepping at the period: one instant, landed
            self._held = live or self.reading()
            self.take_sample()
        else:
            for taken in range(clock.take(current_time, step_size)):
                self._held = live if taken == 0 and live else self.reading()
                self.take_sample()
            self._at_instant = clock.landed
        self._from_inputs = False
