"""The per-step FMI calls of one instance, with everything that does not change resolved once.

At every communication point the master sets the same inputs, reads the same outputs and steps
each FMU. fmpy's ``FMU2Slave`` methods build two ctypes arrays from lists and check the status
in Python at every call, which costs about as much as a call into a Python FMU itself. Here the
getters and setters of each FMI 2.0 type, fmi2DoStep and the status queries are bound once
through ctypes, with their value-reference and value arrays allocated once; the master uses
fmpy for everything else (loading, instantiation, setup, start values, termination, freeing).

Values in the master's table are Python values of the variable's type: a float in our units
for a Real (each port, ``cosim.engine.loading.Port``, converts between ours and the FMU's), an int for
an Integer or an Enumeration, a bool for a Boolean, a str for a String.
"""
from ctypes import (CFUNCTYPE, POINTER, byref, c_bool, c_char_p, c_double, c_int, c_int32, c_int64, c_size_t,
                    c_uint, c_void_p)

_WARNING = 1  # fmi2Warning: the worst status that lets a run go on
OK, DISCARD = 0, 2
_LAST_SUCCESSFUL_TIME, _TERMINATED = 2, 3  # fmi2StatusKind: fmi2LastSuccessfulTime, fmi2Terminated


def _array_call(value_type, version):
    # fmi2Status f(fmi2Component, const fmi2ValueReference[], size_t nvr, fmi2<Type>[]);
    # fmi3Status f(fmi3Instance, const fmi3ValueReference[], size_t nvr, fmi3<Type>[], size_t nValues)
    if version == "3.0":
        return CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(value_type), c_size_t)
    return CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(value_type))


#: the FMI functions (fmi2Get<name>, ...) and C value type of each kind of value, by FMI version: in
#: FMI 2.0 Integer and Enumeration share theirs, in FMI 3.0 an Enumeration is an Int64 and a Boolean
#: a C bool
KINDS = {"2.0": {"Real": ("Real", c_double), "Integer": ("Integer", c_int), "Enumeration": ("Integer", c_int),
                  "Boolean": ("Boolean", c_int), "String": ("String", c_char_p)},
          "3.0": {"Real": ("Float64", c_double), "Integer": ("Int32", c_int32), "Enumeration": ("Int64", c_int64),
                  "Boolean": ("Boolean", c_bool), "String": ("String", c_char_p)}}
# fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
_STEP_CALL = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)
# fmi3Status fmi3DoStep(fmi3Instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
#                       fmi3Boolean *eventHandlingNeeded, *terminateSimulation, *earlyReturn,
#                       fmi3Float64 *lastSuccessfulTime)
_STEP3_CALL = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_bool, POINTER(c_bool), POINTER(c_bool), POINTER(c_bool),
                        POINTER(c_double))
# fmi2Status fmi2Get<Type>Status(fmi2Component, const fmi2StatusKind, <type>*)
_BOOLEAN_STATUS_CALL = CFUNCTYPE(c_int, c_void_p, c_int, POINTER(c_int))
_REAL_STATUS_CALL = CFUNCTYPE(c_int, c_void_p, c_int, POINTER(c_double))


class CallFailed(RuntimeError):
    """An FMI call answered worse than fmi2Warning."""

    def __init__(self, function, status):
        super().__init__(f"{function} returned status {status}")
        self.function = function
        self.status = status


class _Group:
    """The ports of one FMI type that one call sets or gets: references and values allocated once.

    ``ports`` are (key, Port) or, for inputs, (key, Port, transform): ``transform`` (or None) is
    what the connection does to the value on its way (``cosim.engine.transformations.compose``)."""

    def __init__(self, dll, kind, ports, direction, version):
        name, value_type = KINDS[version][kind]
        self.kind, self.name = kind, f"fmi{version[0]}{direction}{name}"
        self.call = _array_call(value_type, version)((self.name, dll))
        self.keys = [entry[0] for entry in ports]
        self.ports = [entry[1] for entry in ports]
        transforms = [entry[2] if len(entry) > 2 else None for entry in ports]
        self.transforms = transforms if any(transforms) else None
        self.refs = (c_uint * len(ports))(*(port.variable.valueReference for port in self.ports))
        self.values = (value_type * len(ports))()
        self.counts = (len(ports),) * (2 if version == "3.0" else 1)  # FMI 3.0 also counts the values

    def __call__(self, component):
        return self.call(component, self.refs, self.counts[0], self.values, *self.counts[1:])


def _groups(dll, ports, direction, version):
    by_kind = {}
    for entry in ports:
        by_kind.setdefault(KINDS[version][entry[1].variable.type][0], []).append(entry)
    return [_Group(dll, ports_of[0][1].variable.type, ports_of, direction, version) for ports_of in by_kind.values()]


