"""`fmurig validate`: FMI conformance of built FMUs, checked by two independent tools.

1. fmpy's validation of the model description (schema, structure, units, start
   values, ModelStructure) — every finding is a failure;
2. libcosim (libcosimpy) instantiates the FMU, initializes it and steps it over a
   few default steps — a load or step failure is a finding.
"""
from pathlib import Path

from fmpy import read_model_description
from fmpy.validation import validate_fmu

LIBCOSIM_STEPS = 5


def fmpy_findings(path):
    try:
        return [f"fmpy: {problem}" for problem in validate_fmu(str(path))]
    except Exception as exc:  # fmpy raises on schema violations instead of listing them
        return [f"fmpy: {exc}"]


def libcosim_findings(path):
    """Load `path` into a libcosim execution and step it; findings as strings."""
    from libcosimpy.CosimEnums import CosimExecutionState
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    try:
        experiment = read_model_description(str(path)).defaultExperiment
    except Exception as exc:
        return [f"libcosim: not attempted, the model description is unreadable ({exc})"]
    step = float(experiment.stepSize) if experiment and experiment.stepSize else 1e-3
    execution = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
    try:
        slave = CosimLocalSlave(fmu_path=str(Path(path).resolve()), instance_name="probe")
        if execution.add_local_slave(slave) < 0:
            return ["libcosim: the FMU could not be instantiated"]
        if not execution.step(LIBCOSIM_STEPS):
            return [f"libcosim: stepping failed ({execution.status().error_code})"]
        status = execution.status()
        if status.state == CosimExecutionState.ERROR:
            return [f"libcosim: execution ended in error ({status.error_code})"]
        if status.current_time != LIBCOSIM_STEPS * int(round(step * 1e9)):
            return [f"libcosim: time is {status.current_time} ns after {LIBCOSIM_STEPS} steps"]
    except Exception as exc:  # libcosimpy reports load failures as exceptions
        return [f"libcosim: {exc}"]
    finally:
        del execution
    return []


def validate(paths):
    """{path: [findings]} for every FMU in `paths`."""
    return {Path(p): fmpy_findings(p) + libcosim_findings(p) for p in paths}
