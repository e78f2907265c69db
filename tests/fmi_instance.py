"""Co-simulation FMU instances for tests: ``Instance``, fmpy's FMU2Slave with its log captured and
the status of each call returned instead of raised; ``Unit``, one of either FMI version with its
log's messages kept."""
import ctypes
import zipfile
from pathlib import Path

import pytest

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class Instance:
    """One instance of an FMU, with ``log`` the list of (status, category, message) received."""

    def __init__(self, fmu_path, name="instance", logging_on=False, unzip_dir=None):
        self.description = read_model_description(fmu_path)
        self.unzip_dir = unzip_dir or extract(fmu_path)
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.log = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(loggingOn=logging_on, callbacks=self.callbacks)

    def _logger(self, env, name, status, category, message):
        self.log.append((status, (category or b"").decode(), message.decode()))

    def call(self, function, *args):
        """Call a method of FMU2Slave; returns (status, result)."""
        try:
            return OK, getattr(self.slave, function)(*args)
        except FMICallException as failure:
            return failure.status, None

    def set(self, **values):
        """Set values by name (Real, Boolean, or Enumeration as int); returns the worst status."""
        worst = OK
        for name, value in values.items():
            kind = self.variables[name].type
            setter = {"Real": "setReal", "Boolean": "setBoolean", "Enumeration": "setInteger",
                      "Integer": "setInteger"}[kind]
            status, _ = self.call(setter, [self.vr[name]], [value])
            worst = max(worst, status)
        return worst

    def get(self, *names):
        values = [self.slave.getReal([self.vr[name]])[0] for name in names]
        return values[0] if len(values) == 1 else values

    def initialize(self, start_time=0.0, **values):
        self.slave.setupExperiment(startTime=start_time)
        self.set(**values)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def free(self):
        self.slave.terminate()
        self.slave.freeInstance()


class Unit:
    """One co-simulation instance of an FMU of either FMI version, driven through fmpy, its log kept."""

    def __init__(self, path, name, unzip=None):
        self.description = read_model_description(path)
        self.fmi = self.description.fmiVersion[0]
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.log = []
        kind = FMU2Slave if self.fmi == "2" else FMU3Slave
        token = self.description.guid if self.fmi == "2" else self.description.instantiationToken
        self.slave = kind(guid=token, unzipDirectory=unzip or extract(path), instanceName=name,
                          modelIdentifier=self.description.coSimulation.modelIdentifier)
        if self.fmi == "2":
            self.callbacks = fmi2CallbackFunctions()
            self.callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, category, message: self.log.append(message.decode()))
            self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
            self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
            self.slave.instantiate(callbacks=self.callbacks)
        else:
            self.logger = fmi3LogMessageCallback(
                lambda env, status, category, message: self.log.append(message.decode()))
            self.slave.instantiate(logMessage=self.logger)

    def start(self):
        if self.fmi == "2":
            self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def get(self, *names):
        read = self.slave.getReal if self.fmi == "2" else self.slave.getFloat64
        return list(read([self.vr[n] for n in names]))

    def set(self, **values):
        write = self.slave.setReal if self.fmi == "2" else self.slave.setFloat64
        write([self.vr[n] for n in values], list(values.values()))

    def step(self, k, h=0.005):
        """Step k of h [s]: from k h to (k + 1) h."""
        self.slave.doStep(k * h, h)

    def refused(self, function, *args):
        """The last message of a call that must fail with an error."""
        with pytest.raises(FMICallException) as failure:
            getattr(self.slave, function)(*args)
        assert failure.value.status == 3  # fmi2Error, fmi3Error
        return self.errors()[-1]

    def errors(self):
        return self.log


def faulty_copy(fmu, folder):
    """A copy of the plant FMU whose model raises a Python exception in a step at t >= 0.5 s (a
    bug in a model), under a module name of its own so that it loads beside the real plant."""
    with zipfile.ZipFile(fmu) as source:
        members = {info.filename: source.read(info) for info in source.infolist()}
    unique = members["resources/slavemodule.txt"].decode().removesuffix("_entry")
    faulty = f"{unique}faulty"
    copy = Path(folder) / "FaultyPlant.fmu"
    with zipfile.ZipFile(copy, "w") as target:
        for name, data in members.items():
            if name.startswith("resources/"):
                name = name.replace(unique, faulty)
                if name.endswith(".py") or name.endswith(".txt"):
                    data = data.decode().replace(unique, faulty).encode()
                if name.endswith("fmu_plant/crane_plant.py"):
                    data = data.decode().replace(
                        "    def step(self, current_time, step_size):\n",
                        "    def step(self, current_time, step_size):\n"
                        "        if current_time >= 0.5:\n"
                        "            raise RuntimeError('injected fault')\n", 1).encode()
            target.writestr(name, data)
    return copy
