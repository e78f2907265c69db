"""Loading a component's FMU, and what the master knows of each of its variables.

``load`` reads an FMU's modelDescription (refusing an archive that would write outside its
folder, whose members overlap or exceed the archive limits, a DTD in an archive or a folder, a
model that is not FMI 2.0 or 3.0 co-simulation) and returns a ``Unit``: its ports
under our names, each with the conversion between our SI value and the FMU's (a map file's
factor and offset and the FMU's declared unit), and whether its outputs depend directly on its
inputs. ``check_value`` says why a value cannot be a variable's start value, by its type.
"""
import difflib
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
from fmpy import read_model_description

from ..system import ConfigurationError, parse_xml
from . import archive, scratch
from .transformations import BASE, SIUnit

#: the FMI 2.0 types a port can have
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
#: the FMI versions the master runs
VERSIONS = ("2.0", "3.0")
#: the FMI 3.0 types the master exchanges, as the FMI 2.0 kinds it handles them as
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration"}


def closest(name, names):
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
    unsupported: str = None    # the FMI 3.0 feature the master cannot exchange ("an array [3]", ...)

    def to_fmu(self, value):
        return self.scale * value + self.shift

    def from_fmu(self, value):
        return (value - self.shift) / self.scale


@dataclass
class Unit:
    """One loaded component."""

    name: str
    path: str
    description: object
    ports: dict
    unzip_dir: str = ""
    slave: object = None
    log: list = field(default_factory=list)
    depends: dict = field(default_factory=dict)  # {output: the inputs it depends on directly}
    problems: list = field(default_factory=list)  # what its map or system file names that it lacks
    warnings: list = field(default_factory=list)  # what was accepted with a remark (--lenient)
    inputs: list = field(default_factory=list)    # [(port, "component.output" or signal)] set at every point
    outputs: list = field(default_factory=list)   # [(name, port)] of every type, read at every point
    exchange: object = None  # the per-step calls (cosim.engine.exchange.Exchange), bound at instantiation

    @property
    def feedthrough(self):
        """Whether an output depends directly on an input."""
        return any(self.depends.values())


#: what this process has read of each FMU archive: {scratch.version_of(path): (its member names,
#: fmpy's model description)}. The checks and fmpy's reading and validation cost a run's start
#: about 6 ms per FMU (FMI 3.0: 9), the same for every run of a study; a file that changes is
#: another version, read and checked anew. The oldest are forgotten beyond _READ_LIMIT.
_READ = {}
_READ_LIMIT = 64


def _read(component, where, lenient, warnings):
    """(member names, fmpy's model description) of a component's FMU, checked (``checked_xml``)
    and read; ConfigurationError if it cannot be, and a warning in ``warnings`` where
    ``lenient`` read it without fmpy's validation."""
    xml, names = checked_xml(component.source, where)
    if os.path.isdir(component.source):  # fmpy reads one, but the master runs and records archives
        raise ConfigurationError([f"{where}: a folder; the master runs FMU archives (.fmu): zip the folder's "
                                  "content into one"])
    try:
        description = read_model_description(component.source)
    except Exception as error:  # fmpy raises many kinds for a missing or malformed FMU
        refusal = f"component {component.name!r}: cannot read FMU {component.source}: {' '.join(str(error).split())}"
        if xml is None or not lenient:
            raise ConfigurationError([refusal + ("" if xml is None else "; --lenient loads it without fmpy's "
                                                 "validation, as other tools do")]) from None
        try:
            description = read_model_description(component.source, validate=False)
        except Exception as again:
            raise ConfigurationError([f"{refusal}; not even without validation: {again}"]) from None
        warnings.append(f"{where}: its model description breaks the FMI standard ({' '.join(str(error).split())}); "
                        "loaded without validation (--lenient)")
    return names, description


