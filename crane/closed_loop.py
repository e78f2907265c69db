"""The closed loop of law (32) and the crane with friction in plain Python, without FMI.

The same functions the FMUs wrap, in the master's sampled-data order: the force over
[t_k, t_k + h] is computed from the state at t_(k - delay) and held. The tests check the
co-simulation against it; the benchmark measures the FMI path by it.
"""
from .integrate import advance
from .laws import actuator_force, proposed_force
from .plant import state_derivative


def proposed_loop(p, gains, x_d, steps, h, rel_tol, max_substeps, delay=0, compensate=True):
    """Run law (32) with the friction feed-forward on the plant (4)-(6) from rest at x = 0.

    Parameters
    ----------
    p : dict
        Plant parameters M, m [kg], l [m], g [m/s^2], F_r0 [N], epsilon [m/s], k_r [N s^2/m^2];
        the controller uses the same (exact model knowledge).
    gains : dict
        k_p [m/s^2], alpha [1], kappa [kg^2/s].
    x_d : float
        Desired cart position [m].
    steps : int
        Number of control periods.
    h : float
        Control period [s].
    rel_tol, max_substeps : float, int
        The plant integrator's tolerance and sub-step bound (``crane.integrate.advance``).
    delay : int
        0 for the master's Gauss-Seidel ordering, 1 for Jacobi (the force one period late).
    compensate : bool
        Add the friction feed-forward to the law's force.

    Returns
    -------
    (list, list)
        The states (x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]) at t_0 ... t_steps and
        the actuator force F_a [N] held over each period.
    """
    plant = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
    law = (gains["k_p"], gains["alpha"], gains["kappa"], p["M"], p["m"], p["l"], p["g"])
    states = [(0.0, 0.0, 0.0, 0.0)]
    forces = []
    for k in range(steps):
        x, x_dot, theta, theta_dot = states[max(k - delay, 0)]
        F = proposed_force(x - x_d, theta, x_dot, theta_dot, *law)
        F_a = actuator_force(F, x_dot, compensate, p["F_r0"], p["epsilon"], p["k_r"])
        forces.append(F_a)
        states.append(advance(lambda y: state_derivative(y, F_a, *plant), states[-1], h, rel_tol, rel_tol,
                              max_substeps)[0])
    return states, forces
