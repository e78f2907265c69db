"""crane-cosim identify: recordings made by the project's own runs with known, changed friction
(F_r0 = 6 N, k_r = -1.2 N s^2/m^2 instead of the testbed set's 4.4 and -0.5) are identified back
within 2 % and within the reported intervals: a simulated run, a HIL run through the emulator with
its encoder quantisation and sensor noise, and a run of the vendor plant through its map file.
identified.json is taken by run --set-file, a scenario's set_file and crane-testbed --set-file;
every bad input is refused before any simulation."""
import json
import math

import numpy as np
import pytest

from conftest import VENDOR
from cosim.paper import project_fmus, runner
from cosim.engine import recording
from cosim import scenario
from cosim.system import ConfigurationError
from cosim_helpers import cosim
from testbed.emulator import Settings

TRUE = {"plant.F_r0": 6.0, "plant.k_r": -1.2}
CHANGED = [f"--set={name}={value}" for name, value in TRUE.items()]


def _identify(recording_path, out, *options):
    done = cosim("identify", recording_path, "--params", "plant.F_r0,plant.k_r", "--out", out, *options)
    return done, (json.loads((out / "identified.json").read_text()) if (out / "identified.json").exists() else None)


def _assert_recovered(found, exact=False):
    """Within 2 % and the intervals; from a noise-free recording (``exact``) to 1e-6, the
    intervals then as narrow as the plant's integration tolerance."""
    assert found["converged"]
    for name, true in TRUE.items():
        value = found["parameters"][name]
        low, high = found["intervals"][name]
        assert abs(value - true) <= (1e-6 if exact else 0.02) * abs(true), (name, value)
        if exact:
            assert high - low < 1e-6, (name, low, high)
        else:
            assert low <= true <= high, (name, low, high)
    if exact:
        assert all(measured["after"] < 1e-9 for measured in found["rms"].values())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """E1 for 10 s with the changed friction: results.csv."""
    out = tmp_path_factory.mktemp("simulated")
    done = cosim("run", "--no-plot", "e1-proposed", *CHANGED, "--stop-time", "10", "--out", out)
    assert done.returncode == 0, done.stderr
    return out / "results.csv"


def test_a_simulated_run_is_identified_back(simulated, tmp_path):
    done, found = _identify(simulated, tmp_path / "fit")
    assert done.returncode == 0, done.stderr
    _assert_recovered(found, exact=True)
    assert found["start"] == {"plant.F_r0": 4.4, "plant.k_r": -0.5}  # the FMU's start values
    assert found["recording"]["rows"] == 2001 and len(found["recording"]["sha256"]) == 64
    assert found["command"].startswith("crane-cosim identify")
    assert "| plant.F_r0 | 4.4 | 6 |" in done.stdout
    assert (tmp_path / "fit" / "identify.png").stat().st_size > 10_000
    # the identified plant is one flag away, and is the plant the recording came from
    again = cosim("run", "--no-plot", "e1-proposed", "--set-file", tmp_path / "fit" / "identified.json", "--stop-time", "10",
                  "--out", tmp_path / "again")
    assert again.returncode == 0, again.stderr
    rerun, original = recording.read(tmp_path / "again" / "results.csv"), recording.read(simulated)
    assert np.max(np.abs(rerun["plant.x"] - original["plant.x"])) < 1e-6


def test_a_hil_recording_with_quantised_noisy_encoders_is_identified_back(start_emulator, tmp_path):
    server = start_emulator(settings=Settings(plant={**Settings().plant, "F_r0": 6.0, "k_r": -1.2},
                                              noise_x=2e-4, noise_theta=math.radians(0.05)))
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    system.components["plant"].parameters.update(port=server.address[1], timeout=0.5)
    system.stop_time = 10.0  # the move and ten swings
    runner.run(system, tmp_path / "hil", plot=False)
    done, found = _identify(tmp_path / "hil" / "results.csv", tmp_path / "fit")
    assert done.returncode == 0, done.stderr
    _assert_recovered(found)
    # what is left is the sensors': their noise and quantisation, sqrt(sigma^2 + q^2 / 12)
    assert 1e-4 < found["rms"]["x"]["after"] < 1.5 * math.hypot(2e-4, 1e-4 / math.sqrt(12))
    assert found["rms"]["theta"]["after"] < 1.5 * math.radians(math.hypot(0.05, 0.1 / math.sqrt(12)))
    from testbed.cli import _identified, _plant
    emulated = _plant([("--set-file", text) for text in _identified([tmp_path / "fit" / "identified.json"])])
    assert (emulated["F_r0"], emulated["k_r"]) == (found["parameters"]["plant.F_r0"], found["parameters"]["plant.k_r"])
    assert emulated["M"] == 6.5


