"""The SSP that export-ssp writes runs in fmpy's SSP runner (fmpy.ssp.simulation.simulate_ssp), a
third-party master, to the trajectories of our Jacobi: E1 (x_d a parameter binding) and G2 (the
trajectory (44) an FMU connected in the SSD).

fmpy 0.3's runner reads SSP 1.0 with FMI 1.0 and 2.0 FMUs. It is Jacobi, with three ways of its
own that the comparison follows (docs/ssp.md):
- it applies none of the SSD's parameter bindings, only the parameter set it is given, so the
  test gives it the SSD's bindings as fmpy itself reads them;
- every connector starts at 0 before the first step, and each step sets every input connector:
  its first step takes all inputs at 0;
- a row holds the time a step starts at and the values it ends with.
In G2 every input is 0 at t = 0 anyway (x_d(0) = 0, the crane at rest): its rows are ours one
step later. In E1 the drive force is not: the plant's first step takes F_a = 0, the crane at rest
stays exactly at rest (the static friction (4) holds it), and from then on it runs our Jacobi one
step late: its rows are ours at the same index.
"""
import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import ParameterSet, read_ssd

from cosim_helpers import cosim, results

COLUMNS = ("plant.x", "plant.x_dot", "plant.theta", "plant.theta_dot", "controller.F_a")


def bindings(archive):
    """The SSD's parameter bindings as the parameter set simulate_ssp applies (names from the top)."""
    every = ParameterSet(version="1.0", name="bindings")
    every.parameters = []
    for component in read_ssd(str(archive)).system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for parameter in values.parameters:
                    parameter.name = f"{component.name}.{parameter.name}"
                    every.parameters.append(parameter)
    return every


@pytest.mark.parametrize("name, late", [("e1-proposed", 0), ("g2-proposed", 1)])
def test_fmpys_ssp_runner_runs_the_export_like_our_jacobi(tmp_path, name, late):
    archive = tmp_path / f"{name}.ssp"
    assert cosim("export-ssp", name, archive).returncode == 0
    assert cosim("run", "--no-plot", name, "--algorithm", "jacobi", "--out", tmp_path / "ours").returncode == 0
    ours = results(tmp_path / "ours" / "results.csv")
    theirs = simulate_ssp(str(archive), stop_time=20.0, step_size=0.005, parameter_set=bindings(archive))
    assert len(theirs) == 4000
    for column in COLUMNS:
        difference = theirs[column] - ours[column][late:late + len(theirs)]
        assert np.max(np.abs(difference)) < 1e-12, column
    assert theirs["plant.x"][-1] == pytest.approx(ours["x_d"][-1], abs=2e-3)  # it reached x_d: the target came through
