"""Sweep speed-up from 1 to 2 local Dask workers on a 20-run study (target ≥ 1.7×).

The study: `quadrotor_identified_pid`, b̂ uniform over ±40 % inertia, 20 runs of 20 s
(IMU noise seed per run). Each cluster is started before the clock starts, so the ratio is the
runs' throughput, not the cluster's start-up.
"""
import tempfile
import time
from pathlib import Path

STUDY = dict(system="quadrotor_identified_pid", parameter_set="nominal",
             variations=["Plant.b_hat=uniform(34.285714285714285, 80.0)"], samples=20, seed=1, stop_time=20.0)


def _timed_sweep(workers, output):
    from dask.distributed import LocalCluster

    from fmurig.studies.sweep import Sweep

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster:
        sweep = Sweep(output=output, **STUDY)
        start = time.perf_counter()
        table = sweep.run(scheduler=cluster.scheduler_address, log=lambda *_: None)
        return time.perf_counter() - start, table


def measure(log=print):
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_sweep_") as workdir:
        one, table_one = _timed_sweep(1, Path(workdir) / "one")
        two, table_two = _timed_sweep(2, Path(workdir) / "two")
        equal = table_one.read_bytes() == table_two.read_bytes()
    rows = [("sweep, 20 runs, 1 local worker", f"{one:.1f} s", ""),
            ("sweep, 20 runs, 2 local workers", f"{two:.1f} s", ""),
            ("speed-up 1 → 2 workers (target ≥ 1.7×)", f"{one / two:.2f}×",
             "tables identical" if equal else "TABLES DIFFER")]
    for row in rows:
        log(f"  {row[0]:<42} {row[1]:>8}  {row[2]}")
    return rows
