"""Property tests (hypothesis) of the laws, the plant and the master, each against a truth that
does not come from the code under test:

1. The control laws (32) ``proposed_force`` and (43) ``energy_force``, and the actuator force
   ``actuator_force`` (friction feed-forward (4) and clip) built on them, give a finite force at
   every state of the physical range and every gain and model parameter in the range the
   controller FMUs declare. Truth: the triangle inequality on the law's terms with every
   bounded factor replaced by its bound (|tanh| <= 1, |arctan| <= pi/2, |sin|, |cos| <= 1,
   |sin cos| <= 1/2, M + m sin^2 >= M): a bound that does not evaluate the saturation and whose
   only denominators (alpha, l, M, k_E + k_v) have positive declared minima, so it is finite at
   every corner of the declared ranges (checked exhaustively at the corners, too).
2. Both laws, with and without the feed-forward and the clip, are odd in the position and the
   target: F(x, x', theta, theta'; x_d) = -F(-x, -x', -theta, -theta'; -x_d). Truth: the
   paper's laws are odd in (e_x, x', theta, theta') with e_x = x - x_d, friction (4) is odd in
   x', a symmetric clip is odd. Tolerance: a few ulp of the largest term.
3. The crane (5), (6) with F_a = 0 and no friction (F_r0 = k_r = 0), integrated as the plant FMU
   does (``crane.integrate.advance`` over ``crane.plant.state_derivative``, the FMU's default
   tolerance, 5 ms steps), keeps its energy E (``crane.dynamics.energy``) and its horizontal
   momentum p = (M + m) x' + m l cos(theta) theta' (by (5), dp/dt = F_a - F_r = 0). Truth:
   exact conservation in the continuous model; the tolerance is the local error the integrator
   accepts, carried through the gradients of E and p.
4. The master's output interval: with ``output_interval`` = n h the rows recorded for E1 are,
   bit for bit, the rows of the full run (every step recorded) at t = 0, n h, 2 n h, ... and
   at the last point. Truth: the full run of the same scenario with the same FMUs.
"""
import itertools
import math
import struct

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from cosim import scenario
from cosim.engine.master import ALGORITHMS, Master
from crane.dynamics import energy
from crane.integrate import advance
from crane.laws import SATURATIONS, actuator_force, energy_force, proposed_force
from crane.plant import state_derivative
from fmu_controller.crane_controller import CraneController
from fmu_controller.energy_controller import EnergyController
from fmu_plant.crane_plant import MAX_SUBSTEPS, CranePlant

EPS = 2.0 ** -52

PROPOSED = {v.name: v for v in CraneController.VARIABLES}
ENERGY = {v.name: v for v in EnergyController.VARIABLES}
PLANT = {v.name: v for v in CranePlant.VARIABLES}

# --- the ranges -----------------------------------------------------------------------------
# Gains, model and friction parameters: exactly the [min, max] each controller FMU declares
# (read from its declarations, so the tests follow them), with the ends, the paper's value
# (the start value) and a log-uniform draw over the decades of the range (alpha = 1e-6 is as
# likely as alpha = 1e2), so the edges are covered and not only the middle of the range.
#
# The state: the controllers' inputs x, x', theta, theta' and x_d declare no range, so the
# physical range is defined here, as the plant FMU's declared start-state bounds, which contain
# anything a crane reaches:
#   |x|, |x_d| <= 1e4 m    (x0's bound; a crane's rail is a few to some tens of metres, and
#                           10 m is among the drawn special values)
#   |x'| <= 100 m/s        (x_dot0's bound; industrial trolleys travel at up to about 4 m/s)
#   |theta| <= pi          (theta0's bound, the paper's -pi < theta < pi of footnote 3; it
#                           contains the stricter |theta| < pi/2 of the load below the trolley,
#                           and +-pi/2 are drawn special values. Neither law divides by
#                           cos(theta), so nothing singular happens at pi/2.)
#   |theta'| <= 100 rad/s  (theta_dot0's bound; a pendulum swinging through +-pi/2 peaks at
#                           sqrt(2 g / l): 5 rad/s on the testbed, 141 rad/s only for the
#                           shortest declared cable, 1 cm, under the largest gravity, 100 m/s^2)


def _decades(low, high):
    """Log-uniform floats in [low, high], 0 < low < high."""
    return st.floats(math.log(low), math.log(high)).map(lambda u: min(high, max(low, math.exp(u))))


