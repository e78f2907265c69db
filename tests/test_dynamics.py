"""The crane's equations (4), (5), (6) against independent forms: the mass-matrix system
solved by numpy, the energy balance, and the small-swing period in closed form."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from crane import parameters
from crane.dynamics import accelerations, energy
from crane.friction import friction_force
from crane.plant import state_derivative
from references import free_cart_period, maxima_times, small_swing_period

TESTBED = parameters.TESTBED
SIM = parameters.SIMULATION


def test_friction_is_equation_4():
    p = TESTBED
    # by hand: 4.4 tanh(0.02/0.01) + 0.5 * 0.02^2
    assert friction_force(0.02, p["F_r0"], p["epsilon"], p["k_r"]) == pytest.approx(4.4 * math.tanh(2.0) + 0.5 * 4e-4)
    assert friction_force(-0.3, p["F_r0"], p["epsilon"], p["k_r"]) == pytest.approx(-(4.4 * math.tanh(30.0) + 0.5 * 0.09))
    assert friction_force(0.0, p["F_r0"], p["epsilon"], p["k_r"]) == 0.0
    assert friction_force(1.7, 0.0, 0.01, 0.0) == 0.0  # off when F_r0 = k_r = 0


@pytest.mark.parametrize("theta, theta_dot, F", [(0.0, 0.0, 3.0), (0.4, -1.2, -7.5), (-1.1, 2.5, 0.2), (2.8, 0.3, 12.0)])
def test_accelerations_solve_the_mass_matrix_system(theta, theta_dot, F):
    """(5), (6) as M(q) q'' = [F + m l theta'^2 sin(theta), -m g l sin(theta)], solved by numpy."""
    M, m, l, g = SIM["M"], SIM["m"], SIM["l"], SIM["g"]
    mass = np.array([[M + m, m * l * math.cos(theta)], [m * l * math.cos(theta), m * l * l]])
    rhs = np.array([F + m * l * theta_dot ** 2 * math.sin(theta), -m * g * l * math.sin(theta)])
    expected = np.linalg.solve(mass, rhs)
    assert accelerations(theta, theta_dot, F, M, m, l, g) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def _run(F_a, p, y0, t_end):
    def f(t, y):
        return state_derivative(y, F_a(t), p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
    return solve_ivp(f, (0.0, t_end), y0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)


def test_energy_balance_with_friction_and_force():
    """E(t) - E(0) equals the work of F_a - F_r: dE/dt = (F_a - F_r) x'."""
    p = TESTBED

    def F_a(t):
        return 6.0 * math.sin(1.3 * t)

    def f(t, z):
        y = z[:4]
        d = state_derivative(y, F_a(t), p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
        power = (F_a(t) - friction_force(y[1], p["F_r0"], p["epsilon"], p["k_r"])) * y[1]
        return [*d, power]
    sol = solve_ivp(f, (0.0, 6.0), [0.0, 0.0, 0.05, 0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-12)
    x, x_dot, theta, theta_dot, work = sol.y[:, -1]
    E0 = energy(0.0, 0.05, 0.0, p["M"], p["m"], p["l"], p["g"])
    E1 = energy(x_dot, theta, theta_dot, p["M"], p["m"], p["l"], p["g"])
    assert abs(work) > 0.05  # the test is not vacuous
    assert E1 - E0 == pytest.approx(work, abs=1e-8)


def test_free_swing_conserves_energy_and_has_the_free_cart_period():
    """Released from 0.1 rad with no force and no friction: the pendulum on a free cart."""
    p = SIM
    sol = _run(lambda t: 0.0, p, [0.0, 0.0, 0.1, 0.0], 20.0)
    t = np.linspace(0.0, 20.0, 200001)
    x, x_dot, theta, theta_dot = sol.sol(t)
    E = [energy(a, b, c, p["M"], p["m"], p["l"], p["g"]) for a, b, c in zip(x_dot[::1000], theta[::1000], theta_dot[::1000])]
    assert np.ptp(E) < 1e-9 * E[0]
    # period between maxima of theta, located to 1e-4 s and refined by interpolation
    crossings = maxima_times(t, theta_dot)
    period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert period == pytest.approx(free_cart_period(p, 0.1), rel=1e-6)
    assert 1.0 < period / small_swing_period(p) < 1.003  # 0.1 rad lengthens the small-swing period by 0.2 %

