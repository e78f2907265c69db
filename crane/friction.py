"""The bridge friction model, equation (4)."""
import math


def friction_force(x_dot, F_r0, epsilon, k_r):
    """Friction force on the cart, equation (4).

    F_r = F_r0 tanh(x_dot / epsilon) - k_r |x_dot| x_dot

    Parameters
    ----------
    x_dot : float
        Cart velocity [m/s].
    F_r0 : float
        Static (Coulomb-like) friction amplitude [N].
    epsilon : float
        Velocity scale of the tanh transition [m/s], > 0.
    k_r : float
        Velocity-squared coefficient [N s^2/m^2]; negative in the paper, so the term adds drag.

    Returns
    -------
    float
        F_r [N], acting against the actuator force: the cart sees F_a - F_r.
    """
    return F_r0 * math.tanh(x_dot / epsilon) - k_r * abs(x_dot) * x_dot
