"""Instances in one process: the three FMUs together in a closed loop, two instances of one FMU
independent of each other, 200 instantiate/free cycles, and no shared module names."""
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import extract

from crane import parameters
from fmi_instance import OK, Instance
from references import H


def _closed_loop(plant, controller, steps, x_d):
    """Sampled-data loop: the controller's force at t_k acts on the plant over [t_k, t_k + h]."""
    plant.initialize(**{k: v for k, v in parameters.SIMULATION.items()})
    controller.initialize(x_d=x_d, friction_compensation=False,
                          **{k: v for k, v in parameters.SIMULATION.items() if k in controller.vr and k not in ("F_r0", "epsilon", "k_r")})
    names = ("x", "x_dot", "theta", "theta_dot")
    rows = []
    for k in range(steps):
        y = plant.get(*names)
        controller.set(**dict(zip(names, y)))
        F_a = controller.get("F_a")
        plant.set(F_a=F_a)
        plant.slave.doStep(k * H, H)
        controller.slave.doStep(k * H, H)
        rows.append((*y, F_a))
    return np.array(rows)


def test_three_fmus_in_one_process(fmus):
    plant = Instance(fmus["CranePlant"], "plant")
    proposed = Instance(fmus["CraneController"], "proposed")
    energy = Instance(fmus["EnergyController"], "energy")
    proposed.set(**parameters.PROPOSED_SIMULATION_GAINS)
    energy.set(**parameters.ENERGY_SIMULATION_GAINS)
    run = _closed_loop(plant, proposed, 4000, 2.0)
    assert run[-1, 0] == pytest.approx(2.0, abs=0.01)
    assert np.degrees(np.max(np.abs(run[:, 2]))) < 5.0  # the paper's G1 claim
    plant.slave.reset()
    plant.log.clear()
    run = _closed_loop(plant, energy, 4000, 2.0)
    assert run[-1, 0] == pytest.approx(2.0, abs=0.01)
    for instance in (plant, proposed, energy):
        instance.free()


def test_two_instances_of_one_fmu_are_independent(fmus):
    unzip_dir = extract(fmus["CranePlant"])
    a = Instance(fmus["CranePlant"], "a", unzip_dir=unzip_dir)
    b = Instance(fmus["CranePlant"], "b", unzip_dir=unzip_dir)
    a.initialize(theta0=0.1, F_r0=0.0, k_r=0.0)
    b.initialize(theta0=-0.05, x0=1.0)
    trace = {"a": [], "b": []}
    for k in range(400):
        a.set(F_a=0.0)
        b.set(F_a=2.0)
        a.slave.doStep(k * H, H)
        b.slave.doStep(k * H, H)
        trace["a"].append(a.get("x", "theta"))
        trace["b"].append(b.get("x", "theta"))
    a.free()
    b.free()
    alone = Instance(fmus["CranePlant"], "alone")
    alone.initialize(theta0=0.1, F_r0=0.0, k_r=0.0)
    for k in range(400):
        alone.slave.doStep(k * H, H)
    assert alone.get("x", "theta") == trace["a"][-1]  # bit for bit, as if alone
    assert trace["b"][-1][0] > 1.0
    alone.free()


def test_200_instantiate_free_cycles(fmus):
    unzip_dir = extract(fmus["CraneController"])
    for cycle in range(200):
        instance = Instance(fmus["CraneController"], f"cycle{cycle}", unzip_dir=unzip_dir)
        instance.initialize(x_d=1.0)
        assert instance.call("doStep", 0.0, H)[0] == OK
        assert instance.get("F") == pytest.approx(2.8 * 6.5 * np.tanh(1.0))
        instance.free()


def test_no_two_fmus_share_a_module_name(fmus):
    tops = {}
    for model, path in fmus.items():
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            slave_module = archive.read("resources/slavemodule.txt").decode().strip()
        # the importable names on the resources folder's path (its __pycache__ is no module: the
        # entry module's bytecode)
        top = {name.split("/")[1].removesuffix(".py") for name in names
               if name.startswith("resources/") and not (name.count("/") == 1 and name.endswith(".txt"))
               and not name.startswith("resources/__pycache__/")}
        assert slave_module in top
        assert all(t.startswith(model.lower() + "_") for t in top), top
        tops[model] = top
    models = list(tops)
    for i, first in enumerate(models):
        for second in models[i + 1:]:
            assert not tops[first] & tops[second]


def test_fmus_instantiated_again_and_again_in_one_process(fmus):
    """pythonfmu issue 228: a pythonfmu FMU loaded again in the same process fails in findClass,
    or the process crashes later. In a subprocess, so that a crash at exit is seen too."""
    script = ("import sys\nfrom fmpy import simulate_fmu\n"
              "for i in range(60):\n"
              "    for path in sys.argv[1:]:\n"
              "        simulate_fmu(path, stop_time=0.01)\n"
              "print('done')\n")
    simulated = [fmus[name] for name in ("CranePlant", "CraneController", "EnergyController")]
    result = subprocess.run([sys.executable, "-c", script, *map(str, simulated)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "done"


def test_an_importer_that_extracts_every_run_loads_pythonfmu_once(fmus):
    """fmpy's simulate_fmu extracts the FMU afresh each time; hundreds of copies of pythonfmu's
    library in one process ended now and then in a heap corruption at exit (a core dump showed
    it in the exit handlers). The status layer shares the first copy (same bytes only)."""
    script = ("import sys\nfrom fmpy import simulate_fmu\n"
              "for i in range(10):\n"
              "    for path in sys.argv[1:]:\n"
              "        simulate_fmu(path, stop_time=0.01)\n"
              "maps = open('/proc/self/maps').read().splitlines()\n"
              "print(len({line.split(None, 5)[5] for line in maps if 'pythonfmu-export.so' in line}))\n")
    simulated = [fmus[name] for name in ("CranePlant", "CraneController")]
    result = subprocess.run([sys.executable, "-c", script, *map(str, simulated)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "1"
