"""A thin FMI 2.0 co-simulation driver over fmpy for tests: variables by name,
logged messages captured, FMI statuses surfaced as exceptions."""
import ctypes

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy


class Instance:
    """One instance of an FMU, instantiated and ready for `initialize`."""

    def __init__(self, path, name="instance", unzip_dir=None):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip_dir or extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.fmu.instantiate(loggingOn=False, callbacks=self._callbacks())

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode()))

    def _callbacks(self):
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        self._keep = callbacks
        return callbacks

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setBoolean([v.valueReference], [bool(value)])

    def get(self, *names):
        out = []
        for name in names:
            v = self.vars[name]
            getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                      "Boolean": self.fmu.getBoolean}[v.type]
            value = getter([v.valueReference])[0]
            out.append(bool(value) if v.type == "Boolean" else value)
        return out[0] if len(out) == 1 else out

    def initialize(self, start_time=0.0, **parameters):
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()
        return self

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def open_instance(path, name="instance", unzip_dir=None, **parameters):
    return Instance(path, name, unzip_dir).initialize(**parameters)