def _values(low, high, *special):
    """Floats in [low, high]: the ends and the special values often, uniform and log-uniform draws."""
    parts = [st.sampled_from(sorted({low, high, *(s for s in special if low <= s <= high)})),
             st.floats(low, high)]
    if high > 0.0:
        parts.append(_decades(max(low, high * 1e-12) if low <= 0.0 else low, high))
    if low < 0.0:
        parts.append(_decades(max(-high, -low * 1e-12) if high >= 0.0 else -high, -low).map(lambda v: -v))
    return st.one_of(parts)


def _declared(variable):
    return _values(variable.min, variable.max, variable.start)


def _state_range(name, *special):
    variable = PLANT[name]
    return _values(variable.min, variable.max, 0.0, *special)


POSITION = _state_range("x0", 10.0, -10.0, 0.6)
STATE = st.tuples(POSITION, _state_range("x_dot0", 5.0, -5.0),
                  _state_range("theta0", math.pi / 2, -math.pi / 2, 1.2, -1.2),
                  _state_range("theta_dot0", 5.0, -5.0))
PROPOSED_PARAMETERS = st.fixed_dictionaries(
    {name: _declared(PROPOSED[name]) for name in ("k_p", "alpha", "kappa", "M", "m", "l", "g")})
ENERGY_PARAMETERS = st.fixed_dictionaries(
    {name: _declared(ENERGY[name]) for name in ("k_p", "k_d", "k_E", "k_v", "m", "l", "g")})
# the actuator path: feed-forward on or off, with the controller's friction model; no limit or
# a limit in the declared range (use_force_limit, F_a_limit)
ACTUATOR = st.fixed_dictionaries({
    "compensate": st.booleans(),
    "F_r0": _declared(PROPOSED["F_r0"]),
    "epsilon": _declared(PROPOSED["epsilon"]),
    "k_r": _declared(PROPOSED["k_r"]),
    "limit": st.none() | _declared(PROPOSED["F_a_limit"]),
})
SATURATION = st.sampled_from(sorted(SATURATIONS))
SATURATION_BOUND = {"tanh": 1.0, "arctan": math.pi / 2}


# --- the laws as sums of terms: bounds and scales -------------------------------------------
def _proposed_terms(x, x_dot, theta, theta_dot, x_d, k_p, alpha, kappa, M, m, l, g, saturation):
    """Magnitudes of the terms of (32) at a state, and how much a rounding of the saturation's
    argument u = e_x - sin(theta)/l moves the first term (slope <= 1, so by |u| ulp(1))."""
    s, c = math.sin(theta), math.cos(theta)
    inertia = M + m * s * s
    u = (x - x_d) - s / l
    return (alpha * k_p * inertia * abs(SATURATIONS[saturation][0](u)),
            alpha * k_p * inertia * abs(u),
            kappa / (alpha * l * inertia) * l * abs(x_dot),
            kappa / (alpha * l * inertia) * abs(c * theta_dot),
            m * g * abs(s * c),
            m * l * abs(s) * theta_dot * theta_dot)


def _proposed_bound(x, x_dot, theta, theta_dot, x_d, k_p, alpha, kappa, M, m, l, g, saturation):
    """|F| of (32) by the triangle inequality, without evaluating the saturation or theta."""
    return (alpha * k_p * (M + m) * SATURATION_BOUND[saturation]
            + kappa / (alpha * l * M) * (l * abs(x_dot) + abs(theta_dot))
            + 0.5 * m * g
            + m * l * theta_dot * theta_dot)


def _energy_terms(x, x_dot, theta, theta_dot, x_d, k_p, k_d, k_E, k_v, m, l, g):
    s, c = math.sin(theta), math.cos(theta)
    return tuple(t / (k_E + k_v) for t in (k_p * abs(x - x_d), k_d * abs(x_dot), k_v * m * l * abs(s) * theta_dot ** 2,
                                           k_v * m * g * abs(s * c), k_v * m * abs(s * c * theta_dot * x_dot)))


def _energy_bound(x, x_dot, theta, theta_dot, x_d, k_p, k_d, k_E, k_v, m, l, g):
    """|F| of (43) by the triangle inequality: |zeta| <= m (l theta'^2 + g), |sin cos| <= 1/2."""
    return (k_p * abs(x - x_d) + k_d * abs(x_dot)
            + k_v * (m * (l * theta_dot * theta_dot + g) + 0.5 * m * abs(theta_dot * x_dot))) / (k_E + k_v)


