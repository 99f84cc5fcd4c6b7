"""The checks of the FMI calls themselves: the model description, loading, the state
machine, fmi2DoStep's arguments, fmi2Reset, FMU state, direct dependencies and
determinism (docs/conformance.md). The expected answers are FMI 2.0.4's."""
from toolchain import fmi_host
from toolchain.conformance.subject import (FAIL, PASS, SHORT_STEPS, Outcome, _crash, _needs_host, _rows, _run,
                                           _short_stop, _simulate)

STATES = ("instantiated", "initialization mode", "step complete", "terminated")
# FMI 2.0.4 §4.2.4: where each co-simulation function may be called. fmi2DoStep is taken
# as synchronous, so fmi2CancelStep has no state; 'error' and 'step failed' are not driven.
ALLOWED = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initialization mode"},
    "fmi2DoStep": {"step complete"},
    "fmi2Terminate": {"step complete"},
    "fmi2Reset": set(STATES),
    "fmi2GetReal": {"initialization mode", "step complete", "terminated"},
    "fmi2SetReal": {"instantiated", "initialization mode", "step complete"},
    "fmi2SetDebugLogging": set(STATES),
    "fmi2CancelStep": set(),
    "fmi2GetRealStatus": {"step complete", "terminated"},
    "fmi2GetFMUstate": set(STATES),
    "fmi2SetFMUstate": set(STATES),
    "fmi2FreeFMUstate": set(STATES),
    "fmi2SerializedFMUstateSize": set(STATES),
    "fmi2SerializeFMUstate": set(STATES),
    "fmi2DeSerializeFMUstate": set(STATES),
}
STATE_FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
                   "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")
SERIALIZING = STATE_FUNCTIONS[3:]


def check_host_loads(subject):
    name = "loads in a host without Python"
    run = _run(subject, subject.unpacked.load(0) + ["free 0"])
    problem = next((line for line in run.lines if line.startswith("status 0 dlopen")), None)
    if problem:
        message = subject.host_error = problem.split(" ", 4)[-1]
        if "_Py" in message:
            return Outcome(name, FAIL, f"the binary needs a Python in its host process ({message}); C and C++ "
                                       "tools cannot load it")
        return Outcome(name, FAIL, f"the C host cannot load the binary: {message}")
    if run.answers(0, "null"):
        subject.host_error = "fmi2Instantiate returned NULL"
        return Outcome(name, FAIL, "fmi2Instantiate returned NULL: " + " ".join(run.logs[-3:]))
    if run.returncode:
        subject.host_error = run.describe()
        return Outcome(name, FAIL, _crash(run) or f"the C host failed ({run.describe()})")
    return Outcome(name, PASS, "dlopen and fmi2Instantiate in the plain C host")


def check_static(subject):
    from fmpy.validation import validate_fmu

    try:
        problems = [str(p) for p in validate_fmu(str(subject.path))]
    except Exception as exc:   # fmpy raises on schema violations instead of listing them
        problems = [str(exc)]
    md = subject.description
    listed = {u.variable.name for u in md.outputs}
    problems += [f"output '{v.name}' is not listed in ModelStructure/Outputs"
                 for v in md.modelVariables if v.causality == "output" and v.name not in listed]
    units = {u.name for u in md.unitDefinitions}
    problems += [f"'{v.name}' declares unit '{v.unit}', which UnitDefinitions does not define"
                 for v in md.modelVariables if getattr(v, "unit", None) and v.unit not in units]
    if problems:
        return Outcome("model description", FAIL, "; ".join(problems))
    with_units = sum(1 for v in md.modelVariables if v.type == "Real" and (v.unit or v.declaredType))
    reals = sum(1 for v in md.modelVariables if v.type == "Real")
    return Outcome("model description", PASS,
                   f"FMI 2.0 schema and FMPy's validation; every output in ModelStructure; "
                   f"{with_units} of {reals} Real variables with units")


