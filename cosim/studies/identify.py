"""Fitting a plant's parameters to a recorded run: ``crane-cosim identify``.

The recorded force is replayed into the plant FMU through the master, as a CSV signal held over
each communication step (as the controller held it), and the named parameters are fitted by
least squares (scipy.optimize.least_squares, within the FMU's declared ranges) so that the
simulated cart position and swing angle follow the recorded ones, each scaled by its own spread.
The result, ``identified.json``, is what ``crane-cosim run --set-file`` and ``crane-testbed
--set-file`` take. docs/model.md, section "Identifying the plant", says what it can tell.
"""
import array
import csv
import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import limits
from ..engine.master import Master, StepFailure
from ..paper import plots
from ..system import Component, ConfigurationError, Signal, System, parse_value
from ..text import shown

#: our names of the recording's columns, and the names looked for when --columns does not say
COLUMNS = {"time": ("time", "t"), "F_a": ("controller.F_a", "plant.F_a", "F_a"), "x": ("plant.x", "x"),
           "theta": ("plant.theta", "theta")}
#: the measured signals the fit compares, with their units
MEASURED = (("x", "m"), ("theta", "rad"))
COMPONENT = "plant"
#: z of a two-sided 95 % interval of a normal distribution
Z95 = 1.959963984540054
#: the step of the finite differences of the Jacobian, relative to max(|value|, 1) in SI units: well
#: above the plant's integration tolerance (1e-10), well below the parameters' uncertainty. Not
#: scipy's relative step, which is relative to |value| alone and vanishes for a parameter that
#: starts at 0 (a scenario without friction: F_r0 = 0), whose Jacobian would then be 0.
DIFF_STEP = 1e-6


class _Exhausted(Exception):
    """The fit used up its evaluations (``Problem.limit``)."""


class FitFailed(RuntimeError):
    """least_squares stopped without converging; ``result`` has the last values (identified.json)."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


@dataclass
class Recording:
    """A recorded run: uniform times from 0 [s], the force [N], x [m] and theta [rad]."""

    path: Path
    time: np.ndarray
    F_a: np.ndarray
    measured: dict
    sha256: str
    columns: dict        # our name -> the recording's column
    resampled: float = None  # [s] the step it was resampled to, or None

    @property
    def step(self):
        return float(self.time[1] - self.time[0])


def parse_columns(text):
    """``time=t,F_a=force,x=pos,theta=angle`` -> {our name: column}."""
    columns = {}
    for part in filter(None, (p.strip() for p in (text or "").split(","))):
        ours, sep, theirs = part.partition("=")
        if not sep or ours not in COLUMNS or not theirs:
            raise ConfigurationError([f"--columns {part!r}: expected NAME=COLUMN with NAME one of "
                                      f"{', '.join(COLUMNS)}"])
        columns[ours] = theirs
    return columns


def read_recording(path, columns=None, step=0.005, resample=None):
    """The ``Recording`` in the CSV file ``path``, checked.

    Parameters
    ----------
    columns : dict
        Our name (time, F_a, x, theta) -> the file's column, for those the defaults of
        ``COLUMNS`` do not find. Values in SI units: s, N, m, rad.
    step : float
        The plant's communication step [s]; the recording's time step must be a multiple of it.
    resample : float
        A time step [s] (a multiple of ``step``) to resample the recording to: the positions
        interpolated linearly, the force held at its last recorded value.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigurationError([f"recording {path}: the file does not exist"])
    where = f"recording {path}"
    try:
        with open(path, newline="", encoding="utf-8") as file:
            found, data = _columns(where, file, columns)
    except UnicodeDecodeError as error:
        raise ConfigurationError([f"{where}: not UTF-8 text ({error.reason} at byte {error.start})"]) from None
    except csv.Error as error:  # a NUL byte, a field beyond csv's field size limit
        raise ConfigurationError([f"{where}: not a CSV file the reader takes: {error}"]) from None
    except OSError as error:
        raise ConfigurationError([f"{where}: cannot be read: {error.strerror or error}"]) from None
    time = data["time"]
    if len(time) < 2:
        raise ConfigurationError([f"recording {path}: {len(time)} row(s); a recording needs at least two"])
    steps = np.diff(time)
    if not np.all(steps > 0):
        bad = int(np.argmax(steps <= 0))
        raise ConfigurationError([f"recording {path}: the time does not increase at row {bad + 3} "
                                  f"({time[bad]:.9g} s, then {time[bad + 1]:.9g} s)"])
    time = time - time[0]
    # one evaluation simulates the whole recording: its steps are refused before any array of them
    # (a resampled grid) is made and before the plant runs
    limits.check("evaluation-steps", math.ceil(time[-1] / step - 1e-9),
                 f"{where} ({time[-1]:g} s at the plant's step {step:g} s, --step)")
    if resample is not None:
        _check_multiple(f"--resample {resample:g}", resample, step)
        grid = np.arange(0.0, time[-1] + resample * 1e-9, resample)
        held = np.searchsorted(time, grid + resample * 1e-9, side="right") - 1
        data = {"F_a": data["F_a"][held], **{name: np.interp(grid, time, data[name]) for name, _ in MEASURED}}
        time = grid
    else:
        dt = float(np.median(steps))
        uneven = np.max(np.abs(steps - dt)) > 1e-6 * dt
        if uneven or not _is_multiple(dt, step):
            said = (f"its time steps range from {steps.min():g} s to {steps.max():g} s" if uneven
                    else f"its time step {dt:g} s")
            raise ConfigurationError([f"recording {path}: {said}, but the plant is stepped every {step:g} s: the "
                                      "recorded force must be held over whole steps. Resample it to a multiple "
                                      f"of {step:g} s with --resample DT (e.g. --resample {step:g})"])
        time = np.arange(len(time)) * dt
    with open(path, "rb") as file:
        digest = hashlib.file_digest(file, "sha256").hexdigest()  # in chunks: the file may be large
    return Recording(path, time, data["F_a"], {name: data[name] for name, _ in MEASURED}, digest, found, resample)


