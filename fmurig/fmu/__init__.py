"""Shared FMU plumbing for the plant and controller FMUs.

`Slave` declares variables with units and direct dependencies, refuses what FMI 2.0
forbids, and turns non-finite values into FMI errors. It imports nothing from the
orchestrator and needs no numpy, so controller FMUs stay numpy-free.
"""
from fmurig.fmu.slave import ACUTE_ANGLE, NON_NEGATIVE, POSITIVE, Domain, ModelError, Slave

__all__ = ["ACUTE_ANGLE", "Domain", "ModelError", "NON_NEGATIVE", "POSITIVE", "Slave"]
