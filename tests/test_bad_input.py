"""Bad input through fmpy: fmi2Error (fmi2Discard for a step that cannot be computed), a log
line that names the variable, the value and what is allowed, and an instance that survives."""
import math

import pytest
from fmpy import read_model_description

import build_fmus
from fmi_instance import DISCARD, ERROR, OK, Instance


@pytest.fixture
def controller(fmus):
    instance = Instance(fmus["CraneController"])
    yield instance
    instance.slave.freeInstance()


def _refusal(instance):
    errors = [message for status, _, message in instance.log if status == ERROR]
    assert errors, instance.log
    return errors[-1]


@pytest.mark.parametrize("name, value, allowed", [
    ("M", -1.0, "[0.01, 1e+06] kg"),
    ("M", 0.0, "[0.01, 1e+06] kg"),
    ("m", -2.5, "[0.001, 1e+06] kg"),
    ("l", 0.0, "[0.01, 1000] m"),
    ("epsilon", 0.0, "[1e-06, 10] m/s"),
    ("epsilon", -0.01, "[1e-06, 10] m/s"),
    ("k_r", 0.5, "[-100000, 0] N.s2/m2"),
    ("g", math.nan, "[0.1, 100] m/s2"),
    ("theta0", 4.0, "[-3.14159, 3.14159] rad"),
])
def test_plant_refuses_a_bad_parameter(plant, name, value, allowed):
    assert plant.set(**{name: value}) == ERROR
    message = _refusal(plant)
    assert f"{name} = {value!r} refused" in message and allowed in message
    assert "CranePlant 'instance'" in message
    plant.initialize()  # the instance still works
    assert plant.get(name) == float(plant.variables[name].start)  # and the bad value was not taken
    assert plant.call("doStep", 0.0, 0.005)[0] == OK


MODELS = tuple(build_fmus.MODELS)


def _settable(fmu):
    """The Real and Integer parameters and inputs of an FMU, as fmpy reads its modelDescription."""
    return [v for v in read_model_description(fmu).modelVariables
            if v.causality in ("parameter", "input") and v.type in ("Real", "Integer")]


@pytest.mark.parametrize("model", MODELS)
def test_every_declared_range_is_enforced_to_the_last_bit(fmus, model):
    """The XML's min and max are the truth: each bound is taken, the next number beyond it is
    refused, and every Real refuses NaN and the infinities."""
    instance = Instance(fmus[model])
    checked = 0
    for variable in _settable(fmus[model]):
        number = float if variable.type == "Real" else int
        beyond = {"Real": lambda bound, way: math.nextafter(bound, way * math.inf),
                  "Integer": lambda bound, way: bound + way}[variable.type]
        for bound, way in ((variable.min, -1), (variable.max, 1)):
            if bound is None:
                continue
            assert instance.set(**{variable.name: number(bound)}) == OK, (variable.name, bound)
            outside = beyond(number(bound), way)
            assert instance.set(**{variable.name: outside}) == ERROR, (variable.name, outside)
            assert f"{variable.name} = {outside!r} refused" in _refusal(instance)
            checked += 1
        if variable.type == "Real":
            for value in (math.nan, math.inf, -math.inf):
                assert instance.set(**{variable.name: value}) == ERROR, (variable.name, value)
                assert f"{variable.name} = {value!r} refused" in _refusal(instance)
    assert checked >= 4
    instance.slave.freeInstance()


@pytest.mark.parametrize("name, value", [("alpha", 0.0), ("alpha", -1.0), ("k_p", math.inf), ("kappa", math.nan),
                                         ("M", -6.5), ("f_c", 0.0)])
def test_controller_refuses_a_bad_parameter(controller, name, value):
    assert controller.set(**{name: value}) == ERROR
    assert f"{name} = {value!r} refused" in _refusal(controller)


