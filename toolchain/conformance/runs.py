"""The checks that run the FMU over an experiment: the hosts agreeing, the reference
results and robustness (docs/conformance.md); FMPy and libcosim run in child processes
(`python -m toolchain.conformance fmpy|libcosim ...`)."""
import json
import subprocess
import sys
from dataclasses import replace
from math import isfinite
from pathlib import Path

from toolchain import fmi_host
from toolchain.conformance.subject import (ATOL, FAIL, LS_REF, ODD_FOLDER, PASS, RTOL, SKIP, Outcome, _crash,
                                           _needs_host, _record, _rows, _run, _short_stop, _simulate)


def _fmpy_child(subject, stop):
    command = [sys.executable, "-m", "toolchain.conformance", "fmpy", str(subject.path),
               repr(subject.start), repr(stop), repr(subject.step)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=900)
    if result.returncode < 0:
        return None, f"FMPy's process died with signal {-result.returncode}"
    try:
        answer = json.loads(result.stdout.splitlines()[-1])
    except (IndexError, ValueError):
        return None, f"FMPy's process failed ({result.stderr.strip()[-300:]})"
    return answer.get("columns"), answer.get("error")


LIBCOSIM_STEPS = 5


def _libcosim_child(subject):
    """What went wrong loading the FMU into libcosim and stepping it, in a child process
    (libcosim crashes on an FMU whose fmi2Instantiate returns NULL), or None."""
    # a few steps, short of the stop time: an FMU may end the simulation there (fmi2Discard)
    steps = max(1, min(LIBCOSIM_STEPS, int(round((subject.stop - subject.start) / subject.step)) - 1))
    result = subprocess.run([sys.executable, "-m", "toolchain.conformance", "libcosim", str(subject.path),
                             repr(subject.step), str(steps)], capture_output=True, text=True, timeout=600)
    if result.returncode < 0:
        return f"libcosim crashed on the FMU (signal {-result.returncode})"
    if result.returncode:
        return f"libcosim: the check failed ({result.stderr.strip()[-300:]})"
    return json.loads(result.stdout.splitlines()[-1])


def _libcosim_run(path, step, steps):
    """Child process: load `path` into a libcosim execution and step it; a problem or None."""
    from libcosimpy.CosimEnums import CosimExecutionState
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    nanoseconds = max(1, int(round(step * 1e9)))
    execution = CosimExecution.from_step_size(step_size=nanoseconds)
    try:
        if execution.add_local_slave(CosimLocalSlave(fmu_path=str(Path(path).resolve()), instance_name="probe")) < 0:
            return "libcosim could not instantiate the FMU"
        if not execution.step(steps):
            return f"libcosim: stepping failed ({execution.status().error_code})"
        status = execution.status()
        if status.state == CosimExecutionState.ERROR:
            return f"libcosim: the execution ended in error ({status.error_code})"
        if status.current_time != steps * nanoseconds:
            return f"libcosim: time is {status.current_time} ns after {steps} steps"
    except Exception as exc:  # libcosimpy reports load failures as exceptions
        return f"libcosim: {exc}"
    return None


def check_hosts_agree(subject):
    name = "hosts agree"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    stop = subject.stop
    run = _run(subject, _simulate(replace(subject, inputs=[]), stop))   # both hosts at the inputs' start values
    if _crash(run) or (run.failures() and not run.answers(0, "terminated")):
        return Outcome(name, FAIL, _crash(run) or f"the C host's run failed ({run.describe()})")
    ours = fmi_host.parse_rows(run, 0, subject.unpacked, subject.variables("output"))
    theirs, error = _fmpy_child(subject, stop)
    if error:
        return Outcome(name, FAIL, f"FMPy could not run the FMU: {error}")
    n = min(len(ours["time"]), len(theirs["time"]))
    if abs(len(ours["time"]) - len(theirs["time"])) > 1:
        return Outcome(name, FAIL, f"C host {len(ours['time'])} points, FMPy {len(theirs['time'])}")
    for column, values in ours.items():
        if column in theirs and [float(x) for x in values[:n]] != [float(x) for x in theirs[column][:n]]:
            return Outcome(name, FAIL, f"'{column}' differs between the C host and FMPy")
    problem = _libcosim_child(subject)
    if problem:
        return Outcome(name, FAIL, problem)
    return Outcome(name, PASS, f"C host = FMPy bit for bit at {n} points; libcosim loads and steps it")


