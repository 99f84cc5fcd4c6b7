"""`fmurig validate`: FMI conformance of built FMUs, checked by three independent hosts.

1. fmpy's validation of the model description (schema, structure, units, start
   values, ModelStructure) — every finding is a failure;
2. libcosim (libcosimpy) instantiates the FMU, initializes it and steps it over a
   few default steps — a load or step failure is a finding;
3. the project's plain C host (`fmi_host.c`, no Python in its process, a clean
   environment) runs the FMU on its DefaultExperiment: its result must equal fmpy's
   bit for bit at every communication point, and a foreign GUID must be refused.
"""
import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from toolchain import fmi_host

LIBCOSIM_STEPS = 5


def fmpy_findings(path):
    try:
        return [f"fmpy: {problem}" for problem in validate_fmu(str(path))]
    except Exception as exc:  # fmpy raises on schema violations instead of listing them
        return [f"fmpy: {exc}"]


def libcosim_findings(path):
    """Load `path` into a libcosim execution and step it, in a child process (libcosim
    crashes on an FMU whose fmi2Instantiate returns NULL); findings as strings."""
    result = subprocess.run([sys.executable, "-m", "toolchain.validate", str(path)],
                            capture_output=True, text=True, timeout=600)
    if result.returncode < 0:
        return [f"libcosim: crashed on the FMU (signal {-result.returncode})"]
    if result.returncode:
        return [f"libcosim: the check failed ({result.stderr.strip()[-500:]})"]
    return json.loads(result.stdout.splitlines()[-1])


def _libcosim_check(path):
    from libcosimpy.CosimEnums import CosimExecutionState
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    try:
        experiment = read_model_description(str(path), validate=False).defaultExperiment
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


def c_host_findings(path):
    """(findings, summary) of the FMU run in the C host against fmpy."""
    try:
        experiment = read_model_description(str(path), validate=False).defaultExperiment
        reference = simulate_fmu(str(path), validate=False, output_interval=float(experiment.stepSize))
    except Exception as exc:  # fmpy raises on any failure of the reference run
        return [f"C host: not compared, fmpy could not run the FMU ({exc})"], ""
    with tempfile.TemporaryDirectory(prefix="fmurig_validate_") as temp:
        env = fmi_host.clean_environment(home=temp)
        columns, run = fmi_host.simulate(path, temp, env=env)
        if run.returncode or run.failures():
            return [f"C host: the FMU did not run ({run.describe()})"], ""
        findings = []
        if len(columns["time"]) != len(reference):
            findings.append(f"C host: {len(columns['time'])} communication points, fmpy {len(reference)}")
        else:
            for name in reference.dtype.names:
                ours = np.asarray(columns[name], dtype=reference[name].dtype)
                if not np.array_equal(ours, reference[name]):
                    findings.append(f"C host: '{name}' differs from fmpy's "
                                    f"(max |Δ| {np.max(np.abs(ours - reference[name])):.3g})")
        fmu = fmi_host.unpack(path, Path(temp) / "guid")
        refused = fmi_host.run_script(fmu.load(0, guid="00000000-0000-0000-0000-000000000000"), env=env)
        if refused.answers(0, "null") != ["null 0"]:
            findings.append("C host: fmi2Instantiate accepted a foreign GUID")
    summary = (f"C host (no Python in the process, clean environment): {len(reference)} points "
               "equal to fmpy bit for bit, foreign GUID refused")
    return findings, "" if findings else summary


@dataclass
class Report:
    """What validation found for one FMU, and what the C host showed."""

    findings: list
    c_host: str


def validate(paths):
    """{path: Report} for every FMU in `paths`."""
    reports = {}
    for p in paths:
        findings, c_host = c_host_findings(p)
        reports[Path(p)] = Report(fmpy_findings(p) + libcosim_findings(p) + findings, c_host)
    return reports


if __name__ == "__main__":
    print(json.dumps(_libcosim_check(sys.argv[1])))
