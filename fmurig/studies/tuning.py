"""`fmurig design` and `fmurig tune ziegler-nichols`: the thesis's gain design (P3 §3.2.2.1).

The ultimate-gain experiment runs on the FMUs themselves: one axis at a time, with the
other axis's gains, the base motion and the target motion zeroed, a P gain on the
axis, and an initial offset to start the motion. For each trial gain the oscillation
of the measured signal is summarized by its growth rate σ (slope of the log of its
successive peak amplitudes): σ < 0 decays, σ > 0 grows. The gain is doubled until σ
changes sign, then the bracket is narrowed by regula falsi on σ; kc is where σ = 0 and
Tc the mean peak-to-peak period there. Table P3.1 turns (kc, Tc) into gains.
"""
import math
from math import isfinite
from pathlib import Path

import numpy as np

from fmurig.master import InputError

# controller FMU -> (gain suffix per axis); all three follow P3.9 with kp/ki/kd<suffix>
AXIS_SUFFIX = {"az": "1", "el": "2"}
PID_CONTROLLERS = ("VisionPID", "JointPID", "RateStabilizer")


def growth_rate(time, signal, skip=0.0):
    """(σ, period) of an oscillating signal from its successive maxima after `skip`."""
    keep = time >= skip
    t, x = time[keep], signal[keep] - np.mean(signal[keep])
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1] and x[i] > 0]
    if len(peaks) < 3:
        return None, None
    amplitudes = np.array([x[i] for i in peaks])
    times = np.array([t[i] for i in peaks])
    sigma = np.polyfit(times, np.log(amplitudes), 1)[0]
    return sigma, float(np.mean(np.diff(times)))


def _controller(system_description):
    from fmurig.master import model_description

    for component in system_description.components.values():
        model = model_description(component).modelName
        if model in PID_CONTROLLERS:
            return component.name
    raise InputError("the system has no PID controller to tune "
                     f"(one of {', '.join(PID_CONTROLLERS)})")


def experiment_overrides(description, controller, axis, kp, offset):
    """Overrides for one trial: P gain on `axis`, the other axis off, base and target still."""
    own, other = AXIS_SUFFIX[axis], AXIS_SUFFIX["el" if axis == "az" else "az"]
    kp, offset = float(kp), float(offset)
    sets = {f"{controller}.kp{own}": kp, f"{controller}.ki{own}": 0.0, f"{controller}.kd{own}": 0.0,
            f"{controller}.kp{other}": 0.0, f"{controller}.ki{other}": 0.0, f"{controller}.kd{other}": 0.0}
    names = description.components
    if "PanTilt" in names:
        for prefix in ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw"):
            sets.update({f"PanTilt.{prefix}_{name}": 0.0 for name in ("amp", "rate", "step_amp")})
        sets[f"PanTilt.{'alpha' if axis == 'az' else 'beta'}_0"] = offset
    if "Target" in names:
        for coordinate in "xyz":
            sets.update({f"Target.{coordinate}_{name}": 0.0 for name in ("amp", "rate", "step_amp")})
    return sets


def _measured(plan, measure):
    """(component, variable) of `--measure COMPONENT.VARIABLE`, an output the run records."""
    component, _, variable = measure.partition(".")
    found = next((c for c in plan.components if c.name == component), None)
    if found is None:
        raise InputError(f"--measure '{measure}': the system has no component '{component}' "
                         f"(components: {', '.join(c.name for c in plan.components)})")
    if variable not in {v.name for v in found.recorded}:
        raise InputError(f"--measure '{measure}': not an output of '{component}' "
                         f"(outputs: {', '.join(v.name for v in found.recorded) or 'none'})")
    return component, variable


