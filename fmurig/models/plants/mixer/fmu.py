"""`Mixer` FMU: total force and torques to the four motor duties (Q2 §2.3.4)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import POSITIVE, Slave
from fmurig.models.plants.mixer.allocation import clip_duty, duties

INPUTS = ("F", "tau_phi", "tau_theta", "tau_psi", "u_roll", "u_pitch", "u_yaw")
MOTORS = ("f", "r", "b", "l")


class Mixer(Slave):
    """δ = M⁻¹·[F, τφ, τθ, τψ], each duty clipped to [0, 1]; direct feedthrough.

    The `u_*` inputs take an attitude controller's normalized command as a differential
    duty (the input of the identified model Q6.6): u_roll = δl − δr adds ℓ·k1·u_roll to
    τφ, u_pitch = δf − δb adds ℓ·k1·u_pitch to τθ, u_yaw = δr + δl − δf − δb adds k2·u_yaw
    to τψ; so the same gains drive the rigid bench and the identified model.
    """

    description = "Force/torque to motor-duty allocation, clipped to [0, 1] (Q2 2.3.4)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("k1", 2.784, "N", "motor force per unit duty, F* = k1·δ*", domain=POSITIVE)
        self.parameter("k2", 0.05, "N.m", "motor drag torque per unit duty, τ* = k2·δ*",
                       domain=POSITIVE)
        self.parameter("ell", 0.25, "m", "arm length from the centre to each motor", domain=POSITIVE)
        self.input("F", 4.0, "N", "total thrust")
        self.input("tau_phi", 0.0, "N.m", "roll torque")
        self.input("tau_theta", 0.0, "N.m", "pitch torque")
        self.input("tau_psi", 0.0, "N.m", "yaw torque")
        self.input("u_roll", 0.0, "1", "roll command as differential duty δl − δr (adds ℓ·k1·u to τφ)")
        self.input("u_pitch", 0.0, "1", "pitch command as differential duty δf − δb (adds ℓ·k1·u to τθ)")
        self.input("u_yaw", 0.0, "1", "yaw command as differential duty δr + δl − δf − δb (adds k2·u to τψ)")
        for index, motor in enumerate(MOTORS):
            self.output(f"delta_{motor}", "1", f"duty of motor {motor} (front, right, back, left)",
                        depends_on=INPUTS, getter=lambda i=index: clip_duty(self._duties()[i]))

    def _duties(self):
        arm_force = self.ell * self.k1
        return duties(self.F, self.tau_phi + arm_force * self.u_roll,
                      self.tau_theta + arm_force * self.u_pitch, self.tau_psi + self.k2 * self.u_yaw,
                      self.k1, self.k2, self.ell)

    def advance(self, current_time, step_size):
        """Stateless."""
