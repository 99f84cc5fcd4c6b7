"""fmurig's co-simulation master: reading and checking SSP systems, running them with
each FMU at its own communication step (docs/master_timing.md), recording the results.

It runs any FMI 2.0 co-simulation FMU through FMI and imports no model code. Its public
API — what the studies and users import — is this package's namespace:

    from fmurig import master
    result = master.run("pantilt_sensors", parameter_set="ship", stop_time=2.0)
    result["PanTilt"]["alpha"]

Users' API is `fmurig.simulate` (docs/api.md), a typed layer over `run`.
"""
import importlib

# Each name is imported from its module when first used: `fmurig --help` or a command that
# only reads a table does not pay for numpy and the stepping library.
_WHERE = {
    "RESULTS": "api", "DEFAULT_OUTPUT": "api", "default_output": "api", "Result": "result",
    "built_systems_folder": "api", "resolve_system": "api", "run": "api",
    "InputError": "errors", "RunFailure": "errors", "RunInterrupted": "errors", "ValueRefused": "errors",
    "lock_folder": "files", "new_file": "files", "own_folder": "files", "plain_name": "files", "read_json": "files",
    "replace_atomically": "files",
    "write_new": "files", "DeferredSignals": "interrupts", "FEEDTHROUGH": "plan", "JACOBI": "plan",
    "build_plan": "plan", "model_description": "variables", "settable": "values", "xsd_double": "values",
    "changeable": "values", "read_checkpoint": "checkpoints",
    "read_table": "recording", "load_system": "ssp", "require": "extras", "MissingExtra": "extras",
    "InputSignal": "inputs", "Master": "master", "MemoryRecorder": "recording",
}
__all__ = sorted(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module 'fmurig.master' has no attribute '{name}'")
    module = importlib.import_module(f"fmurig.master.{_WHERE[name]}")
    value = getattr(module, "load" if name == "load_system" else name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
