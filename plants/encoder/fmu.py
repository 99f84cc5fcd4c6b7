"""`Encoder` FMU: one incremental optical encoder channel (P3.59–3.61)."""
from pythonfmu import DefaultExperiment

from fmucore import Domain, Slave
from plants.encoder.quantization import encoder_reading


class Encoder(Slave):
    """angle_meas = P3.60/3.61 quantization of angle with `nf` slots; feedthrough."""

    description = "Incremental optical encoder, one channel (P3.59-3.61)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("nf", 1024, None, "number of slots N_F of the encoder disc (P3.59)",
                       type="Integer", domain=Domain(1))
        self.input("angle", 0.3, "rad", "true shaft angle")
        self.output("angle_meas", "rad", "angle reported by the encoder (P3.60-3.61)",
                    depends_on=("angle",),
                    getter=lambda: encoder_reading(self.angle, self.nf))

    def advance(self, current_time, step_size):
        """Stateless: the reading follows the input at every communication point."""
