"""Endurance in one process: 1000 instantiate/free cycles and 1000 fmi2Reset cycles of each FMU,
and one hour of simulated crane moves (720,000 steps of 5 ms), each against an independent truth.

- **Cycles.** Each cycle instantiates an FMU, sets start values, initializes, makes a few steps
  with changing inputs, terminates and frees. Every cycle's outputs equal the first cycle's bit
  for bit, the first cycle's equal the equations of ``crane/`` (the plant's integrator, the
  laws with the friction feed-forward and the rate estimator, the emulator's encoders), and no
  cycle logs a warning or an error.
- **Resets.** One instance is reset 1000 times, in turn after fmi2Terminate and straight from a
  completed step, and initialized with two parameter sets in turn: set A gives every parameter
  a value of its own, set B none (the start values of the modelDescription; the testbed bridge
  only its timeout). Each run after a
  reset equals, bit for bit, the run of a fresh instance with the same set: a reset restores
  the start values (B after A) and the state (A after B).
- **One hour.** The master runs E1 (CranePlant and CraneController on the testbed model with
  friction) with x_d a square wave between 0 and 0.6 m: 180 moves of 20 s, back and forth,
  recorded at every point to CSV. Every recorded point equals the plain-Python loop over the
  functions the FMUs wrap; that loop's first move equals ``crane.closed_loop.proposed_loop``'s E1;
  and every move ends within the paper's 1 cm of its target.

CraneTestbed instantiates without a testbed but needs one from fmi2ExitInitializationMode on
(it refuses to initialize after its retries); each of its runs meets a fresh lockstep emulator
(the ``start_emulator`` fixture), because an emulator's crane and clock carry on from one
session to the next.

Speed and memory are not asserted here: ``python bench/endurance.py`` prints the resident
memory over the same cycles, resets and hour.

All tests here are marked ``slow``: together 75 to 110 s on 2 cores here, most of it the hour
(whose plain loop runs in a spawned process on the other core meanwhile). CI runs them with the
rest of the suite (plain ``pytest``); deselect them with ``pytest -m "not slow"``.
"""
import functools
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import pytest
from fmpy import read_model_description

import fmi_instance
from cosim import scenario
from cosim.engine import scratch, signals
from cosim.engine.master import Master
from cosim.engine.recording import CsvRecorder
from cosim.system import Signal
from crane import parameters
from crane.closed_loop import proposed_loop
from crane.estimator import filtered_difference
from crane.friction import friction_force
from crane.integrate import advance
from crane.laws import actuator_force, energy_force, proposed_force
from crane.plant import state_derivative
from fmi_instance import OK, WARNING, Instance
from fmu_plant.crane_plant import MAX_SUBSTEPS
from testbed import protocol
from testbed.emulator import Settings

H = 0.005
CYCLES = 1000
RESETS = 1000
MODELS = ("CranePlant", "CraneController", "EnergyController", "CraneTestbed")
STATES = ("x", "x_dot", "theta", "theta_dot")

HOUR = 3600.0          # [s] simulated
MOVE = 20.0            # [s] per move: E1's run length
LOW, HIGH = 0.0, 0.6   # [m] the targets of the moves
PAPER_POSITION_ERROR = 0.01  # [m] the paper's 1 cm


@dataclass
class Exercise:
    """What one run does with an instance: ``start`` values set before initialization, then per
    step the ``inputs`` set before the outputs are read and the step is made; one more read after
    the last step. ``emulator``: the testbed a CraneTestbed talks to (a fresh one per run)."""

    start: dict
    inputs: tuple
    outputs: tuple
    counts: tuple = ()
    emulator: Settings = None


_FORCES_A = (5.0, -3.0, 2.0, 0.0, 8.0, -6.0)
_FORCES_B = (2.0, -1.0, 4.0, 4.0, 0.5, -2.0)
_MEASURED = tuple({"x": 0.1 * k, "x_dot": 0.3 - 0.1 * k, "theta": 0.02 * math.sin(k), "theta_dot": 0.05 * math.cos(k)}
                  for k in range(6))
