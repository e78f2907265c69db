"""The plant's integrator against closed forms and against scipy's DOP853 at rtol 1e-10."""
import math

import numpy as np
import pytest

from crane import parameters
from crane.integrate import IntegrationFailure, advance
from crane.plant import state_derivative
from references import H, force_profile, plant_reference


def test_harmonic_oscillator_to_the_closed_form():
    omega = 7.0
    y = (1.0, 0.0)
    for _ in range(400):
        y, _ = advance(lambda z: (z[1], -omega * omega * z[0]), y, H, 1e-10, 1e-10, 1000)
    t = 400 * H
    assert y[0] == pytest.approx(math.cos(omega * t), abs=1e-8)
    assert y[1] == pytest.approx(-omega * math.sin(omega * t), abs=1e-7)


@pytest.mark.parametrize("set_name", ["TESTBED", "SIMULATION"])
def test_plant_20_s_agrees_with_dop853(set_name):
    """20 s of the plant (friction on the testbed set) under a reversing held force."""
    p = getattr(parameters, set_name)
    forces = force_profile(4000)
    reference = plant_reference(p, forces)
    args = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
    y = (0.0, 0.0, 0.0, 0.0)
    states = [y]
    for F_a in forces:
        y, _ = advance(lambda z: state_derivative(z, F_a, *args), y, H, 1e-10, 1e-10, 20000)
        states.append(y)
    states = np.array(states)
    assert np.sum(np.diff(np.sign(reference[:, 1])) != 0) >= 6  # the cart reverses again and again
    assert np.max(np.abs(states - reference)) < 1e-6


def test_a_step_that_cannot_be_integrated_fails_cleanly():
    with pytest.raises(IntegrationFailure, match="sub-steps"):
        advance(lambda z: (z[0] * 1e6,), (1.0,), H, 1e-10, 1e-10, 5)
    with pytest.raises(IntegrationFailure, match="non-finite"):
        advance(lambda z: (math.inf,), (1.0,), H, 1e-10, 1e-10, 50)