def ziegler_nichols_experiment(system, axis, measure=None, duration=10.0, start_gain=1.0,
                               offset=0.02, tolerance=0.002, parameter_set=None, log=print):
    """(kc, Tc, trials) of the ultimate-gain experiment on `system`."""
    from fmurig import master
    import tempfile
    from fmurig.master import load_system

    if axis not in AXIS_SUFFIX:
        raise InputError(f"--axis '{axis}': choose az or el")
    for option, value in (("--duration", duration), ("--start-gain", start_gain)):
        if not (isinstance(value, (int, float)) and isfinite(value) and value > 0):
            raise InputError(f"{option} {value}: must be a positive finite number")
    if not (isinstance(offset, (int, float)) and isfinite(offset)):
        raise InputError(f"--offset {offset}: must be a finite number of radians")
    from fmurig.master import resolve_system
    path = resolve_system(system)
    with tempfile.TemporaryDirectory(prefix="fmurig_tune_") as temp:
        description = load_system(path, temp)
        controller = _controller(description)
        measure = measure or f"PanTilt.{'alpha' if axis == 'az' else 'beta'}"
        component, variable = _measured(master.build_plan(description, parameter_set, stop_time=duration),
                                        measure)
        trials = []

        def trial(kp):
            result = master.run(path, parameter_set=parameter_set, stop_time=duration,
                                overrides=experiment_overrides(description, controller, axis, kp, offset),
                                output=Path(temp) / f"trial{len(trials)}")
            table = result[component]
            sigma, period = growth_rate(table["time"], table[variable], skip=duration / 5)
            trials.append((kp, sigma, period))
            growth = "no growth rate (the signal does not oscillate)" if sigma is None else \
                f"growth rate {round(sigma, 5)} 1/s"
            log(f"  kp = {kp:.6g}: {growth}, " + ("no period" if period is None else f"period {round(period, 5)} s"))
            return sigma, period

        low = high = None
        kp = start_gain
        for _ in range(30):
            sigma, _ = trial(kp)
            if sigma is None or sigma < 0:
                low = (kp, sigma if sigma is not None else -1.0)
                kp *= 2.0
            else:
                high = (kp, sigma)
                if low is not None:
                    break
                kp /= 2.0
        if low is None or high is None:
            raise InputError("no sustained oscillation found: the loop stays stable or unstable "
                             "for every gain tried")
        period = None
        for _ in range(40):
            (k0, s0), (k1, s1) = low, high
            kp = k1 - s1 * (k1 - k0) / (s1 - s0) if s1 != s0 else 0.5 * (k0 + k1)
            kp = min(max(kp, k0 + 0.1 * (k1 - k0)), k1 - 0.1 * (k1 - k0))
            sigma, period = trial(kp)
            if sigma is None or sigma < 0:
                low = (kp, sigma if sigma is not None else -1.0)
            else:
                high = (kp, sigma)
            if (high[0] - low[0]) <= tolerance * high[0]:
                break
        (k0, s0), (k1, s1) = low, high
        kc = float(k1 - s1 * (k1 - k0) / (s1 - s0))
        periods = [p for k, s, p in trials if p is not None and abs(k - kc) <= 0.05 * kc]
        tc = float(np.mean(periods)) if periods else period
        return kc, float(tc), controller, trials


def write_parameter_set(path, name, values):
    """An .ssv parameter set of Real values named `component.variable`; non-finite values
    are refused, and any name is written as well-formed XML."""
    from xml.sax.saxutils import quoteattr

    bad = [f"{key} = {v}" for key, v in values.items() if not isfinite(float(v))]
    if bad:
        raise InputError(f"--write {path}: the design gives non-finite values ({', '.join(bad)}): nothing written")
    if not name or any(ord(c) < 32 for c in name):
        raise InputError(f"--name {name!r}: a parameter set needs a name without control characters")
    body = "".join(f'    <ssv:Parameter name={quoteattr(key)}><ssv:Real value="{float(v)!r}"/></ssv:Parameter>\n'
                   for key, v in values.items())
    Path(path).write_text('<?xml version="1.0" encoding="UTF-8"?>\n'
                          '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                          f'version="1.0" name={quoteattr(name)}>\n  <ssv:Parameters>\n{body}  </ssv:Parameters>\n'
                          '</ssv:ParameterSet>\n')
    return Path(path)


def _positive(**numbers):
    """Refuse a design number that is given but not a positive finite number."""
    for option, value in numbers.items():
        if value is not None and not (isfinite(value) and value > 0):
            raise InputError(f"--{option.replace('_', '-')} {value:g}: must be a positive finite number")


