"""SSP 1.0: what export-ssp writes is valid against the SSP schemas, reads back whole (also in
fmpy's SSP reader), and runs to the same results; malformed files are refused."""
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from lxml import etree

from cosim import ssp
from cosim.system import ConfigurationError
from cosim_helpers import E1_BODY, cosim, results, write_scenario
from ssp_helpers import assert_same_system

SCHEMA = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"


@pytest.fixture
def exported(fmus, tmp_path):
    scenario_file = write_scenario(tmp_path / "e1.toml", fmus, E1_BODY)
    done = cosim("export-ssp", scenario_file, tmp_path / "e1.ssp", "--stop-time", "2")
    assert done.returncode == 0, done.stderr
    return scenario_file, tmp_path / "e1.ssp"


def test_the_ssd_is_valid_against_the_ssp_schema(exported):
    with zipfile.ZipFile(exported[1]) as archive:
        names = archive.namelist()
        document = etree.fromstring(archive.read("SystemStructure.ssd"))
    assert {"SystemStructure.ssd", "resources/CranePlant.fmu", "resources/CraneController.fmu"} <= set(names)
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    assert schema.validate(document), schema.error_log


def test_every_connection_is_explicit_and_fmpy_reads_it(exported):
    from fmpy.ssp.ssd import read_ssd
    system = ssp.read(exported[1])
    wired = {str(c) for c in system.connections}
    assert wired == {"plant.x -> controller.x", "plant.x_dot -> controller.x_dot", "plant.theta -> controller.theta",
                     "plant.theta_dot -> controller.theta_dot", "controller.F_a -> plant.F_a"}
    assert system.stop_time == 2.0 and system.step == 0.005
    assert system.signals[0].name == "x_d" and system.signals[0].targets == ["controller.x_d"]
    ssd = read_ssd(str(exported[1]))
    assert {e.name for e in ssd.system.elements} == {"plant", "controller"}
    assert len(ssd.system.connections) == 5


def test_the_ssp_runs_to_the_scenario_results(exported, tmp_path):
    scenario_file, archive = exported
    assert cosim("run", "--no-plot", scenario_file, "--out", tmp_path / "a", "--stop-time", "2").returncode == 0
    done = cosim("run", "--no-plot", "--system", archive, "--out", tmp_path / "b")
    assert done.returncode == 0, done.stderr
    a, b = results(tmp_path / "a" / "results.csv"), results(tmp_path / "b" / "results.csv")
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name])


def test_an_ssd_file_refers_to_the_fmus_where_they_are(fmus, tmp_path):
    scenario_file = write_scenario(tmp_path / "e1.toml", fmus, E1_BODY)
    assert cosim("export-ssp", scenario_file, tmp_path / "e1.ssd").returncode == 0
    system = ssp.read(tmp_path / "e1.ssd")
    assert system.components["plant"].source == str(Path(fmus["CranePlant"]).resolve())


@pytest.mark.parametrize("content, message", [
    (b"not xml at all", "not well-formed XML"),
    (b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]><x>&e;</x>', "entities are refused"),
    (b'<a/>', "not ssd:SystemStructureDescription"),
    (b'<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="n"/>',
     "needs exactly one ssd:System, has 0"),
])
def test_malformed_ssd_is_refused(tmp_path, content, message):
    path = tmp_path / "bad.ssd"
    path.write_bytes(content)
    with pytest.raises(ConfigurationError, match=message):
        ssp.read(path)


def test_an_archive_member_that_climbs_out_is_refused(tmp_path):
    path = tmp_path / "evil.ssp"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", "<x/>")
        archive.writestr("../../escaped.txt", "x")
    with pytest.raises(ConfigurationError, match="outside the extraction folder"):
        ssp.read(path)
    assert not (tmp_path.parent / "escaped.txt").exists()
    (tmp_path / "junk.ssp").write_bytes(b"PK not a zip")
    with pytest.raises(ConfigurationError, match="not a readable SSP archive"):
        ssp.read(tmp_path / "junk.ssp")


def test_a_system_file_may_call_only_the_projects_signal_functions(fmus, tmp_path):
    """A function signal imports and calls the code it names; an SSP can come from anyone."""
    scenario_file = write_scenario(tmp_path / "e1.toml", fmus, E1_BODY)
    assert cosim("export-ssp", scenario_file, tmp_path / "e1.ssd").returncode == 0
    text = (tmp_path / "e1.ssd").read_text()
    hostile = text.replace('"kind": "constant"', '"function": "os:system", "kind": "function"')
    assert hostile != text
    (tmp_path / "hostile.ssd").write_text(hostile)
    with pytest.raises(ConfigurationError, match="signal 'x_d' calls 'os:system'; a system file may only call "
                                                 "functions of crane.signals"):
        ssp.read(tmp_path / "hostile.ssd")


def test_every_scenario_reads_back_unchanged_from_its_export(tmp_path):
    """export-ssp then run --system: the same components, parameters, connections, signals,
    experiment and annotations, for every shipped scenario; and no warning."""
    from cosim.paper import project_fmus
    from cosim import scenario
    from cosim.engine.master import Master
    for name in scenario.names():
        system = scenario.load(name, project_fmus.resolve)
        master = Master(system, base_dir=scenario.SCENARIOS)
        back = ssp.read(ssp.write(master, tmp_path / f"{name}.ssp"))
        assert back.warnings == [], (name, back.warnings)
        assert_same_system(back, system, master, name)
