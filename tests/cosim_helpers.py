"""Helpers for the cosim tests: scenario files written next to the built FMUs."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np


def write_scenario(path, fmus, body):
    """A scenario file whose components refer to the freshly built FMUs by absolute path."""
    text = body.replace("PLANT_FMU", str(fmus["CranePlant"])).replace("CONTROLLER_FMU", str(fmus["CraneController"]))
    path.write_text(text, encoding="utf-8")
    return path


def cosim(*args, cwd=None, env=None):
    """Run crane-cosim in a subprocess (``env``: variables added to this process's); returns the
    CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})})


def signal_package(folder, functions, importable=()):
    """The environment of a command in which an installed package registers ``functions``
    ("module:name") as signal functions, as a user's package does in its pyproject.toml
    ([project.entry-points."gantry_crane_fmus.signals"]): its dist-info in ``folder``, which goes
    on PYTHONPATH with the folders ``importable`` (where the modules are)."""
    from cosim.engine.signals import ENTRY_POINTS
    info = Path(folder) / "test_signals-1.0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: test-signals\nVersion: 1.0\n")
    entries = "".join(f"{value.replace(':', '_')} = {value}\n" for value in functions)
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINTS}]\n{entries}")
    return {"PYTHONPATH": os.pathsep.join(map(str, (folder, *importable)))}


def results(path):
    return np.genfromtxt(path, delimiter=",", names=True, deletechars="")


E1_BODY = '''
description = "E1 with the built FMUs"
stop_time = 20.0
step = 0.005
[components.plant]
fmu = "PLANT_FMU"
[components.controller]
fmu = "CONTROLLER_FMU"
[signals.x_d]
kind = "constant"
value = 0.6
targets = ["controller.x_d"]
[metrics]
position = "plant.x"
target = "x_d"
angle = "plant.theta"
force = "controller.F_a"
'''