def load(component, lenient=False):
    """The ``Unit`` of a component, or a ConfigurationError saying why its FMU cannot run here.

    ``lenient``: load a model description that fmpy's validation rejects, with a warning in
    ``Unit.warnings``, as other tools do (the variables are read as declared).
    """
    where = f"component {component.name!r}: {component.source}"
    warnings = []
    version = scratch.version_of(component.source) if os.path.isfile(component.source) else None
    if version in _READ:
        names, description = _READ[version]
    else:
        names, description = _read(component, where, lenient, warnings)
        if version is not None and not warnings:  # what was read leniently is read, and warned of, again
            _READ[version] = names, description
            while len(_READ) > _READ_LIMIT:
                del _READ[next(iter(_READ))]
    if description.fmiVersion not in VERSIONS:
        raise ConfigurationError([f"{where}: an FMI {description.fmiVersion} FMU; this master runs FMI 2.0 and 3.0 "
                                  "co-simulation FMUs"])
    if description.coSimulation is None:
        raise ConfigurationError([f"{where}: a model-exchange FMU only; this master steps co-simulation FMUs. "
                                  "Integrate it in a tool with its own solver (fmpy simulate, OpenModelica, Dymola, "
                                  "Simulink), or export it for co-simulation"])
    clocks = [v.name for v in description.modelVariables if v.type == "Clock"]
    if clocks:
        raise ConfigurationError([f"{where}: it declares clocks ({', '.join(clocks[:5])}), which need event mode; "
                                  "this master steps co-simulation FMUs without event mode or clocks"])
    missing = _missing_binary(description.coSimulation.modelIdentifier, names, description.fmiVersion)
    if missing:
        raise ConfigurationError([f"{where}: {missing}"])
    mapping = component.mapping
    definitions = {u.name: u for u in description.unitDefinitions}
    ours = {target.name: name for table in (mapping.ports, mapping.parameters) for name, target in table.items()} if mapping else {}
    ports, problems = {}, []
    if mapping:
        theirs = [v.name for v in description.modelVariables]
        for name, target in [*mapping.ports.items(), *mapping.parameters.items()]:
            if target.name not in theirs:
                problems.append(f"component {component.name!r}: the map sends {name} to {target.name!r}, which "
                                f"{component.source} lacks; it has {closest(target.name, theirs)}")
    for variable in description.modelVariables:
        unsupported = _fmi3_feature(variable) if description.fmiVersion == "3.0" else None
        if description.fmiVersion == "3.0" and unsupported is None:
            variable.type = FMI3_TYPES.get(variable.type, variable.type)  # exchanged as the kinds of FMI 2.0
        name = ours.get(variable.name, variable.name)
        target = mapping.target(name) if mapping else None
        unit_name = unit_of(variable)
        declared = fmi_unit(definitions.get(unit_name), unit_name)
        connector_unit = component.connectors.get(variable.name, (None, None))[1]
        if declared is None and connector_unit is not None and variable.type == "Real":
            # the FMU declares no unit; the system file says what its numbers are in
            declared, unit_name = connector_unit, connector_unit.name
        factor, offset = (declared.factor, declared.offset) if declared else (1.0, 0.0)
        dimension = declared.dimension if declared else None
        map_factor, map_offset = (target.factor, target.offset) if target else (1.0, 0.0)
        if variable.type != "Real":
            factor, offset, map_factor, map_offset = 1.0, 0.0, 1.0, 0.0
        ports[name] = Port(variable, map_factor / factor, (map_offset - offset) / factor, dimension, unit_name,
                           (map_factor, map_offset) != (1.0, 0.0), unsupported)
    problems += _connector_problems(component, description, ports)
    unit = Unit(component.name, component.source, description, ports, warnings=warnings)
    ours_of = {port.variable.name: name for name, port in ports.items()}
    inputs = {ours_of[v.name] for v in description.modelVariables if v.causality == "input"}
    for output in description.outputs:
        # no dependencies attribute: the output may depend on every input (FMI 2.0, 2.2.8)
        depends = inputs if output.dependencies is None else \
            {ours_of[d.name] for d in output.dependencies if ours_of.get(d.name) in inputs}
        unit.depends[ours_of[output.variable.name]] = depends
    unit.problems = problems
    return unit


def checked_xml(source, where):
    """(the bytes of modelDescription.xml or None, the FMU's member names) of the FMU at ``source``,
    an archive or a folder (unzipped), ``where`` naming it in messages. The archive is checked
    (``cosim.engine.archive.check``: its limits, members that climb out or overlap) and the document
    parsed by the hardened parser (``cosim.system.parse_xml``), before fmpy reads it: fmpy's lxml
    would honour a DTD. None where there is nothing to read (fmpy then says what is wrong)."""
    xml, names = None, []
    if os.path.isdir(source):
        if (Path(source) / "modelDescription.xml").is_file():
            xml = (Path(source) / "modelDescription.xml").read_bytes()
    else:
        try:
            with zipfile.ZipFile(source) as opened:
                names = opened.namelist()
                archive.check(opened, where)
                if "modelDescription.xml" in names:
                    xml = archive.read_member(opened, "modelDescription.xml", where)
        except ConfigurationError:  # a ValueError, as some of archive.DAMAGED are
            raise
        except archive.DAMAGED:
            pass  # read_model_description says what is wrong with it
    if xml is not None:
        parse_xml(xml, f"{where}: modelDescription.xml")
    return xml, names


