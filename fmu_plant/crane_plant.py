"""CranePlant: the gantry crane with friction, equations (5), (6) and (4), as an FMU.

A thin adapter: the physics is ``crane.plant.state_derivative``, the integration
``crane.integrate.advance``; the FMI side is ``fmu_framework.model.Model``. In model exchange
(FMI 3.0) the importer's solver integrates ``rates`` over the four ``STATES`` instead.
"""

from crane import contract, integrate, plant
from crane.friction import friction_force
from fmu_framework import model
from fmu_framework.variables import Variable

#: bound on the sub-steps of one communication step; beyond it the step is discarded
MAX_SUBSTEPS = 20000


class CranePlant(model.Model):
    """Gantry crane (cart and pendulum load) with bridge friction."""

    description = ("Gantry crane with bridge friction, equations (5), (6) and (4) of Fang et al., "
                   "integrated with adaptive Dormand-Prince 5(4) sub-steps inside each step")
    VARIABLES = (
        contract.actuator_force("input"),
        Variable("theta_dist", "input",
                 "swing disturbance (scenario G3): a displacement of the real load; each change of "
                 "theta_dist is added to the swing angle at the start of the next step (model "
                 "exchange: at the next event)", 0.0, "rad", variability="discrete"),
        *(contract.measurement(name, "output") for name in contract.MEASUREMENT_NAMES),
        Variable("F_r", "output", "friction force of (4) at the current cart velocity (diagnostic)", 0.0, "N",
                 depends_on=("x_dot",)),
        *contract.crane_model("TESTBED"),
        *contract.friction_model("TESTBED"),
        Variable("x0", "parameter", "initial cart position", 0.0, "m", -1e4, 1e4),
        Variable("x_dot0", "parameter", "initial cart velocity", 0.0, "m/s", -100.0, 100.0),
        Variable("theta0", "parameter", "initial swing angle", 0.0, "rad", -contract.ANGLE_LIMIT, contract.ANGLE_LIMIT),
        Variable("theta_dot0", "parameter", "initial swing rate", 0.0, "rad/s", -100.0, 100.0),
        Variable("rel_tol", "parameter",
                 "local error tolerance of the sub-steps (relative, and absolute in SI units)", 1e-10, "1",
                 1e-14, 1e-3),
    )

    STATES = contract.MEASUREMENT_NAMES  # x, x_dot, theta, theta_dot of (5), (6)
    #: the FMU state beside the variables: the four states, and the disturbance already applied
    #: (the sub-steps keep no step size from one communication step to the next)
    SNAPSHOT = ("state", "theta_dist_applied")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start()

    def start(self):
        self.state = (self.x0, self.x_dot0, self.theta0, self.theta_dot0)
        self.theta_dist_applied = 0.0

    def compute_outputs(self):
        self.x, self.x_dot, self.theta, self.theta_dot = self.state
        self.F_r = friction_force(self.x_dot, self.F_r0, self.epsilon, self.k_r)

    def rates(self, state):
        return plant.state_derivative(state, self.F_a, self.M, self.m, self.l, self.g, self.F_r0,
                                      self.epsilon, self.k_r)

    def event_update(self):
        """Add the change of theta_dist since it was last applied to the swing angle."""
        jump = self.theta_dist - self.theta_dist_applied
        x, x_dot, theta, theta_dot = self.state
        self.state = (x, x_dot, theta + jump, theta_dot)
        self.theta_dist_applied = self.theta_dist
        return jump != 0.0

    def step(self, current_time, step_size):
        self.event_update()
        try:
            state, _ = integrate.advance(self.rates, self.state, step_size, self.rel_tol, self.rel_tol,
                                         MAX_SUBSTEPS)
        except integrate.IntegrationFailure as failure:  # also when the state stops being finite
            raise model.StepFailed(f"{failure} (F_a = {self.F_a:g} N, state {self.state})") from None
        self.state = state
