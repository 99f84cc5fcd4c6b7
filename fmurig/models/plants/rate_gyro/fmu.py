"""`RateGyro` FMU: one rate-gyro axis with bias, noise and quantization."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import NON_NEGATIVE
from fmurig.fmu.sampling import SampledSensor
from fmurig.models.plants import noise
from fmurig.models.plants.rate_gyro.gyro import quantize


class RateGyro(SampledSensor):
    """rate_meas = rate + bias + noise (P3.55–3.58), quantized to `resolution`, read every
    `sample_period` (1 kHz) and held until the next; the error is drawn once per sample."""

    description = "Single-axis rate gyro with bias, seeded noise and quantization"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        noise.declare(self, "rad/s", "rate error")
        self.parameter("resolution", 0.0, "rad/s", "quantization step of the reading (0 = none)",
                       domain=NON_NEGATIVE)
        self.input("rate", 0.1, "rad/s", "true angular rate about the sensing axis")
        self.output("rate_meas", "rad/s", "measured angular rate", depends_on=("rate",),
                    getter=self.reading_now)
        self.declare_sample_period(0.001, "gyro reading")

    def build(self):
        self._error = noise.sampled(self, 1)

    def reading(self):
        return (quantize(self.rate + self._error.errors[0], self.resolution),)

    def take_sample(self):
        self._error.next_sample()