def read_description(source, where=None, validate=True):
    """fmpy's model description of the FMU at ``source`` (an archive or a folder), read only after
    ``checked_xml`` passed it; raises ConfigurationError for what that refuses, and fmpy's
    exceptions for the rest."""
    checked_xml(source, where or str(source))
    return read_model_description(source, validate=validate)


def fmi_unit(definition, name):
    """The ``Unit`` of an FMI (or SSP) unit definition with a BaseUnit, or None."""
    base = getattr(definition, "baseUnit", None)
    if base is None:
        return None
    return SIUnit(name, float(getattr(base, "factor", 1.0) or 1.0), float(getattr(base, "offset", 0.0) or 0.0),
                 tuple(int(getattr(base, k, 0) or 0) for k in BASE))


def _fmi3_feature(variable):
    """What of an FMI 3.0 variable the master cannot exchange, or None."""
    if getattr(variable, "dimensions", None):
        return f"an array ({len(variable.dimensions)} dimension{'s' * (len(variable.dimensions) > 1)})"
    if variable.type not in FMI3_TYPES and variable.type not in TYPES:
        return f"of type {variable.type}"
    return None


def _missing_binary(identifier, names, version="2.0"):
    """Why an FMU with the archive members ``names`` has no binary for this platform, or None."""
    platform = fmpy.platform_tuple if version == "3.0" else fmpy.platform
    wanted = f"binaries/{platform}/{identifier}{fmpy.sharedLibraryExtension}"
    if wanted in names:
        return None
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2 and
                        n.split("/")[2]})
    sources = any(n.startswith("sources/") and n.endswith(".c") for n in names)
    has = (f"has binaries for {', '.join(platforms)} only" if platforms else "has no binaries") + \
        (" and C sources (fmpy can compile them: python -m fmpy compile FMU)" if sources else "")
    return f"{has}, none for {platform} ({wanted})"


def _connector_problems(component, description, ports):
    """What a system file declares of the variables that the FMU contradicts."""
    problems = []
    variables = {v.name: v for v in description.modelVariables}
    for name, (_, unit) in component.connectors.items():
        variable = variables.get(name)
        where = f"component {component.name!r}: the system file's connector {name!r}"
        if variable is None:
            problems.append(f"{where} is not a variable of {component.source}; it has "
                            f"{closest(name, list(variables))}")
        elif unit is not None and variable.type == "Real":
            port = next(p for p in ports.values() if p.variable is variable)
            if None not in (unit.dimension, port.dimension) and unit.dimension != port.dimension:
                problems.append(f"{where} has unit {unit.name!r}, which does not convert to the FMU's unit "
                                f"{port.unit!r}")
    return problems


def output_every(interval, step):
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


def unit_of(variable):
    declared = getattr(variable, "declaredType", None)
    return variable.unit or (declared.unit if declared is not None else None)


def check_value(component, name, port, value):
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
    elif variable.type == "Enumeration":
        items = enumeration_items(variable)
        if isinstance(value, str) and value not in items:
            return f"{where} = {value!r} is not an item of the enumeration; its items are {', '.join(items)}"
        if not isinstance(value, str):
            if isinstance(value, bool) or not isinstance(value, int):
                return f"{where} = {value!r}: expected an item name or its integer value"
            if items and value not in items.values():
                return (f"{where} = {value!r} is not the value of an item of the enumeration; its items are "
                        + ", ".join(f"{name} = {number}" for name, number in items.items()))
    elif variable.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{where} = {value!r}: expected an integer"
        low = int(variable.min) if variable.min is not None else None
        high = int(variable.max) if variable.max is not None else None
        if (low is not None and value < low) or (high is not None and value > high):
            return f"{where} = {value!r} is outside [{variable.min}, {variable.max}]"
    elif variable.type == "String":
        if not isinstance(value, str):
            return f"{where} = {value!r}: expected a text"
    else:
        return f"{where} is of type {variable.type}, which this master does not set"
    return None


def enumeration_items(variable):
    """{item name: value} of an Enumeration variable's declared type ({} if it declares none)."""
    declared = variable.declaredType
    return {item.name: int(item.value) for item in declared.items} if declared is not None else {}


def fmu_value(port, value):
    """The FMU's value for a start value in our terms: a Real converted to the FMU's unit, an
    Enumeration's item name as its integer value, others as they are."""
    variable = port.variable
    if variable.type == "Real":
        return port.to_fmu(value)
    if variable.type == "Enumeration" and isinstance(value, str):
        return enumeration_items(variable)[value]
    return value
