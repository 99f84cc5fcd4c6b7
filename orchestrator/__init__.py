"""fmurig's co-simulation master: reading and checking SSP systems, running them with
each FMU at its own communication step (docs/master_timing.md), recording the results.

It runs any FMI 2.0 co-simulation FMU through FMI and imports no model code. Its public
API — what the studies and users import — is this package's namespace:

    import orchestrator
    result = orchestrator.run("pantilt_sensors", parameter_set="ship", stop_time=2.0)
    result["PanTilt"]["alpha"]
"""
from orchestrator.api import RESULTS, RunResult, built_systems_folder, resolve_system, run
from orchestrator.errors import InputError, RunFailure, RunInterrupted, ValueRefused
from orchestrator.files import lock_folder, new_file, plain_name, replace_atomically, write_new
from orchestrator.interrupts import DeferredSignals
from orchestrator.plan import FEEDTHROUGH, JACOBI, build_plan
from orchestrator.variables import model_description
from orchestrator.values import settable, xsd_double
from orchestrator.recording import read_table
from orchestrator.ssp import load as load_system

__all__ = ["DeferredSignals", "FEEDTHROUGH", "InputError", "JACOBI", "RESULTS", "RunFailure", "RunInterrupted",
           "RunResult", "ValueRefused", "build_plan", "built_systems_folder", "load_system", "lock_folder", "model_description",
           "new_file", "plain_name", "read_table", "replace_atomically", "resolve_system", "run", "settable",
           "write_new", "xsd_double"]
