"""The compiled stepping core (cosim/engine/core.py) gives the Python loop's rows to the bit.

Each run here is made twice, by the master's Python loop (``Master.run(compiled=False)``) and by
the core, and the two results.csv compared byte by byte: every scenario in both orderings, and C
FMUs of every type the core exchanges, with transformations, an FMU that ends the simulation
itself and one whose step fails. What the core does not do runs in the Python loop, for a reason
it names.
"""
import numpy as np
import pytest

from c_fmus import ALL_TYPES3, all_types_without_strings, c_fmu
from cosim import scenario
from cosim.engine import core, recording
from cosim.engine.master import Master, StepFailure
from cosim.engine.recording import CsvRecorder
from cosim.engine.transformations import Hop, Linear, Mapping
from cosim.paper import project_fmus
from cosim.system import Component, Connection, Signal, System


def both(system, tmp_path, algorithm="gauss-seidel", base_dir=scenario.SCENARIOS):
    """(the rows of the Python loop, the rows of the core, the two masters) as bytes."""
    found, masters = [], []
    for compiled in (False, True):
        master = Master(system, algorithm, base_dir=base_dir)
        path = tmp_path / f"{algorithm}-{compiled}.csv"
        with CsvRecorder(path, master.columns()) as recorder:
            master.run(recorder, compiled=compiled)
        found.append(path.read_bytes())
        masters.append(master)
        _kept_as_read(recorder, path)
    return found[0], found[1], masters


def _kept_as_read(recorder, path):
    """What the recorder kept of its rows is what reading its file back gives, to the bit; with a
    text column it keeps nothing, and the file is read."""
    kept, read = recorder.table(), recording.read(path)
    if kept is None:
        assert any(column.dtype.kind == "U" for column in read.values())
        return
    assert list(kept) == list(read)
    for name, column in read.items():
        assert column.tobytes() == np.ascontiguousarray(kept[name]).tobytes(), name


@pytest.fixture(scope="module")
def all_types2(tmp_path_factory):
    """tests/all_types without its String variables, so that the core runs it."""
    return all_types_without_strings(tmp_path_factory.mktemp("all-types-2"))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_every_scenario_gives_the_same_rows_in_the_core(tmp_path, algorithm):
    for name in scenario.names():
        system = scenario.load(name, project_fmus.resolver("2", log=lambda line: None))
        if system.annotations.get("hardware"):
            continue
        python, compiled, masters = both(system, tmp_path, algorithm)
        assert core.reason_not(masters[1], None, None) is None, name
        assert python == compiled, name


def test_the_fmi3_twins_give_the_same_rows_in_the_core(tmp_path):
    for name in ("e1-proposed", "g2-proposed", "g3-proposed"):
        system = scenario.load(name, project_fmus.resolver("3", log=lambda line: None))
        python, compiled, _ = both(system, tmp_path)
        assert python == compiled, name


def _pair(fmu, stop_time=0.5, a_parameters=None, connections=()):
    components = {"a": Component("a", str(fmu), dict(a_parameters or {})), "b": Component("b", str(fmu))}
    return System("pair", components, list(connections), [], stop_time, 0.005)


def test_integers_booleans_enumerations_and_linear_transformations_in_the_core(tmp_path, all_types2):
    linear = (Hop(Linear(2.0, 3.0)),)
    system = _pair(all_types2, a_parameters={"real_in": 1.5, "integer_in": 3, "choice_p": 2, "boolean_p": True},
                   connections=[Connection("a", "real_out", "b", "real_in", linear),
                                Connection("a", "integer_out", "b", "integer_in"),
                                Connection("a", "boolean_out", "b", "boolean_in"),
                                Connection("a", "choice_out", "b", "choice_in")])
    system.components["a"].parameters.pop("real_in")  # the signal drives it
    system.signals.append(Signal("drive", "function", {"function": "crane.signals:trajectory_44",
                                                       "arguments": {"x_final": 2.0, "rate": 8.33}}, ["a.real_in"]))
    for algorithm in ("gauss-seidel", "jacobi"):
        python, compiled, masters = both(system, tmp_path, algorithm)
        assert core.reason_not(masters[1], None, None) is None
        assert python == compiled, algorithm
    header, first = python.decode().splitlines()[:2]
    assert header.split(",")[0] == "time" and first.startswith("0.0,")


@pytest.mark.parametrize("stop_at", [0.25, 0.2525])
def test_an_fmu_that_ends_the_simulation_ends_the_core_as_the_loop(tmp_path, all_types2, stop_at):
    """At a point (fmi2OK, then fmi2Terminated) and within a step (fmi2Discard, then fmi2Terminated)."""
    system = _pair(all_types2, a_parameters={"stop_at": stop_at})
    for algorithm in ("gauss-seidel", "jacobi"):
        python, compiled, masters = both(system, tmp_path, algorithm)
        assert python == compiled and masters[0].ended == masters[1].ended == ("a", pytest.approx(stop_at))


def test_an_fmi3_fmu_that_ends_the_simulation_ends_the_core_as_the_loop(tmp_path):
    fmu = c_fmu(tmp_path, ALL_TYPES3, "AllTypes3")
    system = _pair(fmu, a_parameters={"stop_at": 0.25, "integer_in": 4, "boolean_p": True},
                   connections=[Connection("a", "real_out", "b", "real_in"),
                                Connection("a", "integer_out", "b", "integer_in"),
                                Connection("a", "boolean_out", "b", "boolean_in")])
    python, compiled, masters = both(system, tmp_path)
    assert core.reason_not(masters[1], None, None) is None
    assert python == compiled and masters[1].ended == ("a", pytest.approx(0.25))


def test_a_failed_step_stops_the_core_with_the_loops_message_and_rows(tmp_path, all_types2):
    system = _pair(all_types2, a_parameters={"discard_at": 0.1})
    messages, rows = [], []
    for compiled in (False, True):
        master = Master(system)
        path = tmp_path / f"{compiled}.csv"
        with CsvRecorder(path, master.columns()) as recorder:
            with pytest.raises(StepFailure) as failed:
                master.run(recorder, compiled=compiled)
        messages.append(str(failed.value))
        rows.append(path.read_bytes())
    assert messages[0] == messages[1] and "fmi2DoStep returned discard at step 20, t = 0.1 s" in messages[0]
    assert rows[0] == rows[1]


def test_what_the_core_does_not_do_runs_in_the_python_loop(tmp_path, all_types_fmu, all_types2):
    strings = Master(_pair(all_types_fmu))
    assert core.reason_not(strings, None, None) == "String variables"
    table = Master(_pair(all_types2, connections=[Connection("a", "integer_out", "b", "integer_in",
                                                             (Hop(Mapping("IntegerMappingTransformation", ((1, 2),))),))]))
    assert core.reason_not(table, None, None) == "table transformations"
    assert core.reason_not(Master(_pair(all_types2)), (3, print), None) == "FMU state saved or restored"
    python, compiled, _ = both(table.system, tmp_path)
    assert python == compiled

