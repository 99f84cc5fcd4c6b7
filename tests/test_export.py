"""A whole system as one FMU (issue 17): `fmurig export` gives, in fmpy, libcosim and the
plain C host, exposed outputs bit-identical to `fmurig run` of the same system at each
component's communication points; two instances with different parameters each equal
their own run; an inner error surfaces as the exported FMU's fmi2Error, component named."""
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import orchestrator
from libcosim_runner import run_libcosim_fmu
from ssp_writer import ssd_text, write_archive
from toolchain import fmi_host
from toolchain.export import export

SYSTEMS = ("pantilt_vision_pid", "pantilt_encoder_cascade", "pantilt_gyro_fuzzy", "pantilt_sensors",
           "quadrotor_rig_pid", "quadrotor_rig_lyapunov", "quadrotor_identified_pid",
           "quadrotor_identified_lyapunov", "quadrotor_double_integrator_pid",
           "quadrotor_double_integrator_lyapunov")
STOP = 0.2


def _reference(fmu_dir, tmp_path, system, algorithm="feedthrough", overrides=()):
    return orchestrator.run(fmu_dir / f"{system}.ssp", stop_time=STOP, algorithm=algorithm, overrides=overrides,
                            output=tmp_path / f"run-{system}-{algorithm}")


def _assert_equal(columns, run, first_time=0.0):
    """Every recorded output of `run` equals the exported FMU's column at the component's
    communication points (from `first_time` on)."""
    times = np.asarray(columns["time"])
    compared = 0
    for component in run.components:
        table = run[component]
        keep = table["time"] >= first_time - 1e-12
        index = np.searchsorted(times, table["time"][keep] - 1e-12)
        for column in table:
            name = f"{component}.{column}"
            if column == "time" or name not in columns:
                continue
            ours = np.asarray(columns[name], float)[index]
            assert np.array_equal(ours, np.asarray(table[column], float)[keep]), name
            compared += 1
    assert compared >= 5


@pytest.mark.parametrize("system", SYSTEMS)
def test_an_exported_system_equals_fmurig_run_in_fmpy_libcosim_and_the_c_host(fmu_dir, tmp_path, system):
    fmu = export(fmu_dir / f"{system}.ssp", output=tmp_path / f"{system}.fmu")
    assert validate_fmu(str(fmu)) == []
    run = _reference(fmu_dir, tmp_path, system)
    step = run.metadata["base_step"]
    fmpy_result = simulate_fmu(str(fmu), stop_time=STOP, output_interval=step)
    _assert_equal({name: fmpy_result[name] for name in fmpy_result.dtype.names}, run)
    _assert_equal(run_libcosim_fmu(fmu, STOP, step), run, first_time=step)
    columns, host = fmi_host.simulate(fmu, tmp_path / "c-host", env=fmi_host.clean_environment(home=tmp_path),
                                      stop_time=STOP, step_size=step)
    assert host.returncode == 0 and not host.failures(), host.describe()
    _assert_equal(columns, run)


def test_the_jacobi_export_equals_the_jacobi_run(fmu_dir, tmp_path):
    system = "pantilt_gyro_fuzzy"
    fmu = export(fmu_dir / f"{system}.ssp", algorithm="jacobi", output=tmp_path / "jacobi.fmu")
    run = _reference(fmu_dir, tmp_path, system, "jacobi")
    result = simulate_fmu(str(fmu), stop_time=STOP, output_interval=run.metadata["base_step"])
    _assert_equal({name: result[name] for name in result.dtype.names}, run)


