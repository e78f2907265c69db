"""build_fmus.py --cross-check: the FMI cross-check files, checked against independent solutions
and replayed with fmpy."""
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.util import read_csv

import build_fmus
from crane import parameters
from crane.laws import actuator_force, energy_force, proposed_force
from references import plant_reference

P = parameters.TESTBED


@pytest.fixture(scope="module")
def tree(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("cross-check")
    build_fmus.write_cross_check(out, fmus, log=lambda line: None)
    return {folder.name: folder for folder in out.glob("fmus/2.0/cs/linux64/gantry-crane-fmus/*/*")}


def test_the_files_the_rules_name(tree):
    assert set(tree) == {"CranePlant", "CraneController", "EnergyController"}
    for model, folder in tree.items():
        for name in (f"{model}.fmu", f"{model}_in.csv", f"{model}_ref.csv", f"{model}_ref.opt", "ReadMe.txt"):
            assert (folder / name).is_file(), name
        options = dict(line.split(", ") for line in (folder / f"{model}_ref.opt").read_text().splitlines())
        assert options == {"StartTime": "0.0", "StopTime": "10.0", "StepSize": "0.005", "RelTol": "1e-06"}
        assert (folder / f"{model}_ref.csv").read_text().startswith('"time",')


@pytest.mark.parametrize("model", ["CranePlant", "CraneController", "EnergyController"])
def test_replayed_with_fmpy(tree, model):
    folder = tree[model]
    reference = read_csv(folder / f"{model}_ref.csv")
    replay = simulate_fmu(folder / f"{model}.fmu", stop_time=10.0, step_size=0.005, output_interval=0.005,
                          input=read_csv(folder / f"{model}_in.csv"))
    assert len(replay) == len(reference) == 2001
    for name in reference.dtype.names:
        assert np.allclose(replay[name], reference[name], rtol=1e-6, atol=1e-9), name


def test_plant_reference_agrees_with_dop853(tree):
    folder = tree["CranePlant"]
    reference = read_csv(folder / "CranePlant_ref.csv")
    forces = read_csv(folder / "CranePlant_in.csv")["F_a"]
    states = plant_reference(P, forces[:-1])
    simulated = np.column_stack([reference[n] for n in ("x", "x_dot", "theta", "theta_dot")])
    assert np.max(np.abs(simulated - states)) < 1e-6


def test_controller_references_are_the_laws(tree):
    for model in ("CraneController", "EnergyController"):
        inputs = read_csv(tree[model] / f"{model}_in.csv")
        reference = read_csv(tree[model] / f"{model}_ref.csv")
        for row in (50, 1050, 1950):  # the middle of a constant segment
            x, x_dot, theta, theta_dot, x_d = (inputs[n][row] for n in ("x", "x_dot", "theta", "theta_dot", "x_d"))
            if model == "CraneController":
                F = proposed_force(x - x_d, theta, x_dot, theta_dot, 2.8, 1.0, 44.0, P["M"], P["m"], P["l"], P["g"])
            else:
                F = energy_force(x - x_d, theta, x_dot, theta_dot, 60.0, 7.5, 1.2, 1.8, P["m"], P["l"], P["g"])
            expected = actuator_force(F, x_dot, True, P["F_r0"], P["epsilon"], P["k_r"])
            assert reference["F_a"][row] == pytest.approx(expected, rel=1e-12)
