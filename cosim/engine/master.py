"""The co-simulation master: FMI 2.0 and FMI 3.0 co-simulation FMUs stepped at a fixed communication step.

Time is the integer step count k; the communication points are t_k = start + k h.

**Gauss-Seidel** (the default). At each t_k the variables are exchanged in the order of their
declared dependencies (each FMU's ModelStructure): an output is read once the inputs it depends
on directly have been set from the values already exchanged at t_k; the inputs no output
depends on are set last. Then every component steps over [t_k, t_k + h]. A controller therefore
computes its force from the plant's state at t_k, and that force acts on the plant over
[t_k, t_k + h]: the sampled-data loop of a digital controller. Two components may feed each other
(a state of one feeds the other, whose output feeds the first); only a cycle of outputs that
depend directly on each other (an algebraic loop) is refused, named variable by variable.

**Jacobi.** At each t_k every component gets its inputs from the outputs read at the end of the
previous step (after initialization for k = 0), all step, and all outputs are read. This is
what libcosim and fmpy's SSP runner do. A component with direct feed-through then answers a step
late: the force over [t_k, t_k + h] is computed from the state at t_(k-1), a delay of one step h.

The master knows nothing about what it simulates; the system (``cosim.system``) names the FMUs,
their parameters, the connections and the input signals.
"""
import math
import signal
import threading

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from ..system import ConfigurationError
from . import core, scratch
from .exchange import DISCARD, KINDS, CallFailed, Exchange
from .loading import fmu_value, load, output_every
from .realtime import Late, Pacer, RealTime
from .slaves import FMU2Slave, FMU3Slave
from .wiring import transform_of, wire

ALGORITHMS = ("gauss-seidel", "jacobi")
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
#: what a user can do about a call that failed with each status
_WHAT_TO_DO = {
    2: "the FMU could not compute this step (its log above says why): try a smaller step (--step) or other "
       "parameters",
    3: "the FMU refused a call or a value (its log above names it): correct that input or parameter and run again",
    4: "the FMU failed inside (its log above shows the exception): a fault of that FMU, not of the scenario; "
       "report it to the FMU's author with this log",
}


class StepFailure(RuntimeError):
    """An FMU failed during the run; the message names it, the call, the step and the time."""

    def __init__(self, message, step, time):
        super().__init__(message)
        self.step = step
        self.time = time


