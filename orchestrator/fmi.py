"""One FMI 2.0 co-simulation instance hosted through fmpy, with its log captured.

The master and the tests drive FMUs through this class: values by value reference,
log messages kept per instance (so an error can be reported with the FMU's own words),
and every FMI status other than OK raised as fmpy's `FMICallException`.

Each instance gets its own logger callback. fmpy's `addLoggerProxy` (which formats
printf-style arguments) keeps one process-wide target, so with several instances the
messages of one reach another's logger, and a freed instance's callback can be called:
it is not used. fmurig FMUs pass finished messages (their status shim formats them);
another FMU's message arrives as its format string.
"""
from collections import deque
from ctypes import c_double, c_int, c_size_t, c_void_p

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2True,
                       fmi2ValueReference)

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
_BUFFERS = {"Real": fmi2Real, "Integer": fmi2Integer, "Enumeration": fmi2Integer, "Boolean": fmi2Boolean}


class CallFailed(FMICallException):
    """An FMI call of a prepared reader, writer or stepper failed; names the instance."""

    def __init__(self, function, status, instance, what):
        super().__init__(function, status)
        self.instance, self.what = instance, what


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
        self.fmu = FMU2Slave(guid=model_description.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(loggingOn=False, callbacks=callbacks)
        self._alive = True

    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS.get(status, str(status)), message.decode(errors="replace")))

    def last_error(self):
        """The last error or fatal message the FMU logged, or None."""
        for status, message in reversed(self.messages):
            if status in ("error", "fatal"):
                return message
        return None

    def set(self, typ, vrs, values):
        if not vrs:
            return
        if typ == "Real":
            self.fmu.setReal(vrs, values)
        elif typ in ("Integer", "Enumeration"):
            self.fmu.setInteger(vrs, values)
        elif typ == "Boolean":
            self.fmu.setBoolean(vrs, values)
        else:
            self.fmu.setString(vrs, values)

    def get(self, typ, vrs):
        if not vrs:
            return []
        if typ == "Real":
            return self.fmu.getReal(vrs)
        if typ in ("Integer", "Enumeration"):
            return self.fmu.getInteger(vrs)
        if typ == "Boolean":
            return [bool(v) for v in self.fmu.getBoolean(vrs)]
        return [v.decode() if isinstance(v, bytes) else v for v in self.fmu.getString(vrs)]

    # -- prepared calls for the master's loop ------------------------------------
    # The same value references are read and written every step: the ctypes arrays and
    # arguments are built once and the library's functions are called without fmpy's
    # wrapper (per-call logging, conversions) or ctypes argument conversion.
    def _raw(self, name):
        function = self.fmu.dll[name]       # a fresh function object: no argtypes
        function.restype = c_int
        return function

    def reader(self, typ, vrs):
        """A function returning the current values of `vrs` (a list)."""
        if typ not in _BUFFERS:
            return lambda: self.get(typ, vrs)
        n = len(vrs)
        references, buffer = (fmi2ValueReference * n)(*vrs), (_BUFFERS[typ] * n)()
        name = f"fmi2Get{'Integer' if typ == 'Enumeration' else typ}"
        function, component, count = self._raw(name), c_void_p(self.fmu.component), c_size_t(n)

        def read():
            status = function(component, references, count, buffer)
            if status > 1:
                raise CallFailed(name, status, self, f"get{typ}")
            return [bool(v) for v in buffer] if typ == "Boolean" else buffer[:]
        return read

    def writer(self, typ, vrs):
        """A function setting `vrs` to a list of values."""
        if typ not in _BUFFERS:
            return lambda values: self.set(typ, vrs, values)
        n = len(vrs)
        references, buffer = (fmi2ValueReference * n)(*vrs), (_BUFFERS[typ] * n)()
        name = f"fmi2Set{'Integer' if typ == 'Enumeration' else typ}"
        function, component, count = self._raw(name), c_void_p(self.fmu.component), c_size_t(n)

        def write(values):
            buffer[:] = values
            status = function(component, references, count, buffer)
            if status > 1:
                raise CallFailed(name, status, self, f"set{typ}")
        return write

    def stepper(self):
        """A function doing fmi2DoStep(t, h)."""
        function, component, new_step = self._raw("fmi2DoStep"), c_void_p(self.fmu.component), c_int(fmi2True)

        def step(t, h):
            status = function(component, c_double(t), c_double(h), new_step)
            if status > 1:
                raise CallFailed("fmi2DoStep", status, self, "doStep")
        return step

    def close(self):
        if not self._alive:
            return
        self._alive = False
        try:
            self.fmu.terminate()
        except Exception:  # a failed FMU may refuse terminate; it is freed regardless
            pass
        self.fmu.freeInstance()
