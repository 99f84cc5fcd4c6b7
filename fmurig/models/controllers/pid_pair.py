"""The FMU shape shared by VisionPID, JointPID and RateStabilizer: one P3.9 PID per motor.

At each sample instant (every `sample_period` Δ, fmurig.fmu.sampling) the subclass's
`errors()` are read from the inputs present, and the saturated commands u1, u2 become
the outputs one sample later. Each has an `in_view` input; a loop closed on the camera
(`follows_view`: VisionPID, JointPID) outputs 0 out of view and resets both sums
(P3 §3.2.2). The type 3 rate loop does not: out of view only its desired rates are zero
(FuzzyPursuit's rule, P3 §3.4.3), and it keeps the camera still in inertial space.
"""
from fmurig.models.controllers.gains import declare_pid, pid_from
from fmurig.fmu import POSITIVE
from fmurig.fmu.sampling import SampledController


class PidPair(SampledController):
    """Base of the two-motor PID controller FMUs."""

    follows_view = True

    def declare_pids(self, units, what, kp, ki, kd):
        for suffix, motor in (("1", "motor 1 (azimuth)"), ("2", "motor 2 (elevation)")):
            declare_pid(self, suffix, f"{motor}, {what[int(suffix) - 1]}", units, kp=kp, ki=ki, kd=kd)
        self.parameter("U_L", 12.0, "V", "supply limit: commands saturate at ±U_L", domain=POSITIVE)

    def declare_commands(self):
        self.input("in_view", True, None, "target inside the field of view" + (
            "" if self.follows_view else " (the loop keeps running out of view, P3 §3.4.3)"), type="Boolean")
        self.output("u1", "V", "armature voltage command, motor 1")
        self.output("u2", "V", "armature voltage command, motor 2")

    def build(self):
        self._pids = (pid_from(self, "1"), pid_from(self, "2"))

    def errors(self):
        """(e1, e2) of the two channels from the current inputs."""
        raise NotImplementedError

    def sample(self):
        if self.follows_view and not self.in_view:
            for pid in self._pids:
                pid.reset()
            self.u1 = self.u2 = 0.0
            return
        e1, e2 = self.errors()
        self.u1 = self._pids[0].update(e1, self.sample_period)
        self.u2 = self._pids[1].update(e2, self.sample_period)
