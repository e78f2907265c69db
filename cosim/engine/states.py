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
from ..text import shown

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


#: the JSON type names of a state file's values, for its messages
_KINDS = {dict: "an object", list: "a list", str: "a text", bool: "true or false", int: "a number",
          float: "a number", type(None): "null"}


def _shape_problems(document, where):
    """Each key of a state file whose value is not of the shape ``write`` gives it, one line each
    naming the key; an empty list when the file is shaped as a state file."""
    def wrong(key, value, expected):
        return f"{where}: {key} is {_KINDS.get(type(value), 'a value')} ({_excerpt(value)}), expected {expected}"

    problems = []
    saved = document.get("saved from")
    if not isinstance(saved, dict):
        return [wrong('"saved from"', saved, "an object (the system it was saved from)")]
    for key, kind, expected in (("system", str, "a text"), ("components", dict, "an object of components"),
                                ("connections", list, "a list of connections"), ("signals", dict, "an object of signals")):
        if not isinstance(saved.get(key), kind):
            problems.append(wrong(f'"saved from".{key}', saved.get(key), expected))
    for name, component in (saved["components"].items() if isinstance(saved.get("components"), dict) else ()):
        key = f'"saved from".components.{shown(name)}'
        if not isinstance(component, dict):
            problems.append(wrong(key, component, "an object of sha256, fmi, parameters"))
        elif not isinstance(component.get("parameters", {}), dict):
            problems.append(wrong(f"{key}.parameters", component["parameters"], "an object of parameter: value"))
    step, time = document.get("step"), document.get("time")
    if type(step) is not int or step < 0:
        problems.append(wrong("step", step, "a whole number >= 0 (the communication point)"))
    if isinstance(time, bool) or not isinstance(time, (int, float)):
        problems.append(wrong("time", time, "a number [s]"))
    states = document.get("states")
    if not isinstance(states, dict):
        problems.append(wrong("states", states, "an object of component: base64 text"))
        return problems
    for name, text in states.items():
        try:
            if not isinstance(text, str):
                raise ValueError
            base64.b64decode(text, validate=True)
        except ValueError:  # binascii.Error is a ValueError
            problems.append(wrong(f"states.{shown(name)}", text, "base64 text (the serialized FMU state)"))
    return problems


def _excerpt(value, width=80, quoted=True):
    """``value`` of the file as a message quotes it: its repr (a text as it is where not
    ``quoted``), control characters escaped, cut to ``width`` characters."""
    text = shown(repr(value) if quoted or not isinstance(value, str) else value)
    return text if len(text) <= width else text[:width - 3] + "..."


def read(path, master):
    """(step number, {component: bytes}) of a state file for the system of ``master``; every
    difference between the two systems named in one ConfigurationError, and before them every key
    whose value is not of a state file's shape (the file may come from someone else)."""
    where = f"--from-state {path}"
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigurationError([f"{where}: {error.strerror or error}"]) from None
    except UnicodeDecodeError as error:
        raise ConfigurationError([f"{where}: not UTF-8 text ({error.reason} at byte {error.start})"]) from None
    except json.JSONDecodeError as error:
        raise ConfigurationError([f"{where}: not JSON ({error})"]) from None
    except RecursionError:
        raise ConfigurationError([f"{where}: not a state file: its JSON is nested too deep"]) from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ConfigurationError([f"{where}: not a state file of crane-cosim (its format is "
                                  f"{_excerpt(document.get('format') if isinstance(document, dict) else None)}, "
                                  f"expected {FORMAT!r}); it is written by crane-cosim run --save-state"])
    problems = _shape_problems(document, where)
    if problems:
        raise ConfigurationError(problems)
    saved, here = document["saved from"], describe(master)
    differences = []
    for key in ("system", "step", "connections", "signals"):
        if saved.get(key) != here[key]:
            differences.append(f"{where}: the {key} differ: {_excerpt(saved.get(key))} in the file, "
                               f"{here[key]!r} here")
    theirs = saved["components"]
    for name in sorted(set(theirs) | set(here["components"])):
        if name not in here["components"] or name not in theirs:
            differences.append(f"{where}: component {shown(name)} is "
                               f"{'only in the file' if name in theirs else 'not in it'}")
            continue
        for key in ("sha256", "fmi"):
            if theirs[name].get(key) != here["components"][name][key]:
                differences.append(f"{where}: {name}'s FMU differs ({key} {_excerpt(theirs[name].get(key), quoted=False)} "
                                   f"in the file, {here['components'][name][key]} here)")
        ours, recorded = here["components"][name]["parameters"], theirs[name].get("parameters", {})
        for parameter in sorted(set(ours) | set(recorded)):
            if ours.get(parameter) != recorded.get(parameter):
                differences.append(f"{where}: {name}.{shown(parameter)} is {_excerpt(recorded.get(parameter))} "
                                   f"in the file, {ours.get(parameter)!r} here")
    if differences:
        raise ConfigurationError(differences)
    k, steps = document["step"], round(master.system.stop_time / master.system.step)
    if k > steps or abs(document["time"] - k * master.system.step) > 1e-9 * max(1.0, abs(document["time"])):
        raise ConfigurationError([f"{where}: step {k} at time {document['time']!r} s is not a communication point "
                                  f"of this run (step k at k x {master.system.step:g} s, k from 0 to {steps})"])
    if set(document["states"]) != set(master.units):
        raise ConfigurationError([f"{where}: states: the file has states of "
                                  f"{', '.join(map(shown, document['states'])) or 'no component'}, expected one of "
                                  f"every component ({', '.join(master.units)})"])
    return k, {name: base64.b64decode(text, validate=True) for name, text in document["states"].items()}