def check_reference(subject):
    name = "reference results"
    if subject.reference is None:
        return Outcome(name, SKIP, f"no reference results (no {LS_REF} layer in the FMU, no --reference)")
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    variables = {v.name: v for v in subject.variables(None)}
    columns = [c for c in subject.reference if c != "time" and c in variables]
    if not columns:
        return Outcome(name, FAIL, f"no column of {subject.reference_source} is a variable of the FMU")
    recorded = [variables[c] for c in columns]
    unpacked = subject.unpacked
    run = _run(subject, _simulate(subject, recorded=recorded))
    if _crash(run) or (run.failures() and not run.answers(0, "terminated")):
        return Outcome(name, FAIL, _crash(run) or f"the run failed ({run.describe()})")
    ours = fmi_host.parse_rows(run, 0, unpacked, recorded)
    times = ours["time"]
    worst, compared = (0.0, None), 0
    for row, t in enumerate(subject.reference["time"]):
        match = next((i for i in range(max(0, row - 2), min(len(times), row + 3))
                      if abs(times[i] - t) <= 1e-9 * max(1.0, abs(t))), None)
        if match is None:
            last = times[-1] if times else subject.start
            return Outcome(name, FAIL, f"the run has no point at t = {t:g} s of {subject.reference_source} "
                                       f"(it ended at {last:g} s)")
        for column in columns:
            expected, actual = subject.reference[column][row], float(ours[column][match])
            scale = max(1.0, max(abs(x) for x in subject.reference[column]))
            error = abs(actual - expected)
            if not isfinite(actual) or error > RTOL * abs(expected) + ATOL * scale:
                relative = error / abs(expected) if expected else float("inf")
                return Outcome(name, FAIL, f"'{column}' = {actual:.9g} at t = {t:g} s, the reference says "
                                           f"{expected:.9g} (off by {relative:.3g} relative; tolerance "
                                           f"{RTOL:g} relative + {ATOL:g} absolute)")
            worst = max(worst, (error, column), key=lambda w: w[0])
            compared += 1
    return Outcome(name, PASS, f"{compared} values of {len(columns)} variables at {len(subject.reference['time'])} "
                               f"points of {subject.reference_source} within {RTOL:g} relative + {ATOL:g} absolute")


# -- robustness -----------------------------------------------------------------------------
def check_robustness(subject):
    name = "robustness"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    s = subject
    stop = _short_stop(s)
    plain = _run(s, _simulate(s, stop))
    if _crash(plain):
        return Outcome(name, FAIL, _crash(plain))
    expected = _rows(plain)
    problems = []
    odd = _run(s, _simulate(s, stop, folder=s.workdir / ODD_FOLDER))
    if _crash(odd) or _rows(odd) != expected:
        problems.append(f"unpacked under '{ODD_FOLDER}' it does not run as elsewhere ({_crash(odd) or odd.describe()})")
    load, instantiate = s.unpacked.load(0)
    again = _run(s, [load, instantiate, "free 0", "unload 0"] + _simulate(s, stop))
    if _crash(again) or _rows(again) != expected:
        problems.append(f"loaded, freed, unloaded and loaded again it does not run as the first time "
                        f"({_crash(again) or again.describe()})")
    second = s.unpacked.load(1, instance="second")
    inputs = [c for c in _simulate(s, stop) if c.startswith("inputs 0 ")]
    pair = _run(s, [load, instantiate] + second + _record(s, 0) + _record(s, 1) + inputs
                + [c.replace("inputs 0 ", "inputs 1 ") for c in inputs]
                + [f"simulate 1 {s.start.hex()} {stop.hex()} {s.step.hex()}",
                   f"simulate 0 {s.start.hex()} {stop.hex()} {s.step.hex()}"])
    if _crash(pair) or [line.split()[2:] for line in pair.answers(1, "row")] != expected \
            or _rows(pair) != expected:
        problems.append(f"two instances in one process do not run as one ({_crash(pair) or pair.describe()})")
    folder, guid = s.unpacked.folder.resolve().as_uri(), s.unpacked.guid
    threads = _run(s, [f"load 0 {folder} {s.unpacked.identifier}", f"load 1 {folder} {s.unpacked.identifier}",
                       f"together 0 a {guid} {s.unpacked.resource_uri} 1 b {guid} {s.unpacked.resource_uri}",
                       "free 0", "free 1"])
    if _crash(threads) or threads.answers(0, "null") or threads.answers(1, "null") or threads.returncode:
        problems.append(f"two threads instantiating at once fail ({_crash(threads) or threads.describe()})")
    for variable in s.variables("input", "r"):
        nan = _run(s, [load, instantiate, f"initialize 0 {s.start!r} {s.stop!r}",
                       f"set 0 r {variable.valueReference} nan", f"step 0 {s.start!r} {s.step!r}", "free 0"])
        if _crash(nan):
            problems.append(f"NaN into '{variable.name}' crashes it ({_crash(nan)})")
    if problems:
        return Outcome(name, FAIL, "; ".join(problems))
    return Outcome(name, PASS, f"a folder named '{ODD_FOLDER}', load-free-load, two instances, two threads, "
                               f"NaN into {len(s.variables('input', 'r'))} Real inputs")


def _fmpy_run(path, start, stop, step):
    """Child process: the FMU's outputs in FMPy at t = start + n·step, as JSON."""
    from fmpy import simulate_fmu

    try:
        result = simulate_fmu(path, validate=False, start_time=start, stop_time=stop, output_interval=step)
    except Exception as exc:   # FMPy raises whatever the FMU's failure was
        print(json.dumps({"error": str(exc)}))
        return
    print(json.dumps({"columns": {name: [float(x) for x in result[name]] for name in result.dtype.names}}))



