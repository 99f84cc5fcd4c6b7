"""(c) Cost of one communication step of each flagship FMU through FMI (set the inputs,
doStep, get the outputs, as the master does with prepared calls), and of the model work
alone for the gimbal (its plant module's step), best of seven rounds of 2000 steps."""
import tempfile
import time
from pathlib import Path

COMPONENTS = {"Target": [], "PanTilt": ["u1", "u2", "target_x", "target_y", "target_z"],
              "Camera": ["los_x", "los_y", "los_z"], "Encoder": ["angle"], "RateGyro": ["rate"],
              "FuzzyPursuit": ["e_az", "e_el", "u1", "u2"],
              "RateStabilizer": ["wd_z2", "wd_x2", "w2z_meas", "w2x_meas", "beta_meas"]}
ROUNDS, STEPS = 7, 2000


def _fmu_step(fmu, inputs, h):
    from fmpy import read_model_description

    from orchestrator.fmi import FmuInstance
    from orchestrator.master import unpacked_fmu

    md = read_model_description(str(fmu))
    variables = {v.name: v for v in md.modelVariables}
    instance = FmuInstance(md, unpacked_fmu(fmu, str(fmu)), fmu.stem)
    instance.fmu.setupExperiment(startTime=0.0)
    instance.fmu.enterInitializationMode()
    instance.fmu.exitInitializationMode()
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    read, step = instance.reader("Real", outputs), instance.stepper()
    write = instance.writer("Real", [variables[n].valueReference for n in inputs]) if inputs else None
    values = [float(variables[n].start) for n in inputs]
    best, t = float("inf"), 0.0
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for _ in range(STEPS):
            if write:
                write(values)
            step(t, h)
            read()
            t += h
        best = min(best, (time.perf_counter() - start) / STEPS)
    instance.close()
    return best


def _plant_step(h):
    from plants.pantilt import dynamics

    plant = dynamics.PanTiltPlant(dynamics.Gimbal(), dynamics.BaseMotion(), [0.0] * 6)
    best, t = float("inf"), 0.0
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for _ in range(STEPS):
            plant.step(t, h, 1.0, 0.5)
            t += h
        best = min(best, (time.perf_counter() - start) / STEPS)
    return best


def measure(log=print):
    from orchestrator.api import ROOT

    rows = []
    for name, inputs in COMPONENTS.items():
        h = 0.04 if name in ("Camera", "FuzzyPursuit") else 0.001
        cost = _fmu_step(ROOT / "fmus" / f"{name}.fmu", inputs, h)
        note = ""
        if name == "PanTilt":
            model = _plant_step(h)
            note = f"model alone {model * 1e6:.1f} µs, FMI wrapper {(cost - model) * 1e6:.1f} µs"
        rows.append((f"(c) {name}: set + doStep + get, one step of {h * 1e3:g} ms", f"{cost * 1e6:.1f} µs", note))
        log(f"  {rows[-1][0]:<52} {rows[-1][1]:>10}  {note}")
    return rows