def test_the_vendor_plant_through_its_map_file(vendor_fmu, tmp_path):
    out = tmp_path / "vendor"
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", VENDOR / "map.json", *CHANGED,
                 "--stop-time", "10", "--out", out)
    assert done.returncode == 0, done.stderr
    done, found = _identify(out / "results.csv", tmp_path / "fit", "--plant", vendor_fmu, "--map", VENDOR / "map.json")
    assert done.returncode == 0, done.stderr
    _assert_recovered(found, exact=True)
    # the vendor declares friction.quadraticDrag >= 0 in its own sign: k_r <= 0 in ours
    assert found["ranges"]["plant.k_r"] == [-math.inf, 0.0]


def test_the_plant_of_a_scenario_and_a_parameter_that_starts_at_zero(tmp_path):
    """The simulation set (M = 4, m = 2.5, l = 1.5, no friction) with 2 N of friction added: with
    --scenario the fit starts from its F_r0 = 0 and holds its masses and length."""
    out = tmp_path / "g1"
    done = cosim("run", "--no-plot", "g1-proposed-xd1", "--set", "plant.F_r0=2", "--stop-time", "5", "--out", out)
    assert done.returncode == 0, done.stderr
    done = cosim("identify", out / "results.csv", "--scenario", "g1-proposed-xd1", "--params", "plant.F_r0",
                 "--out", tmp_path / "fit")
    assert done.returncode == 0, done.stderr
    found = json.loads((tmp_path / "fit" / "identified.json").read_text())
    assert found["start"] == {"plant.F_r0": 0.0} and found["given"]["M"] == 4.0
    assert abs(found["parameters"]["plant.F_r0"] - 2.0) < 2e-6


def test_columns_of_other_names(simulated, tmp_path):
    run = recording.read(simulated)
    path = _csv(tmp_path / "log.csv", ["seconds", "force", "pos", "angle"],
                zip(run["time"], run["controller.F_a"], run["plant.x"], run["plant.theta"]))
    done = cosim("identify", path, "--columns", "time=seconds,F_a=force,x=pos,theta=angle", "--params", "plant.F_r0",
                 "--fixed", "plant.k_r=-1.2", "--out", tmp_path / "fit")
    assert done.returncode == 0, done.stderr
    found = json.loads((tmp_path / "fit" / "identified.json").read_text())
    assert found["recording"]["columns"] == {"time": "seconds", "F_a": "force", "x": "pos", "theta": "angle"}
    assert abs(found["parameters"]["plant.F_r0"] - 6.0) < 6e-6
    assert "no column 'speed' (--columns x=speed)" in _refused(path, "--columns", "x=speed", "--params", "plant.F_r0")


def test_a_scenario_takes_identified_json(simulated, tmp_path):
    identified = tmp_path / "identified.json"
    identified.write_text(json.dumps({"parameters": TRUE, "converged": True}))
    (tmp_path / "mine.toml").write_text(f'extends = "{scenario.file("e1-proposed")}"\nset_file = "identified.json"\n'
                                        'stop_time = 10.0\n')
    system = scenario.load(tmp_path / "mine.toml")
    assert {k: system.components["plant"].parameters[k] for k in ("F_r0", "k_r")} == {"F_r0": 6.0, "k_r": -1.2}
    (tmp_path / "bad.toml").write_text(f'extends = "{scenario.file("e1-proposed")}"\nset_file = 3\n')
    with pytest.raises(ConfigurationError, match="set_file: expected the path of an identified.json"):
        scenario.load(tmp_path / "bad.toml")


