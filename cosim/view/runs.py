"""A run folder as the views need it: the cart position, swing angle, force and target over time,
which columns they are (the run's metric roles), the rope length and a label.

A run folder is what ``crane-cosim run`` writes: ``run.json`` (how the run is made, written
before its first row), ``results.csv`` (a row per recorded point, growing while it runs) and, at
its end, ``metrics.json``.
"""
import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..engine.loading import read_description
from ..paper.metrics import ROLES
from ..system import ConfigurationError

#: what each role is, for messages
MEANING = {"position": "the cart position", "target": "the target x_d", "angle": "the swing angle",
           "force": "the actuator force"}


@dataclass
class Run:
    """One run's rows for the views; arrays [s], [m], [rad], [N], [m]."""

    label: str
    folder: Path
    length: float   # the rope length l [m]
    columns: dict   # role -> column name
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    position: np.ndarray = field(default_factory=lambda: np.zeros(0))
    angle: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    target: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def append(self, rows):
        """Add rows, each {column: value}."""
        if rows:
            self.time = np.concatenate([self.time, [row["time"] for row in rows]])
            for role in ROLES:
                setattr(self, role, np.concatenate([getattr(self, role), [row[self.columns[role]] for row in rows]]))


def settings(folder):
    """How the run in ``folder`` was made: metrics.json's settings, or run.json while it runs."""
    folder = Path(folder)
    for name, key in (("metrics.json", "settings"), ("run.json", None)):
        path = folder / name
        if path.is_file():
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except ValueError as error:
                raise ConfigurationError([f"{path}: not readable JSON ({error})"]) from None
            found = data.get(key) if key else data
            if isinstance(found, dict):
                return found
            raise ConfigurationError([f"{path}: it holds no settings of a run"])
    raise ConfigurationError([f"{folder}: neither metrics.json nor run.json, so which columns are the cart, the "
                              "angle and the force is unknown (expected a folder that crane-cosim run wrote)"])


def prepare(folder, length=None):
    """An empty ``Run`` for the run in ``folder``: its roles, rope length and label checked."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigurationError([f"{folder}: no such run folder"])
    made = settings(folder)
    roles = made.get("metrics") or {}
    missing = [role for role in ROLES if not isinstance(roles.get(role), str)]
    if missing:
        raise ConfigurationError([f"{folder}: the run names no metric role {role!r} ({MEANING[role]}; its "
                                  "scenario's [metrics] table), so it cannot be drawn" for role in missing])
    return Run(made.get("system") or folder.name, folder, _length(folder, made, roles, length), dict(roles))


def _length(folder, made, roles, length):
    """The rope length [m]: ``length``, the plant's parameter ``l`` in the run's settings, the
    start value of ``l`` in its FMU, or else the one ``l`` the other components give (the
    controller's model of a testbed)."""
    if length is not None:
        if not (math.isfinite(length) and length > 0):
            raise ConfigurationError([f"--length {length!r}: expected a rope length > 0 m"])
        return float(length)
    component = roles["position"].partition(".")[0]
    spec = made.get("components", {}).get(component, {})
    value = spec.get("parameters", {}).get("l")
    if value is None and spec.get("fmu"):
        try:
            variables = {v.name: v for v in read_description(spec["fmu"], validate=False).modelVariables}
            value = float(variables["l"].start) if "l" in variables and variables["l"].start is not None else None
        except Exception:  # the FMU is gone or unreadable: say what to give instead
            value = None
    if value is None:
        # a testbed bridge knows no rope length: the one model of it in the run, a controller's
        others = {c.get("parameters", {}).get("l") for name, c in made.get("components", {}).items() if name != component}
        others.discard(None)
        value = others.pop() if len(others) == 1 else None
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise ConfigurationError([f"{folder}: the run gives no rope length l for {component!r} (no parameter, no "
                                  "start value in its FMU, no one model of it in another component); give it with "
                                  "--length L"])
    return float(value)


def parse_rows(header, lines, where, first_line):
    """[{column: float}] of complete CSV lines; a line of the wrong width or with a non-number in
    a needed column is refused, naming its line number."""
    rows = []
    for number, values in enumerate(csv.reader(lines), start=first_line):
        if len(values) != len(header):
            raise ConfigurationError([f"{where}: line {number} has {len(values)} of {len(header)} fields (a "
                                      "truncated or damaged file)"])
        row = {}
        for name, text in zip(header, values):
            try:
                row[name] = float(text)
            except ValueError:
                row[name] = text  # a String column: not drawn
        rows.append(row)
    return rows


def check_columns(run, header, where):
    absent = [f"{run.columns[role]!r} ({MEANING[role]})" for role in ROLES if run.columns[role] not in header]
    if "time" not in header:
        absent.insert(0, "'time'")
    if absent:
        raise ConfigurationError([f"{where}: no column {', '.join(absent)}; its columns are {', '.join(header)}"])


def load(folder, length=None):
    """The whole ``Run`` of a finished (or stopped) run folder."""
    run = prepare(folder, length)
    path = run.folder / "results.csv"
    if not path.is_file():
        raise ConfigurationError([f"{run.folder}: no results.csv (expected a folder that crane-cosim run wrote)"])
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    if not lines:
        raise ConfigurationError([f"{path}: empty (not even a header)"])
    if not text.endswith("\n"):
        raise ConfigurationError([f"{path}: its last line {len(lines)} is cut off (a truncated file)"])
    header = next(csv.reader([lines[0]]))
    check_columns(run, header, path)
    rows = parse_rows(header, lines[1:], path, 2)
    if not rows:
        raise ConfigurationError([f"{path}: a header and no rows"])
    needed = ["time", *(run.columns[role] for role in ROLES)]
    for number, row in enumerate(rows, start=2):
        bad = [name for name in needed if not isinstance(row[name], float) or not math.isfinite(row[name])]
        if bad:
            raise ConfigurationError([f"{path}: line {number}: {', '.join(bad)} is not a finite number"])
    run.append(rows)
    return run
