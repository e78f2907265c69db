"""Trajectory44 and SwingDisturbance: the paper's signals of time as FMUs without inputs.

Thin adapters over ``crane.signals``: the output at each communication point t is the function
of t with the FMU's parameters as its arguments, so that a closed loop packed as one FMU
(``crane-cosim export-fmu``) carries the trajectory (44) and the G3 disturbance inside it.
"""
import inspect
import math

from crane.signals import swing_disturbance, trajectory_44
from fmu_framework import model
from fmu_framework.variables import Variable


def _default(function, name):
    """The default of an argument of a crane.signals function: its FMU parameter's start value."""
    return inspect.signature(function).parameters[name].default


class TimeSignal(model.Model):
    """A function of time as an FMU: ``OUTPUT = FUNCTION(t, **ARGUMENTS)`` at every point."""

    FUNCTION = None
    OUTPUT = ""
    ARGUMENTS = ()
    SNAPSHOT = ("time",)  # the FMU state beside the variables: the current communication point

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0  # [s] of the current communication point

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = start_time
        self._stale = True

    def step(self, current_time, step_size):
        self.time = current_time + step_size

    def compute_outputs(self):
        value = self.FUNCTION(self.time, **{name: getattr(self, name) for name in self.ARGUMENTS})
        setattr(self, self.OUTPUT, value)


class Trajectory44(TimeSignal):
    """The desired cart position of group 2, equation (44)."""

    description = "Desired cart position x_d(t) = x_final (1 - exp(-rate t^3)) of equation (44) of Fang et al."
    FUNCTION = staticmethod(trajectory_44)
    OUTPUT = "x_d"
    ARGUMENTS = ("x_final", "rate")
    VARIABLES = (
        Variable("x_d", "output", "desired cart position of (44) at the current time", 0.0, "m"),
        Variable("x_final", "parameter", "final position of (44)", _default(trajectory_44, "x_final"), "m",
                 -1e4, 1e4),
        Variable("rate", "parameter", "coefficient of t^3 in (44)", _default(trajectory_44, "rate"), "1/s3",
                 0.0, 1e6),
    )


class SwingDisturbance(TimeSignal):
    """The sinusoidal swing disturbance of group 3."""

    description = ("Swing disturbance of group 3 of Fang et al.: amplitude sin(2 pi (t - t_start) / period) for "
                   "t_start <= t < t_end, zero elsewhere")
    FUNCTION = staticmethod(swing_disturbance)
    OUTPUT = "theta_dist"
    ARGUMENTS = ("amplitude", "period", "t_start", "t_end")
    VARIABLES = (
        Variable("theta_dist", "output", "swing disturbance at the current time", 0.0, "rad"),
        Variable("amplitude", "parameter", "amplitude of the disturbance",
                 _default(swing_disturbance, "amplitude"), "rad", -math.pi, math.pi),
        Variable("period", "parameter", "period of the disturbance", _default(swing_disturbance, "period"), "s",
                 1e-6, 1e6),
        Variable("t_start", "parameter", "time the disturbance starts", _default(swing_disturbance, "t_start"),
                 "s", -1e9, 1e9),
        Variable("t_end", "parameter", "time the disturbance ends", _default(swing_disturbance, "t_end"), "s",
                 -1e9, 1e9),
    )
