"""(c) Cost of one communication step of each flagship FMU — set its inputs, doStep, get
its outputs — measured by the master's own clock inside the flagship run (the wall time
of each component's FMI calls, `component_wall_time` in run.json), against the model work
alone: the same laws called directly as the monolithic loop calls them (for the gimbal its
plant module's step and the outputs it computes, line of sight and body-2 rates, with the
ship's base motion, driven by the voltages and target the run recorded). Best of three
rounds, runs and direct calls interleaved. What the components' calls do not account for
is the stepping loop's own time and recording."""
import math
import tempfile
import time

ROUNDS, STEPS, STOP = 3, 2000, 20.0


def _flagship_run():
    """({component: seconds per step}, wall time, step sizes, {recorded table: columns})."""
    from fmurig import master

    with tempfile.TemporaryDirectory(prefix="fmurig_bench_costs_") as output:
        result = master.run("pantilt_gyro_fuzzy", parameter_set="ship", stop_time=STOP, output=output,
                            format="parquet")
        meta = result.metadata
        recorded = {"u": result["RateStabilizer"], "target": result["Target"], "camera": result["Camera"]}
    costs = {name: seconds / round(STOP / meta["step_sizes"][name])
             for name, seconds in meta["component_wall_time"].items()}
    return costs, meta["wall_time"], meta["step_sizes"], recorded


def _per_call(call):
    start = time.perf_counter()
    for _ in range(STEPS):
        call()
    return (time.perf_counter() - start) / STEPS


def _gimbal(recorded, h=1e-3):
    """The PanTilt FMU's model work per step (plant step and outputs), along the run."""
    from fmurig.models.plants.pantilt import dynamics
    from fmurig.models.plants.prescribed import Prescribed

    base = dynamics.BaseMotion(roll=Prescribed(amp=math.radians(10.0), freq=0.2),
                               pitch=Prescribed(amp=math.radians(5.0), freq=0.15))
    plant = dynamics.PanTiltPlant(dynamics.Gimbal(), base, [0.0] * 6)
    u, target = recorded["u"], recorded["target"]
    clock = [0]

    def step():
        k = clock[0] % (len(u["u1"]) - 1)
        t = k * h
        plant.step(t, h, float(u["u1"][k]), float(u["u2"][k]))
        clock[0] += 1
        alpha, beta, ad, bd = plant.state[:4]
        position, transform = base.pose(t + h)
        point = (float(target["x"][k + 1]), float(target["y"][k + 1]), float(target["z"][k + 1]))
        dynamics.line_of_sight(plant.gimbal, alpha, beta, position, transform, point)
        dynamics.body2_rates(alpha, beta, ad, bd, plant.base_rates(t + h)[0])
    return step


def _laws(recorded):
    """{component: one step of its model work, called directly}."""
    from fmurig.models.controllers.fuzzy_pursuit.mamdani import PursuitAxis
    from fmurig.models.controllers.gains import fuzzy_gains
    from fmurig.models.controllers.pid import DiscretePID
    from fmurig.models.plants.camera.vision import angular_errors
    from fmurig.models.plants.encoder.quantization import encoder_reading
    from fmurig.models.plants.prescribed import Prescribed
    from fmurig.models.plants.rate_gyro.gyro import quantize

    target = (Prescribed(amp=2.0, freq=0.05), Prescribed(offset=10.0), Prescribed(amp=0.5, freq=0.1))
    m1, _, _ = fuzzy_gains(0.3, 0.04)
    pursuit = (PursuitAxis(m1, 2.0, 0.08, -1.0), PursuitAxis(m1, 2.0, 0.08, 1.0))   # the shipped gains
    camera, u = recorded["camera"], recorded["u"]
    frames = [(float(camera["e_az"][j]), float(camera["e_el"][j]), float(u["u1"][40 * j]) / 12.0,
               float(u["u2"][40 * j]) / 12.0) for j in range(len(camera["e_az"])) if camera["in_view"][j]]
    frame = [0]

    def pursue():
        e_az, e_el, s1, s2 = frames[frame[0] % len(frames)]
        frame[0] += 1
        return pursuit[0].update(e_az, -s1, 0.04), pursuit[1].update(e_el, s2, 0.04)

    pids = (DiscretePID(10.0, 100.0, 0.0, 12.0), DiscretePID(10.0, 100.0, 0.0, 12.0))
    return {
        "Target": lambda: [signal.evaluate(0.3)[0] for signal in target],
        "PanTilt": _gimbal(recorded),
        "Camera": lambda: angular_errors((0.05, 10.0, -0.02), 0.3, 0.3),
        "enc_beta": lambda: encoder_reading(0.123, 4096),
        "gyro_x2": lambda: quantize(0.2 + 0.0, 0.0),
        "gyro_z2": lambda: quantize(0.2 + 0.0, 0.0),
        "FuzzyPursuit": pursue,
        "RateStabilizer": lambda: (pids[0].update((0.1 - 0.05) / max(math.cos(0.2), math.cos(1.396)), 1e-3),
                                   pids[1].update(0.02, 1e-3)),
    }


def measure(log=print):
    costs, models, walls = {}, {}, []
    for _ in range(ROUNDS):
        run_costs, wall, step_sizes, recorded = _flagship_run()
        walls.append(wall)
        for name, cost in run_costs.items():
            costs[name] = min(costs.get(name, float("inf")), cost)
        for name, law in _laws(recorded).items():
            models[name] = min(models.get(name, float("inf")), _per_call(law))
    wall, ticks = min(walls), round(STOP / 1e-3)
    rows = []
    for name, cost in costs.items():
        rows.append((f"(c) {name}: set + doStep + get, one step of {step_sizes[name] * 1e3:g} ms",
                     f"{cost * 1e6:.1f} µs",
                     f"model alone {models[name] * 1e6:.1f} µs, FMI and wrapper {(cost - models[name]) * 1e6:.1f} µs"))
    per_tick = sum(cost * 1e-3 / step_sizes[name] for name, cost in costs.items())
    rows.append(("(c) all components, per 1 ms tick", f"{per_tick * 1e6:.1f} µs",
                 f"of {wall / ticks * 1e6:.1f} µs per tick in the run"))
    rows.append(("(c) stepping loop, recording, start-up, per tick", f"{(wall / ticks - per_tick) * 1e6:.1f} µs",
                 "the run's wall time less the components' calls"))
    for a, b, c in rows:
        log(f"  {a:<52} {b:>10}  {c}")
    return rows
