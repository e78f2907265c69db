"""The co-simulation master: FMI 2.0 co-simulation FMUs stepped at a fixed communication step.

Time is the integer step count k; the communication points are t_k = start + k h.

**Gauss-Seidel** (the default). At each t_k the components are visited in an order in which
every component whose outputs depend directly on its inputs (declared in its ModelStructure)
comes after the components that feed it. Each one gets its inputs from the values already
exchanged at t_k, and its outputs are read at once. Then every component steps over
[t_k, t_k + h]. A controller therefore computes its force from the plant's state at t_k, and that
force acts on the plant over [t_k, t_k + h]: the sampled-data loop of a digital controller.
Two components that feed each other directly (an algebraic loop) are refused.

**Jacobi.** At each t_k every component gets its inputs from the outputs read at the end of the
previous step (after initialization for k = 0), all step, and all outputs are read. This is
what libcosim and fmpy's SSP runner do. A component with direct feed-through then answers a step
late: the force over [t_k, t_k + h] is computed from the state at t_(k-1), a delay of one step h.

The master knows nothing about what it simulates; the system (``cosim.system``) names the FMUs,
their parameters, the connections and the input signals.
"""
import difflib
import math
import signal
import threading
import zipfile
from dataclasses import dataclass, field

from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from . import scratch
from . import signals as signal_sources
from .realtime import Late, Pacer, RealTime
from .exchange import CallFailed, Exchange
from .system import ConfigurationError, Connection, parse_xml
from .units import BASE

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


def _closest(name, names):
    """The available names, closest to ``name`` first."""
    close = difflib.get_close_matches(name, names, n=len(names), cutoff=0.0)
    return ", ".join(close[:8]) + (", ..." if len(close) > 8 else "")


@dataclass
class Port:
    """One variable of a component under our name: fmi value = scale * ours + shift.

    ``scale`` and ``shift`` combine a map file's factor and offset (acting on SI values) with
    the FMU's declared unit (its BaseUnit factor and offset); ``dimension`` is the unit's SI
    exponents, None where the FMU declares no unit.
    """

    variable: object
    scale: float = 1.0
    shift: float = 0.0
    dimension: tuple = None
    unit: str = None
    transformed: bool = False  # a map file's factor or offset applies (beyond units)

    def to_fmu(self, value):
        return self.scale * value + self.shift

    def from_fmu(self, value):
        return (value - self.shift) / self.scale


@dataclass
class _Unit:
    """One loaded component."""

    name: str
    path: str
    description: object
    ports: dict
    unzip_dir: str = ""
    slave: object = None
    log: list = field(default_factory=list)
    feedthrough: bool = False
    problems: list = field(default_factory=list)  # what its map names that it lacks
    inputs: list = field(default_factory=list)    # [(port, "component.output" or signal)] set at every point
    outputs: list = field(default_factory=list)   # Real outputs (name, port), read at every point
    counts: list = field(default_factory=list)    # Integer outputs (name, port), recorded as numbers
    exchange: Exchange = None  # the per-step calls, bound at instantiation


