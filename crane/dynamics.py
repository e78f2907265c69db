"""The crane's equations of motion (5), (6), solved for the accelerations, and its energy."""
import math


def accelerations(theta, theta_dot, F, M, m, l, g):
    """Cart and swing accelerations from (5) and (6) (the form of (37)).

    (M + m sin^2 theta) x'' = F + m g sin(theta) cos(theta) + m l theta'^2 sin(theta)
    theta'' = -(cos(theta) x'' + g sin(theta)) / l

    Parameters
    ----------
    theta : float
        Swing angle [rad], 0 with the load hanging straight down.
    theta_dot : float
        Swing rate [rad/s].
    F : float
        Resultant force on the cart, F_a - F_r [N].
    M, m : float
        Cart and load mass [kg].
    l : float
        Cable length [m].
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    tuple of float
        (x'' [m/s^2], theta'' [rad/s^2]).
    """
    s = math.sin(theta)
    c = math.cos(theta)
    x_ddot = (F + m * g * s * c + m * l * theta_dot * theta_dot * s) / (M + m * s * s)
    theta_ddot = -(c * x_ddot + g * s) / l
    return x_ddot, theta_ddot


def energy(x_dot, theta, theta_dot, M, m, l, g):
    """Total mechanical energy of the crane [J], zero at rest with the load hanging down.

    E = (M+m) x'^2 / 2 + m l cos(theta) x' theta' + m l^2 theta'^2 / 2 + m g l (1 - cos theta);
    along (5), (6) its rate is dE/dt = (F_a - F_r) x'.
    """
    c = math.cos(theta)
    kinetic = 0.5 * (M + m) * x_dot * x_dot + m * l * c * x_dot * theta_dot + 0.5 * m * l * l * theta_dot * theta_dot
    return kinetic + m * g * l * (1.0 - c)