def _friction_terms(x_dot, compensate, F_r0, epsilon, k_r, limit):
    return (F_r0 * abs(math.tanh(x_dot / epsilon)), abs(k_r) * x_dot * x_dot) if compensate else ()


def _friction_bound(x_dot, compensate, F_r0, epsilon, k_r, limit):
    return F_r0 + abs(k_r) * x_dot * x_dot if compensate else 0.0


def _proposed(state, x_d, p, saturation):
    x, x_dot, theta, theta_dot = state
    return proposed_force(x - x_d, theta, x_dot, theta_dot, p["k_p"], p["alpha"], p["kappa"], p["M"], p["m"],
                          p["l"], p["g"], saturation)


def _energy(state, x_d, p):
    x, x_dot, theta, theta_dot = state
    return energy_force(x - x_d, theta, x_dot, theta_dot, p["k_p"], p["k_d"], p["k_E"], p["k_v"], p["m"], p["l"],
                        p["g"])


def _actuator(F, state, a):
    return actuator_force(F, state[1], a["compensate"], a["F_r0"], a["epsilon"], a["k_r"], a["limit"])


def _check_bounded(F, F_a, bound, friction_bound, limit):
    """F finite and within its bound; F_a finite, within F's bound plus the friction's, and the limit."""
    assert math.isfinite(bound) and math.isfinite(friction_bound)
    assert math.isfinite(F) and abs(F) <= bound * (1.0 + 1e-12)
    assert math.isfinite(F_a) and abs(F_a) <= (bound + friction_bound) * (1.0 + 1e-12)
    if limit is not None:
        assert abs(F_a) <= limit


# --- 1. finite, bounded forces ----------------------------------------------------------------
@settings(max_examples=2000, deadline=None)
@given(state=STATE, x_d=POSITION, p=PROPOSED_PARAMETERS, saturation=SATURATION, a=ACTUATOR)
def test_proposed_law_gives_a_finite_force_within_the_bound_of_its_terms(state, x_d, p, saturation, a):
    F = _proposed(state, x_d, p, saturation)
    _check_bounded(F, _actuator(F, state, a), _proposed_bound(*state, x_d, **p, saturation=saturation),
                   _friction_bound(state[1], **a), a["limit"])


@settings(max_examples=2000, deadline=None)
@given(state=STATE, x_d=POSITION, p=ENERGY_PARAMETERS, a=ACTUATOR)
def test_energy_law_gives_a_finite_force_within_the_bound_of_its_terms(state, x_d, p, a):
    F = _energy(state, x_d, p)
    _check_bounded(F, _actuator(F, state, a), _energy_bound(*state, x_d, **p), _friction_bound(state[1], **a),
                   a["limit"])


def _corners(variables, names):
    return itertools.product(*[(variables[n].min, variables[n].max) for n in names])


def test_both_laws_are_finite_at_every_corner_of_the_declared_ranges():
    """Every combination of range ends (2^11 per law and angle), where the divisions by alpha,
    l, M and k_E + k_v are at their smallest denominators and every numerator at its largest.
    The largest force there is about 1e18 N (proposed: kappa / (alpha l M) = 1e16 N s/m at the
    corner kappa = 1e6, alpha = 1e-6, l = M = 0.01) and 2e13 N (baseline): absurd as forces,
    but finite, and the consequence of the declared gain ranges, not of a singular division."""
    positions = (PLANT["x0"].min, PLANT["x0"].max)
    rates = [(PLANT[n].min, PLANT[n].max) for n in ("x_dot0", "theta_dot0")]
    angles = (-math.pi, -math.pi / 2, -1.2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2, math.pi)
    largest = {"proposed": 0.0, "energy": 0.0}
    for x, x_d, x_dot, theta_dot in itertools.product(positions, positions, *rates):
        for theta in angles:
            state = (x, x_dot, theta, theta_dot)
            for corner in _corners(PROPOSED, ("k_p", "alpha", "kappa", "M", "m", "l", "g")):
                p = dict(zip(("k_p", "alpha", "kappa", "M", "m", "l", "g"), corner))
                for saturation in SATURATIONS:
                    F = _proposed(state, x_d, p, saturation)
                    bound = _proposed_bound(*state, x_d, **p, saturation=saturation)
                    assert math.isfinite(F) and abs(F) <= bound * (1 + 1e-12)
                    largest["proposed"] = max(largest["proposed"], abs(F))
            for corner in _corners(ENERGY, ("k_p", "k_d", "k_E", "k_v", "m", "l", "g")):
                p = dict(zip(("k_p", "k_d", "k_E", "k_v", "m", "l", "g"), corner))
                F = _energy(state, x_d, p)
                assert math.isfinite(F) and abs(F) <= _energy_bound(*state, x_d, **p) * (1 + 1e-12)
                largest["energy"] = max(largest["energy"], abs(F))
    assert 1e17 < largest["proposed"] < 1e19 and 1e13 < largest["energy"] < 1e14


