"""(g) The gimbal's model alone — one 1 ms step of `PanTiltPlant` (its exponential
integrator and the joint equations) on the ship's base motion, driven by smooth voltages —
in this tree against the same model at a baseline revision of the repository (`BASELINE`,
the model before its speed work; `git archive` gives its files), each in its own process,
alternated, best of five 5000-step runs in each, the median of three processes each. The
final states of the two are compared. Target: at most half the baseline's time."""
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BASELINE = "40a761d"
PROCESSES = 3
ROOT = Path(__file__).resolve().parent.parent
_DRIVE = """
import json, math, sys, time
from fmurig.models.plants.pantilt import dynamics
from fmurig.models.plants.prescribed import Prescribed
def run(steps=5000):
    base = dynamics.BaseMotion(roll=Prescribed(amp=math.radians(10.0), freq=0.2),
                               pitch=Prescribed(amp=math.radians(5.0), freq=0.15))
    plant = dynamics.PanTiltPlant(dynamics.Gimbal(), base, [0.0] * 6)
    start = time.perf_counter()
    for k in range(steps):
        plant.step(k * 1e-3, 1e-3, 3.0 * math.sin(k * 1e-3), 2.0 * math.cos(k * 2e-3))
    return (time.perf_counter() - start) / steps, plant.state
best = min(run()[0] for _ in range(5))
print(json.dumps([best, run()[1]]))
"""


def _step(tree):
    """(seconds per step, final state) of the model in `tree`, in a new process."""
    done = subprocess.run([sys.executable, "-c", _DRIVE], capture_output=True, text=True, check=True,
                          env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"}, cwd=tree)
    return json.loads(done.stdout)


def measure(log=print):
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_model_") as folder:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", BASELINE, "fmurig/__init__.py", "fmurig/models"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
        before, now = [], []
        for _ in range(PROCESSES):
            before.append(_step(Path(folder)))
            now.append(_step(ROOT))
    gap = max(abs(a - b) for a, b in zip(before[0][1], now[0][1]))
    base, ours = statistics.median(t for t, _ in before), statistics.median(t for t, _ in now)
    rows = [(f"(g) PanTilt model step at {BASELINE}", f"{base * 1e6:.1f} µs", "best of five 5000-step runs"),
            ("(g) PanTilt model step, this tree", f"{ours * 1e6:.1f} µs", ""),
            ("(g) this tree / baseline (target ≤ 0.5)", f"{ours / base:.2f}",
             f"final states differ by {gap:.1e} at most")]
    for a, b, c in rows:
        log(f"  {a:<52} {b:>10}  {c}")
    return rows