_PLANT = ("x", "x_dot", "theta", "theta_dot", "F_r")
_CONTROLLER = ("F_a", "F")
_TESTBED = ("x", "x_dot", "theta", "theta_dot", "testbed_time")
_TESTBED_COUNTS = ("lost_answers", "discarded", "flags")

#: model -> (set A: every parameter a value of its own, set B: the start values)
EXERCISES = {
    "CranePlant": (
        Exercise({"M": 5.0, "m": 1.5, "l": 0.9, "g": 9.81, "F_r0": 3.0, "epsilon": 0.02, "k_r": -0.3, "x0": -0.4,
                  "x_dot0": 0.2, "theta0": 0.1, "theta_dot0": -0.05, "rel_tol": 1e-9},
                 tuple({"F_a": F} for F in _FORCES_A), _PLANT),
        Exercise({}, tuple({"F_a": F} for F in _FORCES_B), _PLANT),
    ),
    "CraneController": (
        Exercise({"k_p": 2.0, "alpha": 0.5, "kappa": 30.0, "saturation": 2, "M": 5.0, "m": 1.5, "l": 0.9, "g": 9.81,
                  "friction_compensation": True, "F_r0": 3.0, "epsilon": 0.02, "k_r": -0.3, "use_force_limit": True,
                  "F_a_limit": 9.0, "estimate_rates": True, "f_c": 8.0, "x_d": 1.0},
                 _MEASURED, _CONTROLLER),
        Exercise({}, _MEASURED, _CONTROLLER),
    ),
    "EnergyController": (
        Exercise({"k_p": 40.0, "k_d": 10.0, "k_E": 1.5, "k_v": 1.2, "m": 1.5, "l": 0.9, "g": 9.81,
                  "friction_compensation": False, "F_r0": 3.0, "epsilon": 0.02, "k_r": -0.3, "use_force_limit": True,
                  "F_a_limit": 15.0, "estimate_rates": True, "f_c": 8.0, "x_d": -0.5},
                 _MEASURED, _CONTROLLER),
        Exercise({}, _MEASURED, _CONTROLLER),
    ),
    "CraneTestbed": (
        # both sets wait 10 s for an answer: with the default 50 ms, a busy moment of a 2-core
        # machine (the emulator is a thread of this process) counted as a lost answer once in 1000
        # resets; a lost answer here must mean a datagram lost on loopback, never a slow machine
        Exercise({"timeout": 10.0, "retries": 1}, tuple({"F_a": F} for F in _FORCES_A),
                 _TESTBED, _TESTBED_COUNTS, Settings(plant=dict(parameters.TESTBED_UNCERTAIN_LOAD), rates=True)),
        Exercise({"timeout": 10.0}, tuple({"F_a": F} for F in _FORCES_B), _TESTBED, _TESTBED_COUNTS, Settings()),
    ),
}


# --- one run of an instance ---------------------------------------------------------------------
def read_descriptions_once():
    """Make ``fmi_instance.Instance`` read each modelDescription once (the rest of a cycle runs in
    full); returns a function that undoes it."""
    original = fmi_instance.read_model_description
    fmi_instance.read_model_description = functools.cache(read_model_description)
    return lambda: setattr(fmi_instance, "read_model_description", original)


@pytest.fixture
def descriptions_read_once():
    undo = read_descriptions_once()
    yield
    undo()


def problems(log):
    """The log entries at warning or worse."""
    return [entry for entry in log if entry[0] >= WARNING]


def _outputs(instance, plan):
    reals = instance.slave.getReal([instance.vr[name] for name in plan.outputs])
    counts = instance.slave.getInteger([instance.vr[name] for name in plan.counts]) if plan.counts else []
    return [*reals, *map(float, counts)]


def exercise(instance, plan, port=None):
    """Initialize ``instance`` with the start values of ``plan`` and run its steps; returns the
    outputs read before each step and after the last one (rows), raising at a call that fails."""
    start = dict(plan.start, **({"port": port} if port is not None else {}))
    instance.slave.setupExperiment(startTime=0.0)
    if instance.set(**start) != OK:
        raise AssertionError(f"start values {start} refused: {problems(instance.log)}")
    instance.slave.enterInitializationMode()
    instance.slave.exitInitializationMode()
    rows = []
    for k, inputs in enumerate(plan.inputs):
        if instance.set(**inputs) != OK:
            raise AssertionError(f"inputs {inputs} at step {k} refused: {problems(instance.log)}")
        rows.append(_outputs(instance, plan))
        status, _ = instance.call("doStep", k * H, H)
        if status != OK:
            raise AssertionError(f"fmi2DoStep at step {k} returned {status}: {instance.log[-3:]}")
    rows.append(_outputs(instance, plan))
    return np.array(rows)


