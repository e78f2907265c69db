"""Rate estimation from positions: the filtered backward difference against its closed forms,
and the controller FMU closing the loop from positions alone."""
import cmath
import math

import numpy as np
import pytest

from crane import parameters
from crane.estimator import filtered_difference
from fmi_instance import Instance
from references import H


def test_ramp_converges_geometrically_to_the_slope():
    """For x = v t the raw difference is v, so rate_k = v (1 - (1 - beta)^k)."""
    v, f_c = 0.4, 20.0
    beta = 1 - math.exp(-2 * math.pi * f_c * H)
    rate, previous = 0.0, 0.0
    for k in range(1, 60):
        x = v * k * H
        rate = filtered_difference(x, previous, rate, H, f_c)
        previous = x
        assert rate == pytest.approx(v * (1 - (1 - beta) ** k), rel=1e-12)


@pytest.mark.parametrize("frequency", [0.5, 5.0, 20.0, 60.0])
def test_sinusoid_gain_matches_the_discrete_transfer_function(frequency):
    """Steady-state amplitude of the estimate of d/dt sin(w t) equals |G(e^{jwh})| with
    G(z) = beta / (1 - (1 - beta) z^-1) * (1 - z^-1) / h."""
    f_c = 20.0
    beta = 1 - math.exp(-2 * math.pi * f_c * H)
    w = 2 * math.pi * frequency
    rate, previous, estimates = 0.0, 0.0, []
    n = int(40 / (frequency * H)) + 2000
    for k in range(n):
        x = math.sin(w * k * H)
        rate = filtered_difference(x, previous, rate, H, f_c)
        previous = x
        estimates.append(rate)
    z = cmath.exp(1j * w * H)
    gain = abs(beta / (1 - (1 - beta) / z) * (1 - 1 / z) / H)
    # amplitude over the last whole periods by a least-squares fit of sin and cos at w
    tail = int(round(10 / (frequency * H)))
    t = np.arange(n - tail, n) * H
    basis = np.column_stack([np.sin(w * t), np.cos(w * t)])
    coefficients = np.linalg.lstsq(basis, np.array(estimates[-tail:]), rcond=None)[0]
    assert np.hypot(*coefficients) == pytest.approx(gain, rel=1e-6)
    if frequency <= 0.5:
        assert gain == pytest.approx(w, rel=1e-2)  # well below the cutoff: the true rate


def test_controller_estimating_rates_closes_the_loop_from_positions(fmus):
    """E1 (testbed, friction, proposed law): the controller sees x and theta only, quantised
    like encoders (0.1 mm, 0.1 deg), and still brings the cart to 0.6 m with a small swing."""
    plant = Instance(fmus["CranePlant"], "plant")
    controller = Instance(fmus["CraneController"], "controller")
    plant.initialize()
    controller.initialize(estimate_rates=True)
    swing = 0.0
    for k in range(4000):
        x, theta = plant.get("x", "theta")
        controller.set(x=round(x / 1e-4) * 1e-4, theta=round(theta / math.radians(0.1)) * math.radians(0.1),
                       x_dot=99.0, theta_dot=-99.0)  # rate inputs are ignored in this mode
        plant.set(F_a=controller.get("F_a"))
        plant.slave.doStep(k * H, H)
        controller.slave.doStep(k * H, H)
        swing = max(swing, abs(theta))
    x = plant.get("x")
    plant.free()
    controller.free()
    assert x == pytest.approx(0.6, abs=0.01)
    assert math.degrees(swing) < 10.0
    assert parameters.TESTBED["F_r0"] > 0  # friction was on


def test_theta_dist_displaces_the_load(fmus):
    """A displacement present from the start is the same as a displaced initial angle."""
    runs = []
    for values in ({"theta0": 0.03}, {}):
        plant = Instance(fmus["CranePlant"])
        plant.initialize(**values)
        if not values:
            plant.set(theta_dist=0.03)
        for k in range(200):
            plant.slave.doStep(k * H, H)
        runs.append(plant.get("x", "x_dot", "theta", "theta_dot"))
        plant.free()
    assert runs[0] == pytest.approx(runs[1], abs=1e-12)


def test_the_estimate_does_not_depend_on_the_importers_schedule(fmus):
    """Two schedules give the controller the same position samples at the same instants: read at
    t_k with x(t_k) set, then step (crane-cosim's Gauss-Seidel), or x(t_(k+1)) set at t_k, step,
    and read at t_(k+1) (a sequential container). Both give bit for bit the force of a plain
    loop over the filtered difference and the law."""
    from crane.laws import actuator_force, proposed_force
    samples = [(0.3 * (1 - math.cos(0.9 * k * H)), 0.05 * math.sin(2.1 * k * H)) for k in range(401)]
    p, controller_values = parameters.TESTBED, parameters.PROPOSED_TESTBED_GAINS
    expected, previous = [], None
    for x, theta in samples:
        rates = (0.0, 0.0) if previous is None else tuple(
            filtered_difference(now, before, rate, H, 20.0) for now, before, rate in zip((x, theta), previous[:2], previous[2:]))
        F = proposed_force(x - 0.6, theta, *rates, controller_values["k_p"], controller_values["alpha"],
                           controller_values["kappa"], p["M"], p["m"], p["l"], p["g"])
        expected.append(actuator_force(F, rates[0], True, p["F_r0"], p["epsilon"], p["k_r"]))
        previous = (x, theta, *rates)
    runs = []
    for read_before_step in (True, False):
        controller = Instance(fmus["CraneController"])
        controller.initialize(estimate_rates=True, **controller_values)
        controller.set(x=samples[0][0], theta=samples[0][1])
        forces = [controller.get("F_a")]
        for k in range(400):
            if read_before_step and k > 0:
                controller.set(x=samples[k][0], theta=samples[k][1])
                forces.append(controller.get("F_a"))
            if not read_before_step:
                controller.set(x=samples[k + 1][0], theta=samples[k + 1][1])
            controller.slave.doStep(k * H, H)
            if not read_before_step:
                forces.append(controller.get("F_a"))
        if read_before_step:
            controller.set(x=samples[400][0], theta=samples[400][1])
            forces.append(controller.get("F_a"))
        controller.free()
        runs.append(forces)
    assert runs[0] == runs[1] == expected
