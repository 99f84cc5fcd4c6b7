"""`PanTilt` FMU: the two-motor gimbal on a moving base (docs/pantilt_dynamics.md)."""
import math

from pythonfmu import DefaultExperiment

from fmurig.fmu import ACUTE_ANGLE, NON_NEGATIVE, POSITIVE, Domain, ModelError, Slave
from fmurig.models.plants import prescribed
from fmurig.models.plants.ode import IntegrationFailure
from fmurig.models.plants.pantilt import dynamics

_STATE = ("alpha", "beta", "alpha_dot", "beta_dot", "i1", "i2")
# the default values are dynamics.py's, stated once (its Motor and Gimbal)
_MOTOR, _GIMBAL = dynamics.Motor(), dynamics.Gimbal()
_MOTOR_PARAMETERS = (
    ("R", "Ohm", "armature resistance", POSITIVE),
    ("L", "H", "armature inductance", POSITIVE),
    ("Kt", "N.m/A", "torque constant", POSITIVE),
    ("Ke", "V.s/rad", "back-EMF constant", POSITIVE),
    ("n", "1", "gear ratio (rotor turns per joint turn)", POSITIVE),
    ("Jr", "kg.m2", "rotor inertia about its axis", NON_NEGATIVE),
    ("b", "N.m.s/rad", "viscous friction at the joint", NON_NEGATIVE),
    ("tc", "N.m", "Coulomb friction at the joint (smoothed by omega_c)", NON_NEGATIVE),
)
_BASE_SIGNALS = (("base_x", "m", "base point a, x in G"), ("base_y", "m", "base point a, y in G"),
                 ("base_z", "m", "base point a, z in G"), ("base_roll", "rad", "base roll φ0"),
                 ("base_pitch", "rad", "base pitch θ0"), ("base_yaw", "rad", "base yaw ψ0"))


