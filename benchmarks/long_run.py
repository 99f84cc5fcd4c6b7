"""One simulated hour of the flagship (`pantilt_gyro_fuzzy` on `ship`, 3.6 million
1-ms ticks) recorded to Parquet, in a fresh process (target peak resident
memory ≤ 300 MB): the master holds no history; tables are flushed in 4096-row blocks."""
import subprocess
import sys
import time

from benchmarks.flagship import PARAMETER_SET, SYSTEM

HOUR = 3600.0


def peak_memory(stop):
    """(peak RSS [MB], rows recorded for the gimbal) of a fresh process running the
    flagship for `stop` s with recording on."""
    script = ("import resource, sys, tempfile\nfrom fmurig import master\n"
              "import pyarrow.parquet as pq\n"
              "tenths = [0]\n"
              "def progress(done, total):   # every tenth of the run, on stderr\n"
              "    if done * 10 // total > tenths[0]:\n"
              "        tenths[0] = done * 10 // total\n"
              "        print(f'  {tenths[0] * 10} % simulated', file=sys.stderr, flush=True)\n"
              "with tempfile.TemporaryDirectory() as d:\n"
              f"    master.run({SYSTEM!r}, parameter_set={PARAMETER_SET!r}, stop_time={stop!r},"
              " output=d, format='parquet', progress=progress)\n"
              "    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
              "    print(peak, pq.ParquetFile(d + '/PanTilt.parquet').metadata.num_rows)\n")
    # started from a small process: a process's peak counts what it held when forked
    small_parent = "import subprocess, sys; sys.exit(subprocess.run(sys.argv[1:]).returncode)"
    out = subprocess.run([sys.executable, "-I", "-c", small_parent, sys.executable, "-c", script],
                         stdout=subprocess.PIPE, text=True, check=True)
    peak, rows = out.stdout.split()[-2:]
    return int(peak) / 1024.0, int(rows)


def measure(log=print):
    start = time.perf_counter()
    memory, gimbal_rows = peak_memory(HOUR)
    wall = time.perf_counter() - start
    rows = [("(d) peak RSS, 1 h simulated, recorded (Parquet)", f"{memory:.0f} MB",
             f"target ≤ 300 MB; {gimbal_rows} gimbal rows on disk"),
            ("(d) wall time of that run", f"{wall / 60:.1f} min", f"{wall / HOUR:.3f} s per simulated s")]
    for a, b, c in rows:
        log(f"  {a:<48} {b:>10}  {c}")
    return rows