def _lines(where, file):
    """The lines of ``file``, each refused beyond 1,000 characters a column of the limit
    csv-columns: a line is parsed whole, so a file of one endless line is refused as it streams."""
    longest = 1000 * limits.value("csv-columns")
    while line := file.readline(longest + 1):
        if len(line) > longest:
            raise ConfigurationError([f"{where}: a line is longer than {longest:,} characters (1,000 a column of the "
                                      f"limit csv-columns = {limits.value('csv-columns'):,}); if you trust the file, "
                                      "raise it: crane-cosim --limit csv-columns=N"])
        yield line


def _columns(where, file, columns):
    """({our name: the file's column}, {our name: array of floats}) of the CSV text ``file``, read
    row by row: the header's columns and the rows counted against the limits csv-columns and
    csv-rows as they come, only the four columns kept."""
    reader = csv.reader(_lines(where, file))
    header = next(reader, None)
    if not header:
        raise ConfigurationError([f"{where}: the file is empty; it needs a header of column names"])
    limits.check("csv-columns", len(header), where)
    found, problems = {}, []
    for ours, candidates in COLUMNS.items():
        wanted = (columns or {}).get(ours)
        names = (wanted,) if wanted else candidates
        match = next((name for name in names if name in header), None)
        if match is None:
            what = f"column {wanted!r} (--columns {ours}={wanted})" if wanted else \
                f"{ours} column ({' or '.join(map(repr, candidates))}; name another with --columns {ours}=COLUMN)"
            listed = shown(", ".join(header))
            problems.append(f"{where}: no {shown(what)}; its columns are "
                            f"{listed if len(listed) <= 200 else listed[:197] + '...'}")
        found[ours] = match
    if problems:
        raise ConfigurationError(problems)
    indices = {ours: header.index(column) for ours, column in found.items()}
    data = {ours: array.array("d") for ours in found}
    most_rows, most_columns = limits.value("csv-rows"), limits.value("csv-columns")  # once, not at every row
    for count, row in enumerate(filter(None, reader), start=1):
        if count > most_rows or len(row) > most_columns:  # refused at the first row beyond, the rest unread
            limits.check("csv-rows", count, where)
            limits.check("csv-columns", len(row), f"{where}, row {count + 1}")
        for ours, index in indices.items():
            try:
                data[ours].append(float(row[index]))
            except (ValueError, IndexError):
                text = shown(repr(row[index]))[:40] if index < len(row) else "missing"
                raise ConfigurationError([f"{where}: column {shown(repr(found[ours]))} ({ours}) has a value that is "
                                          f"not a number: {text} at row {count + 1}"]) from None
            if not math.isfinite(data[ours][-1]):
                raise ConfigurationError([f"{where}: column {shown(repr(found[ours]))} ({ours}) is "
                                          f"{data[ours][-1]} at row {count + 1}; every value must be finite"])
    return found, {ours: np.frombuffer(values, dtype=float) if values else np.zeros(0) for ours, values in data.items()}


