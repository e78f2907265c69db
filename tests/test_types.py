"""Every FMI 2.0 type through the master, with tests/all_types (a C FMU of the kind a vendor ships:
a port and a parameter of each type, an end of its own): connections, constant, CSV and function
signals, parameters, results.csv; the simulation an FMU ends itself; the refusals by SSP 1.0's
rules; a vendor plant with a Boolean input and an Integer output swapped in through its map file.
Results are checked against the FMU's closed form, chained twice, in both orderings, and against
fmpy."""
import csv
import json
import math
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import VENDOR
from cosim.engine import recording, signals
from cosim.paper import runner
from cosim import scenario
from cosim.paper.runner import RunFailed
from cosim.system import ConfigurationError
from cosim_helpers import cosim, signal_package

H = 0.005
#: the scenarios' function signals are in this module, registered as an installed package would
#: for the commands (imported from tests/) and by ``signals.register`` for this process
HERE_IMPORTABLE = signal_package(tempfile.mkdtemp(prefix="test-signals-"),
                                 ["test_types:boolean_wave", "test_types:choice_cycle"], [Path(__file__).parent])
CHOICES = 3


# --- signals of time, imported by the scenarios below as "test_types:..." --------------------------
def boolean_wave(t):
    """True for 0.2 s, false for 0.2 s."""
    return (t + 1e-9) % 0.4 < 0.2


