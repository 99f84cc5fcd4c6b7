"""One FMI 2.0 or FMI 3.0 co-simulation instance hosted through fmpy, with its log captured.

The master (to instantiate and initialize; its tick loop then calls the library's
functions itself) and the tests drive FMUs through this class: values by value
reference, log messages kept per instance (so an error can be reported with the FMU's
own words), and every FMI status other than OK raised as fmpy's `FMICallException`.

Each instance gets its own logger callback. fmpy's `addLoggerProxy` (which formats
printf-style arguments) keeps one process-wide target, so with several instances the
messages of one reach another's logger, and a freed instance's callback can be called:
it is not used. fmurig FMUs pass finished messages (their status shim formats them);
another FMU's message arrives as its format string.

An FMI 3.0 instance is made without event mode or early return; the master's core calls it
through `fmi3_adapter.c`, in the shapes of the FMI 2.0 calls its tick loop is written for.
"""
from collections import deque
from ctypes import c_char_p, c_void_p, cast
from pathlib import Path

from fmpy import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from fmurig.master.native import cached_library, fmi_headers

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
ADAPTER_SOURCE = Path(__file__).with_name("fmi3_adapter.c")
FMU_FOLDER = Path(__file__).resolve().parent.parent / "fmu"
ADAPTER_HEADERS = tuple(FMU_FOLDER / name for name in ("file_uri.h", "fmi_bindings.h", "fmi_component.h"))
# the FMI 3.0 function doing what each FMI 2.0 one does (the adapter calls it; messages
# and `fmurig validate` name it); the others keep their name with fmi3 for fmi2
FMI3_NAMES = {"fmi2Instantiate": "fmi3InstantiateCoSimulation", "fmi2SetupExperiment": "fmi3EnterInitializationMode",
              "fmi2GetReal": "fmi3GetFloat64", "fmi2SetReal": "fmi3SetFloat64", "fmi2GetInteger": "fmi3GetInt32",
              "fmi2SetInteger": "fmi3SetInt32", "fmi2GetFMUstate": "fmi3GetFMUState",
              "fmi2SetFMUstate": "fmi3SetFMUState", "fmi2FreeFMUstate": "fmi3FreeFMUState",
              "fmi2SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
              "fmi2SerializeFMUstate": "fmi3SerializeFMUState", "fmi2DeSerializeFMUstate": "fmi3DeserializeFMUState",
              "fmi2Set": "fmi3Set"}


def fmi3_name(name):
    """The FMI 3.0 name of the call FMI 2.0 names `name`."""
    return FMI3_NAMES.get(name, name.replace("fmi2", "fmi3", 1))
# fmpy's names of the typed accessors: (FMI 2.0, FMI 3.0)
_ACCESSORS = {"Real": ("Real", "Float64"), "Integer": ("Integer", "Int32"), "Enumeration": ("Integer", "Int32"),
              "Boolean": ("Boolean", "Boolean"), "String": ("String", "String")}


def _adapter_library():
    library = cached_library(ADAPTER_SOURCE, (f"-I{FMU_FOLDER}", f"-I{fmi_headers()}", "-ldl"),
                             headers=ADAPTER_HEADERS)
    library.fmi3_adapter_new.restype = c_void_p
    library.fmi3_adapter_new.argtypes = [c_void_p, c_void_p]
    library.fmi3_adapter_free.argtypes = [c_void_p]
    library.fmi3_adapter_function.restype = c_void_p
    library.fmi3_adapter_function.argtypes = [c_void_p, c_char_p]
    return library


class FmuInstance:
    """An instantiated FMU, from its model description and unzipped folder."""

    def __init__(self, model_description, unzip_dir, instance_name, keep_messages=50):
        self.name = instance_name
        self.messages = deque(maxlen=keep_messages)
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.version = 3 if model_description.fmiVersion.startswith("3") else 2
        # pythonfmu's FMUs run their models in this interpreter (SteppingLoop.run)
        self.runs_python = (Path(unzip_dir) / "resources" / "slavemodule.txt").is_file()
        self._adapter = None
        arguments = dict(guid=model_description.guid, unzipDirectory=str(unzip_dir),
                         modelIdentifier=model_description.coSimulation.modelIdentifier, instanceName=instance_name)
        if self.version == 3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(**arguments)
            self.fmu.instantiate(loggingOn=False, logMessage=self._log3)
            self._adapter = _adapter_library().fmi3_adapter_new(self.fmu.dll._handle, self.fmu.component)
            if not self._adapter:
                self.fmu.freeInstance()
                raise RuntimeError("the FMU's library lacks an FMI 3.0 co-simulation function")
        else:
            self.fmu = FMU2Slave(**arguments)
            self.fmu.instantiate(loggingOn=False, callbacks=callbacks)
        self._alive = True

    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS.get(status, str(status)), message.decode(errors="replace")))

    def _log3(self, env, status, category, message):
        self._log(env, None, status, category, message)

    def warnings(self):
        """The warning messages the FMU logged (the last ones kept)."""
        return [message for status, message in self.messages if status == "warning"]

    def last_error(self):
        """The last error or fatal message the FMU logged, or None."""
        for status, message in reversed(self.messages):
            if status in ("error", "fatal"):
                return message
        return None

    def set(self, typ, vrs, values):
        """Values of the master's type `typ` (Real, Integer, Enumeration, Boolean, String)."""
        if vrs:
            getattr(self.fmu, "set" + _ACCESSORS[typ][self.version - 2])(vrs, values)

    def get(self, typ, vrs):
        if not vrs:
            return []
        values = getattr(self.fmu, "get" + _ACCESSORS[typ][self.version - 2])(vrs)
        if typ == "Boolean":
            return [bool(v) for v in values]
        if typ == "String":
            return [v.decode() if isinstance(v, bytes) else v for v in values]
        return values

    # -- for the stepping loop, which calls the library directly -------------------
    @property
    def component(self):
        """The fmi2Component pointer of the instance (FMI 3.0: its adapter's)."""
        return self._adapter or self.fmu.component

    def function_name(self, name):
        """The name, in this FMU's FMI version, of the call the master makes as FMI 2.0's `name`."""
        return fmi3_name(name) if self.version == 3 else name

    def function(self, name, optional=False):
        """The address of the FMU library's function `name`, an FMI 2.0 name (FMI 3.0: the
        adapter's function in its place); None if `optional` and the library has none."""
        if self._adapter:
            address = _adapter_library().fmi3_adapter_function(self._adapter, name.encode())
            if address is None and not optional:
                raise AttributeError(f"the FMI 3.0 FMU has no function in place of {name}")
            return address
        try:
            return cast(self.fmu.dll[name], c_void_p).value
        except AttributeError:
            if optional:
                return None
            raise

    def free(self):
        """fmi2FreeInstance, without fmi2Terminate (the master's core terminated it)."""
        if self._alive:
            self._alive = False
            self.fmu.freeInstance()
            self._free_adapter()

    def _free_adapter(self):
        if self._adapter:
            _adapter_library().fmi3_adapter_free(self._adapter)
            self._adapter = None

    def close(self):
        if not self._alive:
            return
        self._alive = False
        try:
            self.fmu.terminate()
        except Exception:  # a failed FMU may refuse terminate; it is freed regardless
            pass
        self.fmu.freeInstance()
        self._free_adapter()
