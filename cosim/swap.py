"""Swapping a component of a system for any FMI 2.0 or 3.0 co-simulation FMU (a vendor's
plant, a hardware-in-the-loop bridge), and the map files for FMUs that speak their own names.

Map files: how our port and parameter names translate to a swapped-in FMU's.

    {"ports":      {"x": "trolley.position", "F_a": "drive.force"},
     "parameters": {"M": "trolleyMass", "k_r": {"name": "friction.quadraticDrag", "factor": -1}},
     "ignore":     ["x_dot0"]}

A name maps to a name, or to {"name", "factor", "offset"} with value_theirs = factor * ours +
offset. Unit differences that the FMU declares (mm for m, deg for rad) are converted by the
master on top of this; ``ignore`` lists our parameters the FMU has no counterpart for.
"""
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .engine.master import Master
from .system import ConfigurationError, read_document
from .text import shown


@dataclass(frozen=True)
class Target:
    """Their variable for one of our names: theirs = factor * ours + offset."""

    name: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class Mapping:
    ports: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    ignore: frozenset = frozenset()

    def target(self, ours):
        """The Target for one of our names (ports and parameters alike); same name if unmapped."""
        return self.ports.get(ours) or self.parameters.get(ours) or Target(ours)


def _quoted(value, width=80):
    """A value of a map file in a message: its repr, control characters escaped, cut to ``width``."""
    text = shown(repr(value))
    return text if len(text) <= width else text[:width - 3] + "..."


def _target(where, value):
    if isinstance(value, str) and value:
        return Target(value)
    if isinstance(value, dict) and isinstance(value.get("name"), str) and value["name"]:
        unknown = set(value) - {"name", "factor", "offset"}
        if unknown:
            raise ConfigurationError([f"{where}: unknown keys {shown(sorted(unknown))}; allowed are name, factor, "
                                      "offset"])
        factor, offset = value.get("factor", 1.0), value.get("offset", 0.0)
        for key, number in (("factor", factor), ("offset", offset)):
            # abs() <= the largest float: finite, and an integer a float can hold (10**309 cannot)
            if isinstance(number, bool) or not isinstance(number, (int, float)) or not abs(number) <= sys.float_info.max:
                raise ConfigurationError([f"{where}: {key} must be a finite number, got {_quoted(number)}"])
        if factor == 0:
            raise ConfigurationError([f"{where}: factor must not be 0"])
        return Target(value["name"], float(factor), float(offset))
    raise ConfigurationError([f"{where}: expected a name or {{\"name\", \"factor\", \"offset\"}}, got {_quoted(value)}"])


def load(path):
    """A Mapping from a JSON map file; every problem of the file in one ConfigurationError."""
    path = Path(path)
    return from_data(read_document(path, "map file", json.loads, json.JSONDecodeError, "JSON"), str(path))


def from_data(data, where="map"):
    if not isinstance(data, dict):
        raise ConfigurationError([f"{where}: the map must be a JSON object, got {_quoted(data)}"])
    problems = [f"{where}: unknown key {shown(repr(key))}; the keys are ports, parameters, ignore"
                for key in data if key not in ("ports", "parameters", "ignore")]
    tables = {}
    for key in ("ports", "parameters"):
        table = data.get(key, {})
        if not isinstance(table, dict):
            problems.append(f"{where}: '{key}' must be an object of our name -> their name")
            continue
        tables[key] = {}
        for ours, theirs in table.items():
            try:
                tables[key][ours] = _target(f"{where}: {key}.{shown(ours)}", theirs)
            except ConfigurationError as error:
                problems.extend(error.problems)
    ignore = data.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(n, str) for n in ignore):
        problems.append(f"{where}: 'ignore' must be a list of our parameter names")
        ignore = []
    if problems:
        raise ConfigurationError(problems)
    return Mapping(tables.get("ports", {}), tables.get("parameters", {}), frozenset(ignore))


def swap(system, component, fmu_path, mapping=None, base_dir="."):
    """Replace the FMU of ``component`` in ``system`` (in place).

    The wiring is fixed first with the original FMUs, so that a system which relies on the
    same-name rule keeps exactly its connections; the master then checks the new FMU against
    them, through ``mapping`` (a ``Mapping``) where given.
    """
    if component not in system.components:
        raise ConfigurationError([f"--swap {component}=...: no component {component!r}; "
                                  f"the components are {', '.join(system.components)}"])
    if not Path(fmu_path).is_file():
        raise ConfigurationError([f"--swap {component}={fmu_path}: the FMU file does not exist"])
    if not system.connections:
        system.connections = list(Master(system, base_dir=base_dir).connections)
    system.components[component].source = str(fmu_path)
    system.components[component].mapping = mapping
    return system
