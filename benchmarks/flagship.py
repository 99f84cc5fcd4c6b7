"""The flagship: `pantilt_gyro_fuzzy` on `ship`, 20 s simulated.

(a) fmurig against libcosim on the same archive in Jacobi mode (target ratio ≤ 0.25),
after checking that both give equal results over the first 0.4 s; (b) fmurig (default
feedthrough) against the monolithic loop of `benchmarks/monolithic.py` (target ≤ 1.2),
after checking they agree, and (b′) the same for the ticks alone: fmurig's run less a run
of 2 s (which cancels the start-up) against the loop's time for those 18 s. Each time is the best of three, runs interleaved, because
this machine is shared. (c) is `fmu-costs`, (d) `long-run`.

Where fmurig's time goes beyond the models' (per 1 ms tick, see (c)): the tick loop runs
in C (`fmurig/master/stepping.c`: values moved, the FMUs' functions called through their
pointers, rows recorded in blocks), about 3 µs with recording; each FMI call enters the
slave's Python method straight from the FMU's shim (well under 1 µs of native work); what
remains is the FMUs' own Python around the laws — argument lists, value-reference tables,
the finiteness checks on inputs and state outputs — about 1.5–3 µs for each small
component and 10–20 µs for the gimbal (three calls, 18 values), for about 17 calls a tick.
"""
import tempfile
import time
from pathlib import Path

import numpy as np

SYSTEM, PARAMETER_SET, STOP, SHORT = "pantilt_gyro_fuzzy", "ship", 20.0, 2.0


def _archive_with_set_first(workdir):
    """libcosim applies each component's first parameter binding: an archive copy with
    `ship` first, so both masters run the same parameters."""
    from fmurig.master import resolve_system
    from fmurig.toolchain.build import ROOT
    from fmurig.toolchain.pack import pack_system

    source = ROOT / "fmurig" / "systems" / SYSTEM
    folder = Path(workdir) / SYSTEM
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_bytes((source / "SystemStructure.ssd").read_bytes())
    (folder / "ship.ssv").write_text((source / "ship.ssv").read_text().replace('name="ship"', 'name="nominal"'))
    return pack_system(folder, resolve_system(SYSTEM).parent, Path(workdir) / f"{SYSTEM}_ship.ssp")[0]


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
    from fmurig import master

    start = time.perf_counter()
    result = master.run(archive, stop_time=stop, algorithm=algorithm, output=output, format="parquet",
                        overwrite=True)   # each repeat replaces the last
    return time.perf_counter() - start, result


REPEATS = 3


def measure(log=print):
    from benchmarks.monolithic import flagship

    with tempfile.TemporaryDirectory(prefix="fmurig_bench_flagship_") as workdir:
        archive = _archive_with_set_first(workdir)
        _, short = _ours(archive, 0.4, Path(workdir) / "short")
        reference = _libcosim(archive, 0.4, sample=True)
        plant = short["PanTilt"]
        difference = max(float(np.abs(plant[name][1:] - values).max()) for name, values in reference.items())
        times = {"ours": [], "libcosim": [], "default": [], "short": [], "mono": []}
        for _ in range(REPEATS):
            times["ours"].append(_ours(archive, STOP, Path(workdir) / "jacobi")[0])
            times["libcosim"].append(_libcosim(archive, STOP))
            elapsed, result = _ours(archive, STOP, Path(workdir) / "default", algorithm="feedthrough")
            times["default"].append(elapsed)
            times["short"].append(_ours(archive, SHORT, Path(workdir) / "short_run", algorithm="feedthrough")[0])
            start = time.perf_counter()
            trajectory = np.array(flagship(STOP))
            times["mono"].append(time.perf_counter() - start)
        agreement = float(np.abs(result["PanTilt"]["alpha"] - trajectory[:, 0]).max())
    best = {k: min(v) for k, v in times.items()}
    ticks = best["default"] - best["short"]
    rows = [("(a) results equal first (max abs difference)", f"{difference:.1e}", "PanTilt outputs, 0.4 s, Jacobi"),
            ("(a) libcosim, Jacobi", f"{best['libcosim']:.2f} s", ""),
            ("(a) fmurig, Jacobi", f"{best['ours']:.2f} s", ""),
            ("(a) fmurig / libcosim (target ≤ 0.25)", f"{best['ours'] / best['libcosim']:.2f}", "same archive, same FMUs"),
            ("(b) monolithic loop, no FMI", f"{best['mono']:.2f} s", f"agrees to {agreement:.1e} rad in α"),
            ("(b) fmurig, default feedthrough", f"{best['default']:.2f} s", ""),
            ("(b) fmurig / monolithic (target ≤ 1.2)", f"{best['default'] / best['mono']:.2f}",
             "FMI, orchestration and start-up"),
            ("(b′) the ticks alone: fmurig / monolithic", f"{ticks / (best['mono'] * (STOP - SHORT) / STOP):.2f}",
             f"fmurig's {STOP:g} s run less its {SHORT:g} s run ({ticks:.2f} s), start-up cancelled")]
    for a, b, c in rows:
        log(f"  {a:<48} {b:>10}  {c}")
    return rows
