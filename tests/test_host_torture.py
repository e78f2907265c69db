"""Issue 36, "An FMU never takes its host down": the torture matrix of tests/host_torture.py,
each case run in fresh processes of the C host tests/c_importer/torture.c (50 times, two at a
time; the valgrind case twice), with no crash (signal), no exit with an unexpected status, no
hang and each case ending as it specifies:

- two and four FMUs instantiated at once from threads (plain, self-contained, both mixed, FMI
  2.0 and 3.0 mixed, two builds of one model): all instantiate;
- four instances stepped at once from threads for 1000 steps: equal to a sequential run;
- instantiate/free cycles across four threads: all complete;
- orders (self-contained CranePlant and CraneTestbed either way round, plain after
  self-contained and the reverse): both instantiate, the plant steps afterwards;
- a self-contained FMU of another Python minor after ours: runs in a worker process of its own,
  with one warning naming both versions, and both step;
- instance names and String values holding %s%n%x, #r0#, "##", 10000 bytes and non-UTF-8
  bytes, then fmi2SetReal(NaN): the host's printf-formatting logger gets the name and prints it
  exactly as given (a name that is no UTF-8 may be refused instead);
- a broken encodings package on PYTHONPATH, a broken PYTHONHOME, GANTRY_CRANE_FMUS_PYTHON naming
  nothing: fmi2Instantiate returns NULL with one message naming the variable, in every round;
- unreadable resources (as the user nobody): an error status and a message;
- calls after dlclose and after the host's own Py_FinalizeEx: no crash;
- a stripped pythonfmu-export.so: an exit guard all the same, and valgrind finds no invalid
  access in the FMU's libraries at exit.

Python-version, valgrind, strip, setpriv and embedding cases are skipped with the reason where
the machine cannot run them. Building what the matrix needs (four kinds of FMUs, a venv of the
other Python) is done once for the module."""
import pytest

from host_torture import CASES, BuildFailed, Unavailable, Workshop, run_case


@pytest.fixture(scope="module")
def workshop(tmp_path_factory):
    made = Workshop(tmp_path_factory.mktemp("host-torture"))
    yield made
    made.close()


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_the_host_survives(case, workshop):
    try:
        tally = run_case(case, workshop, stop_after=3)  # a failing case need not run 50 times
    except Unavailable as reason:
        pytest.skip(str(reason))
    except BuildFailed as failure:
        pytest.fail(f"what {case.name} needs could not be built:\n{failure}", pytrace=False)
    assert tally.passed, tally.summary()
