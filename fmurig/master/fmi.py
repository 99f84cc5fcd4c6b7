"""One FMI 2.0 or FMI 3.0 co-simulation instance, with its log captured.

The master (to instantiate and initialize; its tick loop then calls the library's
functions itself) and the tests drive FMUs through this class: values by value
reference, log messages kept per instance (so an error can be reported with the FMU's
own words), and every FMI status other than OK or warning raised as `FmiCallError`.

An FMI 2.0 FMU is loaded and instantiated here through ctypes (FMI 2.0 §2.1.5), without
FMPy: importing FMPy imports numpy, which a run does not need before its first step.
`fmu` gives the same instance through FMPy's FMU2Slave, for callers that want every FMI
call by name. The memory callbacks are the C library's calloc and free themselves (no
Python on an FMU's allocation); each instance gets its own logger callback — FMPy's
`addLoggerProxy` keeps one process-wide target, so with several instances the messages of
one would reach another's logger. fmurig FMUs pass finished messages (their status shim
formats them); another FMU's message arrives as its format string.

An FMI 3.0 instance is FMPy's FMU3Slave, made without event mode or early return; the
master's core calls it through `fmi3_adapter.c`, in the shapes of the FMI 2.0 calls its
tick loop is written for.
"""
import sys
from collections import deque
from ctypes import (CDLL, CFUNCTYPE, POINTER, Structure, byref, c_char_p, c_double, c_int, c_size_t, c_uint,
                    c_void_p, cast)
from pathlib import Path

from fmurig.master.errors import FmiCallError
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
# the FMI 2.0 callbacks (fmi2FunctionTypes.h); the logger's variadic tail is not read
_LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
_ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
_FREE = CFUNCTYPE(None, c_void_p)
_STEP_FINISHED = CFUNCTYPE(None, c_void_p, c_int)


class _Callbacks(Structure):
    _fields_ = [("logger", _LOGGER), ("allocateMemory", _ALLOCATE), ("freeMemory", _FREE),
                ("stepFinished", _STEP_FINISHED), ("componentEnvironment", c_void_p)]


_C = CDLL(None)
_CALLOC, _C_FREE = cast(_C.calloc, _ALLOCATE), cast(_C.free, _FREE)
# the binaries folder and library suffix of this platform (FMI 2.0 §2.1.1)
_PLATFORM = {"linux": ("linux64", ".so"), "darwin": ("darwin64", ".dylib"), "win32": ("win64", ".dll")}
# the C type of each of the master's types in FMI 2.0 calls, and fmpy's names (FMI 2.0, FMI 3.0)
_C_TYPES = {"Real": c_double, "Integer": c_int, "Enumeration": c_int, "Boolean": c_int, "String": c_char_p}
_ACCESSORS = {"Real": ("Real", "Float64"), "Integer": ("Integer", "Int32"), "Enumeration": ("Integer", "Int32"),
              "Boolean": ("Boolean", "Boolean"), "String": ("String", "String")}


