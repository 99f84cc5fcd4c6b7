"""Sensor errors of P3.55–3.58: measured = true + bias + random error.

    ξ̄ = ξ + e_ξ                     (P3.55)
    e_ξ = e_ξ,OFF + e_ξ,AL           (P3.56)

The random part e_ξ,AL is uniform on ±noise_level (P3.57, noise_type 1) or
gaussian with σ = noise_level (P3.58, noise_type 2); noise_type 0 is none.
Draws come from the standard library's Mersenne Twister, `random.Random(seed)`: the
same seed gives the same sequence bit for bit, in any CPython (docs/signals_and_sensors.md).
"""
import random

from fmurig.fmu import NON_NEGATIVE, Domain

NONE, UNIFORM, GAUSSIAN = 0, 1, 2


class SensorError:
    """Seeded random errors of one sensor: `draw(level)` is one e_ξ,AL."""

    def __init__(self, noise_type=NONE, seed=0):
        if noise_type not in (NONE, UNIFORM, GAUSSIAN):
            raise ValueError(f"noise_type must be 0, 1 or 2, not {noise_type}")
        if seed < 0:
            raise ValueError(f"seed must be >= 0, not {seed}")
        self.noise_type = noise_type
        self._rng = random.Random(seed)

    def draw(self, level):
        if level < 0.0:
            raise ValueError(f"a noise level must be >= 0, not {level}")
        if self.noise_type == UNIFORM:
            return self._rng.uniform(-level, level)
        if self.noise_type == GAUSSIAN:
            return self._rng.gauss(0.0, level)
        return 0.0


class SampledError:
    """bias + random error of each channel, drawn once per sample.

    A sensor FMU is read any number of times at one communication point; its error
    must change only from one sample to the next, never from one read to the next.
    `errors` holds e_ξ = e_ξ,OFF + e_ξ,AL (P3.56) of the current sample, channel by channel.
    """

    def __init__(self, error, levels, biases):
        if any(level < 0.0 for level in levels):
            raise ValueError("noise levels must be >= 0")
        self._error = error
        self._levels = tuple(levels)
        self._biases = tuple(biases)
        self.errors = ()
        self.next_sample()

    def next_sample(self):
        if self._error.noise_type == NONE and self.errors:
            return  # bias only: the errors stay as they are
        self.errors = tuple(b + self._error.draw(level) for level, b in zip(self._levels, self._biases))


def declare(slave, unit, what, bias=0.0, noise_type=NONE, noise_level=0.0, seed=0):
    """Declare the error parameters `seed noise_type noise_level bias` on an FMU."""
    slave.parameter("seed", seed, None, "seed of the noise generator (Mersenne Twister, Python's random)",
                    type="Integer", domain=NON_NEGATIVE)
    slave.parameter("noise_type", noise_type, None,
                    "random error: 0 none, 1 uniform on ±noise_level (P3.57), "
                    "2 gaussian with σ = noise_level (P3.58)", type="Integer", domain=Domain(0, 2))
    slave.parameter("noise_level", noise_level, unit,
                    f"{what}: half-width (uniform) or σ (gaussian) of the random error", domain=NON_NEGATIVE)
    slave.parameter("bias", bias, unit, f"{what}: systematic error (P3.56)")


def sampled(owner, channels):
    """The per-sample errors of `channels` channels sharing an FMU's error parameters."""
    return SampledError(SensorError(owner.noise_type, owner.seed), (owner.noise_level,) * channels,
                        (owner.bias,) * channels)
