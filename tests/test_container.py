"""crane-cosim export-fmu: a scenario's closed loop as one FMI 2.0 co-simulation FMU (a container
of fmu-manipulation-toolbox). fmpy's command line reproduces crane-cosim run with it, in both
orderings; it runs in libcosim as one slave and in a C host with no Python; its interface is the
scenario's; and every bad input is refused in one line before anything is written."""
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.util import write_csv
from fmpy.validation import validate_fmu

from conftest import VENDOR, c_host_environment
from cosim.paper import project_fmus, runner
from cosim import scenario
from cosim_helpers import cosim, results, signal_package

NAMES = scenario.names()
SIMULATED = [name for name in NAMES if not scenario.load(name).annotations.get("hardware")]
LOOP = ("plant.x", "plant.x_dot", "plant.theta", "plant.theta_dot", "controller.F_a")


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """``export(scenario, *options)``: the path of the scenario exported (once per arguments)."""
    folder, made = tmp_path_factory.mktemp("exported"), {}

    def make(name, *options):
        key = (name, *map(str, options))
        if key not in made:
            path = folder / f"{len(made)}-{name}.fmu"
            done = cosim("export-fmu", name, path, *options)
            assert done.returncode == 0, done.stderr
            made[key] = path
        return made[key]
    return make


def _fmpy_command_line(path, out):
    """fmpy's command line, as a user runs it, at every 5 ms point."""
    done = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(path), "--output-interval", "0.005",
                           "--output-file", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return results(out)


def _fmpy_simulate(path, out):
    """fmpy's simulate_fmu, which its command line calls, in this process at every 5 ms point:
    one process of fmpy's command line per scenario would meet, about once in a few hundred, the
    heap corruption at exit that pythonfmu's library shows now and then in a process that ends
    normally (docs/robustness.md, known limits); E1 goes through the command line itself."""
    write_csv(out, simulate_fmu(str(path), output_interval=0.005))
    return results(out)


def _crane_cosim(name, out, *options):
    done = cosim("run", "--no-plot", name, "--out", out, *options)
    assert done.returncode == 0, done.stderr[-3000:]
    return results(out / "results.csv")


def _assert_same(theirs, ours, tolerance, columns=None):
    assert len(theirs) == len(ours) == 4001
    assert np.array_equal(theirs["time"], ours["time"])
    columns = columns or [c for c in theirs.dtype.names if c != "time" and c in ours.dtype.names]
    assert set(LOOP) <= set(columns)
    for column in columns:
        assert np.max(np.abs(theirs[column] - ours[column])) <= tolerance, column


def _start(variable):
    """A variable's start value, typed."""
    text = variable.start.strip()
    return {"Real": float, "Integer": int, "Enumeration": int, "Boolean": lambda t: t in ("true", "1"),
            "String": str}[variable.type](text)


@pytest.mark.parametrize("name", NAMES)
def test_every_scenario_exports_a_valid_fmu_with_the_scenarios_interface(export, name):
    system = scenario.load(name, project_fmus.resolve)
    path = export(name)
    assert validate_fmu(str(path)) == []
    description = read_model_description(path)
    experiment = description.defaultExperiment
    assert (float(experiment.stopTime), float(experiment.stepSize)) == (system.stop_time, system.step)
    variables = {v.name: v for v in description.modelVariables}
    for component_name, component in system.components.items():
        for variable in read_model_description(component.source).modelVariables:
            exposed = variables.get(f"{component_name}.{variable.name}")
            if variable.causality in ("parameter", "output"):
                assert exposed is not None and exposed.causality == variable.causality, (component_name, variable.name)
        for parameter, value in component.parameters.items():
            assert _start(variables[f"{component_name}.{parameter}"]) == value, parameter
    for signal in system.signals:
        if signal.kind == "constant":  # an input with the scenario's value; a function of time is inside
            assert variables[signal.name].causality == "input"
            assert float(variables[signal.name].start) == signal.spec["value"]
        else:
            assert variables[signal.name].causality == "output"
            for argument, value in signal.spec["arguments"].items():
                assert float(variables[f"{signal.name}.{argument}"].start) == value


def test_fmpy_simulate_on_the_command_line_reproduces_crane_cosim_run(export, tmp_path):
    theirs = _fmpy_command_line(export("e1-proposed"), tmp_path / "fmpy.csv")
    _assert_same(theirs, _crane_cosim("e1-proposed", tmp_path / "ours"), 1e-9)


@pytest.mark.parametrize("name", SIMULATED)
def test_fmpy_reproduces_crane_cosim_run_in_every_scenario(export, name, tmp_path):
    _assert_same(_fmpy_simulate(export(name), tmp_path / "fmpy.csv"), _crane_cosim(name, tmp_path / "ours"), 1e-9)


@pytest.mark.parametrize("name", ["e1-proposed", "g3-proposed"])
def test_the_jacobi_export_reproduces_crane_cosim_run_in_jacobi(export, name, tmp_path):
    theirs = _fmpy_simulate(export(name, "--algorithm", "jacobi"), tmp_path / "fmpy.csv")
    _assert_same(theirs, _crane_cosim(name, tmp_path / "ours", "--algorithm", "jacobi"), 1e-9)