def _library_path(unzip_dir, model_identifier):
    folder, suffix = next(v for k, v in _PLATFORM.items() if sys.platform.startswith(k))
    path = Path(unzip_dir) / "binaries" / folder / (model_identifier + suffix)
    if not path.is_file():
        raise RuntimeError(f"the FMU has no binary for this platform (binaries/{folder}/{path.name})")
    return path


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
        self.version = 3 if model_description.fmiVersion.startswith("3") else 2
        # pythonfmu's FMUs run their models in this interpreter (SteppingLoop.run)
        self.runs_python = (Path(unzip_dir) / "resources" / "slavemodule.txt").is_file()
        self._arguments = dict(guid=model_description.guid, unzipDirectory=str(unzip_dir),
                               modelIdentifier=model_description.coSimulation.modelIdentifier,
                               instanceName=instance_name)
        self._adapter = self._view = None
        if self.version == 3:
            self._instantiate_fmi3()
        else:
            self._instantiate_fmi2(Path(unzip_dir), model_description)
        self._alive = True

    def _instantiate_fmi2(self, unzip_dir, model_description):
        self._library = CDLL(str(_library_path(unzip_dir, self._arguments["modelIdentifier"])))
        self._logger = _LOGGER(self._log)
        self._callbacks = _Callbacks(self._logger, _CALLOC, _C_FREE, _STEP_FINISHED(), None)
        instantiate = self._library.fmi2Instantiate
        instantiate.restype = c_void_p
        instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(_Callbacks), c_int, c_int]
        self._component = instantiate(self.name.encode(), 1, (model_description.guid or "").encode(),
                                      (unzip_dir / "resources").as_uri().encode(), byref(self._callbacks), 0, 0)
        if not self._component:
            error = self.last_error()
            raise RuntimeError("fmi2Instantiate returned no instance" + (f": {error}" if error else ""))

    def _instantiate_fmi3(self):
        from fmpy.fmi3 import FMU3Slave

        self._view = FMU3Slave(**self._arguments)
        self._view.instantiate(loggingOn=False, logMessage=self._log3)
        self._library, self._component = self._view.dll, self._view.component
        self._adapter = _adapter_library().fmi3_adapter_new(self._library._handle, self._component)
        if not self._adapter:
            self._view.freeInstance()
            raise RuntimeError("the FMU's library lacks an FMI 3.0 co-simulation function")

    @property
    def fmu(self):
        """The same instance through FMPy's FMU2Slave (FMI 3.0: FMU3Slave), for every FMI call
        by name; FMPy is imported only when this is asked for."""
        if self._view is None:
            from fmpy.fmi2 import FMU2Slave

            self._view = FMU2Slave(**self._arguments)
            self._view.component, self._view.callbacks = self._component, self._callbacks
        return self._view

    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS.get(status, str(status)), (message or b"").decode(errors="replace")))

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

    def _call(self, name, *arguments):
        """FMI 2.0 function `name` called with the component; FmiCallError above warning."""
        status = self._library[name](c_void_p(self._component), *arguments)
        if status > 1:
            raise FmiCallError(name, status)

    def _fmi3_call(self, method, *arguments):
        """FMPy's FMU3Slave `method`; its failure raised as FmiCallError, as FMI 2.0's are."""
        from fmpy.fmi1 import FMICallException

        try:
            return getattr(self._view, method)(*arguments)
        except FMICallException as exc:
            raise FmiCallError(exc.function, exc.status) from None

    def set(self, typ, vrs, values):
        """Values of the master's type `typ` (Real, Integer, Enumeration, Boolean, String)."""
        if not vrs:
            return
        if self.version == 3:
            self._fmi3_call("set" + _ACCESSORS[typ][1], vrs, values)
            return
        if typ == "String":
            values = [v.encode() if isinstance(v, str) else v for v in values]
        count = len(vrs)
        self._call("fmi2Set" + _ACCESSORS[typ][0], (c_uint * count)(*vrs), c_size_t(count),
                   (_C_TYPES[typ] * count)(*values))

    def get(self, typ, vrs):
        if not vrs:
            return []
        if self.version == 3:
            values = self._fmi3_call("get" + _ACCESSORS[typ][1], vrs)
        else:
            count = len(vrs)
            values = (_C_TYPES[typ] * count)()
            self._call("fmi2Get" + _ACCESSORS[typ][0], (c_uint * count)(*vrs), c_size_t(count), values)
            values = list(values)
        if typ == "Boolean":
            return [bool(v) for v in values]
        if typ == "String":
            return [v.decode() if isinstance(v, bytes) else v for v in values]
        return values

    # -- for the stepping loop, which calls the library directly -------------------
    @property
    def component(self):
        """The fmi2Component pointer of the instance (FMI 3.0: its adapter's)."""
        return self._adapter or self._component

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
            return cast(self._library[name], c_void_p).value
        except AttributeError:
            if optional:
                return None
            raise

    def free(self):
        """fmi2FreeInstance, without fmi2Terminate (the master's core terminated it)."""
        if self._alive:
            self._alive = False
            self._free()

    def _free(self):
        if self.version == 3:
            self._view.freeInstance()
            _adapter_library().fmi3_adapter_free(self._adapter)
            self._adapter = None
        else:
            free_instance = self._library.fmi2FreeInstance
            free_instance.restype, free_instance.argtypes = None, [c_void_p]
            free_instance(self._component)
            _C.dlclose(c_void_p(self._library._handle))   # as FMPy's freeInstance does

    def close(self):
        if not self._alive:
            return
        self._alive = False
        try:
            if self.version == 3:
                self._view.terminate()
            else:
                self._call("fmi2Terminate")
        except Exception:  # a failed FMU may refuse terminate; it is freed regardless
            pass
        self._free()
