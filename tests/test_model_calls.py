"""The status layer's own calls into the model (native/layers/model_calls.c): gets and sets of
Reals and steps go to the model object without pythonfmu's export library, and behave as
pythonfmu's calls do. The second implementation to compare with is pythonfmu itself, which a
worker process of the separate-process mode still goes through (tests/test_separate_process.py
shows their runs byte-equal)."""
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from fmi_instance import Unit

VARIABLE = "GANTRY_CRANE_FMUS_SEPARATE_PROCESS"


#: the Python host of tests/misbehaving/ (fmpy), set to raise from t = 0.01 s
DRIVER = Path(__file__).parent / "misbehaving" / "driver.py"


def _drive(misbehaving, separate, fmi="2"):
    folder, guid, vr = misbehaving
    from misbehaving.models import WAYS
    done = subprocess.run([sys.executable, DRIVER, folder, guid, str(vr["how"]), str(WAYS.index("raise") + 1),
                           str(vr["y"]), fmi], capture_output=True, text=True, env={**os.environ, VARIABLE: separate},
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.splitlines()


FATAL = ("Fatal py exception encountered: [doStep] PyObject_CallMethod",
         "RuntimeError(\"a bug of the model's at t = 0.01 s\")")


def test_the_layer_takes_the_model_object_in_this_process_and_not_in_a_worker(misbehaving):
    assert "handed over: True" in _drive(misbehaving, "0")
    assert "handed over: True" not in _drive(misbehaving, "1")  # the worker's Python is not the host's


@pytest.mark.parametrize("separate", ["0", "1"], ids=["in-process", "worker"])
def test_a_model_that_raises_ends_its_instance_with_pythonfmus_fatal_message(misbehaving, separate):
    """Steps 0 and 1 reach y; step 2 raises: Fatal, with pythonfmu's message (its first line, then
    the exception's repr), and step 3 is refused (Error in the host's process, Fatal for a
    worker's, as the status layers answer after a Fatal); the host frees it and lives."""
    lines = _drive(misbehaving, separate)
    steps = [line for line in lines if line.startswith(("step ", "y ", "alive"))]
    refused = "step 3 status 3" if separate == "0" else "step 3 status 4"
    assert steps[:-1] == ["step 0 ok", "y 0 0.005", "step 1 ok", "y 1 0.01", "step 2 status 4", refused], lines
    assert steps[-1].startswith("alive "), lines
    fatal = next(i for i, line in enumerate(lines) if FATAL[0] in line)
    # pythonfmu 0.7 releases the model before it reads the exception, and says "unknown error";
    # the layer says what was raised
    assert lines[fatal + 1] == (FATAL[1] if separate == "0" else "unknown error"), lines


def test_in_process_the_models_messages_before_it_raised_are_not_lost(misbehaving):
    """pythonfmu drops the messages the model queued before an exception; the layer passes them
    on first, then the exception."""
    lines = _drive(misbehaving, "0")
    warned = next(i for i, line in enumerate(lines) if "about to raise at t = 0.01 s" in line)
    assert warned < next(i for i, line in enumerate(lines) if FATAL[0] in line), lines


def test_an_fmi3_model_that_raises_ends_its_instance_with_pythonfmu3s_fatal_message(misbehaving3):
    """The FMI 3.0 layer's own calls: the same steps, then fmi3Fatal (4) with pythonfmu3's first
    line and the exception's repr, after the model's warning; the host frees it and lives."""
    lines = _drive(misbehaving3, "0", fmi="3")
    assert "handed over: True" in lines
    steps = [line for line in lines if line.startswith(("step ", "y ", "alive"))]
    assert steps[:5] == ["step 0 ok", "y 0 0.005", "step 1 ok", "y 1 0.01", "step 2 status 4"], lines
    assert steps[5].startswith("step 3 status ") and steps[-1].startswith("alive "), lines
    fatal = next(i for i, line in enumerate(lines) if FATAL[0] in line)
    assert lines[fatal + 1] == FATAL[1], lines
    assert next(i for i, line in enumerate(lines) if "about to raise at t = 0.01 s" in line) < fatal


# --- plans: the gets and sets of Reals the layer carries out itself ----------------------------
def _packed(unit, module):
    """The module ``module`` (e.g. fmu_framework.fmi2) of the FMU of ``unit``, as its
    instantiation imported it into this process."""
    entry = (Path(unit.slave.unzipDirectory) / "resources" / "slavemodule.txt").read_text().strip()
    return sys.modules[f"{entry.removesuffix('_entry')}.{module}"]


def _counted_unit(built, model, monkeypatch):
    """A Unit of ``model`` whose slave's getter and setter of Reals count their calls: {name: count}."""
    first = Unit(built[model], "first")  # imports the FMU's modules into this process
    slave = _packed(first, f"fmu_framework.fmi{first.fmi}")
    slave = slave.Fmi2Slave if first.fmi == "2" else slave.Fmi3Slave
    first.slave.freeInstance()
    names = ("get_real", "set_real") if first.fmi == "2" else ("get_float64", "set_float64")
    counts = dict.fromkeys(("get", "set"), 0)
    for access, name in zip(counts, names):
        def counting(self, *args, _method=getattr(slave, name), _access=access):
            counts[_access] += 1
            return _method(self, *args)
        monkeypatch.setattr(slave, name, counting)
    return Unit(built[model], "counted"), counts  # its methods bound by the layer after the patch


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_repeated_gets_and_sets_are_answered_by_the_layer_and_refusals_by_the_model(fmus, fmus3, fmi, monkeypatch):
    """The first get or set of a list of references goes to the model's methods, which plan it;
    the next ones the layer answers from the plan. A value out of the plan's bounds (NaN among
    them) and a set in another mode go to the model again, which refuses them with its message.
    The values reach the model: the states after ten steps are those of the plant's equations
    integrated here."""
    from crane import parameters
    from crane.integrate import advance
    from crane.plant import state_derivative
    plant, calls = _counted_unit(fmus if fmi == "2" else fmus3, "CranePlant", monkeypatch)
    for _ in range(3):
        plant.set(M=7.0)
    assert calls == {"get": 0, "set": 1}
    setter = "setReal" if fmi == "2" else "setFloat64"
    assert "M = nan refused" in plant.refused(setter, [plant.vr["M"]], [math.nan])
    assert "M = 1000001.0 refused" in plant.refused(setter, [plant.vr["M"]], [1e6 + 1])
    assert calls == {"get": 0, "set": 3}
    plant.start()  # (FMI 3.0's layer sets the start time through the setter)
    made = calls["set"]
    refusal = plant.refused(setter, [plant.vr["M"]], [7.5])  # planned in instantiated mode only
    assert "M is a fixed parameter" in refusal and "not in step mode" in refusal
    for _ in range(3):
        assert plant.get("M") == [7.0]
    assert calls == {"get": 1, "set": made + 1}
    p = {**parameters.TESTBED, "M": 7.0}
    y = (0.0, 0.0, 0.0, 0.0)
    for k in range(10):
        plant.set(F_a=1.0 + k)
        plant.step(k)
        y = advance(lambda z: state_derivative(z, 1.0 + k, p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"],
                                               p["k_r"]), y, 0.005, 1e-10, 1e-10, 20000)[0]
        assert plant.get("x", "x_dot", "theta", "theta_dot") == list(y)
    assert calls == {"get": 2, "set": made + 2}
    plant.slave.freeInstance()


def _operations(seed, count=400):
    """A seeded sequence of what an importer does with a controller: sets of its inputs (now and
    then a value it must refuse), gets of its outputs, steps, and saving its FMU state and going
    back to the last one saved."""
    import random
    draw = random.Random(seed)
    inputs, outputs = ("x", "x_dot", "theta", "theta_dot", "x_d"), ("F_a", "F", "x", "theta")
    for k in range(count):
        kind = draw.random()
        if kind < 0.45:
            names = draw.sample(inputs, draw.randint(1, 3))
            values = [draw.choice((math.nan, math.inf, 2e4)) if draw.random() < 0.05 else draw.uniform(-2, 2)
                      for _ in names]
            yield "set", names, values
        elif kind < 0.8:
            yield "get", draw.sample(outputs, draw.randint(1, 3)), None
        elif kind < 0.85:
            yield "save" if kind < 0.825 else "restore", None, None
        else:
            yield "step", None, None


#: bytes of a serialized FMU state before the model's text (docs/importing.md, "FMU state")
_HEADER = 200


def _state_now(fmu, direct):
    """The FMU's state now, whose model text (serialized) is the model class's snapshot."""
    fmi3 = fmu.fmi == "3"
    state = fmu.slave.getFMUState() if fmi3 else fmu.slave.getFMUstate()
    data = bytes(fmu.slave.serializeFMUState(state) if fmi3 else fmu.slave.serializeFMUstate(state))
    assert data[_HEADER:-4].decode() == direct.snapshot()
    return state


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_the_layers_plans_answer_every_call_as_the_model_classes_do(fmus, fmus3, fmi):
    """Two implementations of the same calls: the FMU through fmpy (the layer's plans, the model's
    methods where there is none) and the model class in this process called directly (its own
    plans and checks). A seeded mix of sets, refusals, gets, steps and FMU states saved and gone
    back to gives the same statuses, values to the bit, messages and states."""
    from fmu_controller.crane_controller import CraneController
    from fmu_framework.model import fmu_class
    if fmi == "2":
        from fmu_framework.fmi2 import Fmi2Slave as Slave
    else:
        from fmu_framework.fmi3 import Fmi3Slave as Slave
    fmu = Unit((fmus if fmi == "2" else fmus3)["CraneController"], "controller")
    direct = fmu_class(CraneController, Slave)(instance_name="controller")
    refs = fmu.vr
    get, put = (fmu.slave.getReal, fmu.slave.setReal) if fmi == "2" else (fmu.slave.getFloat64, fmu.slave.setFloat64)
    direct_get, direct_put = ((direct.get_real, direct.set_real) if fmi == "2"
                              else (direct.get_float64, direct.set_float64))
    fmu.start()
    direct.enter_initialization_mode()
    direct.exit_initialization_mode()
    k, saved, restored = 0, [], 0
    for operation, names, values in _operations(seed=int(fmi)):
        if operation == "set":
            before = len(fmu.log)
            try:
                put([refs[n] for n in names], values)
                status = 0
            except FMICallException as failure:
                status = failure.status
            direct.log_queue.clear()
            direct_put([refs[n] for n in names], values)
            said = [message.msg for message in direct.log_queue]
            assert (status, fmu.log[before:]) == ((3, said) if said else (0, [])), (names, values)
        elif operation == "get":
            assert list(get([refs[n] for n in names])) == direct_get([refs[n] for n in names]), names
        elif operation == "save":  # the layer takes the state itself (Model.native_state), the class by captured
            saved.append((_state_now(fmu, direct), direct.captured("get"), k))
        elif operation == "restore" and saved:
            state, captured, k = saved[-1]
            fmu.slave.setFMUState(state) if fmi == "3" else fmu.slave.setFMUstate(state)
            direct.applied(captured)
            restored += 1
            _state_now(fmu, direct)  # every value given back, as the class's applied gives it back
        elif operation == "step":
            fmu.step(k)
            direct.do_step(k * 0.005, 0.005)
            k += 1
    assert k > 20 and len(saved) > 3 and restored > 3
    fmu.slave.freeInstance()
