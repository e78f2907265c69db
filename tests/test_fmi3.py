"""FMI 3.0 co-simulation FMUs in the master, beside FMI 2.0 ones: the vendor plant's FMI 3.0 twin
(tests/vendor_plant3, the same C physics as tests/vendor_plant) swapped in through the same map
file gives E1 exactly as the FMI 2.0 vendor plant does, in both orderings; what the master does
not exchange (arrays, clocks), an FMI 1.0 FMU and export-fmu of an FMI 3.0 FMU are refused
before anything runs."""
import re
import zipfile

import numpy as np
import pytest

from conftest import VENDOR
from cosim.engine import recording
from cosim_helpers import cosim


def _e1(tmp_path, fmu, algorithm, *extra):
    out = tmp_path / f"{fmu.stem}-{algorithm}"
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={fmu}", "--map", VENDOR / "map.json", "--algorithm", algorithm,
                 "--stop-time", "5", "--out", out, *extra)
    assert done.returncode == 0, done.stderr
    return recording.read(out / "results.csv")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_fmi3_twin_of_the_vendor_plant_gives_e1_as_the_fmi2_plant(vendor_fmu, vendor3_fmu, tmp_path, algorithm):
    """The controller is the project's FMI 2.0 FMU in both runs: one system of both versions."""
    two, three = _e1(tmp_path, vendor_fmu, algorithm), _e1(tmp_path, vendor3_fmu, algorithm)
    assert set(two) == set(three)
    for column in two:
        assert np.max(np.abs(two[column] - three[column])) <= 1e-12, column
    assert three["plant.x"][-1] > 0.4  # the crane is on its way to its target, 0.6 m


def _edited(fmu, path, edit):
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(path, "w") as out:
        for name in source.namelist():
            data = source.read(name)
            out.writestr(name, edit(data.decode()).encode() if name == "modelDescription.xml" else data)
    return path


def _variable(xml, declaration, unknown=None):
    """The model description with one more variable (and its output entry)."""
    xml = xml.replace("</ModelVariables>", f"{declaration}\n</ModelVariables>")
    if unknown is not None:
        xml = re.sub(r"(<ModelStructure>)", rf"\1\n{unknown}", xml)
    return xml


def test_an_array_port_the_system_drives_is_refused_naming_the_feature(vendor3_fmu, tmp_path):
    arrayed = _edited(vendor3_fmu, tmp_path / "arrayed.fmu", lambda xml: _variable(
        xml, '<Float64 name="drive.forces" valueReference="90" causality="input" variability="continuous" '
             'start="0 0 0"><Dimension start="3"/></Float64>'))
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={arrayed}", "--map", VENDOR / "map.json",
                 "--set", "plant.drive.forces=1.0", "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "plant.drive.forces is an array (1 dimension), which this master does not set" in done.stderr
    assert not (tmp_path / "out").exists()


def test_an_fmu_with_clocks_is_refused_before_anything_runs(vendor3_fmu, tmp_path):
    clocked = _edited(vendor3_fmu, tmp_path / "clocked.fmu", lambda xml: _variable(
        xml, '<Clock name="sample" valueReference="91" causality="input" intervalVariability="triggered"/>'))
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={clocked}", "--map", VENDOR / "map.json",
                 "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "it declares clocks (sample), which need event mode" in done.stderr


def test_an_fmi1_fmu_is_refused_naming_the_versions_the_master_runs(tmp_path):
    fmu = tmp_path / "old.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", '<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="1.0" '
                         'modelName="old" modelIdentifier="old" guid="{1}" numberOfContinuousStates="0" '
                         'numberOfEventIndicators="0"><ModelVariables/><Implementation><CoSimulation_StandAlone>'
                         '<Capabilities/></CoSimulation_StandAlone></Implementation></fmiModelDescription>')
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={fmu}", "--map", VENDOR / "map.json", "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "an FMI 1.0 FMU; this master runs FMI 2.0 and 3.0 co-simulation FMUs" in done.stderr


def test_export_fmu_of_a_system_with_an_fmi3_fmu_is_refused(vendor3_fmu, tmp_path):
    done = cosim("export-fmu", "e1-proposed", tmp_path / "loop.fmu", "--swap", f"plant={vendor3_fmu}", "--map",
                 VENDOR / "map.json")
    assert done.returncode == 2
    assert "plant is an FMI 3.0 FMU; an FMI 2.0 container embeds FMI 2.0 FMUs only (export-fmu --fmi 3" in done.stderr
    assert not (tmp_path / "loop.fmu").exists()
