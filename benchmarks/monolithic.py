"""The flagship as one Python loop over the model modules: the same laws,
parameters and schedule as `pantilt_gyro_fuzzy` on `ship` under the default feedthrough
semantics, no FMI. Its time is the models' own cost; the orchestrator's time over it is
the price of FMI and orchestration (target ≤ 1.2).

Schedule, h = 1 ms, Δ1 = 40 ms: at t_k the target, the line of sight, the encoder and the
gyros are evaluated (direct feedthrough), the camera every Δ1; FuzzyPursuit (every Δ1)
and RateStabilizer (every tick) compute from those and their outputs apply one of their
own steps later; the gimbal integrates over [t_k, t_k + h] with the voltages computed at
t_{k−1}.
"""
import math

from fmurig.models.controllers.fuzzy_pursuit.mamdani import PursuitAxis
from fmurig.models.controllers.gains import fuzzy_gains
from fmurig.models.controllers.pid import DiscretePID
from fmurig.models.plants.camera.vision import angular_errors
from fmurig.models.plants.encoder.quantization import encoder_reading
from fmurig.models.plants.pantilt import dynamics
from fmurig.models.plants.prescribed import Prescribed

H, OUTER, RHO, U_L, SLOTS, M2, M3 = 1e-3, 40, 0.3, 12.0, 4096, 2.0, 0.08   # the shipped pursuit gains


def flagship(stop):
    """Run `stop` s; returns the list of (α, β) at every tick."""
    gimbal = dynamics.Gimbal()
    base = dynamics.BaseMotion(roll=Prescribed(amp=math.radians(10.0), freq=0.2),
                               pitch=Prescribed(amp=math.radians(5.0), freq=0.15))
    plant = dynamics.PanTiltPlant(gimbal, base, [0.0] * 6)
    target = (Prescribed(amp=2.0, freq=0.05), Prescribed(offset=10.0), Prescribed(amp=0.5, freq=0.1))
    m1, _, _ = fuzzy_gains(RHO, OUTER * H)
    pursuit = {"az": PursuitAxis(m1, M2, M3, -1.0), "el": PursuitAxis(m1, M2, M3, 1.0)}
    pids = (DiscretePID(10.0, 100.0, 0.0, U_L), DiscretePID(10.0, 100.0, 0.0, U_L))
    wd, wd_next, u, frame = (0.0, 0.0), None, (0.0, 0.0), None
    trajectory = []
    for k in range(round(stop / H) + 1):
        t = k * H
        alpha, beta, ad, bd = plant.state[:4]
        trajectory.append((alpha, beta))
        point = tuple(s.evaluate(t)[0] for s in target)
        position, transform = base.pose(t)
        los = dynamics.line_of_sight(gimbal, alpha, beta, position, transform, point)
        beta_meas = encoder_reading(beta, SLOTS)
        w2x, _, w2z = dynamics.body2_rates(alpha, beta, ad, bd, base.rates(t)[0])
        if k % OUTER == 0:
            if wd_next is not None:
                wd = wd_next
            frame = angular_errors(los, RHO, RHO)
            e_az, e_el, seen = frame
            if seen:
                wd_next = (pursuit["az"].update(e_az, -u[0] / U_L, OUTER * H),
                           pursuit["el"].update(e_el, u[1] / U_L, OUTER * H))
            else:
                for axis in pursuit.values():
                    axis.reset()
                wd_next = (0.0, 0.0)
        if frame[2]:
            cos_beta = max(math.cos(beta_meas), math.cos(math.radians(80.0)))
            computed = (pids[0].update((wd[0] - w2z) / cos_beta, H), pids[1].update(wd[1] - w2x, H))
        else:
            for pid in pids:
                pid.reset()
            computed = (0.0, 0.0)
        plant.step(t, H, *u)
        u = computed
    return trajectory
