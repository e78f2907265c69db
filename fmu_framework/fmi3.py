"""The FMI 3.0 slave of a model: pythonfmu3's ``Fmi3SlaveBase`` speaking ``model.Model``'s calls,
for co-simulation and, for a model with ``STATES``, model exchange.

pythonfmu3 0.3.4 calls the methods below by name; its own variable registry is not used, the
value references are ours: 0 is the independent variable ``time``, 1 to n the model's
``VARIABLES`` in order, then ``der(<state>)`` for each of ``STATES``. model_description3.py
writes the same numbers into the XML.

pythonfmu3 drops the start time of fmi3EnterInitializationMode and does not tell the model
which interface it was instantiated for or which mode of model exchange it is in. The status
layer (native/layers/status_layer3.c), which sees those calls, tells it through two value references
that the modelDescription does not declare and that the layer refuses from an importer:
``START_TIME_REFERENCE`` (fmi3SetFloat64: the start time [s]) and ``MODE_REFERENCE``
(fmi3SetInt32: one of ``MODES``).
"""
import math
import sys

from pythonfmu3.default_experiment import DefaultExperiment
from pythonfmu3.enums import Fmi3Status
from pythonfmu3.fmi3slave import Fmi3SlaveBase, Fmi3StepResult
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult

from . import model

#: value references of the layer's messages to the model (the largest a uint32 can hold)
START_TIME_REFERENCE = 4294967295
MODE_REFERENCE = 4294967294
#: the codes of MODE_REFERENCE: the mode of model exchange the layer has moved to
MODES = {1: "event", 2: "continuous"}


def _is(references, message):
    """Whether a call's references are the layer's ``message`` (pythonfmu3 hands a uint32 value
    reference over as a C int, so the largest ones arrive negative)."""
    return len(references) == 1 and references[0] % 2**32 == message


#: what fmi3DoStep answers, made once: a result per step cost 0.5 us of the controller's 10
_STEPPED, _DISCARDED = Fmi3StepResult(), Fmi3StepResult(status=Fmi3Status.discard)


class Fmi3Slave(Fmi3SlaveBase):
    """pythonfmu3's slave for a ``model.Model`` subclass placed before it."""

    FMI = "fmi3"
    #: the FMI 3.0 type through which each kind of variable is read and written
    FMI_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Int64",
                 "String": "String"}

    SLAVE_SNAPSHOT = ("time",)  # the FMU state of the slave beside the model's: the independent variable

    def __init__(self, **kwargs):
        self.time = 0.0  # [s] the independent variable: the current communication point, or the solver's time
        super().__init__(**kwargs)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=self.STOP_TIME,
                                                    step_size=self.STEP_SIZE)
        # pythonfmu3 puts the resources folder at the front of sys.path at every instantiation
        resources = kwargs.get("resources")
        while resources and sys.path.count(resources) > 1:
            sys.path.remove(resources)
        first = len(self.VARIABLES) + 1
        self._derivatives = {first + index: index for index in range(len(self.STATES))}

    def register(self, variable):
        """A ``variables.Variable``'s value reference: its place in ``VARIABLES``, from 1."""
        return len(self._by_reference) + 1

    def log_status(self, message, status):
        self.log(message, status=Fmi3Status[status])

    def do_step(self, current_time, step_size):
        # pythonfmu3's own path: the status layer calls advance and sets time itself (model_calls.c)
        if not self.advance(current_time, step_size):
            return _DISCARDED
        self.time = current_time + step_size
        return _STEPPED

    # --- values -------------------------------------------------------------------------------
    def get_float64(self, vrs):
        if 0 in vrs or self._derivatives and any(r in self._derivatives for r in vrs):
            return [self._float64(r) for r in vrs]
        return self._read(vrs, "Float64", float)

    def _float64(self, reference):
        if reference == 0:
            return float(self.time)
        if reference in self._derivatives:
            return float(self.rates(self.state)[self._derivatives[reference]])
        return self._read([reference], "Float64", float)[0]

    def set_float64(self, vrs, values):
        if _is(vrs, START_TIME_REFERENCE):  # only the layer sets it, alone (see the module's docstring)
            self.time = float(values[0])
            self.setup_experiment(self.time)
            self._stale = True
            return
        if 0 in vrs or self._derivatives and any(r in self._derivatives for r in vrs):
            named = [self._name_of(r) for r in vrs if r == 0 or r in self._derivatives]
            self.refuse(f"fmi3SetFloat64: {', '.join(named)} cannot be set: the independent variable and "
                        "the derivatives are computed")
            return
        self._write(vrs, values, "Float64", float)

    def _name_of(self, reference):
        if reference == 0:
            return "time"
        return f"der({self.STATES[self._derivatives[reference]]})"

    def get_int32(self, vrs):
        return self._read(vrs, "Int32", int)

    def set_int32(self, vrs, values):
        if _is(vrs, MODE_REFERENCE):  # only the layer sets it, alone
            self.mode = MODES[values[0]]
            return
        self._write(vrs, values, "Int32", int)

    def get_int64(self, vrs):
        return self._read(vrs, "Int64", int)

    def set_int64(self, vrs, values):
        self._write(vrs, values, "Int64", int)

    def get_boolean(self, vrs):
        return self._read(vrs, "Boolean", bool)

    def set_boolean(self, vrs, values):
        self._write(vrs, values, "Boolean", bool)

    def get_string(self, vrs):
        if model.is_state_reference(vrs):  # the status layer's fmi3GetFMUState
            return [self.offered_state("fmi3GetFMUState")]
        return self._read(vrs, "String", str)

    def set_string(self, vrs, values):
        if model.is_state_reference(vrs):  # the status layer's fmi3SetFMUState
            return self.taken_state("fmi3SetFMUState", values[0])
        self._write(vrs, values, "String", str)

    # pythonfmu3 has them, the modelDescription declares no UInt64 variable
    def get_uint64(self, vrs):
        return self._read(vrs, "UInt64", int)

    def set_uint64(self, vrs, values):
        self._write(vrs, values, "UInt64", int)

    # --- model exchange -----------------------------------------------------------------------
    def get_number_of_continuous_states(self):
        return len(self.STATES)

    def get_continuous_states(self):
        return [float(value) for value in self.state]

    def set_continuous_states(self, values):
        self.state = tuple(float(value) for value in values)
        self._stale = True

    def get_continuous_state_derivatives(self):
        derivative = [float(value) for value in self.rates(self.state)]
        if not all(math.isfinite(value) for value in derivative):
            self.refuse(f"the derivative {derivative} of the states {self.state} is not finite")
        return derivative

    def get_nominals_of_continuous_states(self, size):
        return [1.0] * size

    def get_number_of_event_indicators(self):
        return 0

    def get_event_indicators(self):
        return []

    def set_time(self, time):
        self.time = time
        self._stale = True

    def update_discrete_states(self):
        jumped = self.event_update()
        if jumped:
            self._stale = True
        return Fmi3UpdateDiscreteStatesResult(valuesOfContinuousStatesChanged=bool(jumped))