@pytest.mark.parametrize("name, value", [("x", math.inf), ("theta", math.nan), ("x_d", -math.inf)])
def test_controller_refuses_a_non_finite_input(controller, name, value):
    controller.initialize()
    assert controller.set(**{name: value}) == ERROR
    assert f"{name} = {value!r} refused" in _refusal(controller)
    assert "a finite number" in _refusal(controller)
    assert math.isfinite(controller.get("F_a"))


@pytest.mark.parametrize("model, inputs, named", [
    ("CraneController", {"x_dot": 1e308, "theta_dot": -1e308}, "x_dot = 1e+308 m/s"),  # the damping overflows
    ("EnergyController", {"x": 1e308, "x_d": -1e308}, "x = 1e+308 m"),  # e_x = x - x_d overflows
])
def test_a_law_that_overflows_on_absurd_inputs_says_so(fmus, model, inputs, named):
    """Finite inputs that no crane gives, where a law is not finite."""
    instance = Instance(fmus[model])
    instance.initialize()
    assert instance.set(**inputs) == OK
    assert instance.call("getReal", [instance.vr["F_a"]])[0] == ERROR
    assert "the law gives F_a = " in _refusal(instance)
    assert named in _refusal(instance) and "far outside any crane's range" in _refusal(instance)
    assert instance.set(**{name: 0.0 for name in inputs}) == OK  # back to a crane's inputs
    assert math.isfinite(instance.get("F_a"))
    instance.slave.freeInstance()


def test_plant_refuses_a_non_finite_force(plant):
    plant.initialize()
    assert plant.set(F_a=math.nan) == ERROR
    assert "F_a = nan refused" in _refusal(plant)


def test_refusals_are_logged_even_with_logging_off(fmus):
    instance = Instance(fmus["CranePlant"], logging_on=False)
    assert instance.set(M=-1.0) == ERROR
    assert len(instance.log) == 1 and instance.log[0][0] == ERROR
    instance.slave.freeInstance()


def test_an_enumeration_out_of_range(controller):
    assert controller.set(saturation=3) == ERROR
    assert "saturation = 3 refused" in _refusal(controller)
    assert "1 (tanh), 2 (arctan)" in _refusal(controller)


def test_an_output_cannot_be_set(controller):
    assert controller.set(F_a=1.0) == ERROR
    assert "F_a is an output; it cannot be set" in _refusal(controller)


def test_a_fixed_parameter_cannot_be_set_after_initialization(plant, controller):
    plant.initialize()
    assert plant.set(M=7.0) == ERROR
    assert "M is a fixed parameter" in _refusal(plant) and "not in step mode" in _refusal(plant)
    controller.initialize()
    assert controller.set(k_p=3.0) == OK  # gains are tunable


def test_unknown_value_reference_and_wrong_type(plant):
    assert plant.call("setReal", [999], [1.0])[0] == ERROR
    assert "value reference 999 is unknown" in _refusal(plant)
    assert plant.call("getReal", [999])[0] == ERROR
    assert plant.call("setBoolean", [plant.vr["M"]], [True])[0] == ERROR
    assert "M (value reference" in _refusal(plant) and "is of type Real, not Boolean" in _refusal(plant)


def test_a_step_that_cannot_be_computed_is_discarded(plant):
    plant.initialize()
    assert plant.set(F_a=1e306) == OK
    status, _ = plant.call("doStep", 0.0, 0.005)
    assert status == DISCARD
    message = [m for s, _, m in plant.log if s == DISCARD][-1]
    assert "step from t = 0 s over 0.005 s cannot be computed" in message
    assert plant.get("x") == 0.0  # the state before the step is kept (what may follow: test_call_sequence.py)


def test_a_bad_cross_parameter_combination_in_the_energy_controller(fmus):
    """k_E + k_v appears as a divisor of (43): both have positive lower bounds."""
    instance = Instance(fmus["EnergyController"])
    assert instance.set(k_E=0.0) == ERROR
    assert "k_E = 0.0 refused" in _refusal(instance)
    instance.slave.freeInstance()
