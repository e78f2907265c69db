"""CraneController: the proposed partially saturated law (32) as an FMU.

A thin adapter over ``crane.laws.proposed_force``; the ports and options it shares with the
baseline are in ``controller_base``.
"""
from crane import contract
from crane.laws import SATURATIONS, proposed_force
from fmu_framework.variables import Variable

from . import controller_base


class CraneController(controller_base.Controller):
    """Partially saturated anti-swing controller (32) for gantry cranes."""

    description = ("Partially saturated nonlinear anti-swing controller, law (32) of Fang et al., "
                   "with friction feed-forward (4)")
    VARIABLES = (
        *controller_base.shared_variables(),
        Variable("k_p", "parameter", "positioning gain of (32)", 2.8, "m/s2", 0.0, 1e4, "tunable"),
        Variable("alpha", "parameter", "inverse desired inertia of (21)", 1.0, "1", 1e-6, 1e3, "tunable"),
        Variable("kappa", "parameter", "damping gain of (22)", 44.0, "kg2/s", 0.0, 1e6, "tunable"),
        Variable("saturation", "parameter", "smooth saturation of (32) (Remark 3)", "tanh", "",
                 kind="Enumeration", items=tuple(SATURATIONS)),
        *contract.crane_model("TESTBED", prefix="controller's model: "),
    )

    def resultant_force(self, e_x, theta, x_dot, theta_dot):
        return proposed_force(e_x, theta, x_dot, theta_dot, self.k_p, self.alpha, self.kappa,
                              self.M, self.m, self.l, self.g, self.saturation)
