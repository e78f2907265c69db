"""Scenario files: a system as data (TOML), shipped in ``cosim/scenarios/``.

A scenario names its components' FMUs (a model the project builds, such as "CranePlant", or a
path to any .fmu), their parameters, the connections (none: outputs wire to inputs of the same
name), the input signals and the experiment. ``extends = "base/file.toml"`` merges a base file
under it (tables merge key by key; the scenario's values win). Other tables (``metrics``,
``report``) are kept as annotations for the tools that read them.
"""
import tomllib
from pathlib import Path

from .system import Component, ConfigurationError, Connection, Signal, System, read_document

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
_SYSTEM_KEYS = {"extends", "description", "stop_time", "step", "output_interval", "components", "connections", "signals"}


def names():
    """The shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIOS.glob("*.toml"))


def _merge(base, over):
    merged = dict(base)
    for key, value in over.items():
        merged[key] = _merge(merged[key], value) if isinstance(value, dict) and isinstance(merged.get(key), dict) else value
    return merged


def read(path, seen=()):
    """The merged data of a scenario file."""
    path = Path(path)
    if path in seen:
        raise ConfigurationError([f"{path}: 'extends' loops back to itself"])
    data = read_document(path, "scenario file", tomllib.loads, tomllib.TOMLDecodeError, "TOML")
    if "extends" in data:
        data = _merge(read(path.parent / data["extends"], (*seen, path)), {k: v for k, v in data.items() if k != "extends"})
    return data


def load(name_or_path, resolve_fmu=None):
    """A ``System`` from a shipped scenario name or a scenario file path.

    ``resolve_fmu(source)`` turns a component's ``fmu`` entry into a path (default: as given).
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIOS / f"{name_or_path}.toml"
        if not path.is_file():
            raise ConfigurationError([f"unknown scenario {name_or_path!r}; the scenarios are {', '.join(names())}"])
    data = read(path)
    return from_data(path.stem, data, resolve_fmu or (lambda source: source), path.parent)


def from_data(name, data, resolve_fmu, base_dir):
    problems = []
    components = {}
    for component_name, spec in data.get("components", {}).items():
        if "fmu" not in spec:
            problems.append(f"component {component_name!r} names no 'fmu'")
            continue
        source = spec["fmu"]
        if source.endswith(".fmu") and not Path(source).is_absolute():
            source = str(Path(base_dir) / source)
        components[component_name] = Component(component_name, resolve_fmu(source), dict(spec.get("parameters", {})))
    if not components:
        problems.append(f"scenario {name!r} has no components")
    connections = []
    for text in data.get("connections", []):
        start, arrow, end = text.partition("->")
        a, b = start.strip().partition("."), end.strip().partition(".")
        if not arrow or not a[2] or not b[2]:
            problems.append(f"connection {text!r}: expected 'component.output -> component.input'")
            continue
        connections.append(Connection(a[0], a[2], b[0], b[2]))
    signals = []
    for signal_name, spec in data.get("signals", {}).items():
        spec = dict(spec)
        targets = spec.pop("targets", [])
        if not targets:
            problems.append(f"signal {signal_name!r} has no 'targets'")
        signals.append(Signal(signal_name, spec.pop("kind", "constant"), spec, list(targets)))
    if problems:
        raise ConfigurationError(problems)
    annotations = {k: v for k, v in data.items() if k not in _SYSTEM_KEYS}
    return System(name, components, connections, signals, data.get("stop_time", 20.0), data.get("step", 0.005),
                  data.get("description", ""), annotations, data.get("output_interval"))
