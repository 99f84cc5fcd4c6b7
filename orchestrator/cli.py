"""The `fmurig` command line."""
import argparse
import sys
from pathlib import Path

from orchestrator import build as build_module

EXIT_USAGE = 2


def _build(args):
    build_module.build_all(Path(args.dest), names=args.names or None)
    return 0


def _validate(args):
    from orchestrator.validate import validate

    paths = args.fmus or sorted(Path(args.dest).glob("*.fmu"))
    if not paths:
        print(f"no FMUs in {args.dest}: run 'fmurig build' first", file=sys.stderr)
        return EXIT_USAGE
    results = validate(paths)
    bad = 0
    for path, findings in results.items():
        print(f"{path.name}: {'ok' if not findings else f'{len(findings)} finding(s)'}")
        for finding in findings:
            print(f"  {finding}")
        bad += bool(findings)
    print(f"{len(results) - bad} of {len(results)} FMUs valid, "
          f"{sum(len(f) for f in results.values())} findings")
    return 1 if bad else 0


def _demo(args):
    from orchestrator.demo import run

    run(Path(args.dest), Path(args.output))
    return 0


def parser():
    p = argparse.ArgumentParser(prog="fmurig", description="FMI co-simulation of pan-tilt "
                                "tracking and quadrotor attitude control")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build every FMU into fmus/")
    b.add_argument("names", nargs="*", help="build only these FMUs (default: all)")
    b.add_argument("--dest", default=str(build_module.ROOT / "fmus"), help="output folder")
    b.set_defaults(run=_build)
    v = sub.add_parser("validate", help="check FMUs with fmpy's validation and libcosim")
    v.add_argument("fmus", nargs="*", help="FMU files (default: every FMU in --dest)")
    v.add_argument("--dest", default=str(build_module.ROOT / "fmus"), help="FMU folder")
    v.set_defaults(run=_validate)
    d = sub.add_parser("demo", help="run the built FMUs and write plots to results/demo")
    d.add_argument("--dest", default=str(build_module.ROOT / "fmus"), help="FMU folder")
    d.add_argument("--output", default=str(build_module.ROOT / "results" / "demo"))
    d.set_defaults(run=_demo)
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except build_module.BuildError as exc:
        print(f"fmurig: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
