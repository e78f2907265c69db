"""Input signals that no FMU produces, built from their declaration in a system.

Each is a function of time [s] returning a float, evaluated by the master at every
communication point.
"""
import bisect
import csv
import importlib
import math
from pathlib import Path

from .system import ConfigurationError

KINDS = ("constant", "csv", "function")


def build(signal, base_dir=Path(".")):
    """A callable f(t) for a ``system.Signal``; raises ConfigurationError naming the signal."""
    where = f"signal {signal.name!r}"
    spec = signal.spec
    if signal.kind == "constant":
        if not isinstance(spec.get("value"), (int, float)) or isinstance(spec.get("value"), bool):
            raise ConfigurationError([f"{where}: a constant needs a numeric 'value', got {spec.get('value')!r}"])
        value = float(spec["value"])
        return lambda t: value
    if signal.kind == "csv":
        return _csv_signal(where, spec, base_dir)
    if signal.kind == "function":
        return _function_signal(where, spec)
    raise ConfigurationError([f"{where}: kind {signal.kind!r} is not one of {', '.join(KINDS)}"])


def _csv_signal(where, spec, base_dir):
    path = Path(base_dir) / spec.get("file", "")
    column = spec.get("column")
    interpolation = spec.get("interpolation", "linear")
    if interpolation not in ("linear", "hold"):
        raise ConfigurationError([f"{where}: interpolation {interpolation!r} is not 'linear' or 'hold'"])
    if not path.is_file():
        raise ConfigurationError([f"{where}: CSV file {path} does not exist"])
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "time" not in rows[0] or column not in rows[0]:
        found = ", ".join(rows[0]) if rows else "no rows"
        raise ConfigurationError([f"{where}: {path} needs columns 'time' and {column!r}; it has {found}"])
    try:
        times = [float(r["time"]) for r in rows]
        values = [float(r[column]) for r in rows]
    except ValueError as error:
        raise ConfigurationError([f"{where}: {path}: {error}"]) from None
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


def _function_signal(where, spec):
    name = spec.get("function", "")
    module_name, _, attribute = name.partition(":")
    try:
        function = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError, ValueError):
        raise ConfigurationError([f"{where}: cannot import function {name!r} (expected 'module:name')"]) from None
    arguments = dict(spec.get("arguments", {}))
    try:
        float(function(0.0, **arguments))
    except Exception as error:  # a user's function: report whatever it raises
        raise ConfigurationError([f"{where}: {name}(0, **{arguments}) failed: {error}"]) from None
    return lambda t: function(t, **arguments)