# -- the state machine -------------------------------------------------------------------
def _cases(subject):
    capable = subject.co_simulation.canGetAndSetFMUstate
    serializing = capable and subject.co_simulation.canSerializeFMUstate
    reals_in = subject.variables("input", "r")
    reals = subject.variables("output", "r") or subject.variables(None, "r")
    for function, allowed in ALLOWED.items():
        if function in STATE_FUNCTIONS and not (capable and (serializing or function not in SERIALIZING)):
            continue
        if function == "fmi2SetReal" and not reals_in or function == "fmi2GetReal" and not reals:
            continue
        for state in STATES:
            yield state, function, state in allowed


def _case_commands(subject, state, function):
    s = subject
    drive = {"instantiated": [],
             "initialization mode": [f"call 0 fmi2SetupExperiment {s.start!r}", "call 0 fmi2EnterInitializationMode"],
             "step complete": [f"initialize 0 {s.start!r} {s.stop!r}"],
             "terminated": [f"initialize 0 {s.start!r} {s.stop!r}", "terminate 0"]}[state]
    reals = s.variables("output", "r") or s.variables(None, "r")
    inputs = s.variables("input", "r")
    arguments = {"fmi2DoStep": f" {s.start!r} {s.step!r}",
                 "fmi2GetReal": f" {reals[0].valueReference}" if reals else "",
                 "fmi2SetReal": f" {inputs[0].valueReference} {float(inputs[0].start or 0.0)!r}" if inputs else "",
                 "fmi2SetupExperiment": f" {s.start!r}"}
    saved = []
    if subject.co_simulation.canGetAndSetFMUstate and function in STATE_FUNCTIONS:
        saved = ["call 0 fmi2GetFMUstate"]
        if subject.co_simulation.canSerializeFMUstate:
            saved += ["call 0 fmi2SerializedFMUstateSize", "call 0 fmi2SerializeFMUstate"]
    return saved + drive + [f"call 0 {function}{arguments.get(function, '')}"]


def check_state_machine(subject):
    skipped = _needs_host(subject, "state machine")
    if skipped:
        return skipped
    load, instantiate = subject.unpacked.load(0)
    cases = list(_cases(subject))
    commands = [load]
    for state, function, _ in cases:
        commands += [instantiate] + _case_commands(subject, state, function) + ["free 0"]
    run = _run(subject, commands)
    if _crash(run):
        return Outcome("state machine", FAIL, _crash(run) + f" after {len(_finals(run))} of {len(cases)} calls")
    finals = _finals(run)
    wrong = []
    for (state, function, allowed), final in zip(cases, finals):
        code = int(final.split()[-1]) if final else None
        if allowed and code != 0:
            wrong.append(f"{function} in '{state}' answered {code} (allowed: expected fmi2OK)")
        elif not allowed and code not in (3,):
            wrong.append(f"{function} in '{state}' answered {code} (not allowed: expected fmi2Error)")
    if len(finals) != len(cases):
        wrong.append(f"{len(finals)} of {len(cases)} cases ran ({run.describe()})")
    if wrong:
        return Outcome("state machine", FAIL, "; ".join(wrong))
    return Outcome("state machine", PASS, f"{len(cases)} calls in {len(STATES)} states as FMI 2.0.4 §4.2.4 allows")


def _finals(run):
    finals, last = [], None
    for line in run.lines:
        if line.startswith("called 0 "):
            last = line
        elif line == "ok 0 free":
            finals.append(last)
            last = None
    return finals


def check_step_arguments(subject):
    skipped = _needs_host(subject, "fmi2DoStep arguments")
    if skipped:
        return skipped
    load, instantiate = subject.unpacked.load(0)
    s = subject
    cases = {"a step of 0 s": (s.start, 0.0), "a negative step": (s.start, -s.step),
             "a communication point ahead of the FMU's time": (s.start + s.step, s.step),
             "a non-finite communication point": (float("nan"), s.step)}
    commands = [load]
    for t, h in cases.values():
        commands += [instantiate, f"initialize 0 {s.start!r} {s.stop!r}", f"call 0 fmi2DoStep {t!r} {h!r}", "free 0"]
    run = _run(subject, commands)
    if _crash(run):
        return Outcome("fmi2DoStep arguments", FAIL, _crash(run))
    finals = _finals(run)
    accepted = [what for what, final in zip(cases, finals) if final is None or final.split()[-1] in ("0", "1")]
    if accepted or len(finals) != len(cases):
        return Outcome("fmi2DoStep arguments", FAIL,
                       "fmi2DoStep accepted " + ", ".join(accepted or ["(cases did not run)"]))
    return Outcome("fmi2DoStep arguments", PASS, "refused: " + ", ".join(cases))


