"""FMI call sequences: every function is answered in the states the FMI 2.0.4 co-simulation state
machine (section 4.2.4) allows it, and refused elsewhere with fmi2Error, a log line that names
the function, the state and the states that allow it, and no change of state; as the Reference
FMUs check them. Also the arguments a call sequence check cannot see: NULL arrays, steps that
do not start where the last one ended, another build's GUID, functions the FMU declares it
lacks, and a model exception (fmi2Fatal) that must not take the host process with it."""
import ctypes
import gc
from pathlib import Path

import pytest

from fmi_instance import DISCARD, ERROR, FATAL, OK, Instance, faulty_copy

LAST_SUCCESSFUL_TIME, TERMINATED_STATUS = 2, 3  # fmi2StatusKind
H = 0.005

#: the states of FMI 2.0.4's co-simulation state machine, and the calls that lead there from
#: fmi2Instantiate (the plant's F_a = 1e306 makes its step fail: fmi2Discard)
STATES = {
    "instantiated": [],
    "initializationMode": ["enter"],
    "stepComplete": ["enter", "exit"],
    "stepFailed": ["enter", "exit", "overload", "step"],
    "terminated": ["enter", "exit", "terminate"],
}
#: the states in which the standard's table allows each function (co-simulation, no FMU state)
ALLOWED = {
    "setup": {"instantiated"},
    "enter": {"instantiated"},
    "exit": {"initializationMode"},
    "step": {"stepComplete"},
    "terminate": {"stepComplete", "stepFailed"},
    "get": {"initializationMode", "stepComplete", "stepFailed", "terminated"},
    "set": {"instantiated", "initializationMode", "stepComplete"},
    "status": {"stepComplete", "stepFailed", "terminated"},
    "reset": set(STATES),
}
#: a call that is legal in each state and tells which state the instance is in
PROBE = {
    "instantiated": "setup",
    "initializationMode": "exit",
    "stepComplete": "step",
    "stepFailed": "terminate",
    "terminated": "get",
}


def _call(instance, name):
    """One FMI call by its short name; returns its status."""
    vr = instance.vr
    calls = {
        "setup": lambda: instance.call("setupExperiment", None, 0.0),
        "enter": lambda: instance.call("enterInitializationMode"),
        "exit": lambda: instance.call("exitInitializationMode"),
        "overload": lambda: instance.call("setReal", [vr["F_a"]], [1e306]),
        "step": lambda: instance.call("doStep", 0.0, H),
        "terminate": lambda: instance.call("terminate"),
        "get": lambda: instance.call("getReal", [vr["x"]]),
        "set": lambda: instance.call("setReal", [vr["F_a"]], [1.0]),
        "status": lambda: instance.call("getRealStatus", LAST_SUCCESSFUL_TIME),
        "reset": lambda: instance.call("reset"),
    }
    return calls[name]()[0]


def _errors(instance):
    return [message for status, _, message in instance.log if status == ERROR]


@pytest.mark.parametrize("function", list(ALLOWED))
@pytest.mark.parametrize("state", list(STATES))
def test_each_function_in_each_state(plant, state, function):
    for name in STATES[state]:
        assert _call(plant, name) in (OK, DISCARD)
    plant.log.clear()
    status = _call(plant, function)
    if state in ALLOWED[function]:
        assert status == OK, plant.log
        assert not _errors(plant)
        return
    assert status == ERROR
    [message] = _errors(plant)
    assert message.startswith("CranePlant 'instance': fmi2")
    assert f"illegal call sequence: the instance is in state {state}" in message
    allowed = sorted(ALLOWED[function], key=list(STATES).index)
    named = f"state {allowed[0]}" if len(allowed) == 1 else f"states {', '.join(allowed[:-1])} or {allowed[-1]}"
    assert message.endswith(f"is allowed only in {named}")
    assert _call(plant, PROBE[state]) == OK  # the refused call changed nothing


def test_a_step_must_start_where_the_last_one_ended(plant):
    plant.initialize(start_time=1.0)
    assert plant.call("doStep", 0.0, H)[0] == ERROR
    assert ("the step starts at t = 0 s, but the instance is at t = 1 s (the start time, or the end of the "
            "last step): a step must start where the last one ended") in _errors(plant)[-1]
    assert plant.call("doStep", 1.0, H)[0] == OK
    assert plant.call("doStep", 1.0, H)[0] == ERROR  # a repeated step
    assert "the instance is at t = 1.005 s" in _errors(plant)[-1]
    assert plant.call("doStep", 1.0 + 2 * H, H)[0] == ERROR  # a skipped step
    # the importer's own arithmetic: t_k = k h and t_(k-1) + h differ in the last bits
    for k in range(2, 400):
        assert plant.call("doStep", 1.0 + (k - 1) * H, H)[0] == OK
    assert plant.slave.getRealStatus(LAST_SUCCESSFUL_TIME) == pytest.approx(1.0 + 399 * H, abs=1e-12)


@pytest.mark.parametrize("size", [0.0, -H, float("nan"), float("inf")])
def test_a_step_size_that_is_not_a_finite_positive_number(plant, size):
    plant.initialize()
    assert plant.call("doStep", 0.0, size)[0] == ERROR
    assert f"the communication step size is {size:g} s; it must be a finite number > 0 s" in _errors(plant)[-1]
    assert plant.call("doStep", 0.0, H)[0] == OK


