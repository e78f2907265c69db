"""The FMI 2.0 slave of a model: pythonfmu 0.7's ``Fmi2Slave`` speaking ``model.Model``'s calls.

An FMU's class is ``model.fmu_class(ModelClass, Fmi2Slave)``: the model class first, so that its
methods and the checks of ``model.Model`` come before pythonfmu's.
"""
from pythonfmu import fmi2slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from . import model

_PYTHONFMU_CLASS = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "Enumeration": Integer, "String": String}


class Fmi2Slave(fmi2slave.Fmi2Slave):
    """pythonfmu's slave for a ``model.Model`` subclass placed before it."""

    FMI = "fmi2"
    SLAVE_SNAPSHOT = ()  # the slave keeps nothing of the FMU state beside the model
    #: the FMI 2.0 type through which each kind of variable is read and written
    FMI_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Enumeration": "Integer",
                 "String": "String"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=self.STOP_TIME,
                                                    step_size=self.STEP_SIZE)

    def register(self, variable):
        """Declare a ``variables.Variable`` to pythonfmu; returns its value reference."""
        fmi_variable = _PYTHONFMU_CLASS[variable.kind](
            variable.name,
            causality=Fmi2Causality[variable.causality],
            variability=Fmi2Variability[variable.variability],
            description=variable.description,
        )
        self.register_variable(fmi_variable)
        return fmi_variable.value_reference

    def log_status(self, message, status):
        self.log(message, status=Fmi2Status[status])

    #: pythonfmu's step is the model's own (False for a step that cannot be computed): no call between
    do_step = model.Model.advance

    def get_real(self, vrs):
        return self._read(vrs, "Real", float)

    def get_integer(self, vrs):
        return self._read(vrs, "Integer", int)

    def get_boolean(self, vrs):
        return self._read(vrs, "Boolean", bool)

    def get_string(self, vrs):
        if model.is_state_reference(vrs):  # the status layer's fmi2GetFMUstate
            return [self.offered_state("fmi2GetFMUstate")]
        return self._read(vrs, "String", str)

    def set_real(self, vrs, values):
        self._write(vrs, values, "Real", float)

    def set_integer(self, vrs, values):
        self._write(vrs, values, "Integer", int)

    def set_boolean(self, vrs, values):
        self._write(vrs, values, "Boolean", bool)

    def set_string(self, vrs, values):
        if model.is_state_reference(vrs):  # the status layer's fmi2SetFMUstate
            return self.taken_state("fmi2SetFMUstate", values[0])
        self._write(vrs, values, "String", str)

