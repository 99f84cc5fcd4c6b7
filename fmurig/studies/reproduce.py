"""`fmurig reproduce quadrotor`: the quadrotor thesis's simulation results, from the FMUs.

Every curve is a run of a shipped system (`quadrotor_double_integrator_*` for chapters 4
and 5, `quadrotor_identified_*` for chapter 6) with its parameter sets and `--set`
overrides; nothing here integrates a model. Figures and a table go to
`results/quadrotor/`:

- Fig. 4.8 (PD) and 5.7 (Lyapunov, no integral): unit step with J at 60, 100, 140 %;
- Fig. 4.11: PD vs. PID under a step input disturbance d = 1000 (d/kp = 0.1);
- Fig. 4.12 (PID) and 5.8 (Lyapunov with integral): J at 60, 100, 140 % with that
  disturbance;
- Fig. 6.3 (PID) and 6.5 (Lyapunov): the identified plant through the IMU and estimator,
  with sensor noise;
- the integral-gain trade-off: ki = 3.84·J (Q6.11) and larger, on the step and on the
  disturbance, with the closed-loop poles of J·s³ + kd·s² + kp·s + ki.

Continuous-time references (same gains, derivative on the angle, no filter) are the
closed-loop step responses computed with scipy.signal.
"""
from pathlib import Path

import numpy as np

from fmurig.studies.metrics import recovery_time, rms, step_metrics

J, KP, KD, KI = 100.0, 10000.0, 1600.0, 384.0
DISTURBANCE, DISTURBANCE_TIME = 1000.0, 1.0
INERTIA_SETS = (("inertia_minus_40", "60 %"), ("nominal", "100 %"), ("inertia_plus_40", "140 %"))
KI_OVER_J = (3.84, 20.0, 50.0, 100.0)
THESIS_ESTIMATE = "4/(ζωn) = 0.5 s, overshoot about 5 %"


def continuous_step(kp, ki, kd, inertia, time):
    """Step response of 1/(J·s²) under u = kp·E + ki·∫E − kd·ẏ (Q4.14–4.15)."""
    from scipy import signal

    if ki:
        loop = signal.lti([kp, ki], [inertia, kd, kp, ki])
    else:
        loop = signal.lti([kp], [inertia, kd, kp])
    return signal.step(loop, T=time)[1]


def closed_loop_poles(kp, ki, kd, inertia):
    return np.roots([inertia, kd, kp, ki])


class Reproduction:
    """Runs the cases into `output/runs/` and collects the table rows."""

    def __init__(self, output, log):
        self.output, self.log = Path(output), log
        self.rows = []

    def run(self, label, system, parameter_set, stop_time, overrides=None):
        from fmurig import master

        self.log(f"running {label}")
        return master.run(system, parameter_set=parameter_set, stop_time=stop_time,
                          overrides=overrides, output=self.output / "runs" / label,
                          overwrite=True)   # the reproduction's own folder, made again

    def row(self, figure, case, **values):
        self.rows.append({"figure": figure, "case": case, **values})


