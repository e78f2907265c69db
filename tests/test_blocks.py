"""The blocks of the closed-loop FMU on their own in fmpy, against their closed forms:
Trajectory44 is (44), SwingDisturbance the G3 disturbance, LinearTransformation y = factor u + offset."""
import math

import numpy as np
import pytest
from fmpy import simulate_fmu


def test_trajectory_44_is_the_papers_curve(fmus):
    result = simulate_fmu(fmus["Trajectory44"], stop_time=2.0, output_interval=0.005)
    t = result["time"]
    assert len(t) == 401
    assert np.max(np.abs(result["x_d"] - 2.0 * (1.0 - np.exp(-8.33 * t ** 3)))) < 1e-15
    moved = simulate_fmu(fmus["Trajectory44"], stop_time=1.0, start_values={"x_final": -0.5, "rate": 1.0})
    assert moved["x_d"][-1] == pytest.approx(-0.5 * (1.0 - math.exp(-1.0)), rel=1e-15)


def test_swing_disturbance_acts_in_its_interval_only(fmus):
    result = simulate_fmu(fmus["SwingDisturbance"], stop_time=20.0, output_interval=0.005)
    t, theta = result["time"], result["theta_dist"]
    inside = (t >= 16.0) & (t < 18.0)
    assert np.all(theta[~inside] == 0.0)
    expected = math.radians(2.0) * np.sin(2.0 * math.pi * (t[inside] - 16.0) / 0.5)
    assert np.max(np.abs(theta[inside] - expected)) < 1e-15
    assert np.max(theta) == pytest.approx(math.radians(2.0), rel=1e-9)


def test_linear_transformation(fmus):
    result = simulate_fmu(fmus["LinearTransformation"], stop_time=0.02,
                          start_values={"u": 1.5, "factor": 1000.0, "offset": -3.0})
    assert np.all(result["y"] == 1000.0 * 1.5 - 3.0)
