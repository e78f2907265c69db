"""The crane plant with friction: the state derivative of (5), (6) with (4)."""
from .dynamics import accelerations
from .friction import friction_force


def state_derivative(state, F_a, M, m, l, g, F_r0, epsilon, k_r):
    """Time derivative of the plant state under a held actuator force.

    Parameters
    ----------
    state : sequence of float
        (x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]).
    F_a : float
        Actuator force on the cart [N].
    M, m, l, g : float
        Cart mass [kg], load mass [kg], cable length [m], gravity [m/s^2].
    F_r0, epsilon, k_r : float
        Friction parameters of (4) [N], [m/s], [N s^2/m^2]; F_r0 = k_r = 0 switches friction off.

    Returns
    -------
    tuple of float
        (x_dot, x_ddot, theta_dot, theta_ddot) in SI units.
    """
    _, x_dot, theta, theta_dot = state
    F = F_a - friction_force(x_dot, F_r0, epsilon, k_r)
    x_ddot, theta_ddot = accelerations(theta, theta_dot, F, M, m, l, g)
    return (x_dot, x_ddot, theta_dot, theta_ddot)
