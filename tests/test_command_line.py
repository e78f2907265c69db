"""crane-cosim: the commands, and every bad input refused before any step with a clear message
and nothing written; an FMU that fails mid-run stops the run and keeps the rows before it."""
import errno
import importlib.metadata
import json
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zipfile

import pytest

from cosim.engine import recording
from cosim.paper import runner
from cosim import scenario
from cosim_helpers import E1_BODY, cosim, results, write_scenario
from fmi_instance import faulty_copy

VERSION = importlib.metadata.version("gantry-crane-fmus")


def test_list_names_every_scenario():
    done = cosim("list")
    assert done.returncode == 0
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 13 and lines[0].startswith("e1-energy") and "Fig. 6" in lines[0]
    assert any(line.startswith("hil-e1-proposed") for line in lines)


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """crane-cosim list | head -1: the closed pipe is no error about an --out folder, nor a traceback."""
    listing = subprocess.Popen([sys.executable, "-m", "cosim.cli", "list"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)
    listing.stdout.close()  # before the command writes its first line
    said = listing.stderr.read().decode()
    assert listing.wait() == 1 and said == ""


def test_run_with_overrides_and_jacobi(tmp_path):
    out = tmp_path / "run"
    done = cosim("run", "g1-proposed-xd1", "--out", out, "--set", "controller.k_p=1.5", "--stop-time", "3",
                 "--step", "0.01", "--algorithm", "jacobi")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    settings = metrics["settings"]
    assert settings["algorithm"] == "jacobi" and settings["step"] == 0.01 and settings["stop_time"] == 3.0
    assert settings["components"]["controller"]["parameters"]["k_p"] == 1.5
    assert len(results(out / "results.csv")) == 301
    assert (out / "plot.png").is_file()
    assert "x_f" in done.stdout


def test_no_plot_writes_the_same_results_and_no_plot_not_even_an_earlier_runs(tmp_path):
    out = tmp_path / "run"
    arguments = ("run", "g1-proposed-xd1", "--out", out, "--stop-time", "2")
    assert cosim(*arguments).returncode == 0
    assert (out / "plot.png").is_file()
    plotted = (out / "results.csv").read_bytes()
    done = cosim(*arguments, "--no-plot")
    assert done.returncode == 0, done.stderr
    assert not (out / "plot.png").exists()  # the earlier run's plot would not show this run
    assert (out / "results.csv").read_bytes() == plotted and "x_f" in done.stdout


def _refused(tmp_path, *args, expect):
    out = tmp_path / "out"
    done = cosim(*args, "--out", out)
    assert done.returncode == 2, done.stdout + done.stderr
    for text in expect:
        assert text in done.stderr, done.stderr
    assert not out.exists()  # nothing half-written
    return done.stderr


def test_unknown_scenario(tmp_path):
    _refused(tmp_path, "run", "g9-nothing", expect=["unknown scenario 'g9-nothing'", "g1-proposed-xd1"])


def test_missing_fmu_file(fmus, tmp_path):
    body = E1_BODY.replace("PLANT_FMU", str(tmp_path / "nowhere.fmu"))
    path = write_scenario(tmp_path / "s.toml", fmus, body)
    _refused(tmp_path, "run", path, expect=["component 'plant': cannot read FMU", "nowhere.fmu"])


#: a modelDescription that would read a file of the host into the FMU's description
XXE = (b'<?xml version="1.0"?><!DOCTYPE fmiModelDescription [<!ENTITY secret SYSTEM "file:///etc/hostname">]>'
       b'<fmiModelDescription fmiVersion="2.0" modelName="&secret;" guid="x"/>')


def _copy_with(fmu, path, extra):
    """A copy of an FMU archive with members {name: bytes} added or replaced."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(path, "w") as target:
        for info in source.infolist():
            if info.filename not in extra:
                target.writestr(info.filename, source.read(info))
        for name, data in extra.items():
            target.writestr(name, data)
    return path


@pytest.mark.parametrize("make, expect", [
    (lambda fmus, path: path.write_bytes(b"garbage") and path, "cannot read FMU {path}: File is not a zip file"),
    (lambda fmus, path: zipfile.ZipFile(path, "w").close() or path,
     "cannot read FMU {path}: \"There is no item named 'modelDescription.xml' in the archive\""),
    (lambda fmus, path: _copy_with(fmus["CranePlant"], path, {"../../escaped.txt": b"x"}),
     "{path}: member '../../escaped.txt' would be written outside the extraction folder; the archive is refused"),
    (lambda fmus, path: _copy_with(fmus["CranePlant"], path, {"/etc/escaped.txt": b"x"}),
     "{path}: member '/etc/escaped.txt' would be written outside"),
    (lambda fmus, path: _copy_with(fmus["CranePlant"], path, {"modelDescription.xml": XXE}),
     "{path}: modelDescription.xml: document type declarations and entities are refused"),
])
def test_a_corrupt_fmu_archive(fmus, tmp_path, make, expect):
    path = tmp_path / "Bad.fmu"
    make(fmus, path)
    _refused(tmp_path, "run", "e1-proposed", "--swap", f"plant={path}",
             expect=[f"component 'plant': {expect.format(path=path)}"])
    assert not (tmp_path / "escaped.txt").exists() and not (tmp_path.parent / "escaped.txt").exists()


def _with_connections(fmus, tmp_path, *connections):
    listed = ", ".join(f'"{c}"' for c in connections)
    body = E1_BODY.replace('description = "E1 with the built FMUs"', f'description = "E1"\nconnections = [{listed}]')
    return write_scenario(tmp_path / "s.toml", fmus, body)


def test_a_connection_to_a_port_that_does_not_exist(fmus, tmp_path):
    path = _with_connections(fmus, tmp_path, "plant.x -> controller.x_dott", "controller.F_a -> plant.F_a")
    _refused(tmp_path, "run", path, expect=["controller has no input 'x_dott'", "its inputs are x_dot"])


def test_output_to_output(fmus, tmp_path):
    path = _with_connections(fmus, tmp_path, "controller.F_a -> plant.x")
    _refused(tmp_path, "run", path, expect=["plant.x is an output, not an input"])


def test_unit_mismatch(fmus, tmp_path):
    path = _with_connections(fmus, tmp_path, "plant.theta -> controller.x", "controller.F_a -> plant.F_a")
    _refused(tmp_path, "run", path, expect=["plant.theta -> controller.x: unit 'rad' to 'm' breaks SSP 1.0's rule 'convertible units'"])


def test_type_mismatch(fmus, tmp_path):
    """A vendor controller whose x_d input is a Boolean (its modelDescription edited)."""
    vendor = tmp_path / "Vendor.fmu"
    with zipfile.ZipFile(fmus["CraneController"]) as source, zipfile.ZipFile(vendor, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                scalar = next(v for v in root.iter("ScalarVariable") if v.get("name") == "x_d")
                scalar.set("variability", "discrete")
                scalar.remove(scalar.find("Real"))
                ET.SubElement(scalar, "Boolean", start="false")
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            target.writestr(item, data)
    body = E1_BODY.replace("CONTROLLER_FMU", str(vendor)).replace('targets = ["controller.x_d"]', 'targets = []')
    body = body.replace('[signals.x_d]\nkind = "constant"\nvalue = 0.6\ntargets = []\n', "")
    body = body.replace('description = "E1 with the built FMUs"',
                        'description = "E1"\nconnections = ["plant.x -> controller.x_d", "controller.F_a -> plant.F_a"]')
    path = write_scenario(tmp_path / "s.toml", fmus, body)
    _refused(tmp_path, "run", path, expect=["plant.x -> controller.x_d: Real to Boolean breaks SSP 1.0's rule 'same type'"])


@pytest.mark.parametrize("change, expect", [
    (('connections = []', 'connections = [{ from = "plant.x", to = "controller.x" }]'),
     "connections[1]: expected a text 'component.output -> component.input', got a table"),
    (('connections = []', 'connections = ["plant.x controller.x"]'),
     "connections[1]: 'plant.x controller.x': expected 'component.output -> component.input'"),
    (('connections = []', 'connections = { a = "plant.x -> controller.x" }'),
     "connections: expected a list of texts 'component.output -> component.input', got a table"),
    (('[components.plant]\nfmu = "PLANT_FMU"\n[components.controller]\nfmu = "CONTROLLER_FMU"', 'components = ["plant"]'),
     "components: expected a table of components"),
    (('stop_time = 20.0', 'stop_time = "long"'), "stop_time: expected a time in s, got a text ('long')"),
    (('connections = []', 'colour = "blue"'), "colour: unknown key; the keys here are components, connections"),
    (('[components.plant]\n', '[components.plant]\nmass = 3\n'), "components.plant.mass: unknown key; the keys here are "
                                                                   "fmu, parameters"),
    (('[components.plant]\n', '[components.plant]\nparameters = 4\n'),
     "components.plant.parameters: expected a table of start values (NAME = value), got a number (4)"),
    (('targets = ["controller.x_d"]', 'targets = "controller.x_d"'),
     "signals.x_d.targets: expected a list of texts 'component.input', got a text ('controller.x_d')"),
    (('targets = ["controller.x_d"]', 'targets = [3]'), "signals.x_d.targets[1]: expected a text 'component.input', "
                                                        "got a number (3)"),
    (('value = 0.6', 'value = 0.6\nfile = "x.csv"'), "signals.x_d.file: unknown key; the keys here are value"),
])
def test_a_scenario_entry_of_the_wrong_shape_names_the_file_and_the_entry(fmus, tmp_path, change, expect):
    body = E1_BODY.replace('description = "E1 with the built FMUs"', 'description = "E1"\nconnections = []')
    assert change[0] in body
    path = write_scenario(tmp_path / "s.toml", fmus, body.replace(change[0], change[1], 1))
    _refused(tmp_path, "run", path, expect=[f"{path}: {expect}"])


def test_a_value_outside_the_declared_range(tmp_path):
    _refused(tmp_path, "run", "e1-proposed", "--set", "plant.m=-1",
             expect=["plant.m = -1 is outside the range the FMU declares, [0.001, 1e+06] kg"])


def test_an_unknown_parameter_names_the_closest(tmp_path):
    _refused(tmp_path, "run", "e1-proposed", "--set", "controller.kapa=3", expect=["controller.kapa", "kappa"])


def test_a_malformed_ssp_file(tmp_path):
    (tmp_path / "bad.ssp").write_bytes(b"garbage")
    _refused(tmp_path, "run", "--system", tmp_path / "bad.ssp", expect=["not a readable SSP archive"])


@pytest.mark.parametrize("step", ["0", "-0.005"])
def test_a_non_positive_step(tmp_path, step):
    _refused(tmp_path, "run", "e1-proposed", "--step", step, expect=["the communication step must be a finite number > 0 s"])


@pytest.mark.parametrize("interval, expect", [
    ("0", "the output interval must be a finite number > 0 s, got 0.0"),
    ("nan", "the output interval must be a finite number > 0 s, got nan"),
    ("0.0123", "the output interval 0.0123 s is not a whole multiple of the communication step 0.005 s; "
               "use for example 0.01 s"),
])
def test_an_output_interval_that_is_not_a_multiple_of_the_step(tmp_path, interval, expect):
    _refused(tmp_path, "run", "e1-proposed", "--output-interval", interval, expect=[expect])


def test_an_fmu_failing_mid_run_stops_with_its_message_and_keeps_the_rows(fmus, tmp_path):
    """A target series with a gap (NaN) at t = 1 s: the controller refuses it with fmi2Error."""
    series = tmp_path / "target.csv"
    series.write_text("time,x_d\n0,0.6\n0.999,0.6\n1.0,nan\n20,0.6\n")
    body = E1_BODY.replace('kind = "constant"\nvalue = 0.6', f'kind = "csv"\nfile = "{series}"\ncolumn = "x_d"\ninterpolation = "hold"')
    path = write_scenario(tmp_path / "s.toml", fmus, body)
    out = tmp_path / "out"
    done = cosim("run", path, "--out", out)
    assert done.returncode == 1
    assert "stopped at step 200 (t = 1 s)" in done.stderr
    assert "controller: fmi2SetReal returned error" in done.stderr
    assert "x_d = nan refused" in done.stderr
    assert "the FMU refused a call or a value (its log above names it): correct that input" in done.stderr
    assert len(results(out / "results.csv")) == 200  # every row before the failure
    assert not (out / "metrics.json").exists()
    shutil.rmtree(out)


def test_a_model_exception_mid_run_stops_with_advice_and_keeps_the_rows(fmus, tmp_path):
    out = tmp_path / "out"
    done = cosim("run", "e1-proposed", "--swap", f"plant={faulty_copy(fmus['CranePlant'], tmp_path)}", "--out", out)
    assert done.returncode == 1
    assert "stopped at step 100 (t = 0.5 s): plant: fmi2DoStep returned fatal" in done.stderr
    assert "RuntimeError('injected fault')" in done.stderr
    assert "a fault of that FMU, not of the scenario; report it to the FMU's author with this log" in done.stderr
    assert f"the 101 rows before it are in {out / 'results.csv'}" in done.stderr
    assert len(results(out / "results.csv")) == 101


def test_metric_roles_that_name_no_recorded_column(fmus, tmp_path):
    path = write_scenario(tmp_path / "s.toml", fmus, E1_BODY.replace('position = "plant.x"', 'position = "plant.y"'))
    _refused(tmp_path, "run", path, expect=["metrics.position = 'plant.y' is not a recorded column; the columns are "
                                            "plant.x, plant.x_dot"])


def test_an_interrupted_run_keeps_its_rows_and_says_where_they_are(tmp_path):
    """Ctrl-C (SIGINT) in the middle of a long run."""
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "e1-proposed", "--stop-time", "600",
                                "--out", str(out)], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600  # only against a hang: the first run may build the FMUs
    while not (out / "results.csv").exists() or len((out / "results.csv").read_text().splitlines()) < 50:
        assert process.poll() is None, f"the run ended before its 50th row: {process.stderr.read()}"
        assert time.monotonic() < deadline, "no 50 rows in 10 minutes"
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 1
    rows = len(results(out / "results.csv"))
    assert f"e1-proposed: interrupted; the {rows} rows before it are in {out / 'results.csv'}" in stderr
    assert rows >= 49


def test_an_output_folder_that_cannot_be_made(tmp_path):
    (tmp_path / "file").write_text("")
    done = cosim("run", "e1-proposed", "--out", tmp_path / "file" / "out")
    assert done.returncode == 2
    assert f"crane-cosim: Not a directory: {tmp_path / 'file' / 'out'}; choose another --out folder" in done.stderr


def test_a_disk_that_fills_up_mid_run_keeps_the_rows_written(fmus, monkeypatch, tmp_path):
    """results.csv on a disk that takes 40 kB and then no more: the run stops with the error, and
    the message counts the rows that are on disk."""
    class Full:
        def __init__(self, file):
            self.file, self.room = file, 40_000

        def write(self, text):
            if len(text) > self.room:
                raise OSError(errno.ENOSPC, "No space left on device")
            self.room -= len(text)
            return self.file.write(text)

        def __getattr__(self, name):
            return getattr(self.file, name)
    opened = recording.CsvRecorder.__init__

    def on_a_small_disk(self, path, columns):
        opened(self, path, columns)
        self.file = Full(self.file)
    monkeypatch.setattr(recording.CsvRecorder, "__init__", on_a_small_disk)
    with pytest.raises(runner.RunFailed) as stopped:
        runner.run(scenario.load(write_scenario(tmp_path / "e1.toml", fmus, E1_BODY)), tmp_path, plot=False)
    kept = len(results(tmp_path / "results.csv"))
    assert "e1: the run stopped: [Errno 28] No space left on device" in str(stopped.value)
    assert f"the {kept} rows before it are in {tmp_path / 'results.csv'}" in str(stopped.value)
    assert 0 < kept < 4001


def test_a_report_file_of_ones_own_is_checked_before_anything_runs(tmp_path):
    """report --config: an unknown section, a figure or claim on a scenario the file does not run,
    a scenario that is not a simulated one; each named, nothing written."""
    config = tmp_path / "mine.toml"
    config.write_text('scenarios = ["e1-proposed", "hil-e1-proposed"]\ncolour = "red"\n'
                      '[[figures]]\nfile = "a.png"\ntitle = "A"\nscenarios = ["g2-proposed"]\n'
                      '[[claims]]\ntext = "less swing"\nscenario = "e1-proposed"\nmetric = "theta_max_deg"\n'
                      'below_scenario = "e1-energy"\n')
    done = cosim("report", "--config", config, "--out", tmp_path / "report")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    for message in (f"{config}: 'colour' is not a section of a report file",
                    f"{config}: figure 'a.png' needs the scenario 'g2-proposed', which 'scenarios' does not run",
                    f"{config}: claim 'less swing' needs the scenario 'e1-energy'",
                    f"{config}: 'scenarios': 'hil-e1-proposed' is not a simulated scenario"):
        assert message in done.stderr, done.stderr
    assert not (tmp_path / "report").exists()


def test_version_and_python_m_cosim():
    done = cosim("--version")
    assert done.returncode == 0 and done.stdout.startswith(f"crane-cosim {VERSION} (gantry-crane-fmus): FMI 2.0 and 3.0")
    module = subprocess.run([sys.executable, "-m", "cosim", "list"], capture_output=True, text=True)
    assert module.returncode == 0 and module.stdout == cosim("list").stdout


def test_fmus_copies_the_fmus_to_a_folder_fmus_here_by_default(tmp_path):
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "fmus", "CranePlant", "--fmi", "2,3"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "fmus" / "CranePlant.fmu").is_file() and (tmp_path / "fmus" / "fmi3" / "CranePlant.fmu").is_file()
    assert "2 FMUs in fmus" in done.stdout
    unknown = cosim("fmus", "Crane", "--out", tmp_path / "other")
    assert unknown.returncode == 2 and "unknown model(s) Crane; the models are CranePlant" in unknown.stderr
