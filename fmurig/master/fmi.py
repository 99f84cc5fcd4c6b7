"""One FMI 2.0 co-simulation instance hosted through fmpy, with its log captured.

The master (to instantiate and initialize; its tick loop then calls the library's
functions itself) and the tests drive FMUs through this class: values by value
reference, log messages kept per instance (so an error can be reported with the FMU's
own words), and every FMI status other than OK raised as fmpy's `FMICallException`.

Each instance gets its own logger callback. fmpy's `addLoggerProxy` (which formats
printf-style arguments) keeps one process-wide target, so with several instances the
messages of one reach another's logger, and a freed instance's callback can be called:
it is not used. fmurig FMUs pass finished messages (their status shim formats them);
another FMU's message arrives as its format string.
"""
from collections import deque
from ctypes import c_void_p, cast

from fmpy import calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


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

    # -- for the stepping loop, which calls the library directly -------------------
    @property
    def component(self):
        """The fmi2Component pointer of the instance."""
        return self.fmu.component

    def function(self, name, optional=False):
        """The address of the FMU library's function `name` (None if `optional` and the
        library has none)."""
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

    def close(self):
        if not self._alive:
            return
        self._alive = False
        try:
            self.fmu.terminate()
        except Exception:  # a failed FMU may refuse terminate; it is freed regardless
            pass
        self.fmu.freeInstance()
