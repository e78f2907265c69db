"""Swapping the plant for a vendor FMU not made with pythonfmu: a crane plant in C with names
and units of its own (mm, deg, a positive drag), compiled here with the system C compiler."""
import json
import zipfile

import numpy as np
import pytest

from conftest import VENDOR as HERE
from cosim_helpers import cosim, results


def _map(tmp_path, change):
    data = json.loads((HERE / "map.json").read_text())
    change(data)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(data))
    return path


def test_the_vendor_plant_closes_the_e1_loop_like_ours(vendor_fmu, tmp_path):
    ours = cosim("run", "--no-plot", "e1-proposed", "--out", tmp_path / "ours")
    theirs = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", HERE / "map.json",
                   "--out", tmp_path / "theirs")
    assert ours.returncode == 0 and theirs.returncode == 0, theirs.stderr
    a, b = results(tmp_path / "ours" / "results.csv"), results(tmp_path / "theirs" / "results.csv")
    for column in ("plant.x", "plant.x_dot", "plant.theta", "plant.theta_dot", "controller.F_a"):
        assert np.max(np.abs(a[column] - b[column])) < 1e-6, column  # mm and deg converted back
    assert b["plant.x"][-1] == pytest.approx(0.6, abs=0.01)
    metrics = json.loads((tmp_path / "theirs" / "metrics.json").read_text())
    assert metrics["settings"]["components"]["plant"]["fmu"] == str(vendor_fmu)


def test_one_message_lists_every_interface_problem(vendor_fmu, tmp_path):
    def damage(data):
        del data["ports"]["x"]                      # x is not found under our name
        data["ports"]["theta"] = "load.angel"       # a name the FMU lacks
        del data["parameters"]["k_r"]               # neither translated nor ignored
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", _map(tmp_path, damage),
                 "--out", tmp_path / "out")
    assert done.returncode == 2
    message = done.stderr
    assert "the map sends theta to 'load.angel', which" in message and "it has load.angle" in message
    assert "plant has no output 'x'; its outputs are" in done.stderr
    assert "plant.k_r: the map neither translates nor ignores it" in done.stderr
    assert done.stderr.count("\n  - ") >= 2  # one message, every problem


def test_ignore_drops_a_parameter_the_vendor_lacks(vendor_fmu, tmp_path):
    def ignore_k_r(data):
        del data["parameters"]["k_r"]
        data["ignore"] = ["k_r"]
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", _map(tmp_path, ignore_k_r),
                 "--stop-time", "1", "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr


def test_an_incompatible_unit_is_refused(vendor_fmu, tmp_path):
    def wrong(data):
        data["ports"]["theta"] = "trolley.velocity"
        data["ports"]["x_dot"] = "load.angle"
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", _map(tmp_path, wrong),
                 "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "plant.theta -> controller.theta: unit 'm/s' to 'rad' breaks SSP 1.0's rule 'convertible units'" in done.stderr


@pytest.mark.parametrize("content, message", [
    ("{", "not valid JSON"),
    ('{"port": {}}', "unknown key 'port'"),
    ('{"parameters": {"k_r": {"name": "d", "factor": 0}}}', "factor must not be 0"),
    ('{"ports": {"x": 3}}', "expected a name or"),
])
def test_a_malformed_map_file(vendor_fmu, tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", path, "--out", tmp_path / "out")
    assert done.returncode == 2 and message in done.stderr


def test_export_ssp_with_the_vendor_plant_converts_by_declared_units(vendor_fmu, tmp_path):
    """The SSP names the vendor's own ports and declares its mm and deg units; read back, the
    master converts by those units and gets the swapped run, metrics included."""
    archive = tmp_path / "vendor.ssp"
    done = cosim("export-ssp", "e1-proposed", archive, "--swap", f"plant={vendor_fmu}", "--map", HERE / "map.json")
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(archive) as ssp:
        text = ssp.read("SystemStructure.ssd").decode()
    assert 'startConnector="trolley.position"' in text and 'name="trolleyMass"' in text
    assert '<ssc:Unit name="mm">' in text and 'factor="0.001"' in text
    assert 'name="friction.quadraticDrag"><ssv:Real value="0.5"' in text.replace("\n", "").replace("  ", "")
    assert cosim("run", "--no-plot", "--system", archive, "--out", tmp_path / "ssp", "--stop-time", "2").returncode == 0
    assert cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={vendor_fmu}", "--map", HERE / "map.json",
                 "--stop-time", "2", "--out", tmp_path / "swapped").returncode == 0
    a, b = results(tmp_path / "ssp" / "results.csv"), results(tmp_path / "swapped" / "results.csv")
    # recorded in SI under the vendor's names: its mm and deg were converted on reading
    assert np.max(np.abs(a["plant.trolley.position"] - b["plant.x"])) < 1e-12
    assert np.max(np.abs(a["plant.load.angle"] - b["plant.theta"])) < 1e-12
    assert np.max(np.abs(a["controller.F_a"] - b["controller.F_a"])) < 1e-12
    metrics = json.loads((tmp_path / "ssp" / "metrics.json").read_text())
    assert metrics["x_f"] == json.loads((tmp_path / "swapped" / "metrics.json").read_text())["x_f"]


def test_the_controller_can_be_swapped_too(fmus, tmp_path):
    """The proposed controller replaced by the baseline FMU: the scenario's gains of (32) that the
    baseline lacks are ignored by the map, the rest keep their names."""
    mapping = tmp_path / "map.json"
    mapping.write_text(json.dumps({"ignore": ["alpha", "kappa", "M"], "parameters": {}}))
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"controller={fmus['EnergyController']}", "--map", mapping,
                 "--set", "controller.k_p=60", "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    ours = cosim("run", "--no-plot", "e1-energy", "--out", tmp_path / "energy")
    assert ours.returncode == 0
    a, b = results(tmp_path / "out" / "results.csv"), results(tmp_path / "energy" / "results.csv")
    # e1-energy's other gains are the baseline FMU's defaults, so the two runs are the same loop
    assert np.max(np.abs(a["plant.x"] - b["plant.x"])) < 1e-12
    without_map = cosim("run", "--no-plot", "e1-proposed", "--swap", f"controller={fmus['EnergyController']}", "--out", tmp_path / "x")
    assert without_map.returncode == 2 and "controller.kappa" in without_map.stderr and "controller.alpha" in without_map.stderr
