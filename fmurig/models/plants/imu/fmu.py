"""`IMU` FMU: three accelerometer and three gyro axes read through an ADC."""
import math

from pythonfmu import DefaultExperiment

from fmurig.fmu import NON_NEGATIVE, POSITIVE, Domain
from fmurig.fmu.sampling import SampledSensor
from fmurig.models.plants import noise
from fmurig.models.plants.imu import adc

AXES = "xyz"


class IMU(SampledSensor):
    """Specific force and body rates → ADC counts → the values the annex reads back,
    sampled every `sample_period` (500 Hz) and held until the next sample.

    Errors (P3.55–3.58) are added to the physical signals before the ADC, drawn once per
    sample: `noise_level`/`bias` for the accelerometer [m/s²],
    `gyro_noise_level`/`gyro_bias` for the gyro [rad/s], one `seed` and `noise_type`.
    """

    description = "Accelerometer and gyro with the annex's ADC model (QA.11-A.13, A.25-A.26)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("bits", 10, None, "ADC resolution in bits", type="Integer", domain=Domain(1, 24))
        self.parameter("v_ref", 3.3, "V", "ADC reference voltage", domain=POSITIVE)
        self.parameter("v_zero_g", 1.65, "V", "accelerometer output at 0 g")
        self.parameter("acc_sens", 0.4785, "V/g", "accelerometer sensitivity", domain=POSITIVE)
        self.parameter("v_zero_rate", 1.23, "V", "gyro output at zero rate")
        self.parameter("gyro_sens", 0.002, "V/(deg/s)", "gyro sensitivity", domain=POSITIVE)
        noise.declare(self, "m/s2", "accelerometer error")
        self.parameter("gyro_noise_level", 0.0, "rad/s", "gyro: half-width (uniform) or σ (gaussian)",
                       domain=NON_NEGATIVE)
        self.parameter("gyro_bias", 0.0, "rad/s", "gyro: systematic error (P3.56)")
        for axis, start in zip(AXES, (0.1, 0.0, 0.0)):
            self.input(f"{'pqr'[AXES.index(axis)]}", start, "rad/s", f"body rate about {axis}")
        for axis, start in zip(AXES, (0.0, 0.0, -adc.STANDARD_GRAVITY)):
            self.input(f"f{axis}", start, "m/s2", f"specific force along body {axis}")
        rates, forces = tuple("pqr"), tuple(f"f{a}" for a in AXES)
        for i, axis in enumerate(AXES):
            self.output(f"adc_acc_{axis}", None, f"accelerometer ADC counts, {axis}", type="Integer",
                        depends_on=(forces[i],), getter=lambda i=i: self.reading_now(i))
            self.output(f"acc_{axis}", "m/s2", f"accelerometer reading, {axis} (QA.11-A.13)",
                        depends_on=(forces[i],), getter=lambda i=i: self.reading_now(3 + i))
        for i, axis in enumerate(AXES):
            self.output(f"adc_gyro_{axis}", None, f"gyro ADC counts, {axis}", type="Integer",
                        depends_on=(rates[i],), getter=lambda i=i: self.reading_now(6 + i))
            self.output(f"gyro_{axis}", "rad/s", f"gyro reading, {axis} (QA.25-A.26)",
                        depends_on=(rates[i],), getter=lambda i=i: self.reading_now(9 + i))
        self.declare_sample_period(0.002, "IMU (ADC sampling)")

    def build(self):
        self._error = noise.SampledError(noise.SensorError(self.noise_type, self.seed),
                                         (self.noise_level,) * 3 + (self.gyro_noise_level,) * 3,
                                         (self.bias,) * 3 + (self.gyro_bias,) * 3)

    def reading(self):
        """(accelerometer counts x y z, accelerometer values, gyro counts, gyro values)."""
        acc, gyro = [self._acc_counts(i) for i in range(3)], [self._gyro_counts(i) for i in range(3)]
        return tuple(acc + [self._acc_value(c) for c in acc] + gyro + [self._gyro_value(c) for c in gyro])

    def take_sample(self):
        self._error.next_sample()

    def _acc_counts(self, i):
        force = getattr(self, f"f{AXES[i]}") + self._error.errors[i]
        return adc.accelerometer_counts(force, self.v_zero_g, self.acc_sens, self.bits, self.v_ref)

    def _acc_value(self, counts):
        return adc.STANDARD_GRAVITY * adc.accelerometer_reading(
            counts, self.v_zero_g, self.acc_sens, self.bits, self.v_ref)

    def _gyro_counts(self, i):
        rate = getattr(self, "pqr"[i]) + self._error.errors[3 + i]
        return adc.gyro_counts(rate, self.v_zero_rate, self.gyro_sens, self.bits, self.v_ref)

    def _gyro_value(self, counts):
        return math.radians(adc.gyro_reading(counts, self.v_zero_rate, self.gyro_sens,
                                             self.bits, self.v_ref))
