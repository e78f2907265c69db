"""What both crane controllers share: ports, friction feed-forward, the actuator limit, and
rate estimation from positions. A controller subclass supplies ``resultant_force``."""
import math

from crane import contract
from crane.estimator import filtered_difference
from crane.laws import actuator_force
from fmu_framework import model
from fmu_framework.variables import Variable

_INPUTS = (*contract.MEASUREMENT_NAMES, "x_d")


def shared_variables():
    """The declarations common to every controller: ports, compensation, limit, estimator."""
    return (
        *(contract.measurement(name, "input") for name in contract.MEASUREMENT_NAMES),
        Variable("x_d", "input", "desired cart position (its start value serves when unconnected)", 0.6, "m"),
        contract.actuator_force("output", depends_on=_INPUTS),
        Variable("F", "output", "resultant force of the control law, F_a minus the friction feed-forward",
                 0.0, "N", depends_on=_INPUTS),
        Variable("friction_compensation", "parameter",
                 "add the friction feed-forward F_r(x_dot) of (4) to F (the paper's experiments)", True,
                 "", kind="Boolean"),
        *contract.friction_model("TESTBED", prefix="controller's model: "),
        Variable("use_force_limit", "parameter", "clip F_a to [-F_a_limit, F_a_limit]", False, "",
                 kind="Boolean"),
        Variable("F_a_limit", "parameter", "actuator force limit", 20.0, "N", 0.0, 1e6),
        Variable("estimate_rates", "parameter",
                 "estimate x_dot and theta_dot from x and theta (filtered backward difference) "
                 "and ignore the rate inputs", False, "", kind="Boolean"),
        Variable("f_c", "parameter", "cutoff frequency of the rate estimator's first-order filter",
                 20.0, "Hz", 0.01, 1e4),
    )


class Controller(model.Model):
    """Base of the crane controllers; ``resultant_force(e_x, theta, x_dot, theta_dot)`` is the law."""

    #: the FMU state beside the variables: the rate estimator's samples and its last rates
    SNAPSHOT = ("sample", "age", "previous", "rates")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start()

    # The rate estimator takes a sample whenever the outputs are computed, and a sample becomes
    # final once time has moved on. So it differentiates the positions of successive instants
    # whatever the importer's schedule: read at a point and then stepped (crane-cosim's
    # Gauss-Seidel), or stepped with the inputs of the step's end and then read (a sequential
    # container, or one set before each step and read after it, Jacobi).
    def start(self):
        self.sample = None    # (x, theta, x_dot estimate, theta_dot estimate) at the current time
        self.age = 0.0        # [s] stepped since that sample was taken
        self.previous = None  # the last final sample, and the time h [s] from it to now
        self.rates = (0.0, 0.0)

    def resultant_force(self, e_x, theta, x_dot, theta_dot):
        raise NotImplementedError

    def estimated_rates(self):
        """(x_dot, theta_dot) from the position samples, zero until two instants have a sample."""
        if self.sample is not None and self.age > 0.0:
            self.previous = (*self.sample, self.age)
            self.age = 0.0
        rates = (0.0, 0.0)
        if self.previous is not None:
            x, theta, x_dot, theta_dot, h = self.previous
            rates = (filtered_difference(self.x, x, x_dot, h, self.f_c),
                     filtered_difference(self.theta, theta, theta_dot, h, self.f_c))
        self.sample = (self.x, self.theta, *rates)
        return rates

    def compute_outputs(self):
        self.rates = self.estimated_rates() if self.estimate_rates else (self.x_dot, self.theta_dot)
        x_dot, theta_dot = self.rates
        self.F = self.resultant_force(self.x - self.x_d, self.theta, x_dot, theta_dot)
        self.F_a = actuator_force(self.F, x_dot, self.friction_compensation, self.F_r0, self.epsilon,
                                  self.k_r, self.F_a_limit if self.use_force_limit else None)
        if not math.isfinite(self.F_a):  # finite inputs far beyond any crane (|x| ~ 1e308) overflow the law
            self.refuse(f"the law gives F_a = {self.F_a!r} N at x = {self.x!r} m, x_dot = {x_dot!r} m/s, "
                        f"theta = {self.theta!r} rad, theta_dot = {theta_dot!r} rad/s, x_d = {self.x_d!r} m: "
                        "these inputs are far outside any crane's range")

    def step(self, current_time, step_size):
        self.age += step_size
