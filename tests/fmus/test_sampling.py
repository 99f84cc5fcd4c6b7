"""Rates inside the FMUs: every sampled FMU samples on its own clock whatever
steps its host makes, so a single-rate host runs the thesis's system.

References: the control laws and the noise generator called directly at the instants
t0 + n·T (for the FMUs driven by FMPy with steps of 0.3·T, 2.5·T and a rounding residue
of 1e-13 s); an independent single-rate FMPy master (tests/single_rate_host.py) and
libcosim without step-size hints, against `fmurig run` on every shipped archive."""
import random
import zipfile

import numpy as np
import pytest
from lxml import etree

from fmurig import master
from fmurig.models.controllers.attitude.laws import AttitudePID
from fmurig.fmu.sampling import SampleClock
from libcosim_runner import run_libcosim
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmurig.master import ssp
from fmurig.master.errors import InputError
from fmurig.master.plan import build_plan
from single_rate_host import run_single_rate

T = 0.002


class Instance:
    """One FMU through FMPy's FMI 2.0 calls."""

    def __init__(self, path):
        self.md = read_model_description(str(path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)), instanceName="x",
                             modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, name, value):
        v = self.variables[name]
        getattr(self.fmu, f"set{v.type}")([v.valueReference], [value])

    def get(self, name):
        v = self.variables[name]
        return getattr(self.fmu, f"get{v.type}")([v.valueReference])[0]

    def initialize(self):
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, time, step):
        return self.fmu.doStep(time, step)

    def outputs(self):
        return {n: self.get(n) for n, v in self.variables.items() if v.causality == "output"}

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_the_clock_takes_each_instant_once_whatever_the_steps():
    for step in (0.3 * T, T, 2.5 * T, 0.7 * T):
        clock, time, taken = SampleClock(1.0, T), 1.0, []
        while time < 1.0 + 40 * T - 1e-12:
            taken.append(clock.take(time, step))
            time += step
        # the instants each step takes are exactly those in [t, t + h)
        starts = 1.0 + step * np.arange(len(taken))
        expected = [int(np.ceil((s + step - 1.0) / T - 1e-6)) - int(np.ceil((s - 1.0) / T - 1e-6))
                    for s in starts]
        assert taken == expected, step


def test_a_rounding_residue_takes_no_sample():
    clock = SampleClock(0.0, T)
    time = 0.0
    for _ in range(500):
        assert clock.take(time, T) == 1
        time += T                      # accumulated: 0.9999999999999... after 500 steps
    assert clock.take(time, 1.0 - time + 1e-13) == 0
    assert clock.landed and clock.take(1.0, T) == 1     # the step ended on instant 500


def _drive(fmu_dir, name, steps, inputs, parameters=()):
    """Step the built FMU `name` through FMPy with `steps`; before each step set the
    inputs `inputs(t)`; returns [(t_end, {output: value})] read after each step."""
    fmu = Instance(fmu_dir / f"{name}.fmu")
    for variable, value in parameters:
        fmu.set(variable, value)
    fmu.initialize()
    time, read = 0.0, []
    for step in steps:
        for variable, value in inputs(time).items():
            fmu.set(variable, value)
        fmu.step(time, step)
        time += step
        read.append((time, fmu.outputs()))
    fmu.free()
    return read


def _reference_pid(steps, angle, ref=0.1):
    """AttitudePID (Q4.20–4.25) at the instants n·T from the angle the host set last at or
    before each instant; the output of instant n shown from instant n + 1 on."""
    law = AttitudePID(100.0 / 48.0, 3.84 / 48.0, 16.0 / 48.0, 0.005, 1.0, False)
    points = np.concatenate([[0.0], np.cumsum(steps)])
    shown, results, n = [], [], 0
    for end in points[1:]:
        while n * T < end - 1e-9:
            held = angle(points[np.searchsorted(points, n * T + 1e-9) - 1])
            results.append(law.update(ref, held, 0.0, T))
            n += 1
        published = [r for i, r in enumerate(results) if (i + 1) * T <= end + 1e-9]
        shown.append(published[-1] if published else 0.0)
    return shown


