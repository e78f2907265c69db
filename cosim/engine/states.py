"""The FMU states of a whole system at one communication point, in a file: ``crane-cosim run
--save-state T=FILE`` writes them, ``--from-state FILE`` starts a run from them.

The file is JSON: the format, the system it was saved from (each component's FMU by its SHA-256,
FMI version and parameters, the connections, the signals, the step), the communication point
(step number and time) and each component's serialized FMU state (base64, the FMU's own format:
docs/importing.md, "FMU state"). A run from it must be of the same system: every difference is
named before anything runs.
"""
import base64
import hashlib
import json
from pathlib import Path

from ..system import ConfigurationError

FORMAT = "crane-cosim system state 1"


def _sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def describe(master):
    """What a state file must agree with: the system of ``master`` as plain data."""
    system = master.system
    return {
        "system": system.name,
        "step": system.step,
        "components": {name: {"sha256": _sha256(unit.path), "fmi": unit.description.fmiVersion,
                              "parameters": system.components[name].parameters}
                       for name, unit in master.units.items()},
        "connections": sorted(f"{c.start_component}.{c.start_variable} -> {c.end_component}.{c.end_variable}"
                              for c in master.connections),
        "signals": {s.name: {"kind": s.kind, **s.spec, "targets": list(s.targets)} for s in system.signals},
    }


def check_capable(master, option):
    """Refuse a system with a component that cannot save its state, before anything runs."""
    unable = [f"{option}: {name} ({unit.path}) declares canGetAndSetFMUstate=\"false\" or "
              "canSerializeFMUstate=\"false\"; its state cannot be saved or restored"
              for name, unit in master.units.items()
              if not (unit.description.coSimulation.canGetAndSetFMUstate
                      and unit.description.coSimulation.canSerializeFMUstate)]
    if unable:
        raise ConfigurationError(unable)


def save_point(text, step, stop_time):
    """(step number, path) of a ``--save-state T=FILE`` option's text."""
    time, sep, path = text.partition("=")
    try:
        t = float(time)
    except ValueError:
        t = None
    if not sep or not path or t is None:
        raise ConfigurationError([f"--save-state {text!r}: expected T=FILE, the time [s] and the file"])
    k = round(t / step)
    if not (0 <= t <= stop_time) or abs(k * step - t) > 1e-9 * max(1.0, abs(t)):
        raise ConfigurationError([f"--save-state {text}: T = {t:g} s is not a communication point of this run "
                                  f"(a multiple of the step {step:g} s from 0 to the stop time {stop_time:g} s)"])
    folder = Path(path).resolve().parent
    if not folder.is_dir():
        raise ConfigurationError([f"--save-state {text}: the folder {folder} does not exist"])
    return k, Path(path)


def write(path, master, k, time, states):
    """Write the serialized ``states`` ({component: bytes}) at step ``k``, time [s], into ``path``."""
    document = {"format": FORMAT, "saved from": describe(master), "step": k, "time": time,
                "states": {name: base64.b64encode(data).decode() for name, data in states.items()}}
    partial = Path(path).with_name(Path(path).name + ".part")
    partial.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    partial.replace(path)  # never a half-written state under the final name


def read(path, master):
    """(step number, {component: bytes}) of a state file for the system of ``master``; every
    difference between the two systems named in one ConfigurationError."""
    where = f"--from-state {path}"
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigurationError([f"{where}: {error.strerror or error}"]) from None
    except json.JSONDecodeError as error:
        raise ConfigurationError([f"{where}: not JSON ({error})"]) from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ConfigurationError([f"{where}: not a state file of crane-cosim (its format is "
                                  f"{document.get('format') if isinstance(document, dict) else None!r}, "
                                  f"expected {FORMAT!r}); it is written by crane-cosim run --save-state"])
    saved, here = document.get("saved from", {}), describe(master)
    differences = []
    for key in ("system", "step", "connections", "signals"):
        if saved.get(key) != here[key]:
            differences.append(f"{where}: the {key} differ: {saved.get(key)!r} in the file, {here[key]!r} here")
    theirs = saved.get("components", {})
    for name in sorted(set(theirs) | set(here["components"])):
        if name not in here["components"] or name not in theirs:
            differences.append(f"{where}: component {name} is {'only in the file' if name in theirs else 'not in it'}")
            continue
        for key in ("sha256", "fmi"):
            if theirs[name].get(key) != here["components"][name][key]:
                differences.append(f"{where}: {name}'s FMU differs ({key} {theirs[name].get(key)} in the file, "
                                   f"{here['components'][name][key]} here)")
        ours, recorded = here["components"][name]["parameters"], theirs[name].get("parameters", {})
        for parameter in sorted(set(ours) | set(recorded)):
            if ours.get(parameter) != recorded.get(parameter):
                differences.append(f"{where}: {name}.{parameter} is {recorded.get(parameter)!r} in the file, "
                                   f"{ours.get(parameter)!r} here")
    if differences:
        raise ConfigurationError(differences)
    k = document.get("step")
    if not isinstance(k, int) or k < 0 or set(document.get("states", {})) != set(master.units):
        raise ConfigurationError([f"{where}: the file has no step or not a state for every component"])
    return k, {name: base64.b64decode(text) for name, text in document["states"].items()}