# --- 2. odd symmetry --------------------------------------------------------------------------
# Tolerance: each law is a sum of at most 7 terms (with the feed-forward), each a product of at
# most about 5 rounded factors. On an IEEE machine with sin, tanh and atan exactly odd (glibc's
# are, and round-to-nearest is symmetric) the two evaluations are exact negatives and the
# residual is 0. A libm whose odd functions are off by an ulp between +v and -v moves each term
# by a few ulp of itself, and the saturation's argument by an ulp of it (slope <= 1):
# 32 ulp of the largest of these magnitudes covers that. It is tight: an even part of 1e-12 of
# the largest term makes a residual of 280 to 570 times the tolerance (32 ulp is 32 to 64 eps of
# that term, about 1e-14), see test_the_oddness_check_rejects_an_even_part.
ODD_ULPS = 32


def _odd_residual(force, terms, state, x_d):
    """(|F(state; x_d) + F(-state; -x_d)|, the tolerance) for ``force(state, x_d)``."""
    mirrored = tuple(-v for v in state)
    residual = abs(force(state, x_d) + force(mirrored, -x_d))
    return residual, ODD_ULPS * math.ulp(max((*terms(state, x_d), *terms(mirrored, -x_d), 0.0)))


def _proposed_actuator(p, saturation, a):
    def force(state, x_d):
        return _actuator(_proposed(state, x_d, p, saturation), state, a)

    def terms(state, x_d):
        return (*_proposed_terms(*state, x_d, **p, saturation=saturation), *_friction_terms(state[1], **a))
    return force, terms


def _energy_actuator(p, a):
    def force(state, x_d):
        return _actuator(_energy(state, x_d, p), state, a)

    def terms(state, x_d):
        return (*_energy_terms(*state, x_d, **p), *_friction_terms(state[1], **a))
    return force, terms


@settings(max_examples=2000, deadline=None)
@given(state=STATE, x_d=POSITION, p=PROPOSED_PARAMETERS, saturation=SATURATION, a=ACTUATOR)
def test_proposed_law_and_its_actuator_force_are_odd_in_the_state_and_the_target(state, x_d, p, saturation, a):
    residual, tolerance = _odd_residual(*_proposed_actuator(p, saturation, a), state, x_d)
    assert residual <= tolerance


@settings(max_examples=2000, deadline=None)
@given(state=STATE, x_d=POSITION, p=ENERGY_PARAMETERS, a=ACTUATOR)
def test_energy_law_and_its_actuator_force_are_odd_in_the_state_and_the_target(state, x_d, p, a):
    residual, tolerance = _odd_residual(*_energy_actuator(p, a), state, x_d)
    assert residual <= tolerance


def test_the_oddness_check_rejects_an_even_part():
    """The check above fails for broken variants: friction with k_r x'^2 in place of
    k_r |x'| x' (a classic slip, even in x'), and any even part of 1e-12 of the largest term."""
    state, x_d = (0.3, -0.2, 0.05, -0.1), 0.6
    p = {"k_p": 2.8, "alpha": 1.0, "kappa": 44.0, "M": 6.5, "m": 1.0, "l": 0.75, "g": 9.8}
    a = {"compensate": True, "F_r0": 4.4, "epsilon": 0.01, "k_r": -0.5, "limit": None}
    force, terms = _proposed_actuator(p, "tanh", a)
    residual, tolerance = _odd_residual(force, terms, state, x_d)
    assert residual <= tolerance

    def even_drag(state, x_d):
        return force(state, x_d) + a["k_r"] * abs(state[1]) * state[1] - a["k_r"] * state[1] ** 2
    assert _odd_residual(even_drag, terms, state, x_d)[0] > 1e6 * tolerance

    largest = max(terms(state, x_d))
    residual, tolerance = _odd_residual(lambda s, xd: force(s, xd) + 1e-12 * largest, terms, state, x_d)
    assert residual > 200 * tolerance


