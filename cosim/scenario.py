"""Scenario files: a system as data (TOML), shipped in ``cosim/paper/scenarios/``.

A scenario names its components' FMUs (a model the project builds, such as "CranePlant", or a
path to any .fmu), their parameters, the connections (none: outputs wire to inputs of the same
name), the input signals and the experiment. ``extends = "base/file.toml"`` merges a base file
under it (tables merge key by key; the scenario's values win; a signal whose kind changes keeps
only its targets). The tables ``metrics`` (the Table 1 metric roles) and ``hardware`` (true: the
scenario needs a testbed) are kept as annotations for the tools that read them. Any entry of
the wrong shape, and any key the project does not read, is refused, naming the file and entry.
"""
import json
import math
import tomllib
from pathlib import Path

from . import limits
from .system import Component, ConfigurationError, Connection, Signal, System, read_document
from .text import shown

#: the paper's scenarios: data of the paper's layer (cosim/paper/), read here by name
SCENARIOS = Path(__file__).resolve().parent / "paper" / "scenarios"
_SYSTEM_KEYS = {"extends", "description", "stop_time", "step", "output_interval", "components", "connections", "signals",
                "set_file"}


def names():
    """The shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIOS.glob("*.toml"))


def _merge(base, over, at=()):
    """``over`` merged into ``base`` key by key; a signal whose kind changes keeps only the base's
    targets, since its other keys belong to the other kind."""
    merged = dict(base)
    for key, value in over.items():
        old = merged.get(key)
        changes_kind = (len(at) == 1 and at[0] == "signals" and isinstance(value, dict) and isinstance(old, dict)
                        and value.get("kind", old.get("kind")) != old.get("kind", "constant"))
        if changes_kind:
            merged[key] = {**{k: v for k, v in old.items() if k == "targets"}, **value}
        elif isinstance(value, dict) and isinstance(old, dict):
            merged[key] = _merge(old, value, (*at, key))
        else:
            merged[key] = value
    return merged


def read(path, seen=()):
    """The merged data of a scenario file."""
    path = Path(path)
    if path in seen:
        raise ConfigurationError([f"{path}: 'extends' loops back to itself"])
    data = read_document(path, "scenario file", tomllib.loads, tomllib.TOMLDecodeError, "TOML")
    if "extends" in data:
        if not isinstance(data["extends"], str):
            raise ConfigurationError([f"{path}: extends = {data['extends']!r}: expected the path of a scenario file "
                                      "(a text, relative to this one)"])
        data = _merge(read(path.parent / data["extends"], (*seen, path)), {k: v for k, v in data.items() if k != "extends"})
    return data


def load(name_or_path, resolve_fmu=None):
    """A ``System`` from a shipped scenario name or a scenario file path.

    ``resolve_fmu(source)`` turns a component's ``fmu`` entry into a path (default: as given).
    """
    path = file(name_or_path)
    data = read(path)
    return from_data(path.stem, data, resolve_fmu or (lambda source: source), path.parent, str(path))


def file(name_or_path):
    """The scenario file of a shipped scenario's name or of a path; its folder is where the
    scenario's relative files (CSV signals, FMUs) are found."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = SCENARIOS / f"{name_or_path}.toml"
        if not path.is_file():
            raise ConfigurationError([f"unknown scenario {name_or_path!r}; the scenarios are {', '.join(names())}"])
    return path


_SHAPES = {"table": dict, "list": list, "text": str}
#: the keys each kind of signal takes beyond "kind" and "targets"
SIGNAL_KEYS = {"constant": {"value"}, "csv": {"file", "column", "interpolation"}, "function": {"function", "arguments"}}
#: annotations the project's tools read: the Table 1 metric roles, and a scenario that needs hardware
ANNOTATIONS = {"metrics", "hardware"}


class _Problems(list):
    """The problems of one scenario document, each naming its file and entry."""

    def __init__(self, where):
        super().__init__()
        self.where = where

    def shape(self, value, expected, entry, what):
        """Whether ``value`` is of the ``expected`` shape ("table", "list", "text", "number",
        "boolean"); if not, the problem is noted."""
        if expected == "number":
            fits = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif expected == "boolean":
            fits = isinstance(value, bool)
        else:
            fits = isinstance(value, _SHAPES[expected])
        if not fits:
            self.note(entry, f"expected {what}, got {_described(value)}")
        return fits

    def keys(self, table, allowed, entry):
        """Note every key of ``table`` that is not one of ``allowed``."""
        for key in table:
            if key not in allowed:
                self.note(f"{entry}.{key}" if entry else key, f"unknown key; the keys here are {', '.join(sorted(allowed))}")

    def note(self, entry, text):
        self.append(f"{self.where}: {entry}: {text}")


