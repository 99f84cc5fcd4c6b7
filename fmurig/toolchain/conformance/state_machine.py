"""The state machine and fmi2DoStep's arguments (docs/conformance.md). The expected answers
are FMI 2.0.4's: where the standard says a call sequence is not supported, its behaviour is
undefined, so how the FMU answers there is never a failure (a crash or hang is a warning,
an fmi2OK a note); where it allows the call, the call must work."""
from fmurig.toolchain.conformance.host import _needs_host, run_cases
from fmurig.toolchain.conformance.subject import FAIL, INFO, WARN, outcome_of, start_value

RULES = {
    "state machine": "FMI 2.0.4 §4.2.4: calls the state machine allows must work; other sequences are undefined",
    "fmi2DoStep arguments": "FMI 2.0.4 §4.2.2: h > 0 and a matching communication point are the master's duty "
                            "(undefined otherwise)",
}
STATES = ("instantiated", "initialization mode", "step complete", "terminated")
# FMI 2.0.4 §4.2.4 (table of the co-simulation calls): where each function may be called.
# fmi2DoStep is taken as synchronous, so fmi2CancelStep has no state; 'error' and 'step
# failed' are not driven. fmi2SetReal is tried on an input, which FMI 2.0 lets a master set
# in initialization mode and at a communication point, not in 'instantiated'.
ALLOWED = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initialization mode"},
    "fmi2DoStep": {"step complete"},
    "fmi2Terminate": {"step complete"},
    "fmi2Reset": set(STATES),
    "fmi2GetReal": {"initialization mode", "step complete", "terminated"},
    "fmi2SetReal": {"initialization mode", "step complete"},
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
# answers a call may give where it is allowed: fmi2GetRealStatus answers fmi2Discard when
# the status is not available (§4.2.3)
ANSWERS = {"fmi2GetRealStatus": {0, 1, 2}}
STATE_FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
                   "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")
SERIALIZING = STATE_FUNCTIONS[3:]
CODES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}




def _outcome(name, findings, passed):
    return outcome_of(name, findings, passed, RULES[name])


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


def _drive(subject, state):
    s = subject
    return {"instantiated": [],
            "initialization mode": [f"call 0 fmi2SetupExperiment {s.start!r}", "call 0 fmi2EnterInitializationMode"],
            "step complete": [f"initialize 0 {s.start!r} {s.stop!r}"],
            "terminated": [f"initialize 0 {s.start!r} {s.stop!r}", "terminate 0"]}[state]


def _case_commands(subject, state, function):
    s = subject
    reals = s.variables("output", "r") or s.variables(None, "r")
    inputs = s.variables("input", "r")
    arguments = {"fmi2DoStep": f" {s.start!r} {s.step!r}",
                 "fmi2GetReal": f" {reals[0].valueReference}" if reals else "",
                 "fmi2SetReal": f" {inputs[0].valueReference} {start_value(inputs[0])!r}" if inputs else "",
                 "fmi2SetupExperiment": f" {s.start!r}"}
    saved = []
    if subject.co_simulation.canGetAndSetFMUstate and function in STATE_FUNCTIONS:
        saved = ["call 0 fmi2GetFMUstate"]
        if subject.co_simulation.canSerializeFMUstate:
            saved += ["call 0 fmi2SerializedFMUstateSize", "call 0 fmi2SerializeFMUstate"]
    instantiate = subject.unpacked.load(0)[1]
    # the FMU state the state functions work on is taken in the state they are tried in
    return ([instantiate] + _drive(subject, state) + saved + ["mark 0 call", f"call 0 {function}"
                                                              f"{arguments.get(function, '')}", "free 0"])


def _answer(case, function):
    """(the tested call's status code or None, whether the process ended before it, inside it)."""
    called = [line for line in case.lines if line.startswith(f"called 0 {function} ")]
    reached = "mark 0 call" in case.lines
    return (int(called[-1].split()[-1]) if called else None), reached


