"""The status layer's own calls into the model (native/layers/model_calls.c): gets and sets of
Reals and steps go to the model object without pythonfmu's export library, and behave as
pythonfmu's calls do. The second implementation to compare with is pythonfmu itself, which a
worker process of the separate-process mode still goes through (tests/test_separate_process.py
shows their runs byte-equal)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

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