def _described(value):
    kind = {dict: "a table", list: "a list", str: "a text", bool: "a boolean", int: "a number",
            float: "a number"}.get(type(value), type(value).__name__)
    return f"{kind} ({value!r})" if not isinstance(value, (dict, list)) else kind


def _named_tables(data, key, problems, each):
    """[(name, entry, table)] of the tables in the table ``key`` ([key.NAME]); a value of another
    shape is noted as a problem (``each``: what each table holds, for the message)."""
    table = data.get(key, {})
    if not problems.shape(table, "table", key, f"a table of {key} ([{key}.NAME])"):
        return []
    return [(name, f"{key}.{name}", spec) for name, spec in table.items()
            if problems.shape(spec, "table", f"{key}.{name}", each)]


def _components(data, problems, resolve_fmu, base_dir):
    components = {}
    for name, entry, spec in _named_tables(data, "components", problems, "a table with 'fmu' and 'parameters'"):
        problems.keys(spec, {"fmu", "parameters"}, entry)
        source = spec.get("fmu")
        if source is None:
            problems.note(entry, "names no 'fmu' (a model the project builds, such as CranePlant, or a path to an .fmu)")
            continue
        if not problems.shape(source, "text", f"{entry}.fmu", "a model name or the path of an .fmu"):
            continue
        parameters = spec.get("parameters", {})
        if problems.shape(parameters, "table", f"{entry}.parameters", "a table of start values (NAME = value)"):
            for parameter, value in parameters.items():
                if isinstance(value, (dict, list)):
                    problems.note(f"{entry}.parameters.{parameter}", f"expected a number, a boolean or a text, got "
                                  f"{_described(value)}")
        if source.endswith(".fmu") and not Path(source).is_absolute():
            source = str(Path(base_dir) / source)
        components[name] = Component(name, resolve_fmu(source), dict(parameters) if isinstance(parameters, dict) else {})
    return components


def _connections(data, problems):
    connections = []
    listed = data.get("connections", [])
    if not problems.shape(listed, "list", "connections", "a list of texts 'component.output -> component.input'"):
        return connections
    for number, text in enumerate(listed, start=1):
        entry = f"connections[{number}]"
        if not problems.shape(text, "text", entry, "a text 'component.output -> component.input'"):
            continue
        start, arrow, end = text.partition("->")
        a, b = start.strip().partition("."), end.strip().partition(".")
        if not arrow or not a[0] or not a[2] or not b[0] or not b[2]:
            problems.note(entry, f"{text!r}: expected 'component.output -> component.input'")
            continue
        connections.append(Connection(a[0], a[2], b[0], b[2]))
    return connections


def _signals(data, problems):
    signals = []
    for name, entry, spec in _named_tables(data, "signals", problems, "a table with 'kind', 'targets' and the kind's keys"):
        spec = dict(spec)
        kind = spec.pop("kind", "constant")
        if not problems.shape(kind, "text", f"{entry}.kind", f"one of {', '.join(SIGNAL_KEYS)}"):
            continue
        if kind not in SIGNAL_KEYS:
            problems.note(f"{entry}.kind", f"{kind!r} is not one of {', '.join(SIGNAL_KEYS)}")
            continue
        targets = spec.pop("targets", [])
        if problems.shape(targets, "list", f"{entry}.targets", "a list of texts 'component.input'"):
            for number, target in enumerate(targets, start=1):
                if problems.shape(target, "text", f"{entry}.targets[{number}]", "a text 'component.input'") and \
                        not all(target.partition(".")[::2]):
                    problems.note(f"{entry}.targets[{number}]", f"{target!r}: expected 'component.input'")
        else:
            targets = []
        if not targets:
            problems.note(entry, "has no 'targets' (the inputs it drives, 'component.input')")
        problems.keys(spec, SIGNAL_KEYS[kind], entry)
        for key, expected, what in (("file", "text", "the path of a CSV file"), ("column", "text", "a column name"),
                                    ("interpolation", "text", "'linear' or 'hold'"),
                                    ("function", "text", "'module:name'"), ("arguments", "table", "a table of arguments")):
            if key in spec and key in SIGNAL_KEYS[kind]:
                problems.shape(spec[key], expected, f"{entry}.{key}", what)
        if kind == "constant" and isinstance(spec.get("value"), (dict, list)):
            problems.note(f"{entry}.value", f"expected a number, a boolean or a text, got {_described(spec['value'])}")
        signals.append(Signal(name, kind, spec, [t for t in targets if isinstance(t, str)]))
    return signals


