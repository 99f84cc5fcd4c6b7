"""`Pointing` FMU: type 2 outer loop (P3.12–3.30)."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.camera_inputs import declare_camera_inputs
from fmurig.models.controllers.pointing.geometry import pointing_correction
from fmurig.fmu.sampling import SampledController


class Pointing(SampledController):
    """alpha_d = ᾱ + α', beta_d = β̄ + β' (P3.12–3.13) from the camera's errors and the
    measured angles at each instant (every `sample_period` Δ1, 25 Hz), output at the next;
    out of view α' = β' = 0."""

    description = "Type 2 outer loop: set-points that point the optical axis at the target"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        declare_camera_inputs(self)
        self.input("alpha_meas", 0.0, "rad", "measured azimuth angle ᾱ")
        self.input("beta_meas", 0.0, "rad", "measured elevation angle β̄")
        self.output("alpha_d", "rad", "azimuth set-point α_d (P3.12)")
        self.output("beta_d", "rad", "elevation set-point β_d (P3.13)")
        self.declare_sample_period(0.04, "outer loop (Δ1)")

    def sample(self):
        alpha_prime, beta_prime = (pointing_correction(self.e_az, self.e_el, self.beta_meas)
                                   if self.in_view else (0.0, 0.0))
        self.alpha_d = self.alpha_meas + alpha_prime
        self.beta_d = self.beta_meas + beta_prime