def start_emulator_for(start_emulator, plan):
    """A fresh emulator for a CraneTestbed run (None for the other models)."""
    return start_emulator(settings=plan.emulator) if plan.emulator is not None else None


def instantiate_run_free(path, unzip_dir, name, plan, start_emulator):
    """One whole cycle: fmi2Instantiate ... fmi2FreeInstance; returns (rows, log)."""
    server = start_emulator_for(start_emulator, plan)
    try:
        instance = Instance(path, name, unzip_dir=unzip_dir)
        rows = exercise(instance, plan, server.address[1] if server else None)
        instance.free()
    finally:
        if server is not None:
            server.stop()
    return rows, instance.log


def _first_difference(rows, expected):
    differ = np.nonzero(np.any(rows != expected, axis=1))[0]
    if len(differ) == 0:
        return "no value differs; the bits of a zero's sign do"
    k = differ[0]
    return f"row {k}: {rows[k].tolist()} instead of {expected[k].tolist()}"


# --- the equations: what the first cycle must give ----------------------------------------------
def equations(model, plan):
    """The rows of ``exercise`` computed from the functions in crane/ (for the testbed, through
    the emulator's lockstep clock and encoders of 0.1 mm and 0.1 deg), for a set A."""
    s, steps = plan.start, len(plan.inputs)
    if model == "CranePlant":
        args = (s["M"], s["m"], s["l"], s["g"], s["F_r0"], s["epsilon"], s["k_r"])
        y, rows = (s["x0"], s["x_dot0"], s["theta0"], s["theta_dot0"]), []
        for k in range(steps + 1):
            rows.append((*y, friction_force(y[1], s["F_r0"], s["epsilon"], s["k_r"])))
            if k < steps:
                F_a = plan.inputs[k]["F_a"]
                y = advance(lambda z: state_derivative(z, F_a, *args), y, H, s["rel_tol"], s["rel_tol"], MAX_SUBSTEPS)[0]
        return np.array(rows)
    if model == "CraneTestbed":
        p, tol = plan.emulator.plant, plan.emulator.rel_tol
        args = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
        y, clock, rows = (0.0, 0.0, 0.0, 0.0), 0.0, []
        quantum_x, quantum_theta = 1e-4, math.radians(0.1)
        for k in range(steps + 1):
            x, x_dot, theta, theta_dot = y
            rows.append((round(x / quantum_x) * quantum_x, x_dot, round(theta / quantum_theta) * quantum_theta,
                         theta_dot, clock, 0, 0, protocol.RATES_VALID))
            if k < steps:
                F_a, duration = plan.inputs[k]["F_a"], (k + 1) * H - clock  # to the command's time
                y = advance(lambda z: state_derivative(z, F_a, *args), y, duration, tol, tol, MAX_SUBSTEPS)[0]
                clock += duration
        return np.array(rows, dtype=float)
    if model == "CraneController":
        def law(e_x, theta, x_dot, theta_dot):
            return proposed_force(e_x, theta, x_dot, theta_dot, s["k_p"], s["alpha"], s["kappa"], s["M"], s["m"],
                                  s["l"], s["g"], "arctan" if s["saturation"] == 2 else "tanh")
    else:
        def law(e_x, theta, x_dot, theta_dot):
            return energy_force(e_x, theta, x_dot, theta_dot, s["k_p"], s["k_d"], s["k_E"], s["k_v"], s["m"], s["l"],
                                s["g"])
    previous, rows = None, []  # previous: (x, theta, x_dot estimate, theta_dot estimate) at the last step
    for k in range(steps + 1):
        measured = plan.inputs[min(k, steps - 1)]  # the read after the last step sees the last inputs
        x, theta = measured["x"], measured["theta"]
        if not s["estimate_rates"]:
            rates = (measured["x_dot"], measured["theta_dot"])
        elif previous is None:
            rates = (0.0, 0.0)
        else:
            rates = (filtered_difference(x, previous[0], previous[2], H, s["f_c"]),
                     filtered_difference(theta, previous[1], previous[3], H, s["f_c"]))
        F = law(x - s["x_d"], theta, *rates)
        F_a = actuator_force(F, rates[0], s["friction_compensation"], s["F_r0"], s["epsilon"], s["k_r"],
                             s["F_a_limit"] if s["use_force_limit"] else None)
        rows.append((F_a, F))
        previous = (x, theta, *rates)
    return np.array(rows)


