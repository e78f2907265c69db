"""The control laws: the proposed partially saturated law (32) and the energy-based baseline (43)."""
import math

from .dynamics import energy
from .friction import friction_force

#: Smooth saturations admitted by Remark 3, by name: (function, its antiderivative Omega).
#: The antiderivative is the positioning part of the potential P_d in (28) and (33).
SATURATIONS = {
    "tanh": (math.tanh, lambda u: math.log(math.cosh(u))),
    "arctan": (math.atan, lambda u: u * math.atan(u) - 0.5 * math.log1p(u * u)),
}


def proposed_force(e_x, theta, x_dot, theta_dot, k_p, alpha, kappa, M, m, l, g, saturation="tanh"):
    """Resultant force F of the partially saturated law (32) [N].

    F = - alpha k_p (M + m sin^2 theta) sat(e_x - sin(theta)/l)
        - kappa m l / (alpha det M(q)) (l x' - cos(theta) theta')
        - m g sin(theta) cos(theta) - m l sin(theta) theta'^2,
    with det M(q) = m l^2 (M + m sin^2 theta).

    Parameters
    ----------
    e_x : float
        Positioning error x - x_d [m].
    theta, x_dot, theta_dot : float
        Swing angle [rad], cart velocity [m/s], swing rate [rad/s].
    k_p : float
        Positioning gain [m/s^2] (it multiplies a mass to give a force).
    alpha : float
        Inverse desired inertia of (21) [1], > 0.
    kappa : float
        Damping gain of (22) [kg^2/s].
    M, m, l, g : float
        The controller's nominal cart mass [kg], load mass [kg], cable length [m], gravity [m/s^2].
    saturation : str
        "tanh" (the paper) or "arctan" (Remark 3).
    """
    sat = SATURATIONS[saturation][0]
    s = math.sin(theta)
    c = math.cos(theta)
    inertia = M + m * s * s
    det = m * l * l * inertia
    return (-alpha * k_p * inertia * sat(e_x - s / l)
            - kappa * m * l / (alpha * det) * (l * x_dot - c * theta_dot)
            - m * g * s * c
            - m * l * s * theta_dot * theta_dot)


def lyapunov(e_x, theta, x_dot, theta_dot, k_p, alpha, l, g, saturation="tanh"):
    """Lyapunov function (33) of the objective system [m^2/s^2 per unit desired inertia].

    V = (x'^2 + theta'^2) / (2 alpha) + k_p Omega(e_x - sin(theta)/l) + g/(alpha l) (1 - cos theta),
    with Omega the antiderivative of the saturation (ln cosh for tanh).
    """
    omega = SATURATIONS[saturation][1]
    return ((x_dot * x_dot + theta_dot * theta_dot) / (2.0 * alpha)
            + k_p * omega(e_x - math.sin(theta) / l)
            + g / (alpha * l) * (1.0 - math.cos(theta)))


def lyapunov_rate(theta, x_dot, theta_dot, alpha, kappa, M, m, l):
    """Rate of (33) along the closed loop, equation (34); never positive.

    V' = -kappa m^2 l^2 / (alpha^2 det^2) (l x' - cos(theta) theta')^2.
    """
    s = math.sin(theta)
    det = m * l * l * (M + m * s * s)
    w = l * x_dot - math.cos(theta) * theta_dot
    return -kappa * m * m * l * l / (alpha * alpha * det * det) * w * w


def energy_force(e_x, theta, x_dot, theta_dot, k_p, k_d, k_E, k_v, m, l, g):
    """Resultant force F of the energy-based baseline law (43) [N].

    F = [-k_p e_x - k_d x' + k_v (zeta - m sin(theta) cos(theta) theta' x')] / (k_E + k_v),
    zeta = -m sin(theta) (l theta'^2 + g cos(theta)).

    Parameters
    ----------
    e_x, theta, x_dot, theta_dot : float
        Positioning error [m], swing angle [rad], cart velocity [m/s], swing rate [rad/s].
    k_p : float
        Positioning gain [N/m].
    k_d : float
        Cart damping gain [N s/m].
    k_E, k_v : float
        Weights of the crane's energy and of the kinetic-like term in the storage function [1].
    m, l, g : float
        The controller's nominal load mass [kg], cable length [m], gravity [m/s^2].
    """
    s = math.sin(theta)
    c = math.cos(theta)
    zeta = -m * s * (l * theta_dot * theta_dot + g * c)
    return (-k_p * e_x - k_d * x_dot + k_v * (zeta - m * s * c * theta_dot * x_dot)) / (k_E + k_v)


def energy_storage(e_x, x_dot, theta, theta_dot, k_p, k_E, k_v, M, m, l, g):
    """Storage function of the baseline, V = k_E E + k_v (M + m sin^2 theta) x'^2 / 2 + k_p e_x^2 / 2 [J].

    Along (43) with a matching model its rate is -k_d x'^2.
    """
    s = math.sin(theta)
    return (k_E * energy(x_dot, theta, theta_dot, M, m, l, g)
            + 0.5 * k_v * (M + m * s * s) * x_dot * x_dot + 0.5 * k_p * e_x * e_x)


def actuator_force(F, x_dot, compensate, F_r0, epsilon, k_r, limit=None):
    """Actuator force from a resultant force: friction feed-forward and an optional limit [N].

    F_a = F + F_r(x') with compensation (the paper's experiments, footnote 1), F_a = F without;
    then clipped to [-limit, limit] when a limit [N] is given.
    """
    F_a = F + friction_force(x_dot, F_r0, epsilon, k_r) if compensate else F
    if limit is not None:
        F_a = max(-limit, min(limit, F_a))
    return F_a