# -- reset, FMU state, dependencies, determinism ------------------------------------------
def check_reset(subject):
    skipped = _needs_host(subject, "fmi2Reset")
    if skipped:
        return skipped
    run_once = _simulate(subject, _short_stop(subject))
    run = _run(subject, run_once[:-2] + ["call 0 fmi2Reset", run_once[-3], "free 0"])
    fresh = _run(subject, run_once)
    if _crash(run) or _crash(fresh):
        return Outcome("fmi2Reset", FAIL, _crash(run) or _crash(fresh))
    rows = _rows(run)
    half = len(rows) // 2
    if run.failures() or len(rows) % 2 or half == 0:
        return Outcome("fmi2Reset", FAIL, f"reset and a second run did not complete ({run.describe()})")
    if rows[:half] != rows[half:] or rows[:half] != _rows(fresh):
        differs = next(i for i, (a, b) in enumerate(zip(rows[half:], _rows(fresh))) if a != b) \
            if rows[half:] != _rows(fresh) else None
        where = f"first difference at row {differs}" if differs is not None else "rows differ"
        return Outcome("fmi2Reset", FAIL, f"a run after fmi2Reset differs from a fresh instance's ({where})")
    return Outcome("fmi2Reset", PASS, f"reset + initialization = a fresh instance, {half} rows bit for bit")


def _stepping(subject, first, count, h):
    commands = []
    outputs = subject.variables("output")
    for k in range(first, first + count):
        t = subject.start + k * h
        commands.append(f"step 0 {t!r} {h!r}")
        for kind in "rib":
            refs = [str(v.valueReference) for v in outputs if fmi_host.KINDS[v.type] == kind]
            if refs:
                commands.append(f"get 0 {kind} {' '.join(refs)}")
    return commands