def from_data(name, data, resolve_fmu, base_dir, where=None):
    """A ``System`` from the data of a scenario document; every entry of the wrong shape, or an
    unknown key, is a problem of the ConfigurationError that names ``where`` (the file) and the
    entry."""
    problems = _Problems(where or f"scenario {name!r}")
    problems.keys(data, _SYSTEM_KEYS | ANNOTATIONS, "")
    for key, expected, what in (("description", "text", "a text"), ("stop_time", "number", "a time in s"),
                                ("step", "number", "a time in s"), ("output_interval", "number", "a time in s"),
                                ("metrics", "table", "a table of metric roles (position, target, angle, force)"),
                                ("hardware", "boolean", "true or false")):
        if key in data:
            problems.shape(data[key], expected, key, what)
    components = _components(data, problems, resolve_fmu, base_dir)
    if not components and not problems:
        problems.note("components", "the scenario has no components")
    connections = _connections(data, problems)
    signals = _signals(data, problems)
    files = data.get("set_file", [])
    files = [files] if isinstance(files, str) else files
    if not (isinstance(files, list) and all(isinstance(f, str) for f in files)):
        problems.note("set_file", f"expected the path of an identified.json (crane-cosim identify) or a list of "
                      f"them, got {_described(data['set_file'])}")
        files = []
    if problems:
        raise ConfigurationError(problems)
    limits.check_system(len(components), len(connections), where or name)
    annotations = {k: v for k, v in data.items() if k not in _SYSTEM_KEYS}
    system = System(name, components, connections, signals, data.get("stop_time", 20.0), data.get("step", 0.005),
                    data.get("description", ""), annotations, data.get("output_interval"))
    for text in files:  # over the components' own parameters: the file is what the plant was fitted to
        for assignment in assignments(Path(base_dir) / text, f"{problems.where}: set_file {text}"):
            system.set(assignment)
    return system


def assignments(path, where=None):
    """The "component.parameter=value" texts of an identified.json, as --set takes them
    (``where`` names the option or the scenario entry in messages)."""
    path = Path(path)
    where = where or f"--set-file {path}"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigurationError([f"{where}: {error.strerror or error}"]) from None
    except UnicodeDecodeError as error:
        raise ConfigurationError([f"{where}: not UTF-8 text ({error})"]) from None
    except RecursionError:
        raise ConfigurationError([f"{where}: not JSON: nested too deeply"]) from None
    except ValueError as error:  # malformed JSON, or an integer beyond Python's 4300 digits
        raise ConfigurationError([f"{where}: not JSON ({shown(error)[:200]})"]) from None
    parameters = document.get("parameters") if isinstance(document, dict) else None
    if not isinstance(parameters, dict) or not parameters:
        raise ConfigurationError([f"{where}: no 'parameters' object of name: value; it is written by "
                                  "crane-cosim identify"])
    if document.get("converged") is False:
        raise ConfigurationError([f"{where}: its fit did not converge ({shown(document.get('message', ''))[:200]}); "
                                  "identify again before using its values"])
    texts = []
    for name, value in parameters.items():
        component, dot, variable = name.partition(".")
        if not (component and dot and variable) or any(c in name for c in "=,"):
            raise ConfigurationError([f"{where}: {shown(repr(name))[:100]}: a parameter's name is COMPONENT.PARAMETER"])
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ConfigurationError([f"{where}: {shown(name)} = {shown(repr(value))[:100]}; a parameter's value is a "
                                      "finite number"])
        texts.append(f"{name}={value!r}")
    return texts
