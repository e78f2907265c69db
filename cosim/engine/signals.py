"""Input signals that no FMU produces, built from their declaration in a system.

Each is a function of time [s], evaluated by the master at every communication point, whose
values have the type its targets take: a number for Real inputs, an integer for Integer and
Enumeration inputs, true or false for Boolean inputs, a text for String inputs.
"""
import bisect
import csv
import functools
import math
from importlib import metadata
from pathlib import Path

from .. import limits
from ..system import ConfigurationError
from ..text import shown

KINDS = ("constant", "csv", "function")
#: the entry-point group in which an installed package registers its signal functions; this
#: project registers its own (crane.signals) there too, so the engine names no library
ENTRY_POINTS = "gantry_crane_fmus.signals"
_REGISTERED = {}  # "module:name": function, registered by code in this process (``register``)
#: the value type of a signal, by the FMI type of the inputs it drives
FAMILY = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}
_EXPECTED = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false", "String": "a text"}


def typed(value, family):
    """``value`` as a value of a signal of ``family``, or None when it is not one."""
    if family == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        return float(value) if ok else None
    if family == "Integer":
        return value if isinstance(value, int) and not isinstance(value, bool) else None
    if family == "Boolean":
        return value if isinstance(value, bool) else None
    return value if isinstance(value, str) else None


def build(signal, base_dir=Path("."), family="Real"):
    """A callable f(t) for a ``system.Signal`` whose targets are of ``family`` (see FAMILY);
    raises ConfigurationError naming the signal."""
    where = f"signal {signal.name!r}"
    spec = signal.spec
    if signal.kind == "constant":
        value = typed(spec.get("value"), family)
        if value is None:
            raise ConfigurationError([f"{where}: 'value' = {spec.get('value')!r}, but it drives {family} inputs, "
                                      f"which take {_EXPECTED[family]}"])
        return lambda t: value
    if signal.kind == "csv":
        return _csv_signal(where, spec, base_dir, family)
    if signal.kind == "function":
        return _function_signal(where, spec, family)
    raise ConfigurationError([f"{where}: kind {signal.kind!r} is not one of {', '.join(KINDS)}"])


def _parse(text, family):
    """A CSV field as a value of ``family``; raises ValueError."""
    if family == "Real":
        return float(text)
    if family == "Integer":
        return int(text)
    if family == "Boolean":
        lowered = text.strip().lower()
        if lowered not in ("true", "false", "1", "0"):
            raise ValueError(f"{text!r} is not true, false, 1 or 0")
        return lowered in ("true", "1")
    return text


def _rows(where, path):
    """The rows of a CSV signal as dicts, within the limits csv-rows and csv-columns (counted
    while reading: a file too large is refused before it fills the memory)."""
    rows = []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            limits.check("csv-columns", len(reader.fieldnames or ()), f"{where}: {path}")
            most = limits.value("csv-rows")
            for row in reader:
                rows.append(row)
                if len(rows) > most:
                    limits.check("csv-rows", len(rows), f"{where}: {path}")
    except (UnicodeDecodeError, csv.Error) as error:
        raise ConfigurationError([f"{where}: {path}: not a CSV file of UTF-8 text: {shown(error)}"]) from None
    return rows


def _csv_signal(where, spec, base_dir, family):
    path = Path(base_dir) / spec.get("file", "")
    column = spec.get("column")
    interpolation = spec.get("interpolation", "linear" if family == "Real" else "hold")
    if interpolation not in ("linear", "hold"):
        raise ConfigurationError([f"{where}: interpolation {interpolation!r} is not 'linear' or 'hold'"])
    if interpolation == "linear" and family != "Real":
        raise ConfigurationError([f"{where}: it drives {family} inputs, whose values cannot be interpolated; "
                                  "use interpolation = 'hold' (the default for them)"])
    if not path.is_file():
        raise ConfigurationError([f"{where}: CSV file {path} does not exist"])
    rows = _rows(where, path)
    if not rows or "time" not in rows[0] or column not in rows[0]:
        found = ", ".join(rows[0]) if rows else "no rows"
        raise ConfigurationError([f"{where}: {path} needs columns 'time' and {shown(repr(column))}; it has "
                                  f"{shown(found)}"])
    try:
        times = [float(r["time"]) for r in rows]
    except ValueError as error:
        raise ConfigurationError([f"{where}: {path}: {error}"]) from None
    values = []
    for number, row in enumerate(rows, start=2):
        try:
            values.append(_parse(row[column], family))
        except ValueError as error:
            raise ConfigurationError([f"{where}: {path} line {number}, column {column!r}: {error} (it drives "
                                      f"{family} inputs, which take {_EXPECTED[family]})"]) from None
    if any(b <= a for a, b in zip(times, times[1:])) or not all(map(math.isfinite, times)):
        raise ConfigurationError([f"{where}: {path}: the times must be finite and strictly increasing"])

    def value_at(t):
        i = bisect.bisect_right(times, t) - 1
        if i < 0:
            return values[0]
        if i >= len(times) - 1 or interpolation == "hold":
            return values[i]
        w = (t - times[i]) / (times[i + 1] - times[i])
        return values[i] + w * (values[i + 1] - values[i])
    return value_at


def register(function, name=None):
    """Let files call ``function`` as a signal: under ``name`` ("module:name", default the
    function's own). For code that builds systems in Python; an installed package registers
    its functions in the entry-point group ENTRY_POINTS instead."""
    _REGISTERED[name or f"{function.__module__}:{function.__qualname__}"] = function
    return function


@functools.lru_cache(maxsize=None)
def _installed():
    """{"module:name": entry point} of the functions installed packages register."""
    return {entry.value.replace(" ", ""): entry for entry in metadata.entry_points(group=ENTRY_POINTS)}


def function(name, where):
    """The signal function ``name`` ("module:name") names, when it is one a file may call:
    registered in this process or by an installed package (this project's own among them). A
    file names code, it never chooses what to import: anything else is refused."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name in _installed():
        try:
            return _installed()[name].load()
        except Exception as error:  # an installed package's import: report whatever it raises
            raise ConfigurationError([f"{where}: {name!r}, registered in {ENTRY_POINTS}, cannot be loaded: "
                                      f"{shown(error)}"]) from None
    known = sorted({*_REGISTERED, *_installed()})
    raise ConfigurationError([f"{where}: function {shown(repr(name))} is not a signal function a file may call: "
                              f"those are the ones installed packages register in the entry-point group "
                              f"{ENTRY_POINTS} ({', '.join(known) or 'none'}) (docs/security.md, \"Signal functions\")"])


def _function_signal(where, spec, family):
    name = spec.get("function", "")
    call = function(name, where)
    arguments = spec.get("arguments", {})
    if not isinstance(arguments, dict) or not all(isinstance(key, str) for key in arguments):
        raise ConfigurationError([f"{where}: arguments = {shown(repr(arguments))[:200]}: expected a table of "
                                  "the function's keyword arguments"])
    arguments = dict(arguments)
    try:
        first = call(0.0, **arguments)
    except Exception as error:  # a registered function: report whatever it raises
        raise ConfigurationError([f"{where}: {name}(0, **{shown(arguments)}) failed: {shown(error)}"]) from None
    if typed(first, family) is None:
        raise ConfigurationError([f"{where}: {name}(0) = {shown(repr(first))}, but it drives {family} inputs, which "
                                  f"take {_EXPECTED[family]}"])
    if family == "Real":
        return lambda t: float(call(t, **arguments))
    return lambda t: call(t, **arguments)
