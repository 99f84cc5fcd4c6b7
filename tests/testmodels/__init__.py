"""Purpose-built FMUs for the orchestrator's tests (built by the tests, never shipped)."""