def test_overrides_become_the_fmus_start_values_and_experiment(export):
    path = export("e1-proposed", "--set", "controller.k_p=3.0", "--set", "plant.m=1.5", "--stop-time", "5")
    variables = {v.name: v for v in read_model_description(path).modelVariables}
    assert float(variables["controller.k_p"].start) == 3.0 and variables["controller.k_p"].causality == "parameter"
    assert float(variables["plant.m"].start) == 1.5
    assert float(variables["x_d"].start) == 0.6
    assert float(read_model_description(path).defaultExperiment.stopTime) == 5.0
    # units, display units and ranges as the FMUs inside declare them
    k_p, theta = variables["controller.k_p"], variables["plant.theta"]
    assert (k_p.unit, float(k_p.min), float(k_p.max)) == ("m/s2", 0.0, 1e4)
    assert (theta.unit, theta.displayUnit) == ("rad", "deg") and variables["x_d"].unit == "m"


def test_the_hil_scenario_in_the_container_equals_crane_cosim_with_the_lockstep_emulator(export, start_emulator, tmp_path):
    """The bridge and a controller that estimates its rates: sequentially scheduled inside the
    container, the loop is crane-cosim's Gauss-Seidel bit for bit against the same emulator."""
    runs = []
    for how in ("container", "master"):
        server = start_emulator()
        settings = ("--set", f"plant.port={server.address[1]}", "--set", "plant.timeout=0.5")
        if how == "container":
            runs.append(_fmpy_simulate(export("hil-e1-proposed", *settings, "--force"), tmp_path / "fmpy.csv"))
        else:
            runs.append(_crane_cosim("hil-e1-proposed", tmp_path / "ours", *settings))
        server.stop()
    _assert_same(*runs, 0.0, columns=[*LOOP, "plant.testbed_time"])


def test_a_vendor_plant_in_mm_and_deg_is_converted_inside(export, vendor_fmu, tmp_path):
    """The map's conversions travel as LinearTransformation FMUs: the container's ports are the
    scenario's in SI, its parameters the vendor's own."""
    swap = ("--swap", f"plant={vendor_fmu}", "--map", VENDOR / "map.json")
    path = export("e1-proposed", *swap)
    assert validate_fmu(str(path)) == []
    theirs = _fmpy_simulate(path, tmp_path / "fmpy.csv")
    _assert_same(theirs, _crane_cosim("e1-proposed", tmp_path / "ours", *swap), 1e-9)
    variables = {v.name: v for v in read_model_description(path).modelVariables}
    assert (variables["plant.x"].unit, variables["plant.theta"].unit, variables["controller.F_a"].unit) == ("m", "rad", "N")
    assert "trolley.position in mm converted to m" in variables["plant.x"].description
    assert float(variables["plant.friction.quadraticDrag"].start) == 0.5  # the map's factor -1 on k_r = -0.5
    assert variables["plant.trolleyMass"].unit == "kg"
    with zipfile.ZipFile(path) as archive:  # x in mm and theta in deg; the rates and F_a are in SI already
        assert sum(name.endswith("/LinearTransformation.so") for name in archive.namelist()) == 2


