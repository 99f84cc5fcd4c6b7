"""`python -m benchmarks [NAME ...]`: run the benchmarks, print their tables and update
their sections of `results/benchmarks/RESULTS.md` (each with the machine and date it ran
on); `--update` writes the tracked `benchmarks/RESULTS.md` instead. The default runs them
all (under 10 minutes here, about 6 of them the 1-hour run)."""
import argparse
import re
import time
from pathlib import Path

from benchmarks import (export, flagship, fmu_costs, frequency_response, host_threads, long_run, machine,
                        master_cost, pantilt_model, startup, sweep_speedup, warm_start)

BENCHMARKS = {"flagship": ("The flagship against libcosim and a monolithic loop", flagship),
              "fmu-costs": ("Cost of one FMU step", fmu_costs),
              "pantilt-model": ("The gimbal's model step against a baseline", pantilt_model),
              "export": ("The flagship exported as one FMU", export),
              "host-threads": ("FMU calls from a C host's worker thread", host_threads),
              "sweep": ("Sweeps on a local Dask cluster", sweep_speedup),
              "startup": ("Start-up of the command line", startup),
              "warm-start": ("Warm-start sweeps from a checkpoint", warm_start),
              "frequency-response": ("Frequency response of two loops", frequency_response),
              "master-cost": ("The master's own cost against its peers", master_cost),
              "long-run": ("One simulated hour of the flagship", long_run)}
DEFAULT = tuple(BENCHMARKS)
HEADER = ("# Benchmark results\n\nWritten by `python -m benchmarks` (see `benchmarks/__main__.py`). "
          "Each section says when and where it was measured; ratios are measured within one run.\n")


def _sections(text):
    """{title: section text} of an existing results file, in order."""
    parts = re.split(r"(?m)^## ", text)
    return {part.split("\n", 1)[0]: "## " + part for part in parts[1:]}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("names", nargs="*", help=f"some of {', '.join(BENCHMARKS)} "
                        f"(default: {' '.join(DEFAULT)})")
    parser.add_argument("--results", default=str(Path("results") / "benchmarks" / "RESULTS.md"),
                        help="results file (default: %(default)s)")
    parser.add_argument("--update", action="store_true",
                        help="write the tracked benchmarks/RESULTS.md (the numbers the README quotes)")
    args = parser.parse_args(argv)
    if args.update:
        args.results = str(Path(__file__).with_name("RESULTS.md"))
    unknown = sorted(set(args.names) - set(BENCHMARKS))
    if unknown:
        parser.error(f"no benchmark named {', '.join(unknown)} (choose from {', '.join(BENCHMARKS)})")
    results = Path(args.results)
    sections = _sections(results.read_text()) if results.exists() else {}
    started = time.perf_counter()
    for name in args.names or DEFAULT:
        title, module = BENCHMARKS[name]
        described = machine.describe()
        print(f"{title}\n  {described}")
        rows = module.measure()
        lines = [f"## {title}\n", f"`python -m benchmarks {name}` on {described}.\n",
                 (module.__doc__ or "").strip() + "\n", "| measurement | value | note |", "|---|---|---|"]
        sections[title] = "\n".join(lines + [f"| {a} | {b} | {c} |" for a, b, c in rows]) + "\n"
    ordered = [sections[t] for t, _ in BENCHMARKS.values() if t in sections]
    header = HEADER
    previous = re.search(r"(?m)^The whole bench .*$", results.read_text()) if results.exists() else None
    if not args.names:
        minutes = (time.perf_counter() - started) / 60.0
        header += f"\nThe whole bench (`python -m benchmarks`) took {minutes:.1f} min on {machine.describe()}.\n"
        print(f"the whole bench took {minutes:.1f} min")
    elif previous:
        header += "\n" + previous.group(0) + "\n"
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text(header + "\n" + "\n".join(ordered))
    print(f"wrote {results}")


if __name__ == "__main__":
    main()
