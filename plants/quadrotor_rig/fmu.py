"""`QuadrotorRig` FMU: the rigid 3-DOF bench (Q2.17–2.18, Q3.3)."""
import math

from pythonfmu import DefaultExperiment

from fmucore import ModelError, Slave
from plants.ode import IntegrationFailure
from plants.quadrotor_rig.dynamics import Bench, QuadrotorBench, specific_force

_PARAMETERS = (
    ("Jx", "kg.m2", "roll inertia"), ("Jy", "kg.m2", "pitch inertia"), ("Jz", "kg.m2", "yaw inertia"),
    ("k1", "N", "motor force per unit duty"), ("k2", "N.m", "motor drag torque per unit duty"),
    ("ell", "m", "arm length"), ("c_roll", "N.m.s/rad", "roll damping"),
    ("c_pitch", "N.m.s/rad", "pitch damping"), ("c_yaw", "N.m.s/rad", "yaw damping"),
    ("m_total", "kg", "total mass"), ("d_cg", "m", "centre of mass below the pivot"),
    ("angle_limit", "rad", "roll and pitch stops ±angle_limit"))
MOTORS = ("f", "r", "b", "l")


class QuadrotorRig(Slave):
    """Attitude of the airframe on its cross joint, driven by four motor duties and
    disturbance torques; outputs the Euler angles, body rates and the specific force at
    the pivot (for the IMU). Run alone, the start duties roll it gently to the right."""

    description = "Quadrotor attitude test bench: rigid body on a cross joint (Q2.17-2.18, Q3.3)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = Bench()
        for name, unit, text in _PARAMETERS:
            self.parameter(name, getattr(defaults, name), unit, text)
        for name, unit, text in (("phi_0", "rad", "initial roll"), ("theta_0", "rad", "initial pitch"),
                                 ("psi_0", "rad", "initial yaw"), ("p_0", "rad/s", "initial roll rate"),
                                 ("q_0", "rad/s", "initial pitch rate"), ("r_0", "rad/s", "initial yaw rate")):
            self.parameter(name, 0.0, unit, text)
        for motor, start in zip(MOTORS, (0.5, 0.495, 0.5, 0.505)):
            self.input(f"delta_{motor}", start, "1", f"duty of motor {motor}, clipped to [0, 1]")
        for axis in ("roll", "pitch", "yaw"):
            self.input(f"tau_dist_{axis}", 0.0, "N.m", f"disturbance torque, {axis}")
        names = (("phi", "rad", "roll angle"), ("theta", "rad", "pitch angle"), ("psi", "rad", "yaw angle"),
                 ("p", "rad/s", "body roll rate"), ("q", "rad/s", "body pitch rate"), ("r", "rad/s", "body yaw rate"))
        for index, (name, unit, text) in enumerate(names):
            self.output(name, unit, text, getter=lambda i=index: self._bench.state[i])
        for index, axis in enumerate("xyz"):
            self.output(f"f{axis}", "m/s2", f"specific force at the pivot, body {axis}",
                        getter=lambda i=index: specific_force(*self._bench.state[:2])[i])

    def build(self):
        bench = Bench(**{name: float(getattr(self, name)) for name, _, _ in _PARAMETERS})
        if min(bench.Jx, bench.Jy, bench.Jz, bench.k1, bench.ell) <= 0.0:
            raise ValueError("inertias, k1 and ell must be positive")
        if not 0.0 < bench.angle_limit < math.pi / 2:
            raise ValueError("angle_limit must lie in (0, π/2)")
        state = [float(getattr(self, f"{n}_0")) for n in ("phi", "theta", "psi", "p", "q", "r")]
        self._bench = QuadrotorBench(bench, state)

    def advance(self, current_time, step_size):
        try:
            self._bench.step(current_time, step_size, [getattr(self, f"delta_{m}") for m in MOTORS],
                             (self.tau_dist_roll, self.tau_dist_pitch, self.tau_dist_yaw))
        except IntegrationFailure as exc:
            raise ModelError(str(exc)) from exc
