"""(f) Start-up: the wall time of `fmurig --help`, of `fmurig --version`, and of a 2 ms run
of the double-integrator system (load, plan, instantiate five FMUs, one step, write
tables and run.json), each the median of seven runs of a new process, against a bare
`python -c pass` in the same interpreter (what any Python command costs here); and, in
the same runs, the time from starting the process to the master's first step (noted by a
wrapper around the stepping loop's `run`). Targets: `--help` ≤ 0.1 s; the run's start-up
before its FMUs step ≤ 0.3 s. (k) Peak resident memory of `fmurig run` of the flagship's 20 s
(`pantilt_gyro_fuzzy` on `ship`, tables and summary included), from the kernel's account
of that one process; target ≤ 60 MiB."""
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 7

# `fmurig` with the moment of the stepping loop's first call written to stderr
_NOTING_FIRST_STEP = """
import sys, time
from fmurig.cli import main
from fmurig.master import stepping
run = stepping.SteppingLoop.run
def noting(self, until):
    if not hasattr(stepping, "first_step"):
        stepping.first_step = time.time()
        sys.stderr.write(f"first step at {stepping.first_step!r}\\n")
    return run(self, until)
stepping.SteppingLoop.run = noting
sys.exit(main())
"""


def _median_seconds(command):
    times = []
    for _ in range(RUNS):
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def _median_to_first_step(arguments):
    """Median seconds from the start of a new process to its first step."""
    times = []
    for _ in range(RUNS):
        started = time.time()
        answer = subprocess.run([sys.executable, "-c", _NOTING_FIRST_STEP, *arguments], check=True,
                                capture_output=True, text=True)
        line = next(line for line in answer.stderr.splitlines() if line.startswith("first step at "))
        times.append(float(line.split()[-1]) - started)
    return statistics.median(times)


# the peak resident memory of a command, in KiB: started from this small process, as a
# process's peak includes what it held when forked (a benchmark process holds far more)
_PEAK_OF = """
import os, subprocess, sys
process = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
_, status, usage = os.wait4(process.pid, 0)
sys.exit(os.waitstatus_to_exitcode(status) or print(usage.ru_maxrss))
"""


def _peak_mebibytes(command):
    """The peak resident memory of one run of `command`, in MiB."""
    answer = subprocess.run([sys.executable, "-I", "-c", _PEAK_OF, *command], capture_output=True, text=True)
    if answer.returncode:
        raise RuntimeError(f"{command} failed ({answer.returncode})")
    return int(answer.stdout) / 1024


def measure():
    fmurig = str(Path(sys.executable).parent / "fmurig")
    system = Path("fmus") / "quadrotor_double_integrator_pid.ssp"
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_startup_") as output:
        run = ["run", str(system), "--stop-time", "0.002", "--output", output, "--overwrite"]
        bare = _median_seconds([sys.executable, "-c", "pass"])
        rows = [("python -c pass", f"{bare:.3f} s", "the interpreter alone")]
        for label, command in (("fmurig --help", [fmurig, "--help"]), ("fmurig --version", [fmurig, "--version"]),
                               ("fmurig run (2 ms, 5 FMUs)", [fmurig, *run])):
            seconds = _median_seconds(command)
            rows.append((label, f"{seconds:.3f} s", f"{seconds - bare:.3f} s more than the bare interpreter"))
            print(f"  {label}: {seconds:.3f} s")
        first = _median_to_first_step(run)
        rows.append(("fmurig run: process start to first step (target ≤ 0.3 s)", f"{first:.3f} s",
                     "load, plan, unpack and instantiate five FMUs, initialize"))
        print(f"  to the first step: {first:.3f} s")
        peak = _peak_mebibytes([fmurig, "run", str(Path("fmus") / "pantilt_gyro_fuzzy.ssp"), "--parameter-set", "ship",
                                "--stop-time", "20", "--output", output, "--overwrite"])
        rows.append(("(k) fmurig run, flagship 20 s: peak resident memory (target ≤ 60 MiB)", f"{peak:.0f} MiB",
                     "one process, the kernel's count"))
        print(f"  peak memory, flagship 20 s: {peak:.0f} MiB")
    return rows
