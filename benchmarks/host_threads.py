"""(e) A C host with no Python stepping an FMU from a worker thread, as ecos and OMSimulator
do, against the thread that started the FMU's Python (the plain C host, `time` command):
each host thread keeps one Python thread state for its life, so a worker's calls should cost
what the main thread's do (goal ≤ 1.1×). Signal (the lightest step) and PanTilt (the
heaviest) for 40 000 and 4000 steps of 1 ms; best of five rounds, main and worker interleaved in
one process."""
import tempfile
from pathlib import Path

from fmurig.toolchain import fmi_host

ROUNDS = 5
CASES = (("Signal", 0.001, 40.0), ("PanTilt", 0.001, 4.0))   # FMU, step, stop time


def _times(fmu, folder, step, stop):
    unpacked = fmi_host.unpack(fmu, folder)
    load, instantiate = unpacked.load(0)
    commands = [load]
    for _ in range(ROUNDS):
        for where in ("main", "thread"):
            commands += [instantiate, f"time 0 0 {stop!r} {step!r} {where}", "free 0"]
    run = fmi_host.run_script(commands, env=fmi_host.clean_environment(home=folder))
    seconds = [float(line.split()[2]) for line in run.answers(0, "time")]
    if run.returncode or len(seconds) != 2 * ROUNDS or min(seconds) < 0:
        raise RuntimeError(f"the C host failed: {run.describe()}")
    return min(seconds[0::2]), min(seconds[1::2])


def measure(log=print, fmus=Path("fmus")):
    rows = []
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_threads_") as temp:
        for name, step, stop in CASES:
            main, worker = _times(Path(fmus) / f"{name}.fmu", Path(temp) / name, step, stop)
            steps = round(stop / step)
            rows.append((f"(e) {name}: one step from a worker thread / from the main thread",
                         f"{worker / main:.2f}×",
                         f"{worker / steps * 1e6:.1f} µs against {main / steps * 1e6:.1f} µs per step "
                         f"({steps} steps of {step * 1e3:g} ms)"))
    for a, b, c in rows:
        log(f"  {a:<62} {b:>7}  {c}")
    return rows
