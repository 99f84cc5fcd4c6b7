"""The flagship: `pantilt_gyro_fuzzy` on `ship`, 20 s simulated (issue 7 (a), target
ours/libcosim ≤ 0.25), on the same archive in Jacobi mode, after checking that both
masters give equal results over the first 0.4 s. Also a longer recorded run's peak
resident memory (issue 7 (d)), in a fresh process.
"""
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SYSTEM, PARAMETER_SET, STOP = "pantilt_gyro_fuzzy", "ship", 20.0


def _archive_with_set_first(workdir):
    """libcosim applies each component's first parameter binding: an archive copy with
    `ship` first, so both masters run the same parameters."""
    from orchestrator.api import resolve_system
    from orchestrator.pack import pack_system
    from orchestrator.api import ROOT

    source = ROOT / "ssp" / SYSTEM
    folder = Path(workdir) / SYSTEM
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_bytes((source / "SystemStructure.ssd").read_bytes())
    (folder / "ship.ssv").write_text((source / "ship.ssv").read_text().replace('name="ship"', 'name="nominal"'))
    return pack_system(folder, resolve_system(SYSTEM).parent, Path(workdir) / f"{SYSTEM}_ship.ssp")


def _libcosim(archive, stop, sample=False):
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp_path=str(archive))
    if not sample:
        start = time.perf_counter()
        assert execution.simulate_until(target_time=int(round(stop * 1e9)))
        return time.perf_counter() - start
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {i.name.decode(): i.index for i in execution.slave_infos()}["PanTilt"]
    reals = [v for v in execution.slave_variables(index) if v.causality == CosimVariableCausality.OUTPUT.value
             and v.type == CosimVariableType.REAL.value]
    rows = []
    for _ in range(round(stop / 1e-3)):
        execution.step(1)
        rows.append(observer.last_real_values(index, [v.reference for v in reals]))
    return {v.name.decode(): np.array([r[k] for r in rows]) for k, v in enumerate(reals)}


def _ours(archive, stop, output, algorithm="jacobi"):
    import orchestrator

    start = time.perf_counter()
    result = orchestrator.run(archive, stop_time=stop, algorithm=algorithm, output=output, format="parquet")
    return time.perf_counter() - start, result


def peak_memory(stop):
    """Peak RSS [MB] of a fresh process running the flagship for `stop` s, recording on."""
    script = ("import orchestrator, resource, sys, tempfile\n"
              "with tempfile.TemporaryDirectory() as d:\n"
              f"    orchestrator.run({SYSTEM!r}, parameter_set={PARAMETER_SET!r}, stop_time={stop!r},"
              " output=d, format='parquet')\n"
              "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1]) / 1024.0


def measure(log=print):
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_flagship_") as workdir:
        archive = _archive_with_set_first(workdir)
        _, short = _ours(archive, 0.4, Path(workdir) / "short")
        reference = _libcosim(archive, 0.4, sample=True)
        plant = short["PanTilt"]
        difference = max(float(np.abs(plant[name][1:] - values).max()) for name, values in reference.items())
        ours, _ = _ours(archive, STOP, Path(workdir) / "long")
        cosim = _libcosim(archive, STOP)
        default, _ = _ours(archive, STOP, Path(workdir) / "default", algorithm="feedthrough")
    memory_stop = 120.0
    memory = peak_memory(memory_stop)
    rows = [("flagship 20 s, results equal first", f"{difference:.1e}", "max |Δ| of PanTilt outputs over 0.4 s"),
            ("flagship 20 s, libcosim (Jacobi)", f"{cosim:.2f} s", ""),
            ("flagship 20 s, fmurig (Jacobi)", f"{ours:.2f} s", ""),
            ("flagship 20 s, fmurig (default feedthrough)", f"{default:.2f} s", ""),
            ("fmurig / libcosim (target ≤ 0.25)", f"{ours / cosim:.2f}", "same archive, same FMUs"),
            (f"peak RSS, {memory_stop:g} s flagship recorded (Parquet)", f"{memory:.0f} MB",
             "1-hour run not yet measured (see RESULTS.md text)")]
    for a, b, c in rows:
        log(f"  {a:<52} {b:>10}  {c}")
    return rows
