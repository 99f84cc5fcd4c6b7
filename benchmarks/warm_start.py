"""(g) Warm-start sweeps: a Monte Carlo of target steps after a settled transient. The
flagship (pantilt_gyro_fuzzy, noisy set) runs 10 s; the target steps at 8.5 s by an
amplitude drawn per run. The full sweep simulates every run from 0 s; the warm-start
sweep (`--from-checkpoint`) starts every run from one checkpoint at 8 s, made once by a
run of the transient alone (its cost is counted). Both in-process (`--scheduler serial`) in this one process, so the
ratio compares like with like; the final values of the two sweeps' runs are compared
too (equal bit for bit: the step acts only after the checkpoint)."""
import tempfile
import time
from pathlib import Path

RUNS = 6
STOP, CHECKPOINT, STEP_TIME = 10.0, 8.0, 8.5
METRICS = ["final:PanTilt.alpha", "final:Camera.e_az"]


def measure():
    import pyarrow.parquet as pq

    from fmurig import master
    from fmurig.studies.sweep import SERIAL, Sweep

    archive = Path("fmus") / "pantilt_gyro_fuzzy.ssp"
    amplitude = "Target.x_step_amp=uniform(0.5,3)"
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_warm_") as folder:
        folder = Path(folder)
        started = time.perf_counter()
        # the transient alone: to one base step past the checkpoint
        transient = master.run(archive, parameter_set="noisy", stop_time=CHECKPOINT + 0.001,
                               checkpoint_at=[CHECKPOINT],
                               overrides={"Target.x_step_time": STEP_TIME}, output=folder / "transient")
        checkpoint_seconds = time.perf_counter() - started
        # the noise of every full run is the checkpointed run's: the same seeds
        seeds = [f"{component}.seed=[{seed}]" for component, seed in transient.metadata["seeds"].items()]
        started = time.perf_counter()
        full = Sweep(archive, "noisy", [amplitude, f"Target.x_step_time=[{STEP_TIME}]", *seeds], samples=RUNS,
                     seed=3, metrics=METRICS, stop_time=STOP, output=folder / "full")
        full_table = full.run(SERIAL, log=lambda *_: None)
        full_seconds = time.perf_counter() - started
        started = time.perf_counter() - checkpoint_seconds
        warm = Sweep(archive, None, [amplitude], samples=RUNS, seed=3, metrics=METRICS, stop_time=STOP,
                     output=folder / "warm", from_checkpoint=folder / "transient" / "checkpoints" / "8")
        warm_table = warm.run(SERIAL, log=lambda *_: None)
        warm_seconds = time.perf_counter() - started
        a, b = pq.read_table(full_table).to_pydict(), pq.read_table(warm_table).to_pydict()
        compared = [c for c in b if c not in ("run", "seed", "message")]
        same = all(a[c] == b[c] for c in compared) and set(b["status"]) == {"completed"}
    print(f"  full {full_seconds:.1f} s, warm {warm_seconds:.1f} s (checkpoint {checkpoint_seconds:.1f} s), "
          f"same rows: {same}")
    return [(f"full sweep: {RUNS} runs of {STOP:g} s", f"{full_seconds:.1f} s", "every run from 0 s"),
            (f"warm-start sweep: checkpoint at {CHECKPOINT:g} s + {RUNS} runs of {STOP - CHECKPOINT:g} s",
             f"{warm_seconds:.1f} s", f"the checkpointed run {checkpoint_seconds:.1f} s of it"),
            ("full / warm", f"{full_seconds / warm_seconds:.2f}", "measured in this one run"),
            ("rows (drawn amplitudes and final values) equal", "yes" if same else "NO",
             "the step acts only after the checkpoint")]
