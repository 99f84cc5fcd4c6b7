"""fmurig: FMI co-simulation components for pan-tilt target tracking and quadrotor attitude
control, their master and their tools.

    import fmurig
    result = fmurig.simulate("pantilt_sensors", stop_time=0.1)   # tables in memory
    result["PanTilt"]["alpha"], result.units["PanTilt"]["alpha"]

The API (docs/api.md) is `simulate`, `load`, `sweep`, `compare`, `frequency_response`,
`Result` and the errors;
the command line (`fmurig`, `python -m fmurig`) is its mirror. Importing fmurig loads
nothing else: numpy, FMPy and the master come with the first call."""
import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # what a type checker sees; at run time each name comes with its first use
    from fmurig.api import compare, frequency_response, load, simulate, sweep
    from fmurig.master.errors import InputError, RunFailure, RunInterrupted
    from fmurig.master.result import Result

_WHERE = {"simulate": "fmurig.api", "load": "fmurig.api", "sweep": "fmurig.api", "compare": "fmurig.api",
          "frequency_response": "fmurig.api",
          "Result": "fmurig.master.result", "InputError": "fmurig.master.errors",
          "RunFailure": "fmurig.master.errors", "RunInterrupted": "fmurig.master.errors"}
__all__ = ["InputError", "Result", "RunFailure", "RunInterrupted", "compare", "frequency_response", "load", "simulate",
           "sweep"]


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module 'fmurig' has no attribute '{name}'")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