# --- 3. conservation without friction and input -------------------------------------------------
H = 0.005  # the control period of every scenario (docs/model.md, section 6), the plant's step
REL_TOL = PLANT["rel_tol"].start  # the plant FMU's default, used as rtol and atol
DURATION = 3.0  # [s], 600 steps


def _free_gradients(M, m, l, g):
    """|dE/dy| and |dp/dy| over y = (x, x', theta, theta'), E of crane.dynamics.energy."""
    def gradients(y):
        _, x_dot, theta, theta_dot = y
        s, c = math.sin(theta), math.cos(theta)
        dE = (0.0, abs((M + m) * x_dot + m * l * c * theta_dot), abs(m * l * s * (g - x_dot * theta_dot)),
              abs(m * l * (c * x_dot + l * theta_dot)))
        dp = (0.0, M + m, abs(m * l * s * theta_dot), abs(m * l * c))
        return dE, dp
    return gradients


def _momentum(y, M, m, l):
    return (M + m) * y[1] + m * l * math.cos(y[2]) * y[3]


def _energy_scale(y, M, m, l, g):
    """Sum of the magnitudes of the terms of E: its evaluation is exact to a few eps of this."""
    _, x_dot, theta, theta_dot = y
    return (0.5 * (M + m) * x_dot ** 2 + m * l * abs(x_dot * theta_dot) + 0.5 * m * l * l * theta_dot ** 2
            + 2 * m * g * l)


def _free_run(y, M, m, l, g, F_r0=0.0, k_r=0.0):
    """Integrate as the plant FMU does, F_a = 0; returns (|E drift|, E bound, |p drift|, p bound).

    The exact flow keeps E, so E(y_N) - E(y_0) = sum over sub-steps of E(y_(i+1)) - E(flow(y_i)),
    the energy of each sub-step's local error: no error growth enters. ``advance`` accepts a
    sub-step when its local error estimate is <= rtol (1 + |y_j|) in every component (atol =
    rtol), so each sub-step's energy defect is at most sum_j |dE/dy_j| rtol (1 + |y_j|). The
    gradients are taken at both ends of each 5 ms step and doubled for their variation inside
    it; E's own rounding (a few eps of its terms) is added. The same holds for p.
    """
    derivative = lambda s: state_derivative(s, 0.0, M, m, l, g, F_r0, 0.01, k_r)  # noqa: E731
    gradients = _free_gradients(M, m, l, g)
    E0, p0 = energy(y[1], y[2], y[3], M, m, l, g), _momentum(y, M, m, l)
    E_bound = p_bound = 0.0
    y0 = y
    for _ in range(round(DURATION / H)):
        y_next, substeps = advance(derivative, y, H, REL_TOL, REL_TOL, MAX_SUBSTEPS)
        weights = [REL_TOL * (1.0 + max(abs(a), abs(b))) for a, b in zip(y, y_next)]
        (dE0, dp0), (dE1, dp1) = gradients(y), gradients(y_next)
        E_bound += 2 * substeps * sum(max(a, b) * w for a, b, w in zip(dE0, dE1, weights))
        p_bound += 2 * substeps * sum(max(a, b) * w for a, b, w in zip(dp0, dp1, weights))
        y = y_next
    E_bound += 8 * EPS * (_energy_scale(y0, M, m, l, g) + _energy_scale(y, M, m, l, g))
    p_bound += 8 * EPS * ((M + m) * (abs(y0[1]) + abs(y[1])) + m * l * (abs(y0[3]) + abs(y[3])))
    return (abs(energy(y[1], y[2], y[3], M, m, l, g) - E0), E_bound, abs(_momentum(y, M, m, l) - p0), p_bound)


# Plant parameters: a sub-range of the declared ranges, from a lab model to an industrial crane
# (M 0.1 to 1e4 kg, m / M 1e-3 to 10, l 5 cm to 50 m, g 1 to 30 m/s^2). Its bound is the cost: a
# sub-step of the 1e-10 tolerance spans about 0.04 / omega s, omega^2 ~ g/l (1 + m/M), and this
# range keeps omega below about 80 rad/s (at most ~4000 sub-steps per run, 0.1 s); at the
# declared corners (g/l = 1e4, m/M = 1e8) omega reaches 1e6 rad/s and a run would take hours.
# Initial state: theta0 within +-1.2 rad, x_dot0 within +-3 m/s (trolley speeds), theta_dot0
# within +-sqrt(g/l) (the rate scale of the pendulum: a 1 rad swing peaks at 0.96 sqrt(g/l)).
FREE_CRANE = st.fixed_dictionaries({
    "M": _decades(0.1, 1e4),
    "ratio": _values(1e-3, 10.0, 1.0 / 6.5),
    "l": _values(0.05, 50.0, 0.75, 1.5),
    "g": _values(1.0, 30.0, 9.8),
})
FREE_STATE = st.tuples(_values(-10.0, 10.0, 0.0), _values(-3.0, 3.0, 0.0), _values(-1.2, 1.2, 0.0),
                       _values(-1.0, 1.0, 0.0))