def test_two_instances_with_different_parameters_each_equal_their_own_run(fmu_dir, tmp_path):
    system = "quadrotor_identified_pid"
    fmu = export(fmu_dir / f"{system}.ssp", expose=["Plant.phi", "Plant.theta"], output=tmp_path / "quad.fmu")
    unpacked = fmi_host.unpack(fmu, tmp_path / "quad")
    outputs = unpacked.outputs()
    assert [v.name for v in outputs] == ["Plant.phi", "Plant.theta"]
    commands = []
    for slot, noise in enumerate((0.05, 0.2)):
        commands += unpacked.load(slot, f"quad{slot}") + unpacked.set_commands(slot, {"IMU.noise_level": noise})
        commands += unpacked.record_commands(slot, outputs)
    step = float(unpacked.description.defaultExperiment.stepSize)
    commands += [f"simulate {slot} 0 {STOP.hex()} {step.hex()}" for slot in (0, 1)]
    host = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=tmp_path))
    assert host.returncode == 0 and not host.failures(), host.describe()
    results = [fmi_host.parse_rows(host, slot, unpacked, outputs) for slot in (0, 1)]
    assert not np.array_equal(results[0]["Plant.phi"], results[1]["Plant.phi"])
    for slot, noise in enumerate((0.05, 0.2)):
        run = _reference(fmu_dir, tmp_path / f"noise{slot}", system, overrides=[f"IMU.noise_level={noise}"])
        index = np.searchsorted(np.asarray(results[slot]["time"]), run["Plant"]["time"] - 1e-12)
        for column in ("phi", "theta"):
            assert np.array_equal(np.asarray(results[slot][f"Plant.{column}"])[index], run["Plant"][column])


def test_an_inner_error_is_the_exported_fmus_error_with_the_component_named(test_fmu_dir, tmp_path):
    archive = write_archive(tmp_path / "gain.ssp", ssd_text("gain", [("amplifier", "Gain.fmu", None, [])], []),
                            [test_fmu_dir / "Gain.fmu"])
    fmu = export(archive, expose=["amplifier.u", "amplifier.y"], output=tmp_path / "gain.fmu")
    names = [v.name for v in read_model_description(str(fmu)).modelVariables]
    assert names[:2] == ["amplifier.u", "amplifier.y"]
    unpacked = fmi_host.unpack(fmu, tmp_path / "gain")
    host = fmi_host.run_script(unpacked.load(0, "gain") + [
        "simulate 0 0 0.002 0.001", f"set 0 r 0 {float('nan')}", "step 0 0.002 0.001"],
        env=fmi_host.clean_environment(home=tmp_path))
    assert "status 0 fmi2DoStep 3" in host.lines, host.describe()
    message = " ".join(host.logs)
    assert "component 'amplifier': output 'y' is nan at t=0.002 s" in message, message
    refused = fmi_host.run_script(unpacked.load(0, "gain") + ["simulate 0 0 0.0015 0.0015"],
                                  env=fmi_host.clean_environment(home=tmp_path))
    assert any("not a whole number of the system's base step" in line for line in refused.logs), refused.logs


def test_an_inner_parameter_error_is_forwarded_with_the_component_named(fmu_dir, tmp_path):
    fmu = export(fmu_dir / "quadrotor_identified_pid.ssp", expose=["Plant.phi"], output=tmp_path / "quad.fmu")
    unpacked = fmi_host.unpack(fmu, tmp_path / "quad")
    assert unpacked.variable("Plant.b_hat").causality == "parameter"
    host = fmi_host.run_script(unpacked.load(0, "quad") + unpacked.set_commands(0, {"Plant.b_hat": 0.0})
                               + ["simulate 0 0 0.01 0.002"], env=fmi_host.clean_environment(home=tmp_path))
    assert "status 0 fmi2ExitInitializationMode 3" in host.lines, host.describe()
    message = " ".join(host.logs)
    assert "component 'Plant'" in message and "parameter 'b_hat' = 0 must be > 0" in message, message


def test_fmurig_validate_covers_an_exported_fmu(fmu_dir, tmp_path):
    from toolchain.validate import validate

    fmu = export(fmu_dir / "quadrotor_double_integrator_pid.ssp", output=tmp_path / "double.fmu")
    report = validate([fmu])[fmu]
    assert report.findings == [] and "equal to fmpy bit for bit" in report.c_host