def check_state_machine(subject):
    name = "state machine"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    cases = list(_cases(subject))
    commands = [_case_commands(subject, state, function) for state, function, _ in cases]
    # only where the call is undefined may a hang skip the function's other cases
    runs = run_cases(subject, commands, [None if allowed else function for _, function, allowed in cases])
    findings, accepted, untried = [], [], []
    for index, ((state, function, allowed), case) in enumerate(zip(cases, runs)):
        code, reached = _answer(case, function)
        if allowed and (case.ending or code not in ANSWERS.get(function, {0, 1})) and not subject.only_once:
            # an earlier case in the same process may have left the FMU's globals broken:
            # a failure where the call is allowed counts only if it repeats in a new process
            case = run_cases(subject, [commands[index]])[0]
            code, reached = _answer(case, function)
        where = f"{function} in '{state}'"
        if case.not_run:
            untried.append(where)
        elif case.ending and not reached:
            findings.append((FAIL, f"driving the FMU to '{state}' (for {function}): {case.ending}"))
            _note_hang(subject, case.ending)
        elif case.ending:
            after = "" if code is None else f" after it answered {CODES.get(code, code)}"
            findings.append((FAIL if allowed else WARN, f"{where}{after}: {case.ending}"
                             + ("" if allowed else " (a sequence the standard leaves undefined)")))
            if allowed:
                _note_hang(subject, case.ending)
        elif allowed and function == "fmi2GetRealStatus" and code in CODES and code not in ANSWERS[function]:
            findings.append((WARN, f"{where} answered {CODES.get(code, code)} (§4.2.3: fmi2Discard when the status "
                                   "is not available)"))
        elif allowed and function == "fmi2SetDebugLogging" and code in CODES and code not in (0, 1):
            findings.append((WARN, f"{where} answered {CODES[code]} to turning logging off for all categories "
                                   "(no rule makes it answer fmi2OK, but a master may stop there)"))
        elif allowed and code not in CODES:
            findings.append((FAIL, f"{where} answered {code}, which is no fmi2Status (§2.1.3)"))
        elif allowed and code not in ANSWERS.get(function, {0, 1}):
            findings.append((FAIL, f"{where} answered {CODES[code]} (allowed there: expected fmi2OK)"))
        elif not allowed and code in (0, 1):
            accepted.append(where)
    if accepted:
        findings.append((INFO, f"answered fmi2OK where FMI 2.0 leaves the call undefined: {', '.join(accepted)}"))
    if untried:
        findings.append((INFO, f"not tried after a hang of the same function: {', '.join(untried)}"))
    refused = sum(1 for _, _, allowed in cases if not allowed)
    return _outcome(name, findings, f"{len(cases)} calls in {len(STATES)} states: the allowed ones work, "
                                    f"{refused} undefined ones refused")


def _note_hang(subject, ending):
    if ending.startswith("hangs in "):
        function = ending.split()[2]
        subject.hangs.setdefault(function, ending)


def check_step_arguments(subject):
    name = "fmi2DoStep arguments"
    skipped = _needs_host(subject, name)
    if skipped:
        return skipped
    s = subject
    instantiate = s.unpacked.load(0)[1]
    cases = {"a step of 0 s": (s.start, 0.0), "a negative step": (s.start, -s.step),
             "a communication point ahead of the FMU's time": (s.start + s.step, s.step),
             "a non-finite communication point": (float("nan"), s.step)}
    commands = [[instantiate, f"initialize 0 {s.start!r} {s.stop!r}", "mark 0 call",
                 f"call 0 fmi2DoStep {t!r} {h!r}", "free 0"] for t, h in cases.values()]
    findings, accepted = [], []
    for what, case in zip(cases, run_cases(s, commands)):
        code, reached = _answer(case, "fmi2DoStep")
        if case.ending and not reached:
            findings.append((FAIL, f"initializing (for {what}): {case.ending}"))
            _note_hang(subject, case.ending)
        elif case.ending:
            findings.append((WARN, f"{what}: {case.ending}"))
        elif code in (0, 1):
            accepted.append(what)
    if accepted:
        findings.append((INFO, "fmi2DoStep answered fmi2OK to " + ", ".join(accepted)))
    return _outcome(name, findings, "refused: " + ", ".join(cases))
