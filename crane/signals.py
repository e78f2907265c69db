"""Time signals of the paper's scenarios that no FMU produces, as plain functions of time. Each
is registered in pyproject.toml's entry-point group gantry_crane_fmus.signals, which makes it a
function any scenario or system file may call."""
import math


def trajectory_44(t, x_final=2.0, rate=8.33):
    """Desired cart position of group 2, equation (44): x_d(t) = x_final (1 - exp(-rate t^3)) [m].

    Parameters
    ----------
    t : float
        Time [s].
    x_final : float
        Final position [m] (2 m in the paper).
    rate : float
        Coefficient of t^3 [1/s^3] (8.33 in the paper).
    """
    return x_final * (1.0 - math.exp(-rate * t ** 3))


def swing_disturbance(t, amplitude=math.radians(2.0), period=0.5, t_start=16.0, t_end=18.0):
    """The sinusoidal swing disturbance of group 3 [rad]: amplitude sin(2 pi (t - t_start) / period)
    for t_start <= t < t_end, zero elsewhere (2 deg, 0.5 s, 16 s to 18 s in the paper).

    Parameters
    ----------
    t : float
        Time [s].
    amplitude : float
        Amplitude [rad].
    period : float
        Period [s].
    t_start, t_end : float
        The interval [s] in which the disturbance acts.
    """
    if t_start <= t < t_end:
        return amplitude * math.sin(2.0 * math.pi * (t - t_start) / period)
    return 0.0