def _is_multiple(value, step):
    n = round(value / step)
    return n >= 1 and abs(n * step - value) <= 1e-9 * value


def _check_multiple(what, value, step):
    if not (math.isfinite(value) and _is_multiple(value, step)):
        raise ConfigurationError([f"{what}: the step must be a multiple of the plant's communication step "
                                  f"{step:g} s"])


@dataclass
class Problem:
    """A plant, a recording and the parameters to fit: ``residuals(values)`` replays the recording."""

    recording: Recording
    plant: str                  # the plant FMU's path
    names: list                 # the fitted parameters, "plant.F_r0"
    fixed: dict                 # parameter -> value, "plant.M": 6.5
    mapping: object = None      # a cosim.swap.Mapping for a plant of other names
    step: float = 0.005         # [s]
    work: Path = None           # where the replayed force is written
    start: dict = field(default_factory=dict)
    bounds: tuple = ((), ())
    scale: dict = field(default_factory=dict)
    evaluations: int = 0
    limit: int = 200            # evaluations of the plant at most, the Jacobian's included
    last: dict = None           # the values of the last evaluation
    progress: object = None
    master: Master = None       # the plant with the replayed force (``prepare``)
    given: dict = field(default_factory=dict)  # the plant's parameters of a scenario, NAME: value
    _at: np.ndarray = None      # the parameters of the last residuals, and those residuals
    _residuals: np.ndarray = None

    def _parameters(self, values):
        """The plant component's parameters: a scenario's (``given``), over them the fixed ones and
        ``values`` {"plant.NAME": value}."""
        return {**self.given, **{name.partition(".")[2]: value for name, value in {**self.fixed, **values}.items()}}

    def system(self, values):
        plant = Component(COMPONENT, self.plant, self._parameters(values), self.mapping)
        force = Signal("F_a", "csv", {"file": "force.csv", "column": "F_a", "interpolation": "hold"},
                       [f"{COMPONENT}.F_a"])
        r = self.recording
        return System("identify", {COMPONENT: plant}, signals=[force], stop_time=float(r.time[-1]),
                      step=self.step, output_interval=r.step)

    def prepare(self):
        """Write the force signal, load the plant, check the names against the FMU, and take starts
        and ranges."""
        self.work.mkdir(parents=True, exist_ok=True)
        with open(self.work / "force.csv", "w", newline="") as file:
            writer = csv.writer(file)
            writer.writerow(["time", "F_a"])
            writer.writerows(zip(self.recording.time.tolist(), self.recording.F_a.tolist()))
        # one master for every run of the fit: it applies the component's parameters at each run
        self.master = Master(self.system({}), base_dir=self.work)
        unit = self.master.units[COMPONENT]
        problems = []
        for name in [*self.names, *self.fixed]:
            component, _, variable = name.partition(".")
            port = unit.ports.get(variable) if component == COMPONENT else None
            if component != COMPONENT:
                problems.append(f"{name}: parameters are named {COMPONENT}.NAME")
            elif port is None:
                parameters = sorted(n for n, p in unit.ports.items() if p.variable.causality == "parameter")
                problems.append(f"{name}: the plant has no parameter {variable!r}; its parameters are "
                                f"{', '.join(parameters)}")
            elif port.variable.causality != "parameter":
                causality = port.variable.causality
                problems.append(f"{name}: {'an' if causality[0] in 'aeiou' else 'a'} {causality}, not a parameter; "
                                "only parameters set before initialization (fixed or tunable) are fitted")
            elif port.variable.variability not in ("fixed", "tunable") or port.variable.type not in ("Real", "Float64"):
                problems.append(f"{name}: a {port.variable.variability} {port.variable.type} parameter; only Real "
                                "parameters that can be set before initialization (fixed or tunable) are fitted")
        duplicated = sorted(set(self.names) & set(self.fixed))
        problems += [f"{name}: both fitted (--params) and fixed (--fixed)" for name in duplicated]
        samples = len(self.recording.time) * len(MEASURED)
        if samples <= len(self.names):
            problems.append(f"recording {self.recording.path}: {len(self.recording.time)} rows give {samples} "
                            f"samples, not more than the {len(self.names)} parameters to fit")
        if problems:
            raise ConfigurationError(problems)
        lower, upper = [], []
        for name in self.names:
            port = unit.ports[name.partition(".")[2]]
            # the FMU's range in our terms: a map file's negative factor swaps its ends
            ends = sorted(port.from_fmu(float(bound) if bound is not None else default)
                          for bound, default in ((port.variable.min, -math.inf), (port.variable.max, math.inf)))
            lower.append(ends[0] + 0.0)  # + 0.0: no -0 from a negative factor
            upper.append(ends[1] + 0.0)
            if name not in self.start:
                if port.variable.start is None:
                    raise ConfigurationError([f"{name}: the FMU declares no start value; give one with --start "
                                              f"{name}=VALUE"])
                self.start[name] = port.from_fmu(float(port.variable.start))
            if not lower[-1] <= self.start[name] <= upper[-1]:
                raise ConfigurationError([f"{name}: the start value {self.start[name]:g} is outside the range "
                                          f"[{lower[-1]:g}, {upper[-1]:g}] the FMU declares"])
        self.bounds = (lower, upper)
        for name, _ in MEASURED:
            spread = float(np.std(self.recording.measured[name]))
            if spread == 0.0:
                raise ConfigurationError([f"recording {self.recording.path}: {name} never changes; the fit "
                                          f"scales each position by its spread, and {name} has none"])
            self.scale[name] = spread

    def simulate(self, values):
        """{x, theta: arrays at the recording's times} of the plant with ``values`` {name: value}."""
        rows = []
        self.master.system.components[COMPONENT].parameters = self._parameters(values)
        columns = self.master.columns()
        try:
            self.master.run(recorder=lambda t, row: rows.append(row))
        except StepFailure as failure:
            shown = ", ".join(f"{n} = {v:.6g}" for n, v in values.items())
            raise ConfigurationError([f"the plant failed with {shown}: {failure}"]) from None
        table = np.array(rows, dtype=float)
        return {name: table[:, columns.index(f"{COMPONENT}.{name}")] for name, _ in MEASURED}

    def jacobian(self, vector):
        """d residuals / d parameters at ``vector`` by forward differences (backward at an upper
        bound), of step DIFF_STEP max(|value|, 1); the residuals at ``vector`` are the last ones."""
        vector = np.asarray(vector, dtype=float)
        at = self._residuals if np.array_equal(vector, self._at) else self.residuals(vector)
        columns = []
        for i, value in enumerate(vector):
            h = DIFF_STEP * max(abs(value), 1.0)
            if value + h > self.bounds[1][i]:
                h = -h
            moved = vector.copy()
            moved[i] += h
            columns.append((self.residuals(moved) - at) / h)
        return np.column_stack(columns)

    def residuals(self, vector):
        if self.evaluations >= self.limit:
            raise _Exhausted
        self.last = dict(zip(self.names, map(float, vector)))
        simulated = self.simulate(self.last)
        self.evaluations += 1
        if self.progress is not None:
            self.progress(self.evaluations, vector)
        self._at = np.array(vector, dtype=float)
        self._residuals = np.concatenate([(simulated[name] - self.recording.measured[name]) / self.scale[name]
                                          for name, _ in MEASURED])
        return self._residuals


