"""EnergyController: the energy-based baseline law (43) as an FMU.

A thin adapter over ``crane.laws.energy_force``; the ports and options it shares with the
proposed controller are in ``controller_base``.
"""
from crane import contract
from crane.laws import energy_force
from fmu_framework.variables import Variable

from . import controller_base


class EnergyController(controller_base.Controller):
    """Energy-based nonlinear crane controller (43), the paper's baseline."""

    description = "Energy-based nonlinear crane controller, law (43) of Fang et al. (the paper's baseline)"
    VARIABLES = (
        *controller_base.shared_variables(),
        Variable("k_p", "parameter", "positioning gain of (43)", 60.0, "N/m", 0.0, 1e6, "tunable"),
        Variable("k_d", "parameter", "cart damping gain of (43)", 7.5, "N.s/m", 0.0, 1e6, "tunable"),
        Variable("k_E", "parameter", "weight of the crane's energy in the storage function", 1.2, "1",
                 1e-3, 1e6, "tunable"),
        Variable("k_v", "parameter", "weight of the kinetic-like term in the storage function", 1.8, "1",
                 0.0, 1e6, "tunable"),
        *contract.crane_model("TESTBED", prefix="controller's model: ", names=("m", "l", "g")),
    )

    def resultant_force(self, e_x, theta, x_dot, theta_dot):
        return energy_force(e_x, theta, x_dot, theta_dot, self.k_p, self.k_d, self.k_E, self.k_v,
                            self.m, self.l, self.g)