class PanTilt(Slave):
    """Gimbal dynamics with armature circuits, friction, stops and line of sight.

    Inputs are the armature voltages and the target position; the line of sight and
    pointing error depend on the target directly (feedthrough), every other output
    only on the state. Run alone, the start voltages spin the yoke and drive the
    camera body into its elevation stop.
    """

    description = "Two-axis gimbal with DC motors on a moving base (fmurig docs/pantilt_dynamics.md)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in ("J1x", "J1y", "J1z"):
            self.parameter(name, getattr(_GIMBAL, name), "kg.m2",
                           f"yoke (body 1) principal inertia {name[-1]} about b", domain=POSITIVE)
        for name in ("J2x", "J2y", "J2z"):
            self.parameter(name, getattr(_GIMBAL, name), "kg.m2",
                           f"camera body (body 2) principal inertia {name[-1]} about b", domain=POSITIVE)
        for k in (1, 2):
            for name, unit, text, domain in _MOTOR_PARAMETERS:
                self.parameter(f"{name}{k}", getattr(_MOTOR, name), unit, f"motor {k}: {text}", domain=domain)
        self.parameter("U_L", _GIMBAL.U_L, "V", "supply limit: voltages are clamped to ±U_L", domain=POSITIVE)
        self.parameter("beta_limit", _GIMBAL.beta_limit, "rad", "elevation stop |β| ≤ beta_limit (< π/2)",
                       domain=ACUTE_ANGLE)
        self.parameter("omega_c", _GIMBAL.omega_c, "rad/s", "smoothing rate of Coulomb friction tanh(q̇/omega_c)",
                       domain=POSITIVE)
        for name, unit, text in (("alpha_0", "rad", "initial azimuth α"),
                                 ("beta_0", "rad", "initial elevation β"),
                                 ("alpha_dot_0", "rad/s", "initial azimuth rate"),
                                 ("beta_dot_0", "rad/s", "initial elevation rate"),
                                 ("i1_0", "A", "initial armature current, motor 1"),
                                 ("i2_0", "A", "initial armature current, motor 2")):
            self.parameter(name, 0.0, unit, text)
        for axis in "xyz":
            self.parameter(f"d_ab_{axis}", 0.0, "m", f"point b relative to a, {axis} in frame 0")
        for prefix, unit, text in _BASE_SIGNALS:
            prescribed.declare(self, prefix, unit, text)
        self.parameter("integrator", 0, None, "0 exponential RK4 (exact armature modes, steps of at most "
                       "max_step), 1 error-controlled Dormand-Prince (rel_tol, abs_tol)", type="Integer",
                       domain=Domain(0, 1))
        self.parameter("max_step", 1e-3, "s", "largest step of the exponential integrator", domain=POSITIVE)
        self.parameter("rel_tol", 1e-9, "1", "relative error tolerance of the Dormand-Prince integrator",
                       domain=POSITIVE)
        self.parameter("abs_tol", 1e-11, "1", "absolute error tolerance of the Dormand-Prince integrator",
                       domain=POSITIVE)

        self.input("u1", 1.0, "V", "armature voltage, motor 1 (azimuth)")
        self.input("u2", 0.5, "V", "armature voltage, motor 2 (elevation)")
        for axis, start in zip("xyz", (0.0, 10.0, 0.0)):
            self.input(f"target_{axis}", start, "m", f"target position {axis} in G")

        self.time = 0.0
        state_outputs = (("alpha", "rad", "azimuth angle α of the yoke"),
                         ("beta", "rad", "elevation angle β of the camera body"),
                         ("alpha_dot", "rad/s", "azimuth rate"),
                         ("beta_dot", "rad/s", "elevation rate"))
        for index, (name, unit, text) in enumerate(state_outputs):
            self.output(name, unit, text, getter=lambda i=index: self._plant.state[i])
        for index, axis in enumerate("xyz"):
            self.output(f"w2{axis}", "rad/s", f"angular velocity of body 2, {axis}2 component",
                        getter=lambda i=index: self._w2[i])
        self.output("i1", "A", "armature current, motor 1", getter=lambda: self._plant.state[4])
        self.output("i2", "A", "armature current, motor 2", getter=lambda: self._plant.state[5])
        target = ("target_x", "target_y", "target_z")
        for index, axis in enumerate("xyz"):
            self.output(f"los_{axis}", "m", f"line of sight to the target, {axis}2 component (P3.5)",
                        depends_on=target, getter=lambda i=index: self._los[i])
        self.output("pointing_error", "rad", "angle between the optical axis y2 and the target",
                    depends_on=target, getter=lambda: self._pointing_error)

    def build(self):
        motors = [dynamics.Motor(**{name: float(getattr(self, f"{name}{k}"))
                                    for name, *_ in _MOTOR_PARAMETERS}) for k in (1, 2)]
        gimbal = dynamics.Gimbal(J1x=self.J1x, J1y=self.J1y, J1z=self.J1z, J2x=self.J2x,
                                 J2y=self.J2y, J2z=self.J2z, motor1=motors[0], motor2=motors[1],
                                 U_L=self.U_L, beta_limit=self.beta_limit, omega_c=self.omega_c,
                                 d_ab=(self.d_ab_x, self.d_ab_y, self.d_ab_z))
        for k, axis in ((1, (0, 2, 4)), (2, (1, 3, 5))):
            coefficients = [x for row in dynamics.linear_part(gimbal) for x in (row[i] for i in axis)]
            if not all(map(math.isfinite, coefficients)):
                raise ValueError(f"motor {k}: R{k}/L{k}, Ke{k}·n{k}/L{k} or n{k}·Kt{k}/J overflow: the "
                                 "armature and joint parameters are out of the representable range")
        base = dynamics.BaseMotion(*(prescribed.from_attributes(self, prefix)
                                     for prefix, _, _ in _BASE_SIGNALS))
        initial = [float(getattr(self, f"{name}_0")) for name in _STATE]
        self._plant = dynamics.PanTiltPlant(gimbal, base, initial, self.rel_tol, self.abs_tol,
                                            ("exponential", "dopri5")[self.integrator], self.max_step)
        self._w2_key = self._los_key = None

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time

    def update_outputs(self, state_only=False):
        """Body-2 rates once per time and state; line of sight (P3.5–3.7) once
        per time, state and target."""
        state = self._plant.state
        motion = (self.time, *state[:4])
        if motion != self._w2_key:
            self._w2_key = motion
            self._w2 = dynamics.body2_rates(*state[:4], self._plant.base_rates(self.time)[0])
        if state_only:
            return
        key = (motion, self.target_x, self.target_y, self.target_z)
        if key != self._los_key:
            self._los_key = key
            position, transform = self._plant.base.pose(self.time)
            self._los = dynamics.line_of_sight(self._plant.gimbal, state[0], state[1], position, transform,
                                               key[1:])
            self._pointing_error = dynamics.pointing_error(self._los)

    def advance(self, current_time, step_size):
        try:
            self._plant.step(current_time, step_size, self.u1, self.u2)
        except IntegrationFailure as exc:
            raise ModelError(str(exc)) from exc
        self.time = current_time + step_size
