"""`python -m benchmarks [NAME ...]`: run the benchmarks, print their tables and write
`benchmarks/RESULTS.md` (machine and date included)."""
import argparse
from pathlib import Path

from benchmarks import flagship, fmu_costs, machine, sweep_speedup

BENCHMARKS = {"flagship": ("The flagship against libcosim and a monolithic loop (issue 7)", flagship),
              "fmu-costs": ("Cost of one FMU step (issue 7)", fmu_costs),
              "sweep": ("Sweeps on a local Dask cluster (issue 6)", sweep_speedup)}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("names", nargs="*", help=f"some of {', '.join(BENCHMARKS)} (default: all)")
    parser.add_argument("--results", default=str(Path(__file__).with_name("RESULTS.md")))
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(BENCHMARKS))
    if unknown:
        parser.error(f"no benchmark named {', '.join(unknown)} (choose from {', '.join(BENCHMARKS)})")
    names = args.names or list(BENCHMARKS)
    described = machine.describe()
    print(described)
    sections = [f"# Benchmark results\n\nMeasured by `python -m benchmarks {' '.join(args.names)}`".rstrip()
                + f" on {described}. Ratios are measured within one run.\n"]
    for name in names:
        title, module = BENCHMARKS[name]
        print(title)
        rows = module.measure()
        lines = [f"## {title}\n", (module.__doc__ or "").strip() + "\n", "| measurement | value | note |",
                 "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
        sections.append("\n".join(lines) + "\n")
    Path(args.results).write_text("\n".join(sections))
    print(f"wrote {args.results}")


if __name__ == "__main__":
    main()
