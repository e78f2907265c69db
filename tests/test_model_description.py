"""modelDescription.xml of each FMU: valid for fmpy, SI units everywhere, ranges, structure."""
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import build_fmus

MODELS = tuple(build_fmus.MODELS)
#: the models whose outputs depend directly on their inputs
FEED_THROUGH = ("CraneController", "EnergyController", "LinearTransformation")


def _xml(path):
    with zipfile.ZipFile(path) as archive:
        return ET.fromstring(archive.read("modelDescription.xml"))


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_finds_no_problem(fmus, model):
    assert validate_fmu(str(fmus[model])) == []
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmus[model])],
                            capture_output=True, text=True)
    assert "No problems found" in result.stdout, result.stdout + result.stderr


@pytest.mark.parametrize("model", MODELS)
def test_every_real_has_an_si_unit_and_angles_show_degrees(fmus, model):
    root = _xml(fmus[model])
    units = {unit.get("name"): unit for unit in root.find("UnitDefinitions")}
    for scalar in root.find("ModelVariables"):
        real = scalar.find("Real")
        if real is None:
            assert any(scalar.find(kind) is not None for kind in ("Boolean", "Enumeration", "Integer", "String"))
            continue
        assert real.get("unit") in units, scalar.get("name")
        assert scalar.get("description"), scalar.get("name")
        if real.get("unit") == "rad":
            assert real.get("displayUnit") == "deg"
    if "rad" in units:
        degree = units["rad"].find("DisplayUnit")
        assert degree.get("name") == "deg" and float(degree.get("factor")) == pytest.approx(180 / math.pi)
    if "N" in units:
        assert units["N"].find("BaseUnit").attrib == {"kg": "1", "m": "1", "s": "-2"}


def test_fmpy_info_shows_a_unit_for_every_port(fmus):
    for model in MODELS:
        result = subprocess.run([sys.executable, "-m", "fmpy", "info", str(fmus[model])],
                                capture_output=True, text=True, check=True)
        rows = {line.split()[0]: line.split() for line in result.stdout.splitlines() if line.split()}
        ports = [v for v in read_model_description(fmus[model]).modelVariables
                 if v.causality in ("input", "output") and v.type == "Real"]
        assert ports
        for variable in ports:
            assert variable.unit in rows[variable.name], (model, variable.name)


@pytest.mark.parametrize("model", MODELS)
def test_every_parameter_declares_its_valid_range(fmus, model):
    description = read_model_description(fmus[model])
    for variable in description.modelVariables:
        if variable.causality == "parameter" and variable.type == "Real":
            assert variable.min is not None and variable.max is not None, variable.name
            assert float(variable.min) <= float(variable.start) <= float(variable.max), variable.name


@pytest.mark.parametrize("model", MODELS)
def test_structure_and_default_experiment(fmus, model):
    description = read_model_description(fmus[model])
    experiment = description.defaultExperiment
    assert [float(v) for v in (experiment.startTime, experiment.stopTime, experiment.stepSize)] == [0.0, 20.0, 0.005]
    outputs = [v for v in description.modelVariables if v.causality == "output"]
    assert [u.variable for u in description.outputs] == outputs
    assert [u.variable for u in description.initialUnknowns] == outputs
    inputs = {v.name for v in description.modelVariables if v.causality == "input"}
    for unknown in description.outputs:
        names = {v.name for v in unknown.dependencies}
        # controllers and the transformation feed their inputs through; a plant's outputs are
        # states, a signal's a function of time (no feed-through)
        assert names == (inputs if model in FEED_THROUGH else set())


def test_saturation_is_an_enumeration(fmus):
    root = _xml(fmus["CraneController"])
    items = root.find("TypeDefinitions/SimpleType/Enumeration")
    assert [(i.get("name"), i.get("value")) for i in items] == [("tanh", "1"), ("arctan", "2")]


def test_defaults_are_the_testbed_set_and_its_gains(fmus):
    def starts(model):
        return {v.name: v.start for v in read_model_description(fmus[model]).modelVariables}
    plant = starts("CranePlant")
    assert [float(plant[k]) for k in ("M", "m", "l", "g", "F_r0", "epsilon", "k_r")] == [6.5, 1.0, 0.75, 9.8, 4.4, 0.01, -0.5]
    proposed = starts("CraneController")
    assert [float(proposed[k]) for k in ("k_p", "alpha", "kappa", "M", "m", "l")] == [2.8, 1.0, 44.0, 6.5, 1.0, 0.75]
    energy = starts("EnergyController")
    assert [float(energy[k]) for k in ("k_p", "k_d", "k_E", "k_v")] == [60.0, 7.5, 1.2, 1.8]