def choice_cycle(t):
    """1, 2, 3, 1, ... changing every 0.1 s (an Enumeration's values)."""
    return int((t + 1e-9) // 0.1) % CHOICES + 1


signals.register(boolean_wave, "test_types:boolean_wave")
signals.register(choice_cycle, "test_types:choice_cycle")


def _ramp(t):
    return 2.0 * t  # the CSV of real_in: 0 at 0 s, 4 at 2 s, linear


def _steps(t):
    return 1 if t < 0.5 else (5 if t < 1.0 else -2)  # the CSV of integer_in, held


def _rotate(choice, by):
    return (choice - 1 + by) % CHOICES + 1


def _outputs(real, integer, boolean, string, choice, p):
    """AllTypes' closed form (tests/all_types/all_types.c) for inputs and parameters ``p``."""
    return (p["real_p"] * real, integer + p["integer_p"], boolean != p["boolean_p"], p["string_p"] + string,
            _rotate(choice, p["choice_p"] - 1))


A = {"real_p": 2.0, "integer_p": 3, "boolean_p": True, "string_p": "a-", "choice_p": 2}
B = {"real_p": 0.5, "integer_p": -1, "boolean_p": False, "string_p": "b-", "choice_p": 3}
PORTS = ("real", "integer", "boolean", "string", "choice")


def _system(tmp_path, fmu, stop_time=2.0, a_extra="", body_extra=""):
    (tmp_path / "real.csv").write_text("time,value\n0,0\n2,4\n")
    (tmp_path / "integer.csv").write_text("time,value\n0,1\n0.5,5\n1,-2\n")
    links = ", ".join(f'"a.{name}_out -> b.{name}_in"' for name in PORTS)
    path = tmp_path / "types.toml"
    path.write_text(f'''
description = "every FMI 2.0 type, chained twice"
stop_time = {stop_time}
step = {H}
connections = [{links}]
{body_extra}
[components.a]
fmu = "{fmu}"
parameters = {{ real_p = 2.0, integer_p = 3, boolean_p = true, string_p = "a-", choice_p = "two"{a_extra} }}
[components.b]
fmu = "{fmu}"
parameters = {{ real_p = 0.5, integer_p = -1, boolean_p = false, string_p = "b-", choice_p = 3 }}
[signals.real]
kind = "csv"
file = "real.csv"
column = "value"
targets = ["a.real_in"]
[signals.integer]
kind = "csv"
file = "integer.csv"
column = "value"
targets = ["a.integer_in"]
[signals.boolean]
kind = "function"
function = "test_types:boolean_wave"
targets = ["a.boolean_in"]
[signals.string]
kind = "constant"
value = "in"
targets = ["a.string_in"]
[signals.choice]
kind = "function"
function = "test_types:choice_cycle"
targets = ["a.choice_in"]
''')
    return path


def _run(tmp_path, fmu, algorithm="gauss-seidel", **options):
    path = _system(tmp_path, fmu, **options)
    summary = runner.run(scenario.load(path), tmp_path / "out", algorithm, base_dir=tmp_path, plot=False)
    return recording.read(tmp_path / "out" / "results.csv"), summary


def _columns(results, component):
    return [results[f"{component}.{name}_out"] for name in PORTS]


def test_every_type_chained_twice_under_gauss_seidel_is_the_closed_form(tmp_path, all_types_fmu):
    results, _ = _run(tmp_path, all_types_fmu)
    t = results["time"]
    assert len(t) == 401
    signals = [(_ramp(s), _steps(s), boolean_wave(s), "in", choice_cycle(s)) for s in t]
    a = [_outputs(*inputs, A) for inputs in signals]
    b = [_outputs(*outputs, B) for outputs in a]
    for expected, component in ((a, "a"), (b, "b")):
        real, integer, boolean, string, choice = _columns(results, component)
        assert np.max(np.abs(real - [row[0] for row in expected])) < 1e-12
        assert integer.tolist() == [row[1] for row in expected]
        assert boolean.tolist() == [float(row[2]) for row in expected]  # 1 or 0 in results.csv
        assert string.tolist() == [row[3] for row in expected]
        assert choice.tolist() == [row[4] for row in expected]
    assert results["a.time_out"][-1] == pytest.approx(2.0)


def test_under_jacobi_each_link_answers_a_step_late(tmp_path, all_types_fmu):
    """Outputs are read after each step, from the inputs of the point before: a's at t_k come
    from the signals at t_(k-1), b's from a's at t_(k-1)."""
    results, _ = _run(tmp_path, all_types_fmu, "jacobi")
    t = results["time"]
    signals = [(_ramp(s), _steps(s), boolean_wave(s), "in", choice_cycle(s)) for s in t]
    a = [_outputs(*signals[max(k - 1, 0)], A) for k in range(len(t))]
    start = (0.0, 0, False, "", 1)  # b's inputs before any exchange: their start values
    b = [_outputs(*(a[k - 1] if k > 0 else start), B) for k in range(len(t))]
    for expected, component in ((a, "a"), (b, "b")):
        real, integer, boolean, string, choice = _columns(results, component)
        assert np.max(np.abs(real - [row[0] for row in expected])) < 1e-12
        assert integer.tolist() == [row[1] for row in expected]
        assert boolean.tolist() == [float(row[2]) for row in expected]
        assert string.tolist() == [row[3] for row in expected]
        assert choice.tolist() == [row[4] for row in expected]


def test_fmpy_gives_the_masters_jacobi_values_for_every_type(tmp_path, all_types_fmu):
    """fmpy sets the inputs of t_k, steps and records the outputs at t_(k+1): the Jacobi ordering.
    Its first row is recorded before it sets any input, from the start values."""
    results, _ = _run(tmp_path, all_types_fmu, "jacobi")
    t = results["time"]
    signals = np.zeros(len(t), dtype=[("time", float), ("real_in", float), ("integer_in", np.int32),
                                      ("boolean_in", bool), ("choice_in", np.int32)])
    signals["time"] = t
    signals["real_in"] = [_ramp(s) for s in t]
    signals["integer_in"] = [_steps(s) for s in t]
    signals["boolean_in"] = [boolean_wave(s) for s in t]
    signals["choice_in"] = [choice_cycle(s) for s in t]
    theirs = simulate_fmu(all_types_fmu, stop_time=2.0, step_size=H, output_interval=H, input=signals,
                          start_values={**{k: v for k, v in A.items()}, "string_in": "in"})
    assert len(theirs) == len(t)
    for name in ("real", "integer", "boolean", "choice"):
        assert np.array_equal(np.asarray(theirs[f"{name}_out"][1:], dtype=float), results[f"a.{name}_out"][1:]), name


def test_results_csv_writes_numbers_bare_and_texts_quoted(tmp_path, all_types_fmu):
    _run(tmp_path, all_types_fmu)
    lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    header = lines[0].split(",")
    first = dict(zip(header, next(csv.reader([lines[1]]))))
    assert first["a.boolean_out"] == "0" and first["boolean"] == "1"  # true xor true; the signal true
    assert first["a.integer_out"] == "4" and first["a.choice_out"] == "2"
    assert '"a-in"' in lines[1] and '"b-a-in"' in lines[1]  # texts quoted, numbers not
    assert not lines[0].startswith('"')  # the header names the columns plainly


@pytest.mark.parametrize("stop_at, how", [(1.0025, "fmi2Discard, then fmi2Terminated"),
                                          (1.0, "fmi2OK, then fmi2Terminated")])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_an_fmu_that_ends_the_simulation_ends_the_run_normally(tmp_path, all_types_fmu, stop_at, how, algorithm):
    results, summary = _run(tmp_path, all_types_fmu, algorithm, a_extra=f", stop_at = {stop_at}")
    assert results["time"][-1] == pytest.approx(stop_at, abs=1e-12), how
    assert len(results["time"]) == 201 + (stop_at > 1.0)  # 0 to 1 s, and 1.0025 s for the discarded step
    assert results["a.time_out"][-1] == pytest.approx(stop_at, abs=1e-12)
    assert summary["ended"] == {"component": "a", "time": pytest.approx(stop_at, abs=1e-12)}
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["ended"]["component"] == "a"
    # fmpy ends the same FMU's run the same way, at the same time
    theirs = simulate_fmu(all_types_fmu, stop_time=2.0, step_size=H, output_interval=H,
                          start_values={"stop_at": stop_at})
    # (after an fmi2OK step fmpy does not ask: its next step is discarded, and it records that
    # last time once more)
    assert theirs["time"][-1] == pytest.approx(stop_at, abs=1e-12)
    assert np.array_equal(np.unique(theirs["time"]), results["time"])


def test_the_command_line_says_who_ended_the_run_and_exits_0(tmp_path, all_types_fmu):
    path = _system(tmp_path, all_types_fmu, a_extra=", stop_at = 1.0025")
    done = cosim("run", "--no-plot", path, "--out", tmp_path / "out", env=HERE_IMPORTABLE)
    assert done.returncode == 0, done.stderr
    assert "a ended the simulation at t = 1.0025 s (fmi2Terminated)" in done.stdout


def test_a_discarded_step_without_an_end_is_a_failure_that_says_how_far(tmp_path, all_types_fmu):
    with pytest.raises(RunFailed) as failure:
        _run(tmp_path, all_types_fmu, a_extra=", discard_at = 0.5")
    message = str(failure.value)
    assert "stopped at step 100 (t = 0.5 s)" in message
    assert "a: fmi2DoStep returned discard at step 100, t = 0.5 s, without ending the simulation (its last " \
           "successful time is 0.5 s)" in message


def test_a_connection_between_two_types_names_the_rule(tmp_path, all_types_fmu):
    body = 'connections = ["a.boolean_out -> b.real_in"]'
    system = _system(tmp_path, all_types_fmu).read_text()
    system = re.sub(r"connections = \[.*\]\n", body + "\n", system)
    (tmp_path / "types.toml").write_text(system)
    with pytest.raises(ConfigurationError, match=r"a.boolean_out -> b.real_in: Boolean to Real breaks SSP 1.0's rule "
                                                 r"'same type'"):
        runner.run(scenario.load(tmp_path / "types.toml"), tmp_path / "out", base_dir=tmp_path, plot=False)


def test_enumerations_of_other_items_name_the_rule(tmp_path, all_types_fmu):
    other = tmp_path / "Other.fmu"
    with zipfile.ZipFile(all_types_fmu) as source, zipfile.ZipFile(other, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="three"', b'name="four"')
            target.writestr(item, data)
    system = _system(tmp_path, all_types_fmu).read_text().replace(
        f'[components.b]\nfmu = "{all_types_fmu}"', f'[components.b]\nfmu = "{other}"')
    (tmp_path / "types.toml").write_text(system)
    with pytest.raises(ConfigurationError, match=r"a.choice_out -> b.choice_in: enumeration Choice to Choice breaks SSP "
                                                 r"1.0's rule 'same enumeration': their items differ \(one, two, three "
                                                 r"against one, two, four\)"):
        runner.run(scenario.load(tmp_path / "types.toml"), tmp_path / "out", base_dir=tmp_path, plot=False)


@pytest.mark.parametrize("change, problem", [
    # a constant true for a Real input, a text for an Integer one
    (('value = "in"', 'value = true'), "signal 'string': 'value' = True, but it drives String inputs, which take a text"),
    (('file = "integer.csv"\ncolumn = "value"', 'file = "integer.csv"\ncolumn = "value"\ninterpolation = "linear"'),
     "signal 'integer': it drives Integer inputs, whose values cannot be interpolated; use interpolation = 'hold'"),
    (('function = "test_types:boolean_wave"', 'function = "test_types:choice_cycle"'),
     "signal 'boolean': test_types:choice_cycle(0) = 1, but it drives Boolean inputs, which take true or false"),
    (('targets = ["a.string_in"]', 'targets = ["a.string_in", "b.real_in"]'),
     "signal 'string' drives inputs of more than one value type: a.string_in (String), b.real_in (Real)"),
    (('choice_p = "two"', 'choice_p = "seven"'),
     "a.choice_p = 'seven' is not an item of the enumeration; its items are one, two, three"),
    (('choice_p = 3 }', 'choice_p = 4 }'),
     "b.choice_p = 4 is not the value of an item of the enumeration; its items are one = 1, two = 2, three = 3"),
    (('integer_p = 3,', 'integer_p = 3.5,'), "a.integer_p = 3.5: expected an integer"),
    (('boolean_p = true,', 'boolean_p = 1,'), "a.boolean_p = 1: expected true or false"),
])
def test_values_of_the_wrong_type_are_refused_before_the_run(tmp_path, all_types_fmu, change, problem):
    path = _system(tmp_path, all_types_fmu)
    text = path.read_text()
    assert change[0] in text
    path.write_text(text.replace(change[0], change[1]))
    with pytest.raises(ConfigurationError) as refused:
        runner.run(scenario.load(path), tmp_path / "out", base_dir=tmp_path, plot=False)
    assert problem in str(refused.value), str(refused.value)


def test_a_metric_role_on_an_integer_column_is_refused(tmp_path, all_types_fmu):
    roles = '[metrics]\nposition = "a.integer_out"\ntarget = "a.real_out"\nangle = "b.real_out"\nforce = "a.real_out"'
    path = _system(tmp_path, all_types_fmu)
    path.write_text(path.read_text() + roles + "\n")
    with pytest.raises(ConfigurationError, match="metrics.position = 'a.integer_out' is a column of type Integer; "
                                                 "the metrics read Real columns only"):
        runner.run(scenario.load(path), tmp_path / "out", base_dir=tmp_path, plot=False)


def test_a_vendor_plant_with_an_enable_input_and_a_fault_output(tmp_path, vendor_fmu):
    """Its Boolean drive.enable and Integer status.fault keep their own names: the map file says
    nothing of them. With the drive disabled, the cart does not move and the fault is raised."""
    runs = {}
    for enable in ("true", "false"):
        out = tmp_path / enable
        done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", VENDOR / "map.json",
                     "--set", f"plant.drive.enable={enable}", "--stop-time", "2", "--out", out)
        assert done.returncode == 0, done.stderr
        runs[enable] = recording.read(out / "results.csv")
    assert np.all(runs["true"]["plant.status.fault"] == 0) and runs["true"]["plant.x"][-1] > 0.05
    assert np.all(runs["false"]["plant.status.fault"][1:] == 1) and np.all(runs["false"]["plant.x"] == 0.0)
    assert math.isclose(runs["false"]["controller.F_a"][0], runs["true"]["controller.F_a"][0])


def test_a_sweep_records_an_early_end_as_a_normal_run_with_its_time(tmp_path, all_types_fmu):
    """A study's runs.csv gives each run's end in the column ended_at: empty where the run reached
    its stop time, the FMU's time where it ended the simulation; both runs are "ok"."""
    roles = '[metrics]\nposition = "a.real_out"\ntarget = "real"\nangle = "b.real_out"\nforce = "a.real_out"'
    path = _system(tmp_path, all_types_fmu)
    path.write_text(path.read_text() + roles + "\n")
    done = cosim("sweep", path, "--grid", "a.stop_at=1:3:2", "--workers", "1", "--out", tmp_path / "sweep",
                 env=HERE_IMPORTABLE)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "sweep" / "runs.csv", newline="") as file:
        rows = {float(row["a.stop_at"]): row for row in csv.DictReader(file)}
    assert [rows[1.0]["status"], rows[3.0]["status"]] == ["ok", "ok"]
    assert float(rows[1.0]["ended_at"]) == pytest.approx(1.0, abs=1e-12) and rows[3.0]["ended_at"] == ""
    # the metrics are those of the rows that ran: x_f is the position's last value, at 1 s
    results, _ = _run(tmp_path, all_types_fmu, a_extra=", stop_at = 1.0")
    assert float(rows[1.0]["x_f"]) == results["a.real_out"][-1]
