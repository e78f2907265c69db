"""Adaptive Dormand-Prince 5(4) integration over one communication step.

The friction (4) is stiff near zero velocity (F_r0/epsilon = 440 N s/m on the testbed), so one
explicit step of 5 ms is near its limit. The plant therefore integrates each communication step
with as many sub-steps as a local error test needs. The integrator holds no state between
communication steps: each step starts from a trial sub-step of the whole interval, so a
result depends only on the state and input at the step's start.
"""
import math

# Dormand & Prince (1980) coefficients; B is the 5th-order solution, E = B - B* its error.
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


class IntegrationFailure(ArithmeticError):
    """The step could not be integrated to the requested accuracy."""


def advance(f, y, H, rtol, atol, max_substeps):
    """Integrate y' = f(y) over an interval of length H.

    Parameters
    ----------
    f : callable
        f(y) -> tuple, the autonomous right-hand side (inputs held over the interval).
    y : tuple of float
        State at the interval's start.
    H : float
        Interval length [s], > 0.
    rtol, atol : float
        Relative and absolute local error tolerance per sub-step.
    max_substeps : int
        Bound on accepted plus rejected sub-steps; beyond it the step fails.

    Returns
    -------
    tuple
        (state at the interval's end, number of accepted sub-steps).

    Raises
    ------
    IntegrationFailure
        When the state stops being finite or the sub-step bound is reached.
    """
    t = 0.0
    h = H
    accepted = 0
    k1 = f(y)
    n = len(y)
    for _ in range(max_substeps):
        h = min(h, H - t)
        k = [k1]
        for a in _A[1:]:
            yi = tuple(y[j] + h * sum(a[i] * k[i][j] for i in range(len(a))) for j in range(n))
            k.append(f(yi))
        y_new = yi  # the last stage is the 5th-order solution (FSAL)
        err = 0.0
        for j in range(n):
            e = h * sum(_E[i] * k[i][j] for i in range(7))
            scale = atol + rtol * max(abs(y[j]), abs(y_new[j]))
            err = max(err, abs(e) / scale)
        if not (math.isfinite(err) and all(map(math.isfinite, y_new)) and all(map(math.isfinite, k[6]))):
            raise IntegrationFailure(f"the state became non-finite at t = {t:.6g} s into the step")
        if err <= 1.0:
            t += h
            y = y_new
            k1 = k[6]
            accepted += 1
            if H - t <= 1e-12 * H:
                return y, accepted
        factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        h *= factor
    raise IntegrationFailure(f"{max_substeps} sub-steps did not reach the end of the step")
