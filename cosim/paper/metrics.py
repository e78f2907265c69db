"""The paper's Table 1 metrics of one run, from its recorded columns.

Which columns play which role is data of the scenario (its ``metrics`` annotation): the
``position`` and its ``target``, the swing ``angle`` [rad] and the actuator ``force`` [N].
"""
import math

import numpy as np

RESIDUAL_FROM = 8.0  # [s], the paper's residual swing: max |theta| after 8 s
SETTLING_BAND = 0.01  # 1 % of the final target


def table_1(time, position, target, angle, force, step, residual_from=RESIDUAL_FROM):
    """Metrics of one run.

    Parameters
    ----------
    time, position, target, angle, force : array
        The recorded columns at the communication points: t [s], x [m], x_d [m], theta [rad],
        F_a [N].
    step : float
        The communication step h [s]; F_a is held over each step.

    Returns
    -------
    dict
        ``x_f`` [m], ``x_f_error`` (|x_f - x_d_final|, m), ``theta_max_deg``, ``theta_res_deg`` (max |theta| for t >= 8 s),
        ``F_a_max`` [N], ``energy`` (sum of F_a^2 h over the steps, N^2 s) and
        ``settling_time`` [s] (the time after which |x - x_d_final| stays within 1 % of
        |x_d_final|; None if it never does).
    """
    time, position, target, angle, force = map(np.asarray, (time, position, target, angle, force))
    residual = np.abs(angle[time >= residual_from])
    final = target[-1]
    outside = np.nonzero(np.abs(position - final) > SETTLING_BAND * abs(final))[0]
    if len(outside) == 0:
        settling = float(time[0])
    elif outside[-1] == len(time) - 1:
        settling = None
    else:
        settling = float(time[outside[-1] + 1])
    return {
        "x_f": float(position[-1]),
        "x_f_error": float(abs(position[-1] - final)),
        "theta_max_deg": float(np.degrees(np.max(np.abs(angle)))),
        "theta_res_deg": float(np.degrees(residual.max())) if len(residual) else math.nan,
        "F_a_max": float(np.max(np.abs(force))),
        "energy": float(np.sum(force[:-1] ** 2) * step),
        "settling_time": settling,
    }


ROLES = ("position", "target", "angle", "force")


def check_roles(roles, columns):
    """What is wrong with a scenario's metric roles: each of ``ROLES`` must name a recorded Real
    column. ``columns`` is {column: FMI type} (or a list of names, taken as Real)."""
    types = columns if isinstance(columns, dict) else dict.fromkeys(columns, "Real")
    if not isinstance(roles, dict):
        return [f"metrics must name a recorded column for each of {', '.join(ROLES)}; got {roles!r}"]
    problems = []
    for role in ROLES:
        column = roles.get(role)
        if column not in types:
            problems.append(f"metrics.{role} = {column!r} is not a recorded column; the columns are {', '.join(types)}")
        elif types[column] != "Real":
            problems.append(f"metrics.{role} = {column!r} is a column of type {types[column]}; the metrics read Real "
                            "columns only")
    return problems


def from_results(results, roles, step):
    """Table 1 metrics from a results table (``numpy`` structured array or dict of columns)."""
    return table_1(results["time"], results[roles["position"]], results[roles["target"]],
                   results[roles["angle"]], results[roles["force"]], step)
