"""`Encoder` FMU: one incremental optical encoder channel (P3.59–3.61)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import Domain
from fmurig.fmu.sampling import SampledSensor
from fmurig.models.plants.encoder.quantization import encoder_reading


class Encoder(SampledSensor):
    """angle_meas = P3.60/3.61 quantization of angle with `nf` slots, read every
    `sample_period` (1 kHz): the angle set at an instant, held until the next."""

    description = "Incremental optical encoder, one channel (P3.59-3.61)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("nf", 1024, None, "number of slots N_F of the encoder disc (P3.59)",
                       type="Integer", domain=Domain(1))
        self.input("angle", 0.3, "rad", "true shaft angle")
        self.output("angle_meas", "rad", "angle reported by the encoder (P3.60-3.61)",
                    depends_on=("angle",),
                    getter=self.reading_now)
        self.declare_sample_period(0.001, "encoder reading")

    def reading(self):
        return (encoder_reading(self.angle, self.nf),)
