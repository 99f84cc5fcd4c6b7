"""(c) Cost of one communication step of each flagship FMU — set its inputs, doStep, get
its outputs — measured by the master's own clock inside the flagship run (the wall time
of each component's FMI calls, `component_wall_time` in run.json; best of three 20 s
runs), against the model work alone for the gimbal: its plant module's step plus the
outputs it computes (line of sight, body-2 rates) with the ship's base motion. What the
components' calls do not account for is the stepping loop's own time and recording."""
import json
import math
import tempfile
import time
from pathlib import Path

ROUNDS, STEPS = 7, 2000


def _flagship_costs(stop=20.0, repeats=3):
    """{component: best seconds per step}, and the best run's wall time."""
    import orchestrator

    best, wall = {}, float("inf")
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="fmurig_bench_costs_") as output:
            orchestrator.run("pantilt_gyro_fuzzy", parameter_set="ship", stop_time=stop, output=output,
                             format="parquet")
            meta = json.loads((Path(output) / "run.json").read_text())
        wall = min(wall, meta["wall_time"])
        for name, seconds in meta["component_wall_time"].items():
            steps = round(stop / meta["step_sizes"][name])
            best[name] = min(best.get(name, float("inf")), seconds / steps)
    return best, wall, meta["step_sizes"]


def _gimbal_model_step(h=1e-3):
    """The PanTilt FMU's model work per step, without FMI: plant step and outputs."""
    from plants.pantilt import dynamics
    from plants.prescribed import Prescribed

    base = dynamics.BaseMotion(roll=Prescribed(amp=math.radians(10.0), freq=0.2),
                               pitch=Prescribed(amp=math.radians(5.0), freq=0.15))
    plant = dynamics.PanTiltPlant(dynamics.Gimbal(), base, [0.0] * 6)
    target = (0.0, 10.0, 0.0)
    best, t = float("inf"), 0.0
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for _ in range(STEPS):
            plant.step(t, h, 1.0, 0.5)
            t += h
            alpha, beta, ad, bd = plant.state[:4]
            position, transform = base.pose(t)
            dynamics.line_of_sight(plant.gimbal, alpha, beta, position, transform, target)
            dynamics.body2_rates(alpha, beta, ad, bd, plant.base_rates(t)[0])
        best = min(best, (time.perf_counter() - start) / STEPS)
    return best


def measure(log=print):
    costs, wall, step_sizes = _flagship_costs()
    ticks = round(20.0 / 1e-3)
    rows = []
    for name, cost in costs.items():
        note = ""
        if name == "PanTilt":
            model = _gimbal_model_step()
            note = f"model alone {model * 1e6:.1f} µs, FMI and wrapper {(cost - model) * 1e6:.1f} µs"
        rows.append((f"(c) {name}: set + doStep + get, one step of {step_sizes[name] * 1e3:g} ms",
                     f"{cost * 1e6:.1f} µs", note))
    per_tick = sum(cost * 1e-3 / step_sizes[name] for name, cost in costs.items())
    rows.append(("(c) all components, per 1 ms tick", f"{per_tick * 1e6:.1f} µs",
                 f"of {wall / ticks * 1e6:.1f} µs per tick in the run"))
    rows.append(("(c) stepping loop, recording, start-up, per tick", f"{(wall / ticks - per_tick) * 1e6:.1f} µs",
                 "the run's wall time less the components' calls"))
    for a, b, c in rows:
        log(f"  {a:<52} {b:>10}  {c}")
    return rows