def rms(problem, simulated):
    """{x, theta: RMS of simulated - recorded} in m and rad."""
    return {name: float(np.sqrt(np.mean((simulated[name] - problem.recording.measured[name]) ** 2)))
            for name, _ in MEASURED}


def fit(problem, max_evaluations=200):
    """Fit ``problem`` with at most ``max_evaluations`` runs of the plant; returns (identified.json's
    dict, the curves before and after). ``FitFailed`` if it does not converge, with the same pair."""
    from scipy.optimize import least_squares

    problem.prepare()
    problem.limit = max_evaluations
    start = [problem.start[name] for name in problem.names]
    before = problem.simulate(dict(problem.start))
    try:
        found = least_squares(problem.residuals, start, jac=problem.jacobian, bounds=problem.bounds, x_scale="jac",
                              xtol=1e-10, ftol=1e-12, gtol=1e-10)
    except _Exhausted:
        values = problem.last
        result = _result(problem, values, before, problem.simulate(values), None, "no more evaluations")
        raise FitFailed(f"the fit did not converge after {problem.evaluations} evaluations of the plant "
                        "(--max-evaluations); the last values: "
                        + ", ".join(f"{n} = {v:.6g}" for n, v in values.items()), result) from None
    values = dict(zip(problem.names, map(float, found.x)))
    result = _result(problem, values, before, problem.simulate(values), found, found.message)
    if not found.status > 0:
        raise FitFailed(f"the fit did not converge after {problem.evaluations} evaluations ({found.message}); "
                        "the last values: " + ", ".join(f"{n} = {v:.6g}" for n, v in values.items()), result)
    return result