class _Writer:
    """Sets some inputs from the table of values: one call per FMI type."""

    def __init__(self, component, groups):
        self.component, self.groups = component, groups

    def __call__(self, values):
        for group in self.groups:
            array = group.values
            inputs = [values[key] for key in group.keys]
            if group.transforms is not None:
                inputs = [value if t is None else t(value) for value, t in zip(inputs, group.transforms)]
            if group.kind == "Real":
                for i, (port, value) in enumerate(zip(group.ports, inputs)):
                    array[i] = port.to_fmu(value)
            elif group.kind == "String":
                for i, value in enumerate(inputs):
                    array[i] = value.encode()
            else:
                for i, value in enumerate(inputs):
                    array[i] = int(value)
            status = group(self.component)
            if status > _WARNING:
                raise CallFailed(group.name, status)


class _Reader:
    """Gets some outputs into the table of values: one call per FMI type."""

    def __init__(self, component, groups):
        self.component, self.groups = component, groups

    def __call__(self, values):
        for group in self.groups:
            array = group.values
            status = group(self.component)
            if status > _WARNING:
                raise CallFailed(group.name, status)
            if group.kind == "Real":
                for key, port, value in zip(group.keys, group.ports, array):
                    values[key] = port.from_fmu(value)
            elif group.kind == "String":
                values.update((key, (value or b"").decode(errors="replace")) for key, value in zip(group.keys, array))
            elif group.kind == "Boolean":
                values.update((key, bool(value)) for key, value in zip(group.keys, array))
            else:
                values.update(zip(group.keys, array))


class Exchange:
    """The values one instance exchanges at every communication point.

    Parameters
    ----------
    slave : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        The instantiated FMU (its ``dll`` and ``component``).
    inputs : list of (key, Port, transform)
        The inputs set at every point, each from ``transform(values[key])`` (None: as it is).
    outputs : list of (key, Port)
        The outputs read at every point into ``values[key]``.

    version : str
        "2.0" or "3.0": which API the calls are bound to.

    ``write`` and ``read`` exchange all of them; ``writer`` and ``reader`` bind calls for some, for
    an exchange in the order of the variables' dependencies.
    """

    def __init__(self, slave, inputs, outputs, version="2.0"):
        self.dll = slave.dll
        self.component = slave.component
        self.version = version
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.write = self.writer([entry[1] for entry in self.inputs])
        self.read = self.reader([key for key, _ in self.outputs])
        if version == "3.0":
            self._do_step = _STEP3_CALL(("fmi3DoStep", self.dll))
            # what fmi3DoStep answers besides its status
            self._event, self._terminate, self._early, self._reached = c_bool(), c_bool(), c_bool(), c_double()
        else:
            self._do_step = _STEP_CALL(("fmi2DoStep", self.dll))
            self._boolean_status = _BOOLEAN_STATUS_CALL(("fmi2GetBooleanStatus", self.dll))
            self._real_status = _REAL_STATUS_CALL(("fmi2GetRealStatus", self.dll))
        self.says_when_it_ends = True  # until fmi2GetBooleanStatus(fmi2Terminated) answers otherwise than fmi2OK

    def writer(self, ports):
        """A callable of the table of values that sets the inputs of ``ports`` (Port objects)."""
        wanted = {id(port) for port in ports}
        return _Writer(self.component, _groups(self.dll, [e for e in self.inputs if id(e[1]) in wanted], "Set",
                                               self.version))

    def reader(self, keys):
        """A callable of the table of values that gets the outputs ``keys`` into it."""
        wanted = set(keys)
        return _Reader(self.component, _groups(self.dll, [e for e in self.outputs if e[0] in wanted], "Get",
                                               self.version))

    def step(self, t, h):
        """fmi2DoStep or fmi3DoStep over [t, t + h]; raises CallFailed for a discard and worse."""
        if self.version == "3.0":
            status = self._do_step(self.component, t, h, True, byref(self._event), byref(self._terminate),
                                   byref(self._early), byref(self._reached))
            if status > _WARNING:
                raise CallFailed("fmi3DoStep", status)
            return
        status = self._do_step(self.component, t, h, 1)
        if status > _WARNING:
            raise CallFailed("fmi2DoStep", status)

    def terminated(self):
        """Whether the FMU says it has ended the simulation (fmi2GetBooleanStatus(fmi2Terminated)).

        An FMU that answers this otherwise than with fmi2OK is taken as one that never ends the
        simulation on its own, and is not asked again. FMI 3.0: what fmi3DoStep said
        (terminateSimulation)."""
        if self.version == "3.0":
            return bool(self._terminate.value)
        if not self.says_when_it_ends:
            return False
        answer = c_int(0)
        if self._boolean_status(self.component, _TERMINATED, byref(answer)) != OK:
            self.says_when_it_ends = False
            return False
        return bool(answer.value)

    def last_successful_time(self):
        """fmi2GetRealStatus(fmi2LastSuccessfulTime) [s], or None when the FMU does not say; FMI
        3.0: fmi3DoStep's lastSuccessfulTime."""
        if self.version == "3.0":
            return self._reached.value
        answer = c_double(0.0)
        if self._real_status(self.component, _LAST_SUCCESSFUL_TIME, byref(answer)) != OK:
            return None
        return answer.value