# --- the cycles, shared with bench/endurance.py -------------------------------------------------
def cycles(path, unzip_dir, plan, start_emulator, count=CYCLES):
    """``count`` instantiate/free cycles of set A; yields (cycle, rows, log) after each."""
    for cycle in range(count):
        rows, log = instantiate_run_free(path, unzip_dir, f"cycle{cycle}", plan, start_emulator)
        yield cycle, rows, log


def resets(path, unzip_dir, plans, start_emulator, count=RESETS):
    """One instance run with set A, then ``count`` times reset (in pairs after fmi2Terminate and
    straight from a completed step, so that each set meets each way) and run with B, A, B, ...;
    yields (cycle, set index, rows, the instance's log) after each run, cycle 0 before any reset."""
    instance = Instance(path, "reset", unzip_dir=unzip_dir)
    try:
        for cycle in range(count + 1):
            chosen = cycle % 2
            if cycle > 0:
                if (cycle // 2) % 2 == 0:
                    status, _ = instance.call("terminate")
                    if status != OK:
                        raise AssertionError(f"fmi2Terminate before reset {cycle} returned {status}: {instance.log[-3:]}")
                status, _ = instance.call("reset")
                if status != OK:
                    raise AssertionError(f"reset {cycle} returned {status}: {instance.log[-3:]}")
            server = start_emulator_for(start_emulator, plans[chosen])
            try:
                rows = exercise(instance, plans[chosen], server.address[1] if server else None)
            finally:
                if server is not None:
                    server.stop()
            yield cycle, chosen, rows, instance.log
    finally:
        instance.free()


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_1000_instantiate_free_cycles_give_the_first_cycles_outputs(fmus, model, start_emulator,
                                                                     descriptions_read_once):
    path, plan = fmus[model], EXERCISES[model][0]
    first = None
    for cycle, rows, log in cycles(path, scratch.fmu_folder(path), plan, start_emulator):
        assert not problems(log), f"cycle {cycle}: {problems(log)}"
        if first is None:
            first = rows
            np.testing.assert_allclose(first, equations(model, plan), rtol=1e-12, atol=1e-12)
            assert np.any(first[-1] != first[0])  # it moved: the cycles compare behaviour, not zeros
        assert rows.tobytes() == first.tobytes(), f"cycle {cycle}: {_first_difference(rows, first)}"


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_1000_resets_restore_start_values_and_state(fmus, model, start_emulator, descriptions_read_once):
    path, plans = fmus[model], EXERCISES[model]
    unzip_dir = scratch.fmu_folder(path)
    fresh = [instantiate_run_free(path, unzip_dir, "fresh", plan, start_emulator)[0] for plan in plans]
    assert np.any(fresh[0] != fresh[1])  # the two sets are told apart
    done = 0
    for cycle, chosen, rows, log in resets(path, unzip_dir, plans, start_emulator):
        assert not problems(log), f"after reset {cycle}: {problems(log)}"
        assert rows.tobytes() == fresh[chosen].tobytes(), \
            f"after reset {cycle} (set {'AB'[chosen]}): {_first_difference(rows, fresh[chosen])}"
        done = cycle
    assert done == RESETS


# --- one hour of moves ----------------------------------------------------------------------------
def square_wave(t, low=LOW, high=HIGH, half_period=MOVE):
    """Desired cart position [m]: ``high`` over the first half period, ``low`` over the next, and so
    on (the 1e-9 keeps t = k h at a switching time on the new side)."""
    return high if math.floor(t / half_period + 1e-9) % 2 == 0 else low


signals.register(square_wave)


def hour_system(fmus, stop_time=HOUR):
    """E1 with the built FMUs and x_d the square wave, for ``stop_time`` [s]."""
    system = scenario.load("e1-proposed", lambda source: str(fmus.get(source, source)))
    system.signals = [Signal("x_d", "function", {"function": f"{__name__}:square_wave"}, ["controller.x_d"])]
    system.stop_time = stop_time
    return system


def plain_loop(steps):
    """The master's Gauss-Seidel E1 loop in plain Python over the functions the FMUs wrap, as
    ``crane.closed_loop.proposed_loop`` with x_d(t_k) the square wave: the states at t_0 ...
    t_steps and the force held over each step."""
    p, gains = parameters.TESTBED, parameters.PROPOSED_TESTBED_GAINS
    plant = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])
    law = (gains["k_p"], gains["alpha"], gains["kappa"], p["M"], p["m"], p["l"], p["g"])
    states, forces = np.empty((steps + 1, 4)), np.empty(steps)
    y = states[0] = (0.0, 0.0, 0.0, 0.0)
    for k in range(steps):
        x, x_dot, theta, theta_dot = y
        F = proposed_force(x - square_wave(k * H), theta, x_dot, theta_dot, *law)
        F_a = forces[k] = actuator_force(F, x_dot, True, p["F_r0"], p["epsilon"], p["k_r"])
        y = states[k + 1] = advance(lambda z: state_derivative(z, F_a, *plant), y, H, 1e-10, 1e-10, MAX_SUBSTEPS)[0]
    return states, forces


