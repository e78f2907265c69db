"""Adaptive Dormand-Prince 5(4) integration over one communication step.

The friction (4) is stiff near zero velocity (F_r0/epsilon = 440 N s/m on the testbed), so one
explicit step of 5 ms is near its limit. The plant therefore integrates each communication step
with as many sub-steps as a local error test needs. The integrator holds no state between
communication steps: each step starts from a trial sub-step of the whole interval, so a
result depends only on the state and input at the step's start.
"""
import math

# Dormand & Prince (1980) coefficients, A_ij of stage i, B the 5th-order weights (the 7th
# stage's row, FSAL) and E = B - B* the error weights. The stages are written out below rather
# than looped over: the plant spends most of its time here, and explicit sums over zip()
# are about three times faster in CPython than nested generators. Each sum keeps the order
# j = 1, 2, ... of the textbook form, so the result is the same to the last bit.
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84  # B2 = B7 = 0
E1, E3, E4, E5, E6, E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40  # E2 = 0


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
    for _ in range(max_substeps):
        h = min(h, H - t)
        k2 = f([y_j + h * (A21 * a) for y_j, a in zip(y, k1)])
        k3 = f([y_j + h * (A31 * a + A32 * b) for y_j, a, b in zip(y, k1, k2)])
        k4 = f([y_j + h * (A41 * a + A42 * b + A43 * c) for y_j, a, b, c in zip(y, k1, k2, k3)])
        k5 = f([y_j + h * (A51 * a + A52 * b + A53 * c + A54 * d)
                for y_j, a, b, c, d in zip(y, k1, k2, k3, k4)])
        k6 = f([y_j + h * (A61 * a + A62 * b + A63 * c + A64 * d + A65 * e)
                for y_j, a, b, c, d, e in zip(y, k1, k2, k3, k4, k5)])
        y_new = tuple(y_j + h * (B1 * a + B3 * c + B4 * d + B5 * e + B6 * p)
                      for y_j, a, c, d, e, p in zip(y, k1, k3, k4, k5, k6))
        k7 = f(y_new)  # first stage of the next sub-step (FSAL)
        err = max(abs(h * (E1 * a + E3 * c + E4 * d + E5 * e + E6 * p + E7 * q))
                  / (atol + rtol * max(abs(y_j), abs(n_j)))
                  for y_j, n_j, a, c, d, e, p, q in zip(y, y_new, k1, k3, k4, k5, k6, k7))
        if not (math.isfinite(err) and all(map(math.isfinite, y_new)) and all(map(math.isfinite, k7))):
            raise IntegrationFailure(f"the state became non-finite at t = {t:.6g} s into the step")
        if err <= 1.0:
            t += h
            y = y_new
            k1 = k7
            accepted += 1
            if H - t <= 1e-12 * H:
                return y, accepted
        factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        h *= factor
    raise IntegrationFailure(f"{max_substeps} sub-steps did not reach the end of the step")
