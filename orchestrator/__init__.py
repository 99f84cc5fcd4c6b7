"""fmurig orchestration: FMU build and validation, SSP loading, the multi-rate master."""


def run(system, **options):
    """Run an SSP system; see `orchestrator.api.run` (the API behind `fmurig run`)."""
    from orchestrator.api import run as run_system

    return run_system(system, **options)