def _figure(path, title, panels):
    """panels: [(axis title, [(label, time, values, style)], ylabel)]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3.2 * len(panels)), squeeze=False)
    for ax, (subtitle, curves, ylabel) in zip(axes[:, 0], panels):
        for label, time, values, style in curves:
            ax.plot(time, values, style, label=label, linewidth=1.2)
        ax.set_title(subtitle, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _inertia_figures(rep, figures):
    laws = (("pd", "quadrotor_double_integrator_pid", {"roll.ki": 0.0}, "Fig. 4.8: PD", "fig_4_8_pd_inertia"),
            ("lyapunov", "quadrotor_double_integrator_lyapunov", {"roll.ki": 0.0},
             "Fig. 5.7: Lyapunov", "fig_5_7_lyapunov_inertia"),
            ("pid", "quadrotor_double_integrator_pid", None, "PID", None))
    for law, system, overrides, title, name in laws:
        curves = []
        for parameter_set, percent in INERTIA_SETS:
            result = rep.run(f"{law}_step_{parameter_set}", system, parameter_set, 3.0, overrides)
            plant = result["Plant"]
            m = step_metrics(plant["time"], plant["phi"], 1.0)
            reference = {}
            if parameter_set == "nominal" and law != "lyapunov":
                t = plant["time"]
                exact = step_metrics(t, continuous_step(KP, 0.0 if law == "pd" else KI, KD, J, t), 1.0)
                reference = {"continuous_settling_s": exact["settling_time_s"],
                             "continuous_overshoot_pct": exact["overshoot_pct"], "thesis_estimate": THESIS_ESTIMATE}
            rep.row(title.split(":")[0] if name else "4.12 (no disturbance)", f"{law}, J at {percent}",
                    settling_2pct_s=m["settling_time_s"], overshoot_pct=m["overshoot_pct"],
                    steady_state_error=m["steady_state_error"], **reference)
            curves.append((f"J at {percent}", plant["time"], plant["phi"], "-"))
        if name:
            curves.append(("reference", curves[0][1], np.ones_like(curves[0][1]), "k:"))
            figures.append(_figure(rep.output / f"{name}.png",
                                   f"{title} on 1/(J·s²), gains for J = 100, unit step",
                                   [("roll angle", curves, "φ [rad]")]))


def _disturbance_figures(rep, figures):
    d_over_kp = DISTURBANCE / KP
    comparison = []
    for law, overrides in (("pd", {"roll.ki": 0.0}), ("pid", None)):
        result = rep.run(f"{law}_disturbance", "quadrotor_double_integrator_pid", "disturbance", 60.0, overrides)
        plant = result["Plant"]
        error = 1.0 - plant["phi"]
        at = {s: float(np.interp(s, plant["time"], error)) for s in (10.0, 60.0)}
        rep.row("4.11", f"{law}, step disturbance d = {DISTURBANCE:g} at {DISTURBANCE_TIME:g} s",
                error_at_10s=at[10.0], error_at_60s=at[60.0], d_over_kp=d_over_kp,
                recovery_to_1pct_of_d_over_kp_s=recovery_time(plant["time"], error, 0.01 * d_over_kp,
                                                               DISTURBANCE_TIME))
        comparison.append((law.upper(), plant["time"], plant["phi"], "-"))
    figures.append(_figure(rep.output / "fig_4_11_pd_vs_pid_disturbance.png",
                           "Fig. 4.11: PD vs. PID, step input disturbance (d/kp = 0.1)",
                           [("roll angle", comparison, "φ [rad]")]))
    for law, system, title, name in (("pid", "quadrotor_double_integrator_pid", "Fig. 4.12: PID",
                                      "fig_4_12_pid_inertia_disturbance"),
                                     ("lyapunov", "quadrotor_double_integrator_lyapunov",
                                      "Fig. 5.8: Lyapunov with integral", "fig_5_8_lyapunov_inertia_disturbance")):
        curves = []
        for parameter_set, percent in INERTIA_SETS:
            scale = {"60 %": 0.6, "100 %": 1.0, "140 %": 1.4}[percent]
            result = rep.run(f"{law}_disturbance_{parameter_set}", system, "disturbance", 30.0,
                             {"Plant.b_hat": 1.0 / (J * scale)})
            plant = result["Plant"]
            error = 1.0 - plant["phi"]
            rep.row(title.split(":")[0], f"{law}, J at {percent}, disturbance",
                    error_at_30s=float(error[-1]), d_over_kp=d_over_kp,
                    peak_deviation=float(np.abs(error[plant["time"] > DISTURBANCE_TIME]).max()))
            curves.append((f"J at {percent}", plant["time"], plant["phi"], "-"))
        figures.append(_figure(rep.output / f"{name}.png", f"{title}, J at 60/100/140 %, step disturbance",
                               [("roll angle", curves, "φ [rad]")]))


def _integral_gain_figure(rep, figures):
    d_over_kp = DISTURBANCE / KP
    steps, disturbed = [], []
    for ratio in KI_OVER_J:
        ki = ratio * J
        poles = closed_loop_poles(KP, ki, KD, J)
        real = poles[np.abs(poles.imag) < 1e-9].real
        pair = poles[np.abs(poles.imag) >= 1e-9]
        step = rep.run(f"ki_{ratio:g}_step", "quadrotor_double_integrator_pid", "nominal", 3.0,
                       {"roll.ki": ki})["Plant"]
        hit = rep.run(f"ki_{ratio:g}_disturbance", "quadrotor_double_integrator_pid", "disturbance", 60.0,
                      {"roll.ki": ki})["Plant"]
        m = step_metrics(step["time"], step["phi"], 1.0)
        rep.row("ki trade-off", f"PID, ki = {ratio:g}·J",
                integral_pole=float(real.min()) if len(real) else float("nan"),
                dominant_poles=f"{pair[0].real:.3g} ± {abs(pair[0].imag):.3g}j" if len(pair) else "",
                settling_2pct_s=m["settling_time_s"], overshoot_pct=m["overshoot_pct"],
                recovery_to_1pct_of_d_over_kp_s=recovery_time(hit["time"], 1.0 - hit["phi"],
                                                               0.01 * d_over_kp, DISTURBANCE_TIME))
        steps.append((f"ki = {ratio:g}·J", step["time"], step["phi"], "-"))
        disturbed.append((f"ki = {ratio:g}·J", hit["time"], hit["phi"], "-"))
    figures.append(_figure(rep.output / "integral_gain_tradeoff.png",
                           "Larger ki: faster disturbance rejection, more overshoot",
                           [("unit step", steps, "φ [rad]"),
                            ("step input disturbance d/kp = 0.1 at 1 s", disturbed, "φ [rad]")]))


def _identified_figures(rep, figures):
    runs = {}
    for law, figure, name in (("pid", "6.3", "fig_6_3_identified_pid"),
                              ("lyapunov", "6.5", "fig_6_5_identified_lyapunov")):
        result = rep.run(f"identified_{law}", f"quadrotor_identified_{law}", "nominal", 5.0)
        plant, estimate, reference = result["Plant"], result["Estimator"], result["ref_roll"]
        runs[law] = plant
        # a 5 % band: sensor noise and the type-0 loop's 1.5 % offset would exit a 2 % band
        m = step_metrics(plant["time"], plant["phi"], 0.2, step_time=0.5, threshold=0.05)
        window = (plant["time"] >= 1.5) & (plant["time"] < 2.0)
        rep.row(figure, f"{law}, identified plant, IMU noise, roll step 0.2 rad at 0.5 s",
                settling_5pct_s=m["settling_time_s"], overshoot_pct=m["overshoot_pct"],
                roll_at_2s=float(np.interp(2.0, plant["time"], plant["phi"])),
                rms_error_1_5_to_2s=rms(plant["phi"][window] - 0.2),
                rms_estimation_error=rms(estimate["phi_hat"] - plant["phi"]))
        figures.append(_figure(
            rep.output / f"{name}.png", f"Fig. {figure}: {law.upper() if law == 'pid' else 'Lyapunov'} on the "
            "identified plant (b̂ = 48, a = 1.5) with IMU noise",
            [("roll", [("φ (plant)", plant["time"], plant["phi"], "-"),
                       ("φ̂ (estimator)", estimate["time"], estimate["phi_hat"], "-"),
                       ("reference", reference["time"], reference["y"], "k:")], "[rad]"),
             ("command", [("u roll", result["roll"]["time"], result["roll"]["u"], "-")], "u [1]")]))
    rep.row("6.3 vs 6.5", "max |φ_PID − φ_Lyapunov|, stepped references, same noise (Q6.14–6.15: one law)",
            max_difference=float(np.abs(runs["pid"]["phi"] - runs["lyapunov"]["phi"]).max()))


def _write_table(rows, output):
    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    csv_path = output / "table.csv"
    with open(csv_path, "w") as handle:
        handle.write(",".join(columns) + "\n")
        for row in rows:
            handle.write(",".join(_cell(row.get(c, ""), csv=True) for c in columns) + "\n")
    md_path = output / "table.md"
    lines = ["| figure | case | measured |", "|---|---|---|"]
    for row in rows:
        measured = "; ".join(f"{k} = {_cell(v)}" for k, v in row.items() if k not in ("figure", "case"))
        lines.append(f"| {row['figure']} | {row['case']} | {measured} |")
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def _cell(value, csv=False):
    if isinstance(value, float):
        return repr(value) if csv else f"{value:.4g}"
    text = str(value)
    return f'"{text}"' if csv and ("," in text or " " in text) else text


def quadrotor(output=None, log=print):
    """Run every case; returns (figure paths, table csv, table md)."""
    from fmurig.master import require

    require("matplotlib", "reproduce's figures")
    require("scipy", "reproduce's step responses")
    from fmurig.master import RESULTS

    output = Path(output) if output else RESULTS / "quadrotor"
    output.mkdir(parents=True, exist_ok=True)
    rep, figures = Reproduction(output, log), []
    _inertia_figures(rep, figures)
    _disturbance_figures(rep, figures)
    _integral_gain_figure(rep, figures)
    _identified_figures(rep, figures)
    csv_path, md_path = _write_table(rep.rows, output)
    return figures, csv_path, md_path
