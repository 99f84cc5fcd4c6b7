"""One simulated hour of the flagship (`pantilt_gyro_fuzzy` on `ship`, 3.6 million
1-ms ticks) recorded to Parquet, in a fresh process (issue 7 (d), target peak resident
memory ≤ 300 MB): the master holds no history; tables are flushed in 4096-row blocks."""
import time

from benchmarks.flagship import peak_memory

HOUR = 3600.0


def measure(log=print):
    start = time.perf_counter()
    memory = peak_memory(HOUR)
    wall = time.perf_counter() - start
    rows = [("(d) peak RSS, 1 h simulated, recorded (Parquet)", f"{memory:.0f} MB", "target ≤ 300 MB"),
            ("(d) wall time of that run", f"{wall / 60:.1f} min", f"{wall / HOUR:.3f} s per simulated s")]
    for a, b, c in rows:
        log(f"  {a:<48} {b:>10}  {c}")
    return rows
