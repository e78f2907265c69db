"""Each FMU on its own in fmpy: the plant's free swing, the controllers' force by hand, and the
plant's 20 s trajectory against DOP853."""
import csv
import math
import subprocess
import sys

import numpy as np
import pytest
from fmpy import simulate_fmu

from crane import parameters
from crane.dynamics import energy
from fmi_instance import Instance
from references import H, force_profile, free_cart_period, maxima_times, plant_reference, small_swing_period

TESTBED = parameters.TESTBED


def test_plant_free_swing_in_fmpy_simulate(fmus, tmp_path):
    """fmpy's command line: released from theta0 = 0.1 with F_a = 0 and friction off."""
    out = tmp_path / "swing.csv"
    subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmus["CranePlant"]), "--output-interval", "0.005",
                    "--start-values", "theta0", "0.1", "F_r0", "0", "k_r", "0", "--output-file", str(out)],
                   check=True, capture_output=True)
    with open(out) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time"]) for r in rows])
    theta_dot = np.array([float(r["theta_dot"]) for r in rows])
    assert t[-1] == pytest.approx(20.0)
    crossings = maxima_times(t, theta_dot)
    period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert period == pytest.approx(free_cart_period(TESTBED, 0.1), rel=1e-5)
    assert period == pytest.approx(small_swing_period(TESTBED), rel=3e-3)
    E = [energy(float(r["x_dot"]), float(r["theta"]), float(r["theta_dot"]), TESTBED["M"], TESTBED["m"],
                TESTBED["l"], TESTBED["g"]) for r in rows]
    assert max(E) - min(E) < 1e-9 * E[0]


def test_proposed_controller_from_rest_gives_remark_2(fmus):
    """From rest, F = alpha k_p M tanh(x_d); with x_dot = 0 the friction feed-forward adds nothing."""
    result = simulate_fmu(fmus["CraneController"], start_values={"x_d": 1.7}, output=["F_a", "F"])
    expected = 1.0 * 2.8 * 6.5 * math.tanh(1.7)
    assert result["F"] == pytest.approx(np.full(len(result), expected), rel=1e-14)
    assert result["F_a"] == pytest.approx(np.full(len(result), expected), rel=1e-14)


def test_proposed_controller_with_constant_inputs_by_hand(fmus):
    inputs = {"x": 0.2, "x_dot": 0.1, "theta": 0.05, "theta_dot": -0.2, "x_d": 0.6}
    result = simulate_fmu(fmus["CraneController"], start_values=inputs, output=["F_a", "F"], stop_time=0.1)
    M, m, l, g = 6.5, 1.0, 0.75, 9.8
    s, c = math.sin(0.05), math.cos(0.05)
    F = (-2.8 * (M + m * s * s) * math.tanh(-0.4 - s / l)
         - 44.0 * m * l / (m * l * l * (M + m * s * s)) * (l * 0.1 - c * -0.2)
         - m * g * s * c - m * l * s * 0.04)
    F_r = 4.4 * math.tanh(0.1 / 0.01) + 0.5 * 0.1 * 0.1
    assert result["F"][-1] == pytest.approx(F, rel=1e-13)
    assert result["F_a"][-1] == pytest.approx(F + F_r, rel=1e-13)


def test_energy_controller_with_constant_inputs_by_hand(fmus):
    inputs = {"x": 0.2, "x_dot": 0.1, "theta": 0.05, "theta_dot": -0.2, "x_d": 0.6, "friction_compensation": False}
    result = simulate_fmu(fmus["EnergyController"], start_values=inputs, output=["F_a"], stop_time=0.1)
    m, l, g = 1.0, 0.75, 9.8
    s, c = math.sin(0.05), math.cos(0.05)
    zeta = -m * s * (l * 0.04 + g * c)
    F = (-60.0 * -0.4 - 7.5 * 0.1 + 1.8 * (zeta - m * s * c * -0.2 * 0.1)) / (1.2 + 1.8)
    assert result["F_a"][-1] == pytest.approx(F, rel=1e-13)


def test_force_limit_and_arctan_option(fmus):
    result = simulate_fmu(fmus["CraneController"], output=["F_a"], stop_time=0.1,
                          start_values={"x_d": 5.0, "use_force_limit": True, "F_a_limit": 10.0})
    assert result["F_a"][-1] == 10.0
    result = simulate_fmu(fmus["CraneController"], output=["F"], stop_time=0.1,
                          start_values={"x_d": 5.0, "saturation": 2})
    assert result["F"][-1] == pytest.approx(2.8 * 6.5 * math.atan(5.0), rel=1e-14)


def test_plant_fmu_20_s_agrees_with_dop853(fmus):
    """The FMU driven step by step with a reversing held force, friction on (testbed set)."""
    forces = force_profile(4000)
    reference = plant_reference(TESTBED, forces)
    plant = Instance(fmus["CranePlant"])
    plant.initialize()
    names = ("x", "x_dot", "theta", "theta_dot")
    states = [plant.get(*names)]
    for k, F_a in enumerate(forces):
        plant.set(F_a=float(F_a))
        plant.slave.doStep(k * H, H)
        states.append(plant.get(*names))
    plant.free()
    assert np.max(np.abs(np.array(states) - reference)) < 1e-6