class Master:
    """Steps the FMUs of a ``System``.

    Parameters
    ----------
    system : cosim.system.System
        What to simulate.
    algorithm : str
        "gauss-seidel" (default) or "jacobi".
    base_dir : path
        Folder that relative signal files are found in.
    real_time : bool or cosim.engine.realtime.RealTime
        Pace each communication point to the wall clock and record its lateness, for a
        hardware-in-the-loop component: True for the default pacing, or a ``RealTime`` with its
        options (what an overrun does, priority, core, locked memory; see cosim/engine/realtime.py).
    lenient : bool
        Load FMUs whose model description fmpy's validation rejects, with a warning
        (``self.warnings``).
    """

    def __init__(self, system, algorithm="gauss-seidel", base_dir=".", real_time=False, lenient=False):
        if algorithm not in ALGORITHMS:
            raise ConfigurationError([f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}"])
        self.pacing = RealTime() if real_time is True else (real_time or None)
        if self.pacing is not None and self.pacing.check():
            raise ConfigurationError(self.pacing.check())
        self.system = system
        self.algorithm = algorithm
        self.base_dir = base_dir  # where the system's relative files are (its CSV signals)
        self.real_time = self.pacing is not None
        self.pacer = None  # the run's Pacer, in real time
        self.units = {}
        self.connections = []
        self.sources = {}   # signal name -> callable of t
        self.targets = []   # (signal name, component, variable)
        self.warnings = list(system.warnings)  # what the system's file and --lenient accepted with a remark
        self._prepare(base_dir, lenient)

    # --- checks, all before anything runs ---------------------------------------------------------
    def _prepare(self, base_dir, lenient):
        system = self.system
        problems = []
        if not (isinstance(system.step, (int, float)) and math.isfinite(system.step) and system.step > 0):
            problems.append(f"the communication step must be a finite number > 0 s, got {system.step!r}")
        if not (isinstance(system.stop_time, (int, float)) and math.isfinite(system.stop_time) and system.stop_time > 0):
            problems.append(f"the stop time must be a finite number > 0 s, got {system.stop_time!r}")
        if not problems:
            try:
                self.output_every = output_every(system.output_interval, system.step)
            except ConfigurationError as error:
                problems.extend(error.problems)
        if problems:
            raise ConfigurationError(problems)
        for name, component in system.components.items():
            try:
                self.units[name] = load(component, lenient)
                problems.extend(self.units[name].problems)
                self.warnings.extend(self.units[name].warnings)
            except ConfigurationError as error:
                problems.extend(error.problems)
        if len(self.units) < len(system.components):
            raise ConfigurationError(problems)

        try:
            wiring = wire(system, self.units, base_dir, self.algorithm)
        except ConfigurationError as error:
            raise ConfigurationError(problems + error.problems) from None
        if problems:
            raise ConfigurationError(problems)
        self.connections, self.targets, self.sources, self.schedule = (wiring.connections, wiring.targets,
                                                                       wiring.sources, wiring.schedule)
        for name, unit in self.units.items():
            unit.outputs = [(n, p) for n, p in unit.ports.items() if p.variable.causality == "output" and not p.unsupported]
            self.warnings += [f"{name}.{n} is {p.unsupported}: not recorded (this master does not read it)"
                              for n, p in unit.ports.items() if p.variable.causality == "output" and p.unsupported]
            unit.inputs = [(unit.ports[c.end_variable], f"{c.start_component}.{c.start_variable}",
                            transform_of(c, self.units[c.start_component].ports[c.start_variable], unit.ports[c.end_variable]))
                           for c in self.connections if c.end_component == name]
            unit.inputs += [(unit.ports[variable], signal, None) for signal, component, variable in self.targets
                            if component == name]

    # --- running ------------------------------------------------------------------------------------
    def columns(self):
        """The recorded columns after time: every output as component.variable, then the signals."""
        return ([f"{name}.{port_name}" for name, unit in self.units.items() for port_name, _ in unit.outputs]
                + [signal.name for signal in self.system.signals] + (["lateness"] if self.real_time else []))

    def column_types(self):
        """{column: FMI type} of the recorded columns (a signal has the type of its targets)."""
        types = {f"{name}.{port_name}": port.variable.type for name, unit in self.units.items()
                 for port_name, port in unit.outputs}
        for source, component, variable in self.targets:
            types.setdefault(source, self.units[component].ports[variable].variable.type)
        types.update((source.name, "Real") for source in self.system.signals if source.name not in types)
        if self.real_time:
            types["lateness"] = "Real"
        return types

    def _logger(self, unit):
        def log(env, instance, status, category, message):
            unit.log.append((status, message.decode(errors="replace")))
        return fmi2CallbackLoggerTYPE(log)

    @staticmethod
    def _logger3(unit):
        def log(environment, status, category, message):
            unit.log.append((status, message.decode(errors="replace")))
        return log

    def _instantiate(self):
        for name, unit in self.units.items():
            unit.unzip_dir = scratch.fmu_folder(unit.path)
            version = unit.description.fmiVersion
            arguments = dict(guid=unit.description.guid, unzipDirectory=unit.unzip_dir,
                             modelIdentifier=unit.description.coSimulation.modelIdentifier, instanceName=name)
            try:
                if version == "3.0":
                    unit.slave = FMU3Slave(**arguments)
                    unit.slave.instantiate(logMessage=self._logger3(unit))
                else:
                    callbacks = fmi2CallbackFunctions()
                    callbacks.logger = self._logger(unit)
                    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                    unit.callbacks = callbacks
                    unit.slave = FMU2Slave(**arguments)
                    unit.slave.instantiate(callbacks=callbacks)
            except Exception:
                raise StepFailure(f"{name}: fmi{version[0]}Instantiate of {unit.path} failed{self._last_log(unit)}", 0,
                                  0.0) from None
            unit.exchange = Exchange(unit.slave, [(source, port, transform) for port, source, transform in unit.inputs],
                                     [(f"{name}.{n}", port) for n, port in unit.outputs], version)
        # the Gauss-Seidel exchange, each action bound to its calls once
        self._exchange = [(self.units[component], getattr(self, f"_{kind}"),
                           self._bound(self.units[component], kind, variables))
                          for kind, component, variables in self.schedule]

    @staticmethod
    def _bound(unit, kind, variables):
        if kind == "read":
            return unit.exchange.reader([f"{unit.name}.{v}" for v in variables])
        return unit.exchange.writer([unit.ports[v] for v in variables])

    @staticmethod
    def _last_log(unit):
        return "".join(f"\n    {_STATUS[s] if 0 <= s < len(_STATUS) else s}: {m}" for s, m in unit.log[-5:])

    def _call(self, unit, k, time, function, *args):
        try:
            return getattr(unit.slave, function)(*args)
        except FMICallException as failure:
            raise self._failure(unit, f"fmi{unit.description.fmiVersion[0]}{function[0].upper()}{function[1:]}",
                                failure.status, k, time) from None

    def _failure(self, unit, function, status, k, time, note=""):
        advice = f"\n  {_WHAT_TO_DO[status]}" if status in _WHAT_TO_DO else ""
        return StepFailure(f"{unit.name}: {function} returned {_STATUS[status] if 0 <= status < 6 else status} "
                           f"at step {k}, t = {time:.6g} s{note}{self._last_log(unit)}{advice}", k, time)

    def _set(self, unit, port, value):
        """Set one variable before initialization, from a value in our terms."""
        variable = port.variable
        setter = "set" + KINDS[unit.description.fmiVersion][variable.type][0]  # fmpy's setReal, setFloat64, ...
        self._call(unit, 0, 0.0, setter, [variable.valueReference], [fmu_value(port, value)])

    def run(self, recorder=None, stop_time=None, progress=None, save_state=None, from_state=None, compiled=True):
        """Run the system; ``recorder(time, values)`` receives each row as it is computed: every
        communication point, or one per ``system.output_interval`` and the last point.

        ``save_state`` is (step k, ``callback({component: serialized FMU state})``), called at
        point k before its exchange; ``from_state`` is (step k, {component: serialized state}):
        the run starts at point k from those states instead of initializing (engine/states.py).

        ``progress(fraction)`` is called now and then. An FMU that ends the simulation itself
        (fmi2Terminated, after fmi2Discard or fmi2OK) ends the run normally at its last
        successful time, whose row is recorded; ``self.ended`` is then (component, time).
        Raises StepFailure when an FMU fails; the rows before it have been recorded.

        ``compiled`` lets the compiled stepping core run the points where it can (cosim/engine/core.py;
        the same rows, to the bit); False runs this module's loop throughout. A recorder with a
        ``write_rows`` method takes the core's rows a block at a time.
        """
        h = self.system.step
        t_stop = self.system.stop_time if stop_time is None else stop_time
        steps = int(round(t_stop / h))
        values = {}
        self.ended = None
        # Ctrl-C during an FMI call would raise KeyboardInterrupt inside a Python FMU, which
        # pythonfmu answers with fmi2Fatal: it is taken at the next communication point instead
        interrupted = []
        previous_handler = None
        if threading.current_thread() is threading.main_thread():
            previous_handler = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
        try:
            self._instantiate()
            first = self._start(values, steps * h) if from_state is None else self._restore(*from_state, values)
            columns = self.columns()
            gauss_seidel = self.algorithm == "gauss-seidel"
            # the compiled core runs the whole run where it can (core.reason_not), else this loop
            compiled = compiled and first == 0 and core.reason_not(self, save_state, from_state) is None
            if compiled:
                core.run(self, recorder, steps, progress, interrupted, values)
            if self.real_time:
                self.pacer = Pacer(h, self.pacing)
                self.pacer.begin()
            for k in (() if compiled else range(first, steps + 1)):
                t = k * h
                if interrupted:
                    raise KeyboardInterrupt
                if save_state is not None and k == save_state[0]:
                    save_state[1]({name: self._serialized(unit, k, t) for name, unit in self.units.items()})
                if self.real_time:
                    try:
                        values["lateness"] = self.pacer.wait(k, t)
                    except Late as late:
                        raise StepFailure(str(late), late.step, late.time) from None
                for name, source in self.sources.items():
                    values[name] = source(t)
                if gauss_seidel:
                    for unit, exchange, call in self._exchange:
                        exchange(unit, values, k, t, call)
                else:
                    for unit in self.units.values():
                        self._write(unit, values, k, t)
                if recorder is not None and (k % self.output_every == 0 or k == steps):
                    recorder(t, [values[c] for c in columns])
                if k == steps:
                    break
                for unit in self.units.values():
                    self.ended = self._step(unit, k, t, h)
                    if self.ended:
                        break
                if self.ended:
                    self._end_early(values, columns, recorder, k)
                    break
                if not gauss_seidel:
                    for unit in self.units.values():
                        self._read(unit, values, k + 1, t + h)
                if progress is not None and k % 200 == 0:
                    progress(k / steps)
            for unit in self.units.values():
                self._call(unit, steps, steps * h, "terminate")
        finally:
            if self.pacer is not None:
                self.pacer.end()
            self._free()
            if previous_handler is not None:
                signal.signal(signal.SIGINT, previous_handler)

    def _start(self, values, stop_time):
        """Set the parameters and the signals' first values, and initialize; returns step 0."""
        for name, unit in self.units.items():
            if unit.description.fmiVersion == "2.0":  # FMI 3.0 takes the times at initialization
                self._call(unit, 0, 0.0, "setupExperiment", None, 0.0, stop_time)
            for variable_name, value in self.system.components[name].parameters.items():
                if variable_name in unit.ports:  # else ignored by the component's map
                    self._set(unit, unit.ports[variable_name], value)
        for name, source in self.sources.items():
            values[name] = source(0.0)
        for name, component, variable in self.targets:
            self._set(self.units[component], self.units[component].ports[variable], values[name])
        for unit in self.units.values():
            self._call(unit, 0, 0.0, "enterInitializationMode",
                       *((None, 0.0, stop_time) if unit.description.fmiVersion == "3.0" else ()))
            self._call(unit, 0, 0.0, "exitInitializationMode")
        for unit in self.units.values():
            self._read(unit, values, 0, 0.0)
        return 0

    def _restore(self, k, states, values):
        """Put every FMU in its serialized state of point ``k`` instead of initializing; returns k."""
        t = k * self.system.step
        for name, unit in self.units.items():
            v3 = unit.description.fmiVersion == "3.0"
            state = self._call(unit, k, t, "deserializeFMUState" if v3 else "deSerializeFMUstate", states[name])
            self._call(unit, k, t, "setFMUState" if v3 else "setFMUstate", state)
            self._call(unit, k, t, "freeFMUState" if v3 else "freeFMUstate", state)
        for unit in self.units.values():
            self._read(unit, values, k, t)
        return k

    def _serialized(self, unit, k, t):
        """The serialized FMU state of ``unit`` at point ``k``, time ``t`` [s]."""
        v3 = unit.description.fmiVersion == "3.0"
        state = self._call(unit, k, t, "getFMUState" if v3 else "getFMUstate")
        data = bytes(self._call(unit, k, t, "serializeFMUState" if v3 else "serializeFMUstate", state))
        self._call(unit, k, t, "freeFMUState" if v3 else "freeFMUstate", state)
        return data

    def overruns(self):
        """The real-time figures of the last run (``cosim.engine.realtime.Pacer.figures``), or None."""
        return self.pacer.figures() if self.pacer is not None else None

    def _write(self, unit, values, k, t, call=None):
        """Set the unit's inputs (``call``: some of them, a bound ``exchange.writer``)."""
        try:
            (call or unit.exchange.write)(values)
        except CallFailed as failure:
            raise self._failure(unit, failure.function, failure.status, k, t) from None

    def _read(self, unit, values, k, t, call=None):
        """Get the unit's outputs (``call``: some of them, a bound ``exchange.reader``)."""
        try:
            (call or unit.exchange.read)(values)
        except CallFailed as failure:
            raise self._failure(unit, failure.function, failure.status, k, t) from None

    def _step(self, unit, k, t, h):
        """Step one unit over [t, t + h]; returns (component, time) when the FMU ended the
        simulation (fmi2Terminated), else None."""
        try:
            unit.exchange.step(t, h)
        except CallFailed as failure:
            if failure.status != DISCARD:
                raise self._failure(unit, failure.function, failure.status, k, t) from None
            return self._discarded(unit, k, t)
        return (unit.name, t + h) if unit.exchange.terminated() else None

    def _discarded(self, unit, k, t):
        """A step the FMU discarded: (component, its last successful time) when it ended the
        simulation there; else the StepFailure."""
        last = unit.exchange.last_successful_time()
        if unit.exchange.terminated():
            return unit.name, t if last is None else last
        reached = "it does not say how far it got" if last is None else f"its last successful time is {last:.6g} s"
        raise self._failure(unit, f"fmi{unit.description.fmiVersion[0]}DoStep", DISCARD, k, t,
                            f", without ending the simulation ({reached})")

    def _end_early(self, values, columns, recorder, k):
        """An FMU ended the simulation: the row at its time, the other components' outputs as
        they are (each at the end of its own last step)."""
        _, time = self.ended
        for name, source in self.sources.items():
            values[name] = source(time)
        for unit in self.units.values():
            self._read(unit, values, k + 1, time)
        if recorder is not None:
            recorder(time, [values[c] for c in columns])

    def _free(self):
        for unit in self.units.values():
            if unit.slave is not None:
                try:
                    unit.slave.freeInstance()
                except Exception:  # a failed FMU may not free cleanly; the run's outcome stands
                    pass
                unit.slave = None