def check_fmu_state(subject):
    name = "FMU state"
    cs = subject.co_simulation
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    s = subject
    load, instantiate = s.unpacked.load(0)
    init = f"initialize 0 {s.start!r} {s.stop!r}"
    if not cs.canGetAndSetFMUstate:
        run = _run(s, [load, instantiate, init, "call 0 fmi2GetFMUstate", "free 0"])
        if _crash(run):
            return Outcome(name, FAIL, _crash(run))
        if any(line == "called 0 fmi2GetFMUstate 0" for line in run.lines):
            return Outcome(name, FAIL, "fmi2GetFMUstate answers fmi2OK although canGetAndSetFMUstate is false")
        return Outcome(name, PASS, "not declared, and fmi2GetFMUstate does not claim to work")
    total = int(round((s.stop - s.start) / s.step))
    count, h = (min(SHORT_STEPS, total // 3), s.step) if total >= 6 else (2, (s.stop - s.start) / 6)
    saved = s.workdir / "state.bin"
    if not cs.canSerializeFMUstate:
        run = _run(s, [load, instantiate, init] + _stepping(s, 0, count, h) + ["call 0 fmi2GetFMUstate"]
                   + _stepping(s, count, count, h) + ["call 0 fmi2SetFMUstate"] + _stepping(s, count, count, h) + ["free 0"])
        values = [line for line in run.lines if line.startswith("values 0")]
        replay = values[len(values) // 3:]
        if _crash(run) or run.failures() or replay[:len(replay) // 2] != replay[len(replay) // 2:]:
            return Outcome(name, FAIL, _crash(run) or "fmi2SetFMUstate did not restore the saved state")
        return Outcome(name, PASS, f"get/set replays {count} steps bit for bit (serialization not declared)")
    here = _run(s, [load, instantiate, init] + _stepping(s, 0, count, h) + [f"save 0 {saved}"]
                + _stepping(s, count, count, h) + [f"restore 0 {saved}"] + _stepping(s, count, count, h) + ["free 0"])
    elsewhere = _run(s, [load, instantiate, init, f"restore 0 {saved}"] + _stepping(s, count, count, h) + ["free 0"])
    for run in (here, elsewhere):
        if _crash(run) or run.failures():
            return Outcome(name, FAIL, _crash(run) or f"saving or restoring failed ({run.describe()})")
    values = [line for line in here.lines if line.startswith("values 0")]
    groups = len(values) // (3 * count)
    after, replayed = values[count * groups:2 * count * groups], values[2 * count * groups:]
    restored = [line for line in elsewhere.lines if line.startswith("values 0")]
    if after != replayed:
        return Outcome(name, FAIL, "fmi2SetFMUstate (after deserializing) does not continue as the saved run did")
    if restored != after:
        return Outcome(name, FAIL, "a state deserialized in a new process does not continue as the saved run did")
    return Outcome(name, PASS, f"a serialized state replays {count} steps bit for bit, here and in a new process")


def _perturbed(variable):
    kind = fmi_host.KINDS[variable.type]
    start = variable.start
    if kind == "b":
        return 0 if str(start).lower() in ("true", "1") else 1
    value = float(start) if start not in (None, "") else 0.0
    low = float(variable.min) if getattr(variable, "min", None) not in (None, "") else None
    high = float(variable.max) if getattr(variable, "max", None) not in (None, "") else None
    candidate = value + (0.5 * abs(value) + 0.25 if kind == "r" else 1)
    if high is not None and candidate > high:
        candidate = value - (0.5 * abs(value) + 0.25 if kind == "r" else 1)
    if low is not None and candidate < low:
        return None
    return int(candidate) if kind == "i" else candidate


def check_dependencies(subject):
    name = "direct dependencies"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    s = subject
    outputs, inputs = s.variables("output"), s.variables("input")
    if not inputs or not outputs:
        return Outcome(name, PASS, "no inputs or no outputs: nothing to declare")
    declared = {}
    for unknown in s.description.outputs:
        deps = unknown.dependencies
        declared[unknown.variable.name] = None if deps is None else {d.name for d in deps}
    load, instantiate = s.unpacked.load(0)
    reads = [f"get 0 {kind} {' '.join(str(v.valueReference) for v in outputs if fmi_host.KINDS[v.type] == kind)}"
             for kind in "rib" if any(fmi_host.KINDS[v.type] == kind for v in outputs)]
    commands, tried = [load, instantiate, f"initialize 0 {s.start!r} {s.stop!r}"] + reads, []
    for variable in inputs:
        value = _perturbed(variable)
        if value is None:
            continue
        kind = fmi_host.KINDS[variable.type]
        text = float(value).hex() if kind == "r" else str(int(value))
        commands += [f"set 0 {kind} {variable.valueReference} {text}"] + reads
        tried.append(variable)
    run = _run(s, commands + ["free 0"])
    if _crash(run):
        return Outcome(name, FAIL, _crash(run))
    groups = [line for line in run.lines if line.startswith("values 0")]
    per = len(reads)
    ordered = [v for kind in "rib" for v in outputs if fmi_host.KINDS[v.type] == kind]
    base = [w for line in groups[:per] for w in line.split()[2:]]
    hidden = []
    for index, variable in enumerate(tried):
        after = [w for line in groups[per * (index + 1):per * (index + 2)] for w in line.split()[2:]]
        for output, a, b in zip(ordered, base, after):
            listed = declared.get(output.name)
            if a != b and listed is not None and variable.name not in listed:
                hidden.append(f"'{output.name}' changes with input '{variable.name}' but does not declare it")
        base = after
    if hidden:
        return Outcome(name, FAIL, "; ".join(hidden))
    return Outcome(name, PASS, f"{len(tried)} inputs changed without a step: every output that moved declares them")


def check_determinism(subject):
    name = "determinism"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    runs = [_run(subject, _simulate(subject, _short_stop(subject))) for _ in range(2)]
    for run in runs:
        if _crash(run):
            return Outcome(name, FAIL, _crash(run))
    if _rows(runs[0]) != _rows(runs[1]):
        return Outcome(name, FAIL, "two runs of the same experiment differ")
    return Outcome(name, PASS, f"two runs of {len(_rows(runs[0]))} rows bit for bit")


