"""`fmurig validate`: a component-level conformance test for any FMI 2.0 co-simulation FMU.

Each check is one named result — pass, fail with the evidence, or skip with the reason —
and docs/conformance.md says what each proves. The FMU under test never runs in this
process: the plain C host (`fmi_host.c`, no Python in its process, a clean environment),
FMPy and libcosim each run it in a child process, so a crashing FMU is a finding.

The expected answers are the standard's, written here from FMI 2.0.4 (§2.1.4, §4.2.4 and
the co-simulation state machine), not taken from any implementation.
"""
import subprocess
from pathlib import Path

from lxml import etree

from toolchain.conformance.calls import (check_determinism, check_dependencies, check_fmu_state, check_host_loads,
                                         check_reset, check_state_machine, check_static, check_step_arguments)
from toolchain.conformance.runs import check_hosts_agree, check_reference, check_robustness
from toolchain.conformance.subject import FAIL, PASS, SKIP, Outcome, UnusableInput, open_subject

__all__ = ["FAIL", "PASS", "SKIP", "Outcome", "UnusableInput", "open_subject", "run_checks", "summary",
           "validate", "write_junit", "write_report"]

CHECKS = (check_static, check_host_loads, check_state_machine, check_step_arguments, check_reset,
          check_fmu_state, check_dependencies, check_determinism, check_hosts_agree, check_reference,
          check_robustness)


def run_checks(subject, progress=None):
    """Every check on `subject`, each reported to `progress(outcome)` as it ends."""
    outcomes = []
    for check in CHECKS:
        try:
            outcome = check(subject)
        except subprocess.TimeoutExpired as exc:
            outcome = Outcome(check.__name__[6:].replace("_", " "), FAIL, f"timed out after {exc.timeout:g} s")
        outcomes.append(outcome)
        if progress:
            progress(outcome)
    return outcomes


# -- running a battery and reporting it ---------------------------------------------------
def validate(paths, workdir, reference=None, inputs=None, stop_time=None, step=None, out=print):
    """{path: [Outcome]} for every FMU in `paths`, each opened first (UnusableInput for the
    first that cannot be checked, before any check runs); progress lines to `out`."""
    subjects = []
    for index, path in enumerate(paths):
        folder = Path(workdir) / f"{index}"
        folder.mkdir(parents=True)
        if len(paths) > 1:
            out(f"opening {index + 1} of {len(paths)}: {path}")
        subjects.append(open_subject(path, folder, reference, inputs, stop_time, step))
    results = {}
    for number, subject in enumerate(subjects, start=1):
        out(f"[{number}/{len(subjects)}] {subject.path}: experiment {subject.start:g} to {subject.stop:g} s, "
            f"step {subject.step:g} s")
        results[subject.path] = run_checks(subject, lambda o: out(f"  {o.status:4}  {o.check}: {o.evidence}"))
        counts = {status: sum(1 for o in results[subject.path] if o.status == status) for status in (PASS, FAIL, SKIP)}
        out(f"  {counts[PASS]} passed, {counts[FAIL]} failed, {counts[SKIP]} skipped")
    return results


def summary(results):
    failing = [p for p, outcomes in results.items() if any(o.status == FAIL for o in outcomes)]
    findings = sum(1 for outcomes in results.values() for o in outcomes if o.status == FAIL)
    return (f"{len(results) - len(failing)} of {len(results)} FMUs pass every check, "
            f"{findings} finding{'s' if findings != 1 else ''}")


def write_junit(results, target):
    """A JUnit XML file: one test suite per FMU, one test case per check."""
    suites = etree.Element("testsuites", name="fmurig validate")
    for path, outcomes in results.items():
        suite = etree.SubElement(suites, "testsuite", name=Path(path).name, tests=str(len(outcomes)),
                                 failures=str(sum(o.status == FAIL for o in outcomes)),
                                 skipped=str(sum(o.status == SKIP for o in outcomes)), errors="0")
        for outcome in outcomes:
            case = etree.SubElement(suite, "testcase", name=outcome.check, classname=Path(path).stem)
            if outcome.status == FAIL:
                etree.SubElement(case, "failure", message=outcome.evidence[:200]).text = outcome.evidence
            elif outcome.status == SKIP:
                etree.SubElement(case, "skipped", message=outcome.evidence)
            else:
                etree.SubElement(case, "system-out").text = outcome.evidence
    Path(target).write_bytes(etree.tostring(suites, xml_declaration=True, encoding="UTF-8", pretty_print=True))


def write_report(results, target):
    """A Markdown report: one table per FMU."""
    lines = ["# fmurig validate", "", summary(results), ""]
    for path, outcomes in results.items():
        lines += [f"## {Path(path).name}", "", "| check | result | evidence |", "|---|---|---|"]
        lines += [f"| {o.check} | {o.status} | {o.evidence.replace('|', '/')} |" for o in outcomes]
        lines.append("")
    Path(target).write_text("\n".join(lines), encoding="utf-8")


