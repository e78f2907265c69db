"""The per-step FMI calls of one instance, with everything that does not change resolved once.

At every communication point the master sets the same inputs, reads the same outputs and steps
each FMU. fmpy's ``FMU2Slave`` methods build two ctypes arrays from lists and check the status
in Python at every call, which costs about as much as a call into a Python FMU itself. Here
fmi2SetReal, fmi2GetReal, fmi2GetInteger and fmi2DoStep are bound once through ctypes with
their value-reference and value arrays allocated once; the master uses fmpy for everything
else (loading, instantiation, setup, start values, termination, freeing).
"""
from ctypes import CFUNCTYPE, POINTER, c_double, c_int, c_size_t, c_uint, c_void_p

_WARNING = 1  # fmi2Warning: the worst status that lets a run go on


def _array_call(value_type):
    # fmi2Status f(fmi2Component, const fmi2ValueReference[], size_t, fmi2<Type>[])
    return CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(value_type))


_REAL_CALL = _array_call(c_double)
_INTEGER_CALL = _array_call(c_int)
# fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
_STEP_CALL = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


def _references(ports):
    return (c_uint * len(ports))(*(port.variable.valueReference for _, port in ports))


class CallFailed(RuntimeError):
    """An FMI call answered worse than fmi2Warning."""

    def __init__(self, function, status):
        super().__init__(f"{function} returned status {status}")
        self.function = function
        self.status = status


class Exchange:
    """The values one instance exchanges at every communication point.

    Values in the master's table are in our units; each port (``cosim.master.Port``) converts
    between ours and the FMU's.

    Parameters
    ----------
    slave : fmpy.fmi2.FMU2Slave
        The instantiated FMU (its ``dll`` and ``component``).
    inputs : list of (key, Port)
        The Real inputs set at every point, each from ``values[key]``.
    outputs : list of (key, Port)
        The Real outputs read at every point into ``values[key]``.
    counts : list of (key, Port)
        The Integer outputs read at every point into ``values[key]``.
    """

    def __init__(self, slave, inputs, outputs, counts):
        dll = slave.dll
        self.component = slave.component
        self._set_real = _REAL_CALL(("fmi2SetReal", dll))
        self._get_real = _REAL_CALL(("fmi2GetReal", dll))
        self._get_integer = _INTEGER_CALL(("fmi2GetInteger", dll))
        self._do_step = _STEP_CALL(("fmi2DoStep", dll))
        self.inputs = [(key, port.to_fmu) for key, port in inputs]
        self.input_refs = _references(inputs)
        self.input_values = (c_double * len(inputs))()
        self.outputs = [(key, port.from_fmu) for key, port in outputs]
        self.output_refs = _references(outputs)
        self.output_values = (c_double * len(outputs))()
        self.count_keys = [key for key, _ in counts]
        self.count_refs = _references(counts)
        self.count_values = (c_int * len(counts))()

    def write(self, values):
        """fmi2SetReal of every input from the table ``values``."""
        if not self.inputs:
            return
        array = self.input_values
        for i, (key, to_fmu) in enumerate(self.inputs):
            array[i] = to_fmu(values[key])
        status = self._set_real(self.component, self.input_refs, len(array), array)
        if status > _WARNING:
            raise CallFailed("fmi2SetReal", status)

    def read(self, values):
        """fmi2GetReal and fmi2GetInteger of every output into the table ``values``."""
        if self.outputs:
            array = self.output_values
            status = self._get_real(self.component, self.output_refs, len(array), array)
            if status > _WARNING:
                raise CallFailed("fmi2GetReal", status)
            for (key, from_fmu), value in zip(self.outputs, array):
                values[key] = from_fmu(value)
        if self.count_keys:
            array = self.count_values
            status = self._get_integer(self.component, self.count_refs, len(array), array)
            if status > _WARNING:
                raise CallFailed("fmi2GetInteger", status)
            values.update(zip(self.count_keys, array))

    def step(self, t, h):
        """fmi2DoStep over [t, t + h]."""
        status = self._do_step(self.component, t, h, 1)
        if status > _WARNING:
            raise CallFailed("fmi2DoStep", status)