def test_libcosim_runs_the_container_as_one_slave(export, tmp_path):
    ours = _crane_cosim("e1-proposed", tmp_path / "ours")
    done = subprocess.run([sys.executable, Path(__file__).parent / "libcosim_run.py", export("e1-proposed"), "20",
                           *(f"system.{column}" for column in LOOP)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    theirs = json.loads(done.stdout.strip().splitlines()[-1])
    for column in LOOP:
        steps = np.array(theirs[f"system.{column}"]["steps"])
        assert len(steps) == 4000 and steps[-1] == 3999
        assert np.max(np.abs(np.array(theirs[f"system.{column}"]["values"]) - ours[column][steps])) < 1e-12, column


def test_a_c_host_without_python_runs_the_container_of_two_python_fmus(export, c_host, tmp_path):
    path = export("e1-proposed")
    description = read_model_description(path)
    references = {v.name: v.valueReference for v in description.modelVariables}
    done = subprocess.run([c_host, "single", "4000", "0.005", extract(path), description.coSimulation.modelIdentifier,
                           description.guid, *(str(references[column]) for column in LOOP)],
                          capture_output=True, text=True, env=c_host_environment())
    assert done.returncode == 0, done.stderr[-3000:]
    theirs = np.loadtxt(done.stdout.splitlines(), delimiter=",")
    ours = _crane_cosim("e1-proposed", tmp_path / "ours")
    assert len(theirs) == 4001
    for index, column in enumerate(LOOP, start=1):
        assert np.max(np.abs(theirs[:, index] - ours[column])) < 1e-12, column


def _refused(folder, *arguments, env=None):
    """crane-cosim export-fmu with ``arguments``: exit 2, one line, nothing written in ``folder``."""
    before = sorted(folder.iterdir())
    done = cosim("export-fmu", *arguments, env=env)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert sorted(folder.iterdir()) == before
    return done.stderr


def _scenario(tmp_path, fmus, body):
    path = tmp_path / "system.toml"
    path.write_text(body.replace("PLANT_FMU", str(fmus["CranePlant"])).replace("CONTROLLER_FMU",
                                                                               str(fmus["CraneController"])))
    return path


def test_bad_outputs_are_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    assert "unknown scenario 'e9'" in _refused(out, "e9", out / "x.fmu")
    assert "name the file OUT.fmu" in _refused(out, "e1-proposed", out / "x.ssp")
    (out / "a-file").write_text("")
    assert "is not a folder" in _refused(out, "e1-proposed", out / "a-file" / "x.fmu")
    assert "does not exist" in _refused(out, "e1-proposed", out / "missing" / "x.fmu")
    (out / "taken.fmu").write_bytes(b"keep me")
    assert "exists; --force overwrites it" in _refused(out, "e1-proposed", out / "taken.fmu")
    assert (out / "taken.fmu").read_bytes() == b"keep me"
    assert cosim("export-fmu", "e1-proposed", out / "taken.fmu", "--force").returncode == 0
    assert validate_fmu(str(out / "taken.fmu")) == []


def _feeding_each_other(tmp_path, fmu, output, input_):
    """A system of two instances of ``fmu``, "first" and "second", each output feeding the other's input."""
    path = tmp_path / "system.toml"
    path.write_text(f'connections = ["first.{output} -> second.{input_}", "second.{output} -> first.{input_}"]\n'
                    f'[components.first]\nfmu = "{fmu}"\n[components.second]\nfmu = "{fmu}"\n')
    return path


def test_an_algebraic_loop_is_refused(fmus, tmp_path):
    system = _feeding_each_other(tmp_path, fmus["LinearTransformation"], "y", "u")
    assert "algebraic loop" in _refused(tmp_path, system, tmp_path / "loop.fmu")


def test_components_without_feed_through_that_feed_each_other_need_jacobi(fmus, tmp_path):
    system = _feeding_each_other(tmp_path, fmus["CranePlant"], "theta", "theta_dist")
    assert "export with --algorithm jacobi" in _refused(tmp_path, system, tmp_path / "pair.fmu")
    assert cosim("export-fmu", system, tmp_path / "pair.fmu", "--algorithm", "jacobi").returncode == 0


def test_a_model_exchange_only_fmu_is_refused(vendor_fmu, tmp_path):
    with zipfile.ZipFile(vendor_fmu) as archive:
        xml = archive.read("modelDescription.xml").decode()
        library = archive.read("binaries/linux64/VendorCrane.so")
    xml = re.sub(r"<CoSimulation [^>]*/>", '<ModelExchange modelIdentifier="VendorCrane"/>', xml)
    model_exchange = tmp_path / "OnlyME.fmu"
    with zipfile.ZipFile(model_exchange, "w") as archive:
        archive.writestr("modelDescription.xml", xml)
        archive.writestr("binaries/linux64/VendorCrane.so", library)
    stderr = _refused(tmp_path, "e1-proposed", tmp_path / "x.fmu", "--swap", f"plant={model_exchange}",
                      "--map", VENDOR / "map.json")
    assert "a model-exchange FMU only; this master steps co-simulation FMUs" in stderr


@pytest.mark.parametrize("signal, message", [
    ('kind = "csv"\nfile = "x_d.csv"\ncolumn = "x_d"', "(a csv signal): export-fmu packs constants and the functions"),
    ('kind = "function"\nfunction = "math:cos"', "(math:cos): export-fmu packs constants and the functions"),
])
def test_signals_that_cannot_travel_inside_are_refused_by_name(fmus, tmp_path, signal, message):
    """math:cos registered as an installed package would (a file may call nothing else), but not
    one of the functions export-fmu has a block for."""
    (tmp_path / "x_d.csv").write_text("time,x_d\n0,0.6\n20,0.6\n")
    system = _scenario(tmp_path, fmus, f"""
[components.plant]
fmu = "PLANT_FMU"
[components.controller]
fmu = "CONTROLLER_FMU"
[signals.x_d]
{signal}
targets = ["controller.x_d"]
""")
    registered = signal_package(tmp_path / "installed", ["math:cos"])
    assert message in _refused(tmp_path, system, tmp_path / "x.fmu", env=registered)


def test_the_master_runs_an_e1_container_like_its_own_loop(export, tmp_path):
    """The container is an FMU like any other: crane-cosim runs it as a system of one."""
    system = scenario.from_data("packed", {"components": {"system": {"fmu": str(export("e1-proposed"))}}},
                                lambda source: source, tmp_path)
    runner.run(system, tmp_path / "packed", plot=False)
    theirs = results(tmp_path / "packed" / "results.csv")
    ours = _crane_cosim("e1-proposed", tmp_path / "ours")
    for column in LOOP:
        assert np.max(np.abs(theirs[f"system.{column}"] - ours[column])) < 1e-12, column
