"""Independent references for the tests: high-accuracy solutions by scipy and closed forms."""
import math

import numpy as np
from scipy.integrate import quad, solve_ivp

from crane.plant import state_derivative

H = 0.005  # the paper's control period [s]


def force_profile(n_steps, seed=3):
    """A held actuator force per 5 ms step [N]: slow pushes and pulls with reversals, so that
    the cart crosses zero velocity many times (where the friction is stiff)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * H
    return 10.0 * np.cos(1.7 * t) + 2.0 * np.sign(np.sin(0.6 * t)) + rng.normal(0.0, 0.5, n_steps)


def plant_reference(p, forces, y0=(0.0, 0.0, 0.0, 0.0), h=H):
    """States at every step of the plant under a zero-order-hold force, by DOP853 with
    rtol 1e-10 restarted at every step (the force is discontinuous there)."""
    y = np.array(y0, dtype=float)
    states = [y]
    args = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
    for F_a in forces:
        sol = solve_ivp(lambda t, z: state_derivative(z, F_a, *args), (0.0, h), y, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        y = sol.y[:, -1]
        states.append(y)
    return np.array(states)


def free_cart_period(p, theta0):
    """Exact period of the free-cart pendulum by quadrature of its energy integral.

    With no force the momentum (M+m) x' + m l cos(theta) theta' stays 0, so
    E = J(theta) theta'^2 / 2 + m g l (1 - cos theta), J = m l^2 (M + m sin^2 theta) / (M + m),
    and T = 4 int_0^theta0 sqrt(J / (2 m g l (cos theta - cos theta0))) dtheta. The classic
    substitution sin(theta/2) = k sin(phi), k = sin(theta0/2), makes the integrand smooth:
    T = 4 int_0^(pi/2) sqrt(J / (m g l)) / sqrt(1 - k^2 sin^2 phi) dphi.
    """
    M, m, l, g = p["M"], p["m"], p["l"], p["g"]
    k = math.sin(theta0 / 2)

    def integrand(phi):
        theta = 2 * math.asin(k * math.sin(phi))
        J = m * l * l * (M + m * math.sin(theta) ** 2) / (M + m)
        return math.sqrt(J / (m * g * l)) / math.sqrt(1 - (k * math.sin(phi)) ** 2)
    return 4 * quad(integrand, 0.0, math.pi / 2, epsabs=1e-13, epsrel=1e-13)[0]


def small_swing_period(p):
    """2 pi sqrt(M l / ((M + m) g)): the free-cart pendulum's small-amplitude period [s]."""
    return 2 * math.pi * math.sqrt(p["M"] * p["l"] / ((p["M"] + p["m"]) * p["g"]))


def maxima_times(t, rate):
    """Times where a rate crosses zero from above (maxima of its integral), interpolated."""
    i = np.nonzero((rate[:-1] > 0) & (rate[1:] <= 0))[0]
    return t[i] + rate[i] / (rate[i] - rate[i + 1]) * (t[i + 1] - t[i])
