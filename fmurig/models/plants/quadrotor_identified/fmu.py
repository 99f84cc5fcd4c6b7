"""`QuadrotorRigIdentified` FMU: roll and pitch each b̂/(s + a)² (Q6.6)."""
from pythonfmu import DefaultExperiment

from fmurig.fmu import NON_NEGATIVE, POSITIVE, ModelError, Slave
from fmurig.models.plants.ode import IntegrationFailure
from fmurig.models.plants.quadrotor_identified.model import IdentifiedAxis
from fmurig.models.plants.quadrotor_rig.dynamics import specific_force


class QuadrotorRigIdentified(Slave):
    """Identified roll/pitch model with input saturation and additive disturbances. Run
    alone, the start commands drive both axes toward a static tilt."""

    description = "Identified roll/pitch model of the quadrotor rig, b/(s+a)^2 (Q6.6)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=6.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("b_hat", 48.0, "rad/s2", "identified gain b̂ (Q6.6)", domain=POSITIVE)
        self.parameter("a", 1.5, "1/s", "identified double pole at −a (Q6.6)", domain=NON_NEGATIVE)
        self.parameter("u_limit", 1.0, "1", "command saturation ±u_limit", domain=POSITIVE)
        for name, unit, text in (("phi_0", "rad", "initial roll"), ("theta_0", "rad", "initial pitch"),
                                 ("p_0", "rad/s", "initial roll rate"), ("q_0", "rad/s", "initial pitch rate")):
            self.parameter(name, 0.0, unit, text)
        self.input("u_roll", 0.01, "1", "roll command")
        self.input("u_pitch", -0.01, "1", "pitch command")
        self.input("dist_roll", 0.0, "1", "roll disturbance, added to the saturated command")
        self.input("dist_pitch", 0.0, "1", "pitch disturbance, added to the saturated command")
        self.output("phi", "rad", "roll angle", getter=lambda: self._roll.state[0])
        self.output("theta", "rad", "pitch angle", getter=lambda: self._pitch.state[0])
        self.output("p", "rad/s", "roll rate", getter=lambda: self._roll.state[1])
        self.output("q", "rad/s", "pitch rate", getter=lambda: self._pitch.state[1])
        for index, axis in enumerate("xyz"):
            self.output(f"f{axis}", "m/s2", f"specific force at the pivot, body {axis} (for the IMU)",
                        getter=lambda i=index: specific_force(self._roll.state[0],
                                                              self._pitch.state[0])[i])

    def build(self):
        self._roll = IdentifiedAxis(self.b_hat, self.a, self.u_limit, self.phi_0, self.p_0)
        self._pitch = IdentifiedAxis(self.b_hat, self.a, self.u_limit, self.theta_0, self.q_0)

    def advance(self, current_time, step_size):
        try:
            self._roll.step(current_time, step_size, self.u_roll, self.dist_roll)
            self._pitch.step(current_time, step_size, self.u_pitch, self.dist_pitch)
        except IntegrationFailure as exc:
            raise ModelError(str(exc)) from exc
