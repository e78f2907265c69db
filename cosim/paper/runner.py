"""One run of a system into an output folder: run.json (how it is made, written first), results.csv,
metrics.json and a plot."""
import hashlib
import importlib.metadata
import json
import platform
import sys
from pathlib import Path

from ..engine import recording, states
from ..engine.master import Master, StepFailure
from ..engine.recording import CsvRecorder
from ..system import ConfigurationError
from . import drawing, metrics, plots


class RunFailed(RuntimeError):
    """The run stopped; the message says where, and results.csv holds every row before it."""


def sha256(path):
    """The hex SHA-256 of a file: which FMU a result was made with."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def versions():
    """Python's and the packages' versions, for the provenance of results."""
    found = {"python": platform.python_version()}
    for package in ("gantry-crane-fmus", "fmpy", "numpy", "pythonfmu"):
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    return found


def _settings(system, master, algorithm, command):
    """How a run is made: the system, the algorithm, the FMUs (with their hashes) and their
    parameters, the signals, the metric roles, the versions and the command."""
    return {
        "system": system.name,
        "description": system.description,
        "algorithm": algorithm,
        "real_time": master.real_time and {key: value for key, value in vars(master.pacing).items()
                                           if key not in ("clock", "sleep")},
        "step": system.step,
        "output_interval": system.step * master.output_every,
        "stop_time": system.stop_time,
        "components": {name: {"fmu": c.source, "sha256": sha256(c.source), "parameters": c.parameters}
                       for name, c in system.components.items()},
        "signals": {s.name: {"kind": s.kind, **s.spec, "targets": s.targets} for s in system.signals},
        "metrics": system.annotations.get("metrics"),
        "versions": versions(),
        "command": command or sys.argv,
    }


def _state_options(master, save_state, from_state):
    """The master's ``save_state`` and ``from_state`` of the options, every problem refused first."""
    saving = starting = None
    if from_state is not None:
        states.check_capable(master, "--from-state")
        starting = states.read(from_state, master)
    if save_state is not None:
        states.check_capable(master, "--save-state")
        k, path = states.save_point(save_state, master.system.step, master.system.stop_time)
        if starting is not None and k < starting[0]:
            raise ConfigurationError([f"--save-state {save_state}: the run starts later, at t = "
                                      f"{starting[0] * master.system.step:g} s (--from-state)"])
        saving = (k, lambda found: states.write(path, master, k, k * master.system.step, found))
    return saving, starting


def run(system, out_dir, algorithm="gauss-seidel", base_dir=".", progress=None, command=None, real_time=False,
        lenient=False, warn=None, save_state=None, from_state=None, plot=True):
    """Run ``system`` and write its results into ``out_dir``; returns the metrics (or None when the
    system declares no metric roles). ``plot``: draw plot.png too (matplotlib: about 1 s of CPU,
    more than a 20 s crane run itself, the first time in a process), or a ``drawing.Drawer`` to
    draw it in its process, which imported matplotlib while this one ran.

    ``save_state`` ("T=FILE") writes every component's FMU state at time T [s] into FILE;
    ``from_state`` (a FILE so written, for the same system) starts the run there, and the rows and
    metrics are those from that time on (cosim.engine.states).

    ``lenient`` loads FMUs whose model description fmpy's validation rejects; ``warn(text)``
    receives what the system's file and --lenient accepted with a remark, before the run.

    ``real_time`` is False, True (default pacing) or a ``cosim.engine.realtime.RealTime``. Every check
    happens before the folder is touched, so a system that cannot run leaves nothing behind.
    Raises ``system.ConfigurationError`` for a system that cannot run and ``RunFailed`` when an
    FMU fails during the run (results.csv is then kept).
    """
    master = Master(system, algorithm, base_dir, real_time, lenient)
    for text in master.warnings if warn else ():
        warn(text)
    roles = system.annotations.get("metrics")
    problems = metrics.check_roles(roles, master.column_types()) if roles is not None else []
    if problems:
        raise ConfigurationError([f"{system.name}: {problem}" for problem in problems])
    saving, starting = _state_options(master, save_state, from_state)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("metrics.json", "plot.png"):
        (out_dir / stale).unlink(missing_ok=True)
    settings = _settings(system, master, algorithm, command)
    # how the run is made, before its first row: a watcher (crane-cosim watch) reads it
    (out_dir / "run.json").write_text(json.dumps(settings, indent=2) + "\n")
    results_path = out_dir / "results.csv"
    with CsvRecorder(results_path, master.columns()) as recorder:
        try:
            master.run(recorder, progress=progress, save_state=saving, from_state=starting)
            recorder.flush()  # the last rows: a disk that fills up now is the run's failure too
        except StepFailure as failure:
            raise RunFailed(f"{system.name}: the run stopped at step {failure.step} (t = {failure.time:.6g} s): "
                            f"{failure}\nthe {recorder.written()} rows before it are in {results_path}") from None
        except KeyboardInterrupt:
            raise RunFailed(f"{system.name}: interrupted; the {recorder.written()} rows before it are in {results_path}") from None
        except OSError as error:  # e.g. the disk filled up while results.csv grew
            raise RunFailed(f"{system.name}: the run stopped: {error}\nthe {recorder.written()} rows before it are in "
                            f"{results_path}") from None
    results = recorder.table() or recording.read(results_path)
    # with a coarser output the metrics are those of the recorded rows (F_a held over each interval)
    summary = metrics.from_results(results, roles, system.step * master.output_every) if roles else None
    if master.real_time:
        summary = {**(summary or {}), "real_time": master.overruns()}
    if master.ended:
        # an FMU ended the simulation (fmi2Terminated): a normal end, at its time
        summary = {**(summary or {}), "ended": {"component": master.ended[0], "time": master.ended[1]}}
    (out_dir / "metrics.json").write_text(json.dumps({**(summary or {}), "settings": settings}, indent=2) + "\n")
    if plot:
        draw = plot.draw if isinstance(plot, drawing.Drawer) else plots.run_plot
        draw(results, roles, system.name, system.description, out_dir / "plot.png", master.column_types())
    return summary
