"""`FuzzyPursuit` FMU: type 3 outer loop, Mamdani FLC per axis (P3.39–3.54, docs/fuzzy_pursuit.md)."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.camera_inputs import declare_camera_inputs
from fmurig.models.controllers.fuzzy_pursuit.mamdani import PursuitAxis
from fmurig.models.controllers.gains import fuzzy_gains
from fmurig.fmu import ACUTE_ANGLE, NON_NEGATIVE, POSITIVE
from fmurig.fmu.sampling import SampledController


class FuzzyPursuit(SampledController):
    """Desired body-2 rates from the camera errors: wd_z2 from the azimuth FLC times −1
    (Fig. 3.26 note), wd_x2 from the elevation FLC; the saturation levels are
    NiS_R1 = −u1/U_L and NiS_R2 = u2/U_L (P3.42–3.43). Gains M* = 0 are derived from the
    field of view and Δ1 = `sample_period` (P3.46–3.54). Sampled every Δ1 (25 Hz), output
    one sample later. Out of view wd = 0."""

    description = "Type 3 outer loop: Mamdani fuzzy pursuit (P3.39-3.54)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.04)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("rho_az", 0.3, "rad", "camera field-of-view half-angle in azimuth", domain=ACUTE_ANGLE)
        self.parameter("rho_el", 0.3, "rad", "camera field-of-view half-angle in elevation", domain=ACUTE_ANGLE)
        for axis in ("az", "el"):
            self.parameter(f"M1_{axis}", 0.0, "1/rad", f"{axis}: error normalization 1/ê_M (0: 1/ρ)",
                           domain=NON_NEGATIVE)
            self.parameter(f"M2_{axis}", 0.0, "s/rad", f"{axis}: error-rate normalization 1/ė_M (0: 4Δ1/ρ)",
                           domain=NON_NEGATIVE)
            self.parameter(f"M3_{axis}", 0.0, "rad/s", f"{axis}: rate increment scale ωd_inc_M (0: ρ/(8Δ1))",
                           domain=NON_NEGATIVE)
        self.parameter("U_L", 12.0, "V", "supply limit used in the saturation levels", domain=POSITIVE)
        declare_camera_inputs(self)
        self.input("u1", 0.0, "V", "voltage command of motor 1 (saturation level)")
        self.input("u2", 0.0, "V", "voltage command of motor 2 (saturation level)")
        self.output("wd_z2", "rad/s", "desired angular rate of body 2 about z2")
        self.output("wd_x2", "rad/s", "desired angular rate of body 2 about x2")
        self.declare_sample_period(0.04, "outer loop (Δ1)")

    def build(self):
        self._axes = {}
        for axis, sign in (("az", -1.0), ("el", 1.0)):
            derived = fuzzy_gains(getattr(self, f"rho_{axis}"), self.sample_period)
            gains = [getattr(self, f"M{i}_{axis}") or derived[i - 1] for i in (1, 2, 3)]
            self._axes[axis] = PursuitAxis(*gains, sign)

    def sample(self):
        if not self.in_view:
            for axis in self._axes.values():
                axis.reset()
            self.wd_z2 = self.wd_x2 = 0.0
            return
        dt = self.sample_period
        self.wd_z2 = self._axes["az"].update(self.e_az, -self.u1 / self.U_L, dt)
        self.wd_x2 = self._axes["el"].update(self.e_el, self.u2 / self.U_L, dt)
