"""(i) Frequency response: the wall time of `fmurig frequency-response` — run to the
operating point once, a stepped-sine experiment per frequency from the saved state, the
margins' refinement, the table, the JSON and the Bode and Nyquist figures — on the attitude
loop (`quadrotor_identified_pid` broken at `roll.u → Plant.u_roll`, 10 frequencies
0.2–40 Hz, 8 periods each) and on type 3's rate loop (`pantilt_gyro_fuzzy` at
`RateStabilizer.u1 → PanTilt.u1`, 10 frequencies 0.5–100 Hz, 4 periods), each in a new
process. Target: each under a minute on 2 cores."""
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LOOPS = {
    "attitude loop": ["quadrotor_identified_pid", "--open-loop", "roll.u=Plant.u_roll", "--frequencies", "0.2:40:10",
                      "--amplitude", "0.1", "--periods", "8"],
    "type 3 rate loop": ["pantilt_gyro_fuzzy", "--open-loop", "RateStabilizer.u1=PanTilt.u1", "--frequencies",
                         "0.5:100:10", "--amplitude", "0.2", "--at", "2", "--settle", "0.5", "--periods", "4"],
}


def measure():
    fmurig = str(Path(sys.executable).parent / "fmurig")
    rows = []
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_frequency_") as folder:
        for name, arguments in LOOPS.items():
            started = time.perf_counter()
            done = subprocess.run([fmurig, "frequency-response", *arguments, "--folder", str(Path(folder) / name)],
                                  check=True, capture_output=True, text=True)
            seconds = time.perf_counter() - started
            margins = "; ".join(" ".join(line.split("(")[0].split()) for line in done.stdout.splitlines()
                                if line.startswith(("phase margin", "gain margin", "delay margin")))
            rows.append((f"{name}: {' '.join(arguments[:3])}", f"{seconds:.1f} s", margins))
            print(f"  {name}: {seconds:.1f} s ({margins})")
    return rows
