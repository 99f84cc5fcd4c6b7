"""(j) The master's own cost against its peers: chains of 2, 10 and 100 C FMUs — the
conformance tests' `Passthrough` model (tests/conformance_fmus, built with gcc: y = u, a few
nanoseconds of work), each one's `real_out` connected to the next one's `real_in` — stepped
at 1 ms by fmurig (the master core's tick loop, `--algorithm jacobi` as libcosim's and
ecos's fixed-step algorithms are), libcosim and ecos. The model costs next to nothing, so
the time per component step is the master's own: moving the values, calling the FMI
functions, recording (fmurig records every output; the peers record nothing). fmurig's is
the difference of a long and a third as long run (start-up cancels out; 300 000
component steps in the long one, at least 3000 steps), the best of three; the peers' is
their stepping call over the same difference in steps. Target: fmurig the lowest, and linear in the number
of components."""
import ctypes
import glob
import sys
import tempfile
import time
from pathlib import Path

CHAINS = (2, 10, 100)
STEP = 0.001
COMPONENT_STEPS = 300_000   # per measurement: a chain of N runs COMPONENT_STEPS / N steps (at least 3000)


def _steps(count):
    """(short, long): the two run lengths whose difference is measured."""
    longer = max(3000, COMPONENT_STEPS // count)
    return longer // 3, longer


def _archive(folder, count, fmu):
    from tests.ssp_writer import ssd_text, write_archive

    _, longer = _steps(count)
    connectors = [("real_in", "input", "Real"), ("real_out", "output", "Real")]
    components = [(f"c{i}", fmu.name, STEP, connectors) for i in range(count)]
    wires = [(f"c{i}", "real_out", f"c{i + 1}", "real_in") for i in range(count - 1)]
    return write_archive(Path(folder) / f"chain_{count}.ssp",
                         ssd_text(f"chain_{count}", components, wires, base_step=STEP, stop_time=longer * STEP),
                         [fmu])


def _fmurig(archive, count):
    from fmurig import master

    times, (short, longer) = {}, _steps(count)
    for steps in (short, longer):
        best = float("inf")
        for _ in range(3):
            started = time.perf_counter()
            master.run(archive, stop_time=steps * STEP, algorithm="jacobi")
            best = min(best, time.perf_counter() - started)
        times[steps] = best
    return (times[longer] - times[short]) / (longer - short)


def _libcosim(archive, count):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp_path=str(archive))
    short, longer = _steps(count)
    execution.step(1)
    started = time.perf_counter()
    execution.step(longer - short)
    return (time.perf_counter() - started) / (longer - short)


def _ecos(count, fmu):
    for library in sorted(glob.glob(f"{sys.prefix}/lib/libtbb.so.12")):
        ctypes.CDLL(library, mode=ctypes.RTLD_GLOBAL)
    from ecospy import EcosSimulation, EcosSimulationStructure

    with EcosSimulationStructure() as structure:
        for i in range(count):
            structure.add_model(f"c{i}", str(fmu))
        for i in range(count - 1):
            structure.make_real_connection(f"c{i}::real_out", f"c{i + 1}::real_in")
        with EcosSimulation(structure=structure, step_size=STEP) as simulation:
            short, longer = _steps(count)
            simulation.init()
            simulation.step(1)
            started = time.perf_counter()
            simulation.step(longer - short)
            return (time.perf_counter() - started) / (longer - short)


def _peer(function, *args):
    try:
        return function(*args)
    except ImportError:
        return None


def measure():
    from tests.conformance_fmus.corpus import build

    rows = []
    with tempfile.TemporaryDirectory(prefix="fmurig_bench_chain_") as folder:
        build("Passthrough", folder)
        fmu = Path(folder) / "Passthrough.fmu"
        for count in CHAINS:
            archive = _archive(folder, count, fmu)
            per_step = {"fmurig": _fmurig(archive, count), "libcosim": _peer(_libcosim, archive, count),
                        "ecos": _peer(_ecos, count, fmu)}
            for name, seconds in per_step.items():
                if seconds is None:
                    rows.append((f"{count} components, {name}", "not installed", ""))
                    continue
                per_component = 1e6 * seconds / count
                ratio = "" if name == "fmurig" else f"{seconds / per_step['fmurig']:.2f}× fmurig's time"
                rows.append((f"{count} components, {name}", f"{per_component:.3f} µs per component step",
                             f"{1e6 * seconds:.1f} µs per step of the chain; {ratio}".rstrip("; ")))
                print(f"  {count:3d} components, {name:8s}: {per_component:.3f} µs per component step {ratio}")
    return rows
