"""Driving one FMU by variable name in tests, through the orchestrator's FMI host
(`fmurig.master.fmi.FmuInstance`): logged messages captured, FMI statuses above warning
raised as FmiCallError (by the host's own calls) or FMPy's FMICallException (by the calls
made through FMPy's view of the instance, `.fmu`)."""
from fmpy import read_model_description

from fmurig.master.fmi import FmuInstance
from fmurig.master.master import unpacked_fmu


class Instance(FmuInstance):
    """An instantiated FMU, ready for `initialize`; variables by name."""

    def __init__(self, path, name="instance"):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        super().__init__(self.md, unpacked_fmu(path, str(path)), name)

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            convert = {"Real": float, "Integer": int, "Boolean": bool}[v.type]
            super().set(v.type, [v.valueReference], [convert(value)])

    def get(self, *names):
        out = [super(Instance, self).get(self.vars[n].type, [self.vars[n].valueReference])[0]
               for n in names]
        return out[0] if len(out) == 1 else out

    def initialize(self, start_time=0.0, **parameters):
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**parameters)
        self.fmu.exitInitializationMode()
        return self

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)


def open_instance(path, name="instance", **parameters):
    return Instance(path, name).initialize(**parameters)