def _result(problem, values, before, after, found, message):
    """(identified.json's dict, the curves before and after); ``found`` is least_squares' answer
    (None: the fit stopped before it gave one, no intervals)."""
    if found is None:
        half = [math.inf] * len(values)
    else:
        # the covariance of the linearized problem: s^2 (J^T J)^-1, s^2 the residuals' variance
        degrees = len(found.fun) - len(found.x)
        variance = 2.0 * found.cost / degrees
        jac = np.asarray(found.jac)
        covariance = variance * np.linalg.pinv(jac.T @ jac)
        half = Z95 * np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    result = {
        "parameters": values,
        "intervals": {name: [values[name] - w, values[name] + w] for name, w in zip(problem.names, half)},
        "start": dict(problem.start),
        "fixed": dict(problem.fixed),
        "given": dict(problem.given),
        "ranges": {name: [lo, hi] for name, lo, hi in zip(problem.names, *problem.bounds)},
        "rms": {name: {"before": rms(problem, before)[name], "after": rms(problem, after)[name], "unit": unit}
                for name, unit in MEASURED},
        "scale": problem.scale,
        "plant": str(problem.plant),
        "recording": {"path": str(problem.recording.path), "sha256": problem.recording.sha256,
                      "rows": len(problem.recording.time), "step": problem.recording.step,
                      "columns": problem.recording.columns, "resampled": problem.recording.resampled},
        "converged": found is not None and bool(found.status > 0),
        "evaluations": problem.evaluations,
        "message": message,
        "command": " ".join(["crane-cosim", *sys.argv[1:]]) if sys.argv else "",
    }
    return result, {"before": before, "after": after}


def write(result, curves, problem, out):
    """identified.json and identify.png into ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "identified.json"
    partial = path.with_name(path.name + ".part")
    partial.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    partial.replace(path)
    figure = out / "identify.png"
    plot(problem.recording, curves, result, figure)
    return path, figure


def plot(recording, curves, result, path):
    """Recorded against simulated x and theta, with the start values and the identified ones."""
    figure, axes = plots.subplots(len(MEASURED), 1, figsize=(9, 6), sharex=True)
    shown = {"x": (1.0, "x [m]"), "theta": (180 / math.pi, "theta [deg]")}
    for axis, (name, _) in zip(axes, MEASURED):
        factor, label = shown[name]
        plots.line(axis, recording.time, recording.measured[name] * factor, color="0.2", lw=2.5, alpha=0.35,
                   label="recorded")
        for which, style in (("before", "--"), ("after", "-")):
            error = result["rms"][name][which] * factor
            plots.line(axis, recording.time, curves[which][name] * factor, style, lw=1.2,
                       label=f"{'start values' if which == 'before' else 'identified'} (RMS {error:.3g})")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fitted = ", ".join(f"{n.partition('.')[2]} = {v:.4g}" for n, v in result["parameters"].items())
    axes[0].set_title(f"identified {fitted}", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def summary(result):
    """The printed table: each parameter's start, identified value and interval; the RMS."""
    lines = ["| parameter | start | identified | 95 % interval | declared range |", "|---|---|---|---|---|"]
    for name, value in result["parameters"].items():
        lo, hi = result["intervals"][name]
        low, high = result["ranges"][name]
        lines.append(f"| {name} | {result['start'][name]:.6g} | {value:.6g} | [{lo:.6g}, {hi:.6g}] | "
                     f"[{low:g}, {high:g}] |")
    for name, measured in result["rms"].items():
        lines.append(f"RMS of {name} - recorded: {measured['before']:.3g} {measured['unit']} with the start "
                     f"values, {measured['after']:.3g} {measured['unit']} identified")
    return "\n".join(lines)


def parse_assignment(text, option):
    """``plant.M=6.5`` -> ("plant.M", 6.5)."""
    name, sep, value = text.partition("=")
    parsed = parse_value(value.strip()) if sep else None
    if not sep or "." not in name or not isinstance(parsed, (int, float)) or isinstance(parsed, bool):
        raise ConfigurationError([f"{option} {text!r}: expected plant.PARAMETER=NUMBER"])
    return name.strip(), float(parsed)
