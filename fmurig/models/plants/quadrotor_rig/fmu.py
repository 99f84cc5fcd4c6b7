"""`QuadrotorRig` FMU: the rigid 3-DOF bench (Q2.17–2.18, Q3.3)."""

from pythonfmu import DefaultExperiment

from fmurig.fmu import ACUTE_ANGLE, NON_NEGATIVE, POSITIVE, ModelError, Slave
from fmurig.models.plants.ode import IntegrationFailure
from fmurig.models.plants.quadrotor_rig.dynamics import Bench, QuadrotorBench, specific_force

_PARAMETERS = (
    ("Jx", "kg.m2", "roll inertia", POSITIVE), ("Jy", "kg.m2", "pitch inertia", POSITIVE),
    ("Jz", "kg.m2", "yaw inertia", POSITIVE), ("k1", "N", "motor force per unit duty", POSITIVE),
    ("k2", "N.m", "motor drag torque per unit duty", NON_NEGATIVE), ("ell", "m", "arm length", POSITIVE),
    ("c_roll", "N.m.s/rad", "roll damping", NON_NEGATIVE),
    ("c_pitch", "N.m.s/rad", "pitch damping", NON_NEGATIVE),
    ("c_yaw", "N.m.s/rad", "yaw damping", NON_NEGATIVE), ("m_total", "kg", "total mass", POSITIVE),
    ("d_cg", "m", "centre of mass below the pivot", None),
    ("angle_limit", "rad", "roll and pitch stops ±angle_limit", ACUTE_ANGLE))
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
        for name, unit, text, domain in _PARAMETERS:
            self.parameter(name, getattr(defaults, name), unit, text, domain=domain)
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
        bench = Bench(**{name: float(getattr(self, name)) for name, *_ in _PARAMETERS})
        state = [float(getattr(self, f"{n}_0")) for n in ("phi", "theta", "psi", "p", "q", "r")]
        self._bench = QuadrotorBench(bench, state)

    def advance(self, current_time, step_size):
        try:
            self._bench.step(current_time, step_size, [getattr(self, f"delta_{m}") for m in MOTORS],
                             (self.tau_dist_roll, self.tau_dist_pitch, self.tau_dist_yaw))
        except IntegrationFailure as exc:
            raise ModelError(str(exc)) from exc