@pytest.mark.parametrize("ratio", [0.3, 2.5, 1.0])
def test_a_controller_samples_at_its_instants_whatever_the_host_steps(fmu_dir, ratio):
    steps = [ratio * T] * round(0.2 / (ratio * T))
    angle = lambda t: 0.05 * np.sin(7.0 * t)  # noqa: E731
    read = _drive(fmu_dir, "AttitudePID", steps, lambda t: {"ref": 0.1, "angle": angle(t)})
    expected = _reference_pid(steps, angle)
    assert max(abs(r[1]["u"] - e) for r, e in zip(read, expected)) <= 1e-12
    changes = sum(1 for a, b in zip(read, read[1:]) if a[1]["u"] != b[1]["u"])
    assert changes >= (0.2 / T - 2) * (1 if ratio <= 1 else 1 / 2.5) - 1


def test_an_extra_step_of_1e_13_s_changes_no_controller_output(fmu_dir):
    for name, inputs in (("AttitudePID", {"ref": 0.1, "angle": 0.02}),
                         ("AttitudeLyapunov", {"ref": 0.1, "angle": 0.02}),
                         ("JointPID", {"alpha_meas": 0.01}), ("VisionPID", {"e_az": 0.01}),
                         ("RateStabilizer", {"w2z_meas": 0.01}),
                         ("Pointing", {"e_az": 0.01}), ("FuzzyPursuit", {"e_az": 0.01})):
        fmu = Instance(fmu_dir / f"{name}.fmu")
        period = float(fmu.variables["sample_period"].start)
        fmu.initialize()
        time = 0.0
        for _ in range(10):
            for variable, value in inputs.items():
                fmu.set(variable, value)
            fmu.step(time, period)
            time += period
        before = fmu.outputs()
        fmu.step(time, 1e-13)
        assert fmu.outputs() == before, name
        fmu.free()


@pytest.mark.parametrize("ratio", [0.3, 2.5])
def test_a_sensor_reads_at_its_instants_with_one_noise_draw_each(fmu_dir, ratio):
    period, level, bias, seed = 0.001, 0.01, 0.002, 11
    steps = [ratio * period] * round(0.05 / (ratio * period))
    rate = lambda t: 0.3 * np.cos(5.0 * t)  # noqa: E731
    read = _drive(fmu_dir, "RateGyro", steps, lambda t: {"rate": rate(t)},
                  parameters=[("noise_type", 1), ("noise_level", level), ("bias", bias), ("seed", seed)])
    rng = random.Random(seed)
    points = np.concatenate([[0.0], np.cumsum(steps)])
    n, last = 0, None
    for end, outputs in read:
        while n * period < end - 1e-9:           # the reading of instant n, noise draw n
            held = rate(points[np.searchsorted(points, n * period + 1e-9) - 1])
            last = held + bias + rng.uniform(-level, level)
            n += 1
        assert outputs["rate_meas"] == pytest.approx(last, abs=1e-15)


def test_a_sensor_at_an_instant_shows_the_inputs_set_there(fmu_dir):
    fmu = Instance(fmu_dir / "Encoder.fmu")
    fmu.initialize()
    for k in range(3):
        fmu.set("angle", 0.1 * k)
        assert fmu.outputs()["angle_meas"] == pytest.approx(0.1 * k, abs=2 * np.pi / 1024)
        fmu.step(k * 0.001, 0.0004)
        fmu.set("angle", 5.0)                    # between instants: the reading holds
        assert fmu.outputs()["angle_meas"] == pytest.approx(0.1 * k, abs=2 * np.pi / 1024)
        fmu.step(k * 0.001 + 0.0004, 0.0006)
    fmu.free()


# -- the master: a component's step is its sample period ---------------------------------
def test_a_step_size_sets_the_sample_period_and_a_sample_period_sets_the_step(fmu_dir, tmp_path):
    system = ssp.load(fmu_dir / "pantilt_vision_pid.ssp", tmp_path)
    plan = build_plan(system, stop_time=0.2, step_sizes={"Camera": 0.02, "VisionPID": 0.02})
    camera = next(c for c in plan.components if c.name == "Camera")
    assert camera.step_multiple == 20 and camera.start_values["sample_period"] == 0.02
    plan = build_plan(system, stop_time=0.2, overrides={"Camera.sample_period": 0.008})
    camera = next(c for c in plan.components if c.name == "Camera")
    assert camera.step_multiple == 8
    with pytest.raises(InputError, match=r"component 'Camera': sample_period 0.0015 s is not a "
                                         r"multiple of the base step 0.001 s"):
        build_plan(system, stop_time=0.2, overrides={"Camera.sample_period": 0.0015})