def test_crane_testbed_refuses_an_identified_json_of_another_component(tmp_path):
    import subprocess
    import sys
    path = tmp_path / "controller.json"
    path.write_text(json.dumps({"parameters": {"controller.k_p": 2.0}, "converged": True}))
    done = subprocess.run([sys.executable, "-m", "testbed.cli", "--set-file", path, "--port", "0"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "controller.k_p is not a parameter of the plant" in done.stderr


def _csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "".join(",".join(map(str, row)) + "\n" for row in rows))
    return path


def _refused(*args):
    done = cosim("identify", *args)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    return done.stderr


@pytest.mark.parametrize("header, rows, message", [
    (["seconds", "controller.F_a", "plant.x", "plant.theta"], [[0, 1, 0, 0], [0.005, 1, 0, 0]],
     "no time column ('time' or 't'"),
    (["time", "plant.x", "plant.theta"], [[0, 0, 0], [0.005, 0, 0]], "no F_a column ('controller.F_a' or"),
    (["time", "controller.F_a", "plant.theta"], [[0, 1, 0], [0.005, 1, 0]], "no x column ('plant.x' or 'x'"),
    (["time", "controller.F_a", "plant.x", "plant.theta"], [[0, 1, 0, 0], [0.01, 1, 0, 0], [0.005, 1, 0, 0]],
     "the time does not increase at row 4 (0.01 s, then 0.005 s)"),
    (["time", "controller.F_a", "plant.x", "plant.theta"], [[0, 1, 0, 0], [0.0075, 1, 0, 0], [0.015, 1, 0, 0]],
     "its time step 0.0075 s, but the plant is stepped every 0.005 s"),
    (["time", "controller.F_a", "plant.x", "plant.theta"], [[0, 1, 0, 0], [0.005, "n/a", 0, 0]],
     "column 'controller.F_a' (F_a) has a value that is not a number"),
])
def test_a_bad_recording_is_refused_before_any_simulation(tmp_path, header, rows, message):
    path = _csv(tmp_path / "bad.csv", header, rows)
    stderr = _refused(path, "--params", "plant.F_r0", "--out", tmp_path / "out")
    assert message in stderr
    assert not (tmp_path / "out").exists()


def test_uneven_times_name_the_resample_option_which_mends_them(simulated, tmp_path):
    run = recording.read(simulated)
    keep = np.sort(np.r_[0, np.random.default_rng(1).choice(np.arange(1, 2001), 1200, replace=False)])
    path = _csv(tmp_path / "uneven.csv", ["time", "controller.F_a", "plant.x", "plant.theta"],
                zip(run["time"][keep], run["controller.F_a"][keep], run["plant.x"][keep], run["plant.theta"][keep]))
    assert "Resample it to a multiple of 0.005 s with --resample DT" in _refused(path, "--params", "plant.F_r0")
    assert "--resample 0.0075: the step must be a multiple" in _refused(path, "--params", "plant.F_r0",
                                                                        "--resample", "0.0075")
    done = cosim("identify", path, "--params", "plant.F_r0", "--resample", "0.01", "--out", tmp_path / "fit",
                 "--fixed", "plant.k_r=-1.2")
    assert done.returncode == 0, done.stderr
    found = json.loads((tmp_path / "fit" / "identified.json").read_text())
    assert found["recording"]["resampled"] == 0.01
    # the force held at its last recorded value over the gaps is not the force the plant got
    assert abs(found["parameters"]["plant.F_r0"] - 6.0) < 0.5


@pytest.mark.parametrize("options, message", [
    (["--params", "plant.mass"], "plant.mass: the plant has no parameter 'mass'; its parameters are F_r0, M,"),
    (["--params", "plant.x"], "plant.x: an output, not a parameter; only parameters set before initialization"),
    (["--params", "controller.k_p"], "controller.k_p: parameters are named plant.NAME"),
    (["--params", "plant.F_r0", "--fixed", "plant.F_r0=5"], "plant.F_r0: both fitted (--params) and fixed"),
    (["--params", "plant.F_r0", "--start", "plant.F_r0=-1"], "plant.F_r0: the start value -1 is outside the range"),
    (["--params", "plant.F_r0", "--columns", "speed=v"], "--columns 'speed=v': expected NAME=COLUMN"),
    (["--params", "plant.F_r0", "--plant", "NoSuchPlant"], "--plant NoSuchPlant: neither a model of this project"),
    (["--params", "plant.F_r0", "--max-evaluations", "0"], "--max-evaluations 0: the fit needs at least one run"),
    (["--params", "plant.port", "--plant", "CraneTestbed"], "plant.port: a fixed Integer parameter; only Real "
                                                             "parameters that can be set before initialization"),
])
def test_bad_parameters_are_refused_before_any_simulation(simulated, tmp_path, options, message):
    assert message in _refused(simulated, *options, "--out", tmp_path / "out")


def test_fewer_samples_than_parameters_are_refused(tmp_path):
    path = _csv(tmp_path / "short.csv", ["time", "controller.F_a", "plant.x", "plant.theta"],
                [[0, 1, 0, 0], [0.005, 1, 1e-6, 1e-6]])
    stderr = _refused(path, "--params", "plant.F_r0,plant.k_r,plant.M,plant.m", "--out", tmp_path / "out")
    assert "2 rows give 4 samples, not more than the 4 parameters to fit" in stderr


def test_a_fit_that_does_not_converge_says_so_and_its_file_is_not_taken(simulated, tmp_path):
    done, found = _identify(simulated, tmp_path / "fit", "--max-evaluations", "3")
    assert done.returncode == 1
    assert "the fit did not converge after 3 evaluations of the plant (--max-evaluations); the last values: " \
           "plant.F_r0 = " in done.stderr
    assert found["converged"] is False
    refused = cosim("run", "--no-plot", "e1-proposed", "--set-file", tmp_path / "fit" / "identified.json", "--out", tmp_path / "no")
    assert refused.returncode == 2 and "its fit did not converge" in refused.stderr