def axis_gains(controller, axis, gains):
    """{component.variable: value} of (kp, ki, kd) for one pan-tilt axis of `controller`."""
    return {f"{controller}.{g}{AXIS_SUFFIX[axis]}": v for g, v in zip(("kp", "ki", "kd"), gains)}


def design_table(kc=None, tc=None, rho=None, outer_step=None):
    """Lines of the thesis's design formulas for the numbers given."""
    from fmurig.models.controllers.gains import ZIEGLER_NICHOLS, fuzzy_gains, ziegler_nichols

    _positive(kc=kc, tc=tc, rho=rho, outer_step=outer_step)
    lines = []
    if kc is not None and tc is not None:
        lines.append(f"Ziegler-Nichols (Table P3.1), kc = {kc:g}, Tc = {tc:g} s:")
        lines.append(f"  {'type':<5} {'kp':>12} {'ki':>12} {'kd':>12}")
        for kind in ZIEGLER_NICHOLS:
            kp, ki, kd = ziegler_nichols(kc, tc, kind)
            lines.append(f"  {kind:<5} {kp:12.6g} {ki:12.6g} {kd:12.6g}")
    if rho is not None and outer_step is not None:
        m1, m2, m3 = fuzzy_gains(rho, outer_step)
        lines.append(f"Fuzzy gains (P3.46-3.54), rho = {rho:g} rad, outer step = {outer_step:g} s:")
        lines.append(f"  e_M = {rho:g} rad, de_M = {rho / (4 * outer_step):g} rad/s, "
                     f"wd_inc_M = {m3:g} rad/s")
        lines.append(f"  M1 = {m1:g} 1/rad, M2 = {m2:g} s/rad, M3 = {m3:g} rad/s")
    if not lines:
        raise InputError("give --kc and --tc (Ziegler-Nichols) and/or --rho and --outer-step (fuzzy)")
    return lines


def attitude_gains(law, wn, zeta, J=None, b_hat=None):
    """(J, the law's gains) of the quadrotor design formulas (docs/attitude_control.md)."""
    from fmurig.models.controllers.attitude.design import inertia, lyapunov_gains, pid_gains

    if wn is None or zeta is None:
        raise InputError(f"design {law}: give --wn and --zeta")
    _positive(wn=wn, zeta=zeta, J=J, b_hat=b_hat)
    try:
        J = inertia(J, b_hat)
    except ValueError:
        raise InputError(f"design {law}: give exactly one of --J and --b-hat") from None
    return J, pid_gains(wn, zeta, J) if law == "pid" else lyapunov_gains(wn, zeta, J)


def attitude_parameters(law, J, gains, components):
    """{component.variable: value} setting the FMU parameters of `law` on each component."""
    names = ("kp", "ki", "kd") if law == "pid" else ("p11", "p22", "ki")
    values = {}
    for component in components:
        if law == "lyapunov":
            values[f"{component}.J"] = J
        values.update({f"{component}.{n}": gains[n] for n in names})
    return values


def attitude_design(law, wn, zeta, J=None, b_hat=None):
    """Lines of the quadrotor design formulas (docs/attitude_control.md) for one attitude law."""
    from fmurig.models.controllers.attitude.design import settling_times

    J, gains = attitude_gains(law, wn, zeta, J, b_hat)
    settle = settling_times(wn, zeta)
    lines = [f"{law} design, wn = {wn:g} rad/s, zeta = {zeta:g}, J = {J:.6g}"
             + (f" (1/b_hat, b_hat = {b_hat:g})" if b_hat is not None else "") + ":"]
    lines += [f"  {name} = {value:.6g}" for name, value in gains.items()]
    lines.append(f"  settling time 4/(zeta wn) = {settle['2%']:.4g} s (2 %), "
                 f"3/(zeta wn) = {settle['5%']:.4g} s (5 %)")
    return lines


def tune_summary(kc, tc):
    return design_table(kc, tc) + [f"  (ultimate gain kc = {kc:.6g}, period Tc = {tc:.6g} s, "
                                   f"ultimate frequency {2 * math.pi / tc:.6g} rad/s)"]
