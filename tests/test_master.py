"""The master's closed loop against a plain-Python loop over the same law and dynamics
functions with the same step ordering, for Gauss-Seidel and for Jacobi."""
import numpy as np
import pytest

from cosim.paper import runner
from cosim import scenario
from crane import parameters
from crane.closed_loop import proposed_loop
from cosim_helpers import E1_BODY, results, write_scenario
from fmu_plant.crane_plant import MAX_SUBSTEPS

H = 0.005
STEPS = 4000


def _plain_loop(delay):
    """E1 in plain Python: the force over [t_k, t_k+h] from the state at t_(k - delay)."""
    states, forces = proposed_loop(parameters.TESTBED, parameters.PROPOSED_TESTBED_GAINS, 0.6, STEPS, H,
                                   1e-10, MAX_SUBSTEPS, delay)
    return np.array(states), np.array(forces)


@pytest.mark.parametrize("algorithm, delay", [("gauss-seidel", 0), ("jacobi", 1)])
def test_master_equals_the_plain_loop(fmus, tmp_path, algorithm, delay):
    system = scenario.load(write_scenario(tmp_path / "e1.toml", fmus, E1_BODY))
    runner.run(system, tmp_path / "run", algorithm, plot=False)
    recorded = results(tmp_path / "run" / "results.csv")
    states, forces = _plain_loop(delay)
    simulated = np.column_stack([recorded[f"plant.{n}"] for n in ("x", "x_dot", "theta", "theta_dot")])
    assert len(recorded) == STEPS + 1
    assert np.max(np.abs(simulated - states)) < 1e-9
    assert np.max(np.abs(recorded["controller.F_a"][:-1] - forces)) < 1e-9
    assert recorded["plant.x"][-1] == pytest.approx(0.6, abs=0.01)


def test_time_is_an_integer_step_count(fmus, tmp_path):
    system = scenario.load(write_scenario(tmp_path / "e1.toml", fmus, E1_BODY))
    system.stop_time = 2.0
    runner.run(system, tmp_path / "run", plot=False)
    time = results(tmp_path / "run" / "results.csv")["time"]
    assert list(time) == [k * H for k in range(401)]  # k h exactly, never a running sum


def test_jacobi_lags_gauss_seidel_by_one_step(fmus, tmp_path):
    """The first force differs only where the delay shows: Jacobi's F_a at t_1 is GS's F_a at t_0."""
    system = scenario.load(write_scenario(tmp_path / "e1.toml", fmus, E1_BODY))
    system.stop_time = 0.05
    runner.run(system, tmp_path / "gs", "gauss-seidel", plot=False)
    runner.run(system, tmp_path / "jacobi", "jacobi", plot=False)
    gs, jacobi = results(tmp_path / "gs" / "results.csv"), results(tmp_path / "jacobi" / "results.csv")
    assert jacobi["controller.F_a"][1] == gs["controller.F_a"][0]
    assert jacobi["controller.F_a"][2] != gs["controller.F_a"][2]


def test_an_fmu_written_anew_at_the_same_path_is_read_anew(fmus, tmp_path):
    """A process reads an FMU archive once per version of the file: what another run loads from
    the same path after the file was replaced is the new FMU, and a file that can no longer be
    read is refused again, not served from what was read before."""
    import shutil
    from cosim.engine import loading
    from cosim.system import Component, ConfigurationError
    path = tmp_path / "component.fmu"
    shutil.copyfile(fmus["CranePlant"], path)
    component = Component("c", str(path))
    assert "theta_dist" in loading.load(component).ports
    assert "theta_dist" in loading.load(component).ports  # the same version, read once
    shutil.copyfile(fmus["CraneController"], path)
    ports = loading.load(component).ports
    assert "k_p" in ports and "theta_dist" not in ports
    path.write_bytes(b"not an archive")
    with pytest.raises(ConfigurationError, match="cannot read FMU"):
        loading.load(component)