@pytest.mark.slow
def test_one_hour_of_moves_equals_the_plain_loop_and_every_move_settles(fmus, tmp_path):
    system = hour_system(fmus)
    steps, per_move = int(round(HOUR / H)), int(round(MOVE / H))
    master = Master(system)
    columns = ["time", *master.columns()]
    # the plain loop runs on the other core meanwhile (a spawned process: no FMU in it)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        reference = pool.submit(plain_loop, steps)
        with CsvRecorder(tmp_path / "results.csv", master.columns()) as recorder:
            master.run(recorder)
        states, forces = reference.result()
    for name, unit in master.units.items():
        assert not [entry for entry in unit.log if entry[0] >= WARNING], name
    recorded = np.loadtxt(tmp_path / "results.csv", delimiter=",", skiprows=1)
    assert recorded.shape == (steps + 1, len(columns))
    time = recorded[:, columns.index("time")]
    assert np.array_equal(time, np.arange(steps + 1) * H)  # k h, never a running sum

    simulated = recorded[:, [columns.index(f"plant.{name}") for name in STATES]]
    differ = np.nonzero(np.any(simulated != states, axis=1))[0]
    assert len(differ) == 0, (f"{len(differ)} points differ from the plain loop, the first at t = {time[differ[0]]} s, "
                              f"by up to {np.max(np.abs(simulated - states)):.3g}")
    assert np.array_equal(recorded[:-1, columns.index("controller.F_a")], forces)
    first_move, _ = proposed_loop(parameters.TESTBED, parameters.PROPOSED_TESTBED_GAINS, HIGH, per_move, H,
                                  1e-10, MAX_SUBSTEPS)
    assert np.array_equal(states[:per_move + 1], np.array(first_move))

    moves = steps // per_move
    targets = np.array([HIGH if j % 2 == 0 else LOW for j in range(moves)])
    assert np.array_equal(recorded[:-1, columns.index("x_d")], np.repeat(targets, per_move))
    x = recorded[:, columns.index("plant.x")]
    ends = x[per_move::per_move]  # the position at the end of each move
    assert len(ends) == moves == 180
    misses = np.nonzero(np.abs(ends - targets) > PAPER_POSITION_ERROR)[0]
    assert len(misses) == 0, f"moves {misses.tolist()[:10]} end {np.abs(ends - targets)[misses][:10]} m from target"
    # and each move crossed the whole distance: it is not a crane at rest for an hour
    halfway = np.abs(x[:-1].reshape(moves, per_move) - (HIGH + LOW) / 2)
    assert np.all(np.min(halfway, axis=1) < 0.05)
