"""The FMUs run where only fmpy and what it imports are installed: no pythonfmu, no project packages."""
import json
import os
import subprocess
import venv

import pytest

SCRIPT = r"""
import importlib.util, json, sys
assert importlib.util.find_spec("pythonfmu") is None, "pythonfmu is installed here"
assert importlib.util.find_spec("crane") is None, "the project is importable here"
from fmpy import simulate_fmu
plant, controller, energy = sys.argv[1:4]
swing = simulate_fmu(plant, start_values={"theta0": 0.1}, stop_time=2.0)
force = simulate_fmu(controller, start_values={"x_d": 1.0}, stop_time=0.1)
baseline = simulate_fmu(energy, start_values={"x_d": 1.0}, stop_time=0.1)
print(json.dumps({"theta": float(swing["theta"][-1]), "F": float(force["F"][-1]), "F_a": float(baseline["F_a"][-1])}))
"""


#: what fmpy's simulate_fmu imports, at the versions of the venv the tests run in
PACKAGES = ("fmpy", "numpy", "attrs", "lxml")


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory):
    """A virtual environment with fmpy and what it imports only, installed by this venv's pip
    without fmpy's other dependencies (cmake, jinja2, nbformat ...: 20 s of installing that a
    simulation does not use)."""
    import importlib.metadata
    import sys
    where = tmp_path_factory.mktemp("bare-venv")
    venv.create(where, with_pip=False)
    python = where / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    pins = [f"{name}=={importlib.metadata.version(name)}" for name in PACKAGES]
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--disable-pip-version-check",
                    "--target", site, *pins], check=True)
    return python


def test_fmus_run_without_pythonfmu(fmus, bare_python, tmp_path):
    result = subprocess.run([bare_python, "-c", SCRIPT, str(fmus["CranePlant"]), str(fmus["CraneController"]),
                             str(fmus["EnergyController"])], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    values = json.loads(result.stdout.strip().splitlines()[-1])
    from fmpy import simulate_fmu  # the same runs here, where pythonfmu is installed
    assert values["theta"] == simulate_fmu(fmus["CranePlant"], start_values={"theta0": 0.1}, stop_time=2.0)["theta"][-1]
    assert values["F"] == pytest.approx(2.8 * 6.5 * 0.7615941559557649, rel=1e-12)
    assert values["F_a"] == pytest.approx(60.0 * 1.0 / 3.0, rel=1e-12)