def _load(component):
    where = f"component {component.name!r}: {component.source}"
    member = xml = None
    try:
        with zipfile.ZipFile(component.source) as archive:
            member = scratch.climbing_member(archive.namelist())
            xml = archive.read("modelDescription.xml")
    except (zipfile.BadZipFile, OSError, KeyError):
        pass  # read_model_description says what is wrong with it
    if member is not None:
        raise ConfigurationError([f"{where}: member {member!r} would be written outside the extraction folder; "
                                  "the archive is refused"])
    if xml is not None:
        parse_xml(xml, f"{where}: modelDescription.xml")  # fmpy's lxml would honour a DTD
    try:
        description = read_model_description(component.source)
    except Exception as error:  # fmpy raises many kinds for a missing or malformed FMU
        raise ConfigurationError([f"component {component.name!r}: cannot read FMU {component.source}: {error}"]) from None
    if description.coSimulation is None:
        raise ConfigurationError([f"component {component.name!r}: {component.source} is not a co-simulation FMU"])
    if description.fmiVersion != "2.0":
        raise ConfigurationError([f"component {component.name!r}: {component.source} is FMI "
                                  f"{description.fmiVersion}; this master runs FMI 2.0"])
    mapping = component.mapping
    definitions = {u.name: u for u in description.unitDefinitions}
    ours = {target.name: name for table in (mapping.ports, mapping.parameters) for name, target in table.items()} if mapping else {}
    ports, problems = {}, []
    if mapping:
        theirs = [v.name for v in description.modelVariables]
        for name, target in [*mapping.ports.items(), *mapping.parameters.items()]:
            if target.name not in theirs:
                problems.append(f"component {component.name!r}: the map sends {name} to {target.name!r}, which "
                                f"{component.source} lacks; it has {_closest(target.name, theirs)}")
    for variable in description.modelVariables:
        name = ours.get(variable.name, variable.name)
        target = mapping.target(name) if mapping else None
        unit_name = _unit_of(variable)
        definition = definitions.get(unit_name)
        base = getattr(definition, "baseUnit", None)
        factor = float(getattr(base, "factor", 1.0) or 1.0) if base is not None else 1.0
        offset = float(getattr(base, "offset", 0.0) or 0.0) if base is not None else 0.0
        dimension = tuple(int(getattr(base, k, 0) or 0) for k in BASE) if base is not None else None
        map_factor, map_offset = (target.factor, target.offset) if target else (1.0, 0.0)
        if variable.type != "Real":
            factor, offset, map_factor, map_offset = 1.0, 0.0, 1.0, 0.0
        ports[name] = Port(variable, map_factor / factor, (map_offset - offset) / factor, dimension, unit_name,
                           (map_factor, map_offset) != (1.0, 0.0))
    unit = _Unit(component.name, component.source, description, ports)
    inputs = {v.name for v in description.modelVariables if v.causality == "input"}
    for output in description.outputs:
        depends = output.dependencies
        if depends is None or any(d.name in inputs for d in depends):
            unit.feedthrough = True
    unit.problems = problems
    return unit


def _output_every(interval, step):
    """How many communication steps lie between recorded rows, for an output interval [s]."""
    if interval is None:
        return 1
    if isinstance(interval, bool) or not isinstance(interval, (int, float)) or not math.isfinite(interval) or interval <= 0:
        raise ConfigurationError([f"the output interval must be a finite number > 0 s, got {interval!r}"])
    every = round(interval / step)
    if every < 1 or abs(every * step - interval) > 1e-9 * interval:
        raise ConfigurationError([f"the output interval {interval!r} s is not a whole multiple of the "
                                  f"communication step {step!r} s; use for example {max(every, 1) * step:g} s"])
    return every


def _unit_of(variable):
    declared = getattr(variable, "declaredType", None)
    return variable.unit or (declared.unit if declared is not None else None)