def test_every_shipped_hint_is_the_fmus_own_period(fmu_dir, tmp_path):
    """libcosim and ecos step by the hints, fmurig by sample_period: they agree."""
    for archive in sorted(fmu_dir.glob("*.ssp")):
        system = ssp.load(archive, tmp_path / archive.stem)
        plan = build_plan(system)
        for c in plan.components:
            hint = system.components[c.name].step_hint or plan.base_step
            assert c.step_multiple * plan.base_step == pytest.approx(hint, rel=1e-12), \
                f"{archive.stem}: {c.name}"


# -- single-rate hosts give the same system ---------------------------------------------
def _compare(archive, tables, reference):
    """Every row fmurig recorded (each component at its own communication points) against
    the reference's values at the same time; the number of values compared."""
    compared = 0
    for component, columns in reference.items():
        table = tables[component]
        ours_time, times = np.asarray(table["time"]), np.array(columns["time"])
        rows = np.clip(np.searchsorted(times, ours_time - 1e-12), 0, len(times) - 1)
        keep = np.abs(times[rows] - ours_time) <= 1e-12     # libcosim has no row at t0
        assert keep.sum() >= len(ours_time) - 1
        for name, values in columns.items():
            if name == "time":
                continue
            ours = np.asarray(table[name], dtype=float)[keep]
            theirs = np.asarray(values, dtype=float)[rows[keep]]
            difference = np.abs(ours - theirs)
            worst = int(np.argmax(difference))
            assert difference[worst] <= 1e-9, f"{archive.stem}: {component}.{name} differs by " \
                f"{difference[worst]:.3g} at t = {ours_time[keep][worst]:g}"
            compared += len(ours)
    return compared


SHIPPED = ["pantilt_sensors", "pantilt_vision_pid", "pantilt_encoder_cascade", "pantilt_gyro_fuzzy",
           "quadrotor_double_integrator_pid", "quadrotor_double_integrator_lyapunov",
           "quadrotor_identified_pid", "quadrotor_identified_lyapunov",
           "quadrotor_rig_pid", "quadrotor_rig_lyapunov"]


@pytest.mark.parametrize("name", SHIPPED)
def test_a_single_rate_fmpy_master_runs_the_same_system(fmu_dir, tmp_path, name):
    archive = fmu_dir / f"{name}.ssp"
    stop = 0.6
    ours = master.run(archive, stop_time=stop, output=tmp_path / "ours")
    reference = run_single_rate(archive, stop, tmp_path / "fmpy")
    assert _compare(archive, ours, reference) > 500


def _without_hints(archive, dest):
    """A copy of `archive` whose SSDs carry no component annotation (the StepSizeHints):
    every component at the base step, as in a tool that knows no OSP annotation."""
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(dest, "w") as copy:
        for info in source.infolist():
            data = source.read(info.filename)
            if info.filename.endswith(".ssd"):
                root = etree.fromstring(data)
                for annotations in root.iterfind("ssd:System/ssd:Elements/ssd:Component/ssd:Annotations",
                                                 {"ssd": ssp.NS["ssd"]}):
                    annotations.getparent().remove(annotations)
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
                assert b"StepSizeHint" not in data
            copy.writestr(info, data)
    return dest


@pytest.mark.parametrize("name", SHIPPED)
def test_libcosim_without_hints_runs_the_same_system_as_jacobi(fmu_dir, tmp_path, name):
    archive = fmu_dir / f"{name}.ssp"
    stop = 0.6
    ours = master.run(archive, algorithm="jacobi", stop_time=stop, output=tmp_path / "ours")
    base = ours.metadata["base_step"]
    single = _without_hints(archive, tmp_path / archive.name)
    reference = run_libcosim(single, stop, base, {c: base for c in ours.metadata["step_sizes"]})
    assert _compare(archive, ours, reference) > 500
