"""The flagship exported as one FMU (`fmurig export`): `pantilt_gyro_fuzzy` on
`ship` in Jacobi mode, 20 s simulated, (e) run by libcosim at 1 ms communication steps,
against libcosim running the flagship SSP (the ratio is reported) and against `fmurig run`
of the same system (target: the exported FMU at least as fast, within 10 %).

libcosim hands every step of every FMU to a worker thread and waits for it. On this
virtual machine a waiting thread's CPU halts, and waking it costs tens of µs, whatever the
FMU: the plain C probe FMU (`fmurig/toolchain/probe_fmu.c`), whose step only keeps its CPU busy —
not at all, or as long as the exported FMU's step takes — run with and without that
handoff (libcosim confined to one CPU, in a child process), measures it. The exported FMU
is therefore also timed where the host's handoff is cheap: libcosim confined to one CPU,
the plain C host (`fmurig/toolchain/fmi_host.c`, a whole process: starting Python, loading,
20 000 steps) and fmpy, each at 1 ms steps. Best of three, runs interleaved; the exported
FMU's outputs are checked equal to `fmurig run`'s first.
"""
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.flagship import REPEATS, STOP, _archive_with_set_first, _libcosim, _ours
from fmurig.toolchain.probe import BUSY_VR, probe_fmu


def _libcosim_fmu(fmu, stop, busy=None):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    start = time.perf_counter()   # loading included, as in fmurig run's time
    execution = CosimExecution.from_step_size(step_size=int(round(1e-3 * 1e9)))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="flagship"))
    if busy is not None:
        execution.real_initial_value(index, BUSY_VR, busy)
    assert execution.simulate_until(target_time=int(round(stop * 1e9)))
    return time.perf_counter() - start


def _libcosim_one_cpu(fmu, stop, busy=None):
    """_libcosim_fmu in a child process confined to one CPU: libcosim's handoffs then
    never wait for a halted CPU."""
    code = f"from benchmarks.export import _libcosim_fmu; print(_libcosim_fmu({str(fmu)!r}, {stop!r}, {busy!r}))"
    cpu = min(os.sched_getaffinity(0))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          cwd=Path(__file__).parents[1], preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    return float(done.stdout.split()[-1])


def _c_host(fmu, workdir, stop, step):
    """The exported FMU in the plain C host, a whole process; also the time of the same
    process with no step (starting Python, loading, initializing)."""
    from fmurig.toolchain import fmi_host

    unpacked = fmi_host.unpack(fmu, Path(workdir) / "c-host")
    elapsed = []
    for run in ([f"simulate 0 0 {stop!r} {step!r}"], [f"initialize 0 0 {stop!r}"]):
        start = time.perf_counter()
        host = fmi_host.run_script(unpacked.load(0, "flagship") + run + ["free 0"],
                                   env=fmi_host.clean_environment(home=workdir))
        elapsed.append(time.perf_counter() - start)
        if host.returncode or host.failures():
            raise RuntimeError(f"the C host failed: {host.describe()}")
    return elapsed


def _fmpy(fmu, stop, step):
    from fmpy import simulate_fmu

    start = time.perf_counter()
    simulate_fmu(str(fmu), stop_time=stop, output_interval=step)
    return time.perf_counter() - start


def measure(log=print):
    from fmpy import simulate_fmu

    from fmurig.toolchain.export import export

    ticks = round(STOP / 1e-3)
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_export_") as workdir:
        archive = _archive_with_set_first(workdir)
        fmu = export(archive, algorithm="jacobi", expose=["PanTilt.alpha", "PanTilt.beta"],
                     output=Path(workdir) / "flagship.fmu")
        busy = probe_fmu(workdir)
        _, short = _ours(archive, 0.4, Path(workdir) / "short")
        exported = simulate_fmu(str(fmu), stop_time=0.4, output_interval=1e-3)
        difference = float(np.abs(exported["PanTilt.alpha"] - short["PanTilt"]["alpha"]).max())
        times = {k: [] for k in ("fmu", "ssp", "run", "idle", "one_cpu", "busy", "busy_one_cpu", "c_host",
                                 "c_host_start", "fmpy")}
        for _ in range(REPEATS):
            times["fmu"].append(_libcosim_fmu(fmu, STOP))
            times["ssp"].append(_libcosim(archive, STOP))
            times["run"].append(_ours(archive, STOP, Path(workdir) / "run")[0])
            times["idle"].append(_libcosim_fmu(busy, STOP, 0.0))
            times["one_cpu"].append(_libcosim_one_cpu(fmu, STOP))
            step_time = min(times["one_cpu"]) / ticks
            times["busy"].append(_libcosim_fmu(busy, STOP, step_time))
            times["busy_one_cpu"].append(_libcosim_one_cpu(busy, STOP, step_time))
            whole, starting = _c_host(fmu, workdir, STOP, 1e-3)
            times["c_host"].append(whole)
            times["c_host_start"].append(starting)
            times["fmpy"].append(_fmpy(fmu, STOP, 1e-3))
    best = {k: min(v) for k, v in times.items()}
    run = best["run"]
    handoff = best["busy"] - best["busy_one_cpu"]
    rows = [("(e) exported FMU equals fmurig run (max abs difference)", f"{difference:.1e}", "PanTilt.alpha, 0.4 s"),
            ("(e) libcosim, the flagship SSP (Jacobi)", f"{best['ssp']:.2f} s", ""),
            ("(e) libcosim, the exported FMU at 1 ms", f"{best['fmu']:.2f} s", "loading included"),
            ("(e) exported FMU / SSP in libcosim", f"{best['fmu'] / best['ssp']:.2f}", "the ratio asked for"),
            ("(e) fmurig run, Jacobi", f"{run:.2f} s", "loading, 20 000 ticks, recording"),
            ("(e) exported FMU in libcosim / fmurig run (target ≤ 1.1)", f"{best['fmu'] / run:.2f}", ""),
            ("(e) libcosim at 1 ms, a C FMU that returns at once", f"{best['idle']:.2f} s",
             f"{1e6 * best['idle'] / ticks:.0f} µs per step, {best['idle'] / run:.2f} of fmurig run"),
            (f"(e) libcosim at 1 ms, a C FMU busy {1e6 * step_time:.0f} µs per step", f"{best['busy']:.2f} s",
             f"confined to one CPU {best['busy_one_cpu']:.2f} s: the handoff costs "
             f"{1e6 * handoff / ticks:.0f} µs per step"),
            ("(e) exported FMU in libcosim, less that handoff, / fmurig run",
             f"{(best['fmu'] - handoff) / run:.2f}", ""),
            ("(e) exported FMU in libcosim confined to one CPU / fmurig run", f"{best['one_cpu'] / run:.2f}",
             f"{best['one_cpu']:.2f} s"),
            ("(e) exported FMU in the plain C host at 1 ms / fmurig run", f"{best['c_host'] / run:.2f}",
             f"{best['c_host']:.2f} s, the whole process; {best['c_host_start']:.2f} s of it without steps"),
            ("(e) exported FMU in fmpy at 1 ms / fmurig run", f"{best['fmpy'] / run:.2f}",
             f"{best['fmpy']:.2f} s, with loading and recording")]
    for a, b, c in rows:
        log(f"  {a:<60} {b:>10}  {c}")
    return rows
