"""`Mixer` FMU: total force and torques to the four motor duties (Q2 §2.3.4)."""
from pythonfmu import DefaultExperiment

from fmucore import Slave
from plants.mixer.allocation import clip_duty, duties

INPUTS = ("F", "tau_phi", "tau_theta", "tau_psi")
MOTORS = ("f", "r", "b", "l")


class Mixer(Slave):
    """δ = M⁻¹·[F, τφ, τθ, τψ], each duty clipped to [0, 1]; direct feedthrough."""

    description = "Force/torque to motor-duty allocation, clipped to [0, 1] (Q2 2.3.4)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("k1", 2.784, "N", "motor force per unit duty, F* = k1·δ*")
        self.parameter("k2", 0.05, "N.m", "motor drag torque per unit duty, τ* = k2·δ*")
        self.parameter("ell", 0.25, "m", "arm length from the centre to each motor")
        self.input("F", 4.0, "N", "total thrust")
        self.input("tau_phi", 0.01, "N.m", "roll torque")
        self.input("tau_theta", 0.0, "N.m", "pitch torque")
        self.input("tau_psi", 0.0, "N.m", "yaw torque")
        for index, motor in enumerate(MOTORS):
            self.output(f"delta_{motor}", "1", f"duty of motor {motor} (front, right, back, left)",
                        depends_on=INPUTS, getter=lambda i=index: clip_duty(self._duties()[i]))

    def build(self):
        if self.k1 <= 0.0 or self.k2 <= 0.0 or self.ell <= 0.0:
            raise ValueError("k1, k2 and ell must be positive")

    def _duties(self):
        return duties(self.F, self.tau_phi, self.tau_theta, self.tau_psi, self.k1, self.k2, self.ell)

    def advance(self, current_time, step_size):
        """Stateless."""