def test_after_a_discarded_step_the_instance_can_be_read_terminated_or_reset(plant):
    plant.initialize()
    assert plant.call("doStep", 0.0, H)[0] == OK
    assert plant.set(F_a=1e306) == OK
    assert plant.call("doStep", H, H)[0] == DISCARD
    assert plant.slave.getRealStatus(LAST_SUCCESSFUL_TIME) == H  # the step that failed started there
    assert plant.call("doStep", H, H)[0] == ERROR  # the standard allows no further step
    assert "in state stepFailed (the last fmi2DoStep returned fmi2Discard)" in _errors(plant)[-1]
    assert plant.call("reset")[0] == OK
    plant.initialize()
    assert plant.call("doStep", 0.0, H)[0] == OK


def test_the_status_functions(plant):
    plant.initialize()
    assert plant.call("doStep", 0.0, H)[0] == OK
    assert plant.slave.getRealStatus(LAST_SUCCESSFUL_TIME) == H
    assert not plant.slave.getBooleanStatus(TERMINATED_STATUS)  # the FMU never asks to end the simulation
    assert plant.call("getStatus", 0)[0] == DISCARD  # fmi2DoStepStatus: no step is ever pending


@pytest.mark.parametrize("function, args, declared", [
    ("getDirectionalDerivative", ([5], [0], [1.0]), 'providesDirectionalDerivative="false"'),
    ("setRealInputDerivatives", ([0], [1], [1.0]), 'canInterpolateInputs="false"'),
    ("getRealOutputDerivatives", ([5], [1]), 'maxOutputDerivativeOrder="0"'),
    ("cancelStep", (), "fmi2DoStep never returns fmi2Pending"),
])
def test_a_function_the_fmu_declares_it_lacks(plant, function, args, declared):
    plant.initialize()
    assert plant.call(function, *args)[0] == ERROR
    assert f"fmi2{function[0].upper()}{function[1:]}: not supported: " in _errors(plant)[-1]
    assert declared in _errors(plant)[-1]
    assert plant.call("doStep", 0.0, H)[0] == OK


def _native(instance, function):
    """The FMU's own function, through a handle of our own (fmpy's raises on a bad status)."""
    native = getattr(ctypes.CDLL(instance.slave.dll._name), function)
    native.restype = ctypes.c_int
    return native


@pytest.mark.parametrize("function", ["fmi2GetReal", "fmi2SetReal"])
def test_null_arrays(plant, function):
    plant.initialize()
    native = _native(plant, function)
    component = ctypes.c_void_p(plant.slave.component)
    values = (ctypes.c_double * 1)()
    references = (ctypes.c_uint * 1)(plant.vr["F_a"])
    assert native(component, None, ctypes.c_size_t(1), values) == ERROR
    assert f"{function}: vr is NULL with nvr = 1" in _errors(plant)[-1]
    assert native(component, references, ctypes.c_size_t(1), None) == ERROR
    assert f"{function}: value is NULL with nvr = 1" in _errors(plant)[-1]
    assert native(component, None, ctypes.c_size_t(0), None) == OK  # nothing asked, nothing wrong


def _instantiate(fmu, guid, fmu_type):
    """fmi2Instantiate called with the given GUID and type; returns (component, log)."""
    instance = Instance(fmu, "probe")  # a loaded library and its logger
    instance.log.clear()
    native = ctypes.CDLL(instance.slave.dll._name).fmi2Instantiate
    native.restype = ctypes.c_void_p
    component = native(b"other", fmu_type, guid.encode(), Path(instance.unzip_dir, "resources").as_uri().encode(),
                       ctypes.byref(instance.callbacks), 0, 0)
    instance.slave.freeInstance()
    return component, instance.log


def test_the_guid_of_another_build_is_refused(fmus):
    component, log = _instantiate(fmus["CranePlant"], "00000000-0000-0000-0000-000000000000", 1)
    assert component is None
    [(status, _, message)] = log
    assert status == ERROR
    assert message.startswith("CranePlant 'other': fmi2Instantiate: the GUID is not this FMU's")
    assert "import the FMU again" in message and "GUID given: 00000000-0000-0000-0000-000000000000" in message


def test_model_exchange_is_refused(fmus):
    guid = Instance(fmus["CraneController"]).description.guid
    component, log = _instantiate(fmus["CraneController"], guid, 0)
    assert component is None
    assert "this FMU supports co-simulation only; fmuType must be fmi2CoSimulation (1)" in log[-1][2]


def test_a_model_exception_ends_the_instance_but_not_the_host(fmus, tmp_path):
    """pythonfmu answers an exception with fmi2Fatal and releases the Python object; a further
    call would crash the process. The layer refuses every call but fmi2FreeInstance."""
    instance = Instance(faulty_copy(fmus["CranePlant"], tmp_path))
    instance.initialize()
    for k in range(100):
        assert instance.call("doStep", k * H, H)[0] == OK
    assert instance.call("doStep", 100 * H, H)[0] == FATAL
    fatal = [message for status, _, message in instance.log if status == FATAL]
    assert "RuntimeError('injected fault')" in fatal[0]
    assert fatal[-1] == ("CranePlant 'instance': fmi2DoStep ended the instance with fmi2Fatal (the model's "
                         "exception is above); free it (fmi2FreeInstance) and instantiate the FMU anew")
    for function, args in [("getReal", ([instance.vr["x"]],)), ("setReal", ([instance.vr["F_a"]], [0.0])),
                           ("doStep", (100 * H, H)), ("terminate", ()), ("reset", ())]:
        assert instance.call(function, *args)[0] == ERROR
        assert "an earlier call ended with fmi2Fatal (see the log); only fmi2FreeInstance can be called now" in \
            _errors(instance)[-1]
    instance.slave.freeInstance()
    gc.collect()  # a double release of pythonfmu's Python objects would crash here
    plant = Instance(fmus["CranePlant"])  # the real plant, in the same process, is unaffected
    plant.initialize()
    assert plant.call("doStep", 0.0, H)[0] == OK
    plant.free()
