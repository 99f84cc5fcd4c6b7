"""The flagship exported as one FMU (`fmurig export`, issue 17): `pantilt_gyro_fuzzy` on
`ship` in Jacobi mode, 20 s simulated, (e) run by libcosim at 1 ms communication steps,
against libcosim running the flagship SSP (the ratio is reported) and against `fmurig run`
of the same system (target: the exported FMU at least as fast, within 10 %). libcosim's
own cost per communication step is measured apart, with an exported system of a single
`Signal` (a few µs of model work), and the exported FMU is also timed in fmpy at the
camera's 40 ms step, where the host's per-step cost vanishes. Best of three, runs
interleaved; the exported FMU's outputs are checked equal to `fmurig run`'s first.
"""
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.flagship import REPEATS, STOP, _archive_with_set_first, _libcosim, _ours


def _libcosim_fmu(fmu, stop):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(round(1e-3 * 1e9)))
    execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="flagship"))
    start = time.perf_counter()
    assert execution.simulate_until(target_time=int(round(stop * 1e9)))
    return time.perf_counter() - start


def _single_signal(workdir):
    """A system of one Signal, exported: libcosim's own cost per step."""
    from orchestrator import resolve_system
    from toolchain.export import export
    from toolchain.pack import pack_system

    folder = Path(workdir) / "signal"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(_SIGNAL_SSD)
    archive = pack_system(folder, resolve_system("pantilt_sensors").parent, Path(workdir) / "signal.ssp")
    return export(archive, output=Path(workdir) / "signal.fmu")


_SIGNAL_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" name="signal" version="1.0">
  <ssd:System name="signal"><ssd:Elements>
    <ssd:Component name="source" source="resources/Signal.fmu"/>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="20.0"><ssd:Annotations>
    <ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
      <osp:FixedStepAlgorithm baseStepSize="0.001"/></osp:Algorithm></ssc:Annotation>
  </ssd:Annotations></ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def _fmpy(fmu, stop, step):
    from fmpy import simulate_fmu

    start = time.perf_counter()
    simulate_fmu(str(fmu), stop_time=stop, output_interval=step)
    return time.perf_counter() - start


def measure(log=print):
    from fmpy import simulate_fmu

    from toolchain.export import export

    with tempfile.TemporaryDirectory(prefix="fmurig_bench_export_") as workdir:
        archive = _archive_with_set_first(workdir)
        fmu = export(archive, algorithm="jacobi", expose=["PanTilt.alpha", "PanTilt.beta"],
                     output=Path(workdir) / "flagship.fmu")
        signal = _single_signal(workdir)
        _, short = _ours(archive, 0.4, Path(workdir) / "short")
        exported = simulate_fmu(str(fmu), stop_time=0.4, output_interval=1e-3)
        difference = float(np.abs(exported["PanTilt.alpha"] - short["PanTilt"]["alpha"]).max())
        times = {"fmu": [], "ssp": [], "run": [], "signal": [], "fmpy": []}
        for _ in range(REPEATS):
            times["fmu"].append(_libcosim_fmu(fmu, STOP))
            times["ssp"].append(_libcosim(archive, STOP))
            times["run"].append(_ours(archive, STOP, Path(workdir) / "run")[0])
            times["signal"].append(_libcosim_fmu(signal, STOP))
            times["fmpy"].append(_fmpy(fmu, STOP, 0.04))
    best = {k: min(v) for k, v in times.items()}
    per_step = best["signal"] / round(STOP / 1e-3)
    rows = [("(e) exported FMU equals fmurig run (max abs difference)", f"{difference:.1e}", "PanTilt.alpha, 0.4 s"),
            ("(e) libcosim, the flagship SSP (Jacobi)", f"{best['ssp']:.2f} s", ""),
            ("(e) libcosim, the exported FMU at 1 ms", f"{best['fmu']:.2f} s", ""),
            ("(e) exported FMU / SSP in libcosim", f"{best['fmu'] / best['ssp']:.2f}", ""),
            ("(e) fmurig run, Jacobi", f"{best['run']:.2f} s", ""),
            ("(e) exported FMU in libcosim / fmurig run (target ≤ 1.1)", f"{best['fmu'] / best['run']:.2f}", ""),
            ("(e) libcosim's own cost per 1 ms step (one Signal)", f"{1e6 * per_step:.0f} µs", "20 000 steps"),
            ("(e) exported FMU in libcosim, less that cost, / fmurig run",
             f"{(best['fmu'] - best['signal']) / best['run']:.2f}", ""),
            ("(e) exported FMU in fmpy at 40 ms steps", f"{best['fmpy']:.2f} s", "includes loading"),
            ("(e) exported FMU in fmpy / fmurig run", f"{best['fmpy'] / best['run']:.2f}", "")]
    for a, b, c in rows:
        log(f"  {a:<56} {b:>10}  {c}")
    return rows