def _check_value(component, name, port, value):
    """Why ``value`` (ours) cannot be the start value of a port, or None."""
    variable = port.variable
    where = f"{component}.{name}"
    if variable.causality not in ("parameter", "input"):
        return f"{where} is an {variable.causality}; only parameters and inputs take values"
    if variable.type == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{where} = {value!r}: expected a finite number"
        theirs = port.to_fmu(value)
        low = float(variable.min) if variable.min is not None else -math.inf
        high = float(variable.max) if variable.max is not None else math.inf
        if not low <= theirs <= high:
            unit = port.unit or ""
            shown = f"{value!r}" if theirs == value else f"{value!r} (= {theirs!r} {unit} for {variable.name})"
            return f"{where} = {shown} is outside the range the FMU declares, [{low:g}, {high:g}] {unit}".rstrip()
    elif variable.type == "Boolean":
        if not isinstance(value, bool):
            return f"{where} = {value!r}: expected true or false"
    elif variable.type in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{where} = {value!r}: expected an integer"
        if variable.min is not None and not int(variable.min) <= value <= int(variable.max):
            return f"{where} = {value!r} is outside [{variable.min}, {variable.max}]"
    elif variable.type == "String":
        if not isinstance(value, str):
            return f"{where} = {value!r}: expected a text"
    else:
        return f"{where} is of type {variable.type}, which this master does not set"
    return None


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
    real_time : bool or cosim.realtime.RealTime
        Pace each communication point to the wall clock and record its lateness, for a
        hardware-in-the-loop component: True for the default pacing, or a ``RealTime`` with its
        options (what an overrun does, priority, core, locked memory; see cosim/realtime.py).
    """

    def __init__(self, system, algorithm="gauss-seidel", base_dir=".", real_time=False):
        if algorithm not in ALGORITHMS:
            raise ConfigurationError([f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}"])
        self.pacing = RealTime() if real_time is True else (real_time or None)
        if self.pacing is not None and self.pacing.check():
            raise ConfigurationError(self.pacing.check())
        self.system = system
        self.algorithm = algorithm
        self.real_time = self.pacing is not None
        self.pacer = None  # the run's Pacer, in real time
        self.units = {}
        self.connections = []
        self.sources = {}   # signal name -> callable of t
        self.targets = []   # (signal name, component, variable)
        self._prepare(base_dir)

    # --- checks, all before anything runs ---------------------------------------------------------
    def _prepare(self, base_dir):
        system = self.system
        problems = []
        if not (isinstance(system.step, (int, float)) and math.isfinite(system.step) and system.step > 0):
            problems.append(f"the communication step must be a finite number > 0 s, got {system.step!r}")
        if not (isinstance(system.stop_time, (int, float)) and math.isfinite(system.stop_time) and system.stop_time > 0):
            problems.append(f"the stop time must be a finite number > 0 s, got {system.stop_time!r}")
        if not problems:
            try:
                self.output_every = _output_every(system.output_interval, system.step)
            except ConfigurationError as error:
                problems.extend(error.problems)
        if problems:
            raise ConfigurationError(problems)
        for name, component in system.components.items():
            try:
                self.units[name] = _load(component)
                problems.extend(self.units[name].problems)
            except ConfigurationError as error:
                problems.extend(error.problems)
        if len(self.units) < len(system.components):
            raise ConfigurationError(problems)

        for name, component in system.components.items():
            unit = self.units[name]
            ignored = component.mapping.ignore if component.mapping else frozenset()
            for variable_name, value in component.parameters.items():
                port = unit.ports.get(variable_name)
                if port is None:
                    if variable_name in ignored:
                        continue
                    settable = [v for v, p in unit.ports.items() if p.variable.causality in ("parameter", "input")]
                    how = ("the map neither translates nor ignores it" if component.mapping
                           else f"{unit.path} has no such variable")
                    problems.append(f"{name}.{variable_name}: {how}; the FMU has {_closest(variable_name, settable)}")
                    continue
                problem = _check_value(name, variable_name, port, value)
                if problem:
                    problems.append(problem)

        driven = set()
        for signal in system.signals:
            try:
                self.sources[signal.name] = signal_sources.build(signal, base_dir)
            except ConfigurationError as error:
                problems.extend(error.problems)
            for target in signal.targets:
                component, _, variable = target.partition(".")
                problem = self._check_port(component, variable, "input", f"signal {signal.name!r} -> {target}")
                if problem:
                    problems.append(problem)
                    continue
                if self.units[component].ports[variable].variable.type != "Real":
                    problems.append(f"signal {signal.name!r} -> {target}: the input is not of type Real")
                    continue
                self.targets.append((signal.name, component, variable))
                driven.add((component, variable))

        connections = system.connections or self._by_name(driven)
        for connection in connections:
            found = [self._check_port(connection.start_component, connection.start_variable, "output", str(connection)),
                     self._check_port(connection.end_component, connection.end_variable, "input", str(connection))]
            if any(found):
                problems.extend(p for p in found if p)
                continue
            start = self.units[connection.start_component].ports[connection.start_variable]
            end = self.units[connection.end_component].ports[connection.end_variable]
            if start.variable.type != end.variable.type:
                problems.append(f"{connection}: type {start.variable.type} does not match type {end.variable.type}")
            elif start.dimension != end.dimension and None not in (start.dimension, end.dimension):
                problems.append(f"{connection}: unit {start.unit!r} does not match unit {end.unit!r} "
                                "(they differ in more than a factor and an offset)")
            elif (start.dimension is None) != (end.dimension is None) and start.unit != end.unit:
                problems.append(f"{connection}: unit {start.unit!r} does not match unit {end.unit!r} "
                                "(one side declares no unit definition to convert by)")
            elif (connection.end_component, connection.end_variable) in driven:
                problems.append(f"{connection}: the input is already driven by another connection or a signal")
            else:
                driven.add((connection.end_component, connection.end_variable))
                self.connections.append(connection)
        if problems:
            raise ConfigurationError(problems)
        self.order = self._order()
        for name, unit in self.units.items():
            unit.outputs = [(n, p) for n, p in unit.ports.items() if p.variable.causality == "output" and p.variable.type == "Real"]
            unit.counts = [(n, p) for n, p in unit.ports.items() if p.variable.causality == "output" and p.variable.type == "Integer"]
            unit.inputs = [(unit.ports[c.end_variable], f"{c.start_component}.{c.start_variable}")
                           for c in self.connections if c.end_component == name]
            unit.inputs += [(unit.ports[variable], signal) for signal, component, variable in self.targets if component == name]

    def _check_port(self, component, variable, causality, where):
        unit = self.units.get(component)
        if unit is None:
            return f"{where}: no component {component!r}; the components are {', '.join(self.units)}"
        found = unit.ports.get(variable)
        if found is None:
            names = [v for v, p in unit.ports.items() if p.variable.causality == causality]
            return f"{where}: {component} has no {causality} {variable!r}; its {causality}s are {_closest(variable, names)}"
        if found.variable.causality != causality:
            return f"{where}: {component}.{variable} is an {found.variable.causality}, not an {causality}"
        return None

    def _by_name(self, driven):
        """Connections of every output to the inputs of the same name in the other components."""
        connections = []
        for start, unit in self.units.items():
            for name, port in unit.ports.items():
                if port.variable.causality != "output":
                    continue
                for end, other in self.units.items():
                    target = other.ports.get(name)
                    if end != start and target is not None and target.variable.causality == "input" and (end, name) not in driven:
                        connections.append(Connection(start, name, end, name))
        return connections

    def _order(self):
        """Components in Gauss-Seidel order: a feed-through component after those feeding it."""
        feeds = {name: set() for name in self.units}
        for c in self.connections:
            if self.units[c.end_component].feedthrough and c.start_component != c.end_component:
                feeds[c.end_component].add(c.start_component)
        order, visiting = [], set()

        def visit(name, path):
            if name in order:
                return
            if name in visiting:
                cycle = " -> ".join(path + [name])
                raise ConfigurationError([f"algebraic loop: {cycle} feed each other directly; "
                                          "this master cannot solve it"])
            visiting.add(name)
            for source in sorted(feeds[name]):
                visit(source, path + [name])
            visiting.discard(name)
            order.append(name)
        for name in self.units:
            visit(name, [])
        return order

    # --- running ------------------------------------------------------------------------------------
    def columns(self):
        """The recorded columns after time: every Real output as component.variable, then the signals."""
        return ([f"{name}.{port_name}" for name, unit in self.units.items() for port_name, _ in unit.outputs + unit.counts]
                + [signal.name for signal in self.system.signals] + (["lateness"] if self.real_time else []))

    def _logger(self, unit):
        def log(env, instance, status, category, message):
            unit.log.append((status, message.decode(errors="replace")))
        return fmi2CallbackLoggerTYPE(log)

    def _instantiate(self):
        for name, unit in self.units.items():
            unit.unzip_dir = scratch.fmu_folder(unit.path)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = self._logger(unit)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            unit.callbacks = callbacks
            unit.slave = FMU2Slave(guid=unit.description.guid, unzipDirectory=unit.unzip_dir,
                                   modelIdentifier=unit.description.coSimulation.modelIdentifier, instanceName=name)
            try:
                unit.slave.instantiate(callbacks=callbacks)
            except Exception:
                raise StepFailure(f"{name}: fmi2Instantiate of {unit.path} failed{self._last_log(unit)}", 0, 0.0) from None
            unit.exchange = Exchange(
                unit.slave,
                [(source, port) for port, source in unit.inputs],
                [(f"{name}.{n}", port) for n, port in unit.outputs],
                [(f"{name}.{n}", port) for n, port in unit.counts])

    @staticmethod
    def _last_log(unit):
        return "".join(f"\n    {_STATUS[s] if 0 <= s < len(_STATUS) else s}: {m}" for s, m in unit.log[-5:])

    def _call(self, unit, k, time, function, *args):
        try:
            return getattr(unit.slave, function)(*args)
        except FMICallException as failure:
            raise self._failure(unit, f"fmi2{function[0].upper()}{function[1:]}", failure.status, k, time) from None

    def _failure(self, unit, function, status, k, time):
        advice = f"\n  {_WHAT_TO_DO[status]}" if status in _WHAT_TO_DO else ""
        return StepFailure(f"{unit.name}: {function} returned {_STATUS[status] if 0 <= status < 6 else status} "
                           f"at step {k}, t = {time:.6g} s{self._last_log(unit)}{advice}", k, time)

    def _set_start_values(self, unit, parameters, k, time):
        for variable_name, value in parameters.items():
            port = unit.ports.get(variable_name)
            if port is None:  # ignored by the component's map
                continue
            variable = port.variable
            setter = {"Real": "setReal", "Boolean": "setBoolean", "String": "setString"}.get(variable.type, "setInteger")
            self._call(unit, k, time, setter, [variable.valueReference],
                       [port.to_fmu(value) if variable.type == "Real" else value])

    def run(self, recorder=None, stop_time=None, progress=None):
        """Run the system; ``recorder(time, values)`` receives each row as it is computed: every
        communication point, or one per ``system.output_interval`` and the last point.

        ``progress(fraction)`` is called now and then. Raises StepFailure when an FMU fails; the
        rows before it have been recorded.
        """
        h = self.system.step
        t_stop = self.system.stop_time if stop_time is None else stop_time
        steps = int(round(t_stop / h))
        values = {}
        # Ctrl-C during an FMI call would raise KeyboardInterrupt inside a Python FMU, which
        # pythonfmu answers with fmi2Fatal: it is taken at the next communication point instead
        interrupted = []
        previous_handler = None
        if threading.current_thread() is threading.main_thread():
            previous_handler = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
        try:
            self._instantiate()
            for name, unit in self.units.items():
                self._call(unit, 0, 0.0, "setupExperiment", None, 0.0, steps * h)
                self._set_start_values(unit, self.system.components[name].parameters, 0, 0.0)
            for name, source in self.sources.items():
                values[name] = float(source(0.0))
            for name, component, variable in self.targets:
                port = self.units[component].ports[variable]
                self._call(self.units[component], 0, 0.0, "setReal", [port.variable.valueReference], [port.to_fmu(values[name])])
            for unit in self.units.values():
                self._call(unit, 0, 0.0, "enterInitializationMode")
                self._call(unit, 0, 0.0, "exitInitializationMode")
            for unit in self.units.values():
                self._read(unit, values, 0, 0.0)
            columns = self.columns()
            gauss_seidel = self.algorithm == "gauss-seidel"
            if self.real_time:
                self.pacer = Pacer(h, self.pacing)
                self.pacer.begin()
            for k in range(steps + 1):
                t = k * h
                if interrupted:
                    raise KeyboardInterrupt
                if self.real_time:
                    try:
                        values["lateness"] = self.pacer.wait(k, t)
                    except Late as late:
                        raise StepFailure(str(late), late.step, late.time) from None
                for name, source in self.sources.items():
                    values[name] = float(source(t))
                if gauss_seidel:
                    # outputs at t_k in dependency order; a feed-through unit first gets its inputs
                    for name in self.order:
                        unit = self.units[name]
                        if unit.feedthrough:
                            self._write(unit, values, k, t)
                        self._read(unit, values, k, t)
                for unit in self.units.values():
                    if not (gauss_seidel and unit.feedthrough):
                        self._write(unit, values, k, t)
                if recorder is not None and (k % self.output_every == 0 or k == steps):
                    recorder(t, [values[c] for c in columns])
                if k == steps:
                    break
                for unit in self.units.values():
                    self._step(unit, k, t, h)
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

    def overruns(self):
        """The real-time figures of the last run (``cosim.realtime.Pacer.figures``), or None."""
        return self.pacer.figures() if self.pacer is not None else None

    def _write(self, unit, values, k, t):
        try:
            unit.exchange.write(values)
        except CallFailed as failure:
            raise self._failure(unit, failure.function, failure.status, k, t) from None

    def _read(self, unit, values, k, t):
        try:
            unit.exchange.read(values)
        except CallFailed as failure:
            raise self._failure(unit, failure.function, failure.status, k, t) from None

    def _step(self, unit, k, t, h):
        try:
            unit.exchange.step(t, h)
        except CallFailed as failure:
            raise self._failure(unit, failure.function, failure.status, k, t) from None

    def _free(self):
        for unit in self.units.values():
            if unit.slave is not None:
                try:
                    unit.slave.freeInstance()
                except Exception:  # a failed FMU may not free cleanly; the run's outcome stands
                    pass
                unit.slave = None

