"""`AttitudeEstimator` FMU: roll and pitch from the IMU, annex A's filter or annex B's Kalman."""
from pythonfmu import DefaultExperiment

from fmurig.models.controllers.attitude.estimation import (GravityVectorFilter, TiltKalmanFilter,
                                             accelerometer_angles)
from fmurig.fmu import NON_NEGATIVE, POSITIVE, Domain, ModelError
from fmurig.fmu.sampling import SampledSensor

READINGS = ("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")


class AttitudeEstimator(SampledSensor):
    """One estimator sample every `sample_period` (500 Hz), from the IMU readings set at
    that instant.

    Outputs are feedthrough: at an instant, reading them answers the estimate for the
    inputs just set (what the thesis's loop does within one sample); the step commits
    that sample, and the estimate is held until the next.
    `mode` 0: gravity-vector filter (QA.34–A.67); 1: continuous–discrete Kalman (QB, Table B.4).
    """

    description = "Roll and pitch estimator: annex A gravity-vector filter or annex B Kalman filter"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("mode", 0, None, "0 gravity-vector filter (annex A), 1 Kalman filter (annex B)",
                       type="Integer", domain=Domain(0, 1))
        self.parameter("w_gyro", 10.0, "1", "annex A: weight of the gyro vector against the "
                       "accelerometer (A.64)", domain=NON_NEGATIVE)
        self.parameter("rz_threshold", 0.1, "1", "annex A: below this |RzEst| the gyro phase is "
                       "skipped (A.61 caveat)", domain=NON_NEGATIVE)
        self.parameter("q_angle", 1e-3, "rad2/s", "annex B: angle process-noise spectral density",
                       domain=NON_NEGATIVE)
        self.parameter("q_bias", 1e-5, "rad2/s3", "annex B: gyro-bias process-noise spectral density",
                       domain=NON_NEGATIVE)
        self.parameter("r_angle", 1e-3, "rad2", "annex B: variance of the accelerometer angle", domain=POSITIVE)
        self.parameter("p0_bias", 2.5e-3, "rad2/s2", "annex B: initial gyro-bias variance", domain=NON_NEGATIVE)
        # starts: a reading of about 0.1 rad roll, so the default experiment shows a tilt
        for axis, start in zip("xyz", (0.0, -1.0, -9.75)):
            self.input(f"acc_{axis}", start, "m/s2", f"accelerometer reading, {axis}")
        for axis, start in zip("xyz", (0.05, 0.0, 0.0)):
            self.input(f"gyro_{axis}", start, "rad/s", f"gyro reading, {axis}")
        for index, (name, unit, text) in enumerate((
                ("phi_hat", "rad", "estimated roll"), ("theta_hat", "rad", "estimated pitch"),
                ("p_hat", "rad/s", "estimated roll rate (bias-corrected in mode 1)"),
                ("q_hat", "rad/s", "estimated pitch rate (bias-corrected in mode 1)"))):
            self.output(name, unit, text, depends_on=READINGS,
                        getter=lambda i=index: self.reading_now(i))
        for index, name in enumerate(("phi_acc", "theta_acc")):
            self.output(name, "rad", f"{name[:-4]} from the accelerometer alone",
                        depends_on=READINGS[:3], getter=lambda i=index: self.reading_now(4 + i))
        self._cache = (None, None)
        self.declare_sample_period(0.002, "estimator")

    def build(self):
        if self.mode == 0:
            self._filter = GravityVectorFilter(self.w_gyro, self.rz_threshold)
        elif self.mode == 1:
            self._filter = TiltKalmanFilter(self.q_angle, self.q_bias, self.r_angle, self.p0_bias)
        else:
            raise ValueError("mode must be 0 (gravity-vector filter) or 1 (Kalman filter)")
        self._samples = 0
        self._cache = (None, None)

    def _readings(self):
        return tuple(getattr(self, name) for name in READINGS)

    def _accelerometer(self):
        try:
            return accelerometer_angles(self._readings()[:3])
        except ValueError:
            return (float("nan"), float("nan"))

    def _proposal(self):
        """The filter state after the sample at the current time (cached per input values)."""
        readings = self._readings()
        key, state = self._cache
        if key != (self._samples, readings):
            try:
                since = self.sample_period if self._samples else 0.0
                state = self._filter.propose(readings[:3], readings[3:], since)
            except ValueError as exc:
                raise ModelError(str(exc)) from None
            self._cache = ((self._samples, readings), state)
        return state

    def _estimate(self):
        try:
            state = self._proposal()
        except ModelError:
            return (float("nan"),) * 4
        rates = self._readings()[3:]
        return self._filter.angles(state) + self._filter.body_rates(state, rates)

    def reading(self):
        return self._estimate() + self._accelerometer()

    def take_sample(self):
        self._filter.accept(self._proposal())
        self._samples += 1