@settings(max_examples=80, deadline=None)
@given(crane=FREE_CRANE, start=FREE_STATE)
def test_crane_without_friction_and_input_keeps_its_energy_and_horizontal_momentum(crane, start):
    M, l, g = crane["M"], crane["l"], crane["g"]
    m = min(PLANT["m"].max, max(PLANT["m"].min, crane["ratio"] * M))
    x0, x_dot0, theta0, scale = start
    y = (x0, x_dot0, theta0, scale * math.sqrt(g / l))
    E_drift, E_bound, p_drift, p_bound = _free_run(y, M, m, l, g)
    assert E_drift <= E_bound
    assert p_drift <= p_bound


def test_the_conservation_check_sees_the_testbeds_drag():
    """Not vacuous: the testbed's quadratic drag alone (k_r = -0.5 N s^2/m^2) breaks both
    balances by far more than the bounds, which are below 1e-6 of E and of p. (The bounds are
    worst cases: the drifts seen stay below 1/500 of them, 5e-12 J here; a wrong sign in (5) or a
    1e-5 error in a coefficient of (6) fails the test above, a 1e-7 error does not.)"""
    y = (0.0, 0.5, 0.3, 0.0)
    E_drift, E_bound, p_drift, p_bound = _free_run(y, 6.5, 1.0, 0.75, 9.8, k_r=-0.5)
    assert E_drift > 1e3 * E_bound and p_drift > 1e3 * p_bound
    E_drift, E_bound, p_drift, p_bound = _free_run(y, 6.5, 1.0, 0.75, 9.8)
    assert E_bound < 1e-6 * energy(0.5, 0.3, 0.0, 6.5, 1.0, 0.75, 9.8) and E_drift <= E_bound


# --- 4. the master's output interval -------------------------------------------------------------
MASTER_STEPS = 600  # 3 s of E1


def _record(fmus, algorithm, output_interval, steps):
    """The rows (t, values...) the master gives its recorder for E1 over ``steps`` steps."""
    system = scenario.load("e1-proposed", resolve_fmu=lambda source: str(fmus[source]))
    assert system.step == H
    system.output_interval = output_interval
    rows = []
    Master(system, algorithm).run(lambda t, values: rows.append((t, *values)), stop_time=steps * system.step)
    return rows


def _bits(rows):
    return [struct.pack(f"<{len(row)}d", *row) for row in rows]


@pytest.fixture(scope="module")
def e1_full_runs(fmus):
    """{algorithm: the rows of E1 over MASTER_STEPS steps, every step recorded}."""
    runs = {algorithm: _record(fmus, algorithm, None, MASTER_STEPS) for algorithm in ALGORITHMS}
    for rows in runs.values():
        assert [row[0] for row in rows] == [k * H for k in range(MASTER_STEPS + 1)]
    return runs


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 50), steps=st.integers(1, MASTER_STEPS), algorithm=st.sampled_from(ALGORITHMS))
@example(n=1, steps=MASTER_STEPS, algorithm="gauss-seidel")  # every step
@example(n=50, steps=600, algorithm="gauss-seidel")  # the last point on the grid: recorded once
@example(n=50, steps=49, algorithm="jacobi")  # shorter than one interval: the first and the last point
@example(n=7, steps=1, algorithm="gauss-seidel")
def test_output_interval_records_the_full_runs_rows_at_every_nth_and_the_last_point(e1_full_runs, fmus, n, steps,
                                                                                      algorithm):
    """Against the first ``steps`` + 1 rows of one 600-step run, which are also the rows of a
    run stopped at ``steps`` (nothing in E1 depends on the stop time); rows compared as bytes,
    so -0.0 and 0.0 differ."""
    rows = _record(fmus, algorithm, n * H, steps)
    points = sorted({*range(0, steps + 1, n), steps})
    assert [row[0] for row in rows] == [k * H for k in points]
    assert _bits(rows) == _bits([e1_full_runs[algorithm][k] for k in points])
