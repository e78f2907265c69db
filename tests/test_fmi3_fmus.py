"""The project's FMUs as FMI 3.0 (build_fmus.py --fmi 3): the same model classes rendered for
pythonfmu3. Each validates; the twins give E1 exactly as the FMI 2.0 FMUs do, in the master and
in a C host without Python; CranePlant's model-exchange interface integrated by fmpy's CVODE
reproduces its co-simulation; and the FMI 3.0 status layer refuses bad values and illegal call
sequences with fmi3Error, leaving the instance usable."""
import ctypes
import re
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

import build_fmus
from conftest import c_host_environment
from cosim.engine import recording
from cosim_helpers import cosim

STATES = ("x", "x_dot", "theta", "theta_dot")
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


class Instance3:
    """An FMI 3.0 instance of an FMU (fmpy's FMU3Slave or FMU3Model) with its log captured."""

    def __init__(self, fmu_path, interface="CoSimulation", name="instance"):
        self.description = read_model_description(fmu_path)
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.log = []
        kind = FMU3Slave if interface == "CoSimulation" else FMU3Model
        self.fmu = kind(guid=self.description.guid, unzipDirectory=extract(fmu_path),
                        modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(logMessage=lambda env, status, category, message:
                             self.log.append((status, message.decode())))

    def call(self, function, *args):
        """Call a method of the fmpy instance; returns (status, result)."""
        try:
            return OK, getattr(self.fmu, function)(*args)
        except FMICallException as failure:
            return failure.status, None

    def get(self, *names):
        return self.fmu.getFloat64([self.vr[n] for n in names])

    def errors(self):
        return [message for status, message in self.log if status == ERROR]


@pytest.fixture
def plant3(fmus3):
    instance = Instance3(fmus3["CranePlant"])
    yield instance
    instance.fmu.freeInstance()


def test_every_fmi3_fmu_validates_and_declares_what_the_fmi2_twin_does(fmus, fmus3):
    assert sorted(fmus3) == sorted(build_fmus.MODELS)
    for name, path in fmus3.items():
        assert validate_fmu(str(path)) == [], name
        three, two = read_model_description(path), read_model_description(fmus[name])
        assert three.fmiVersion == "3.0" and three.coSimulation.canHandleVariableCommunicationStepSize
        assert (three.defaultExperiment.stopTime, three.defaultExperiment.stepSize) == ("20.0", "0.005")
        ours3 = {v.name: v for v in three.modelVariables if v.name != "time" and not v.name.startswith("der(")}
        ours2 = {v.name: v for v in two.modelVariables}
        assert list(ours3) == list(ours2), name
        for variable, twin in ((ours3[n], ours2[n]) for n in ours2):
            assert (variable.causality, variable.unit, variable.min, variable.max, variable.start) == \
                   (twin.causality, twin.unit, twin.min, twin.max, twin.start), (name, variable.name)
        assert (three.modelExchange is not None) == (name == "CranePlant"), name
    enumerations = 0
    for name in fmus3:
        twins = [[v for v in read_model_description(path).modelVariables if v.type == "Enumeration"]
                 for path in (fmus3[name], fmus[name])]
        for three, two in zip(*twins):
            assert [(i.name, i.value) for i in three.declaredType.items] == \
                   [(i.name, i.value) for i in two.declaredType.items], (name, three.name)
            enumerations += 1
    assert enumerations == 1  # CraneController's saturation
    plant = read_model_description(fmus3["CranePlant"])
    assert [d.variable.name for d in plant.derivatives] == [f"der({s})" for s in STATES]
    theta = next(v for v in plant.modelVariables if v.name == "theta")
    assert (theta.unit, theta.displayUnit) == ("rad", "deg")


def _e1(tmp_path, label, plant, controller, algorithm):
    out = tmp_path / label
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={plant}", "--swap", f"controller={controller}",
                 "--algorithm", algorithm, "--out", out)
    assert done.returncode == 0, done.stderr
    return recording.read(out / "results.csv")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_e1_with_the_fmi3_twins_equals_e1_with_the_fmi2_fmus(fmus, fmus3, tmp_path, algorithm):
    two = _e1(tmp_path, "two", fmus["CranePlant"], fmus["CraneController"], algorithm)
    three = _e1(tmp_path, "three", fmus3["CranePlant"], fmus3["CraneController"], algorithm)
    mixed = _e1(tmp_path, "mixed", fmus3["CranePlant"], fmus["CraneController"], algorithm)
    assert set(two) == set(three) == set(mixed) and len(two["time"]) == 4001
    for column in two:
        assert np.max(np.abs(two[column] - three[column])) <= 1e-12, column
        assert np.max(np.abs(two[column] - mixed[column])) <= 1e-12, column
    assert abs(three["plant.x"][-1] - 0.6) < 0.01


def test_model_exchange_integrated_by_cvode_reproduces_the_co_simulation_plant(fmus3):
    """The same held force, the same swing start: fmpy's CVODE over the model-exchange
    interface against the plant's own Dormand-Prince sub-steps, to 1e-7 over 20 s."""
    held = np.array([(0.0, 8.0, 0.0), (20.0, 8.0, 0.0)], dtype=[("time", float), ("F_a", float), ("theta_dist", float)])
    start = {"theta0": 0.1, "x_dot0": -0.2}
    runs = {kind: simulate_fmu(fmus3["CranePlant"], fmi_type=kind, input=held, start_values=start, stop_time=20.0,
                               output_interval=0.005, relative_tolerance=1e-11, output=list(STATES),
                               **({"solver": "CVode"} if kind == "ModelExchange" else {}))
            for kind in ("ModelExchange", "CoSimulation")}
    me, cs = runs["ModelExchange"], runs["CoSimulation"]
    assert len(me) == len(cs) == 4001 and np.allclose(me["time"], cs["time"], atol=1e-12)
    for name in STATES:
        assert np.max(np.abs(me[name] - cs[name])) < 1e-7, name
    assert cs["x"][-1] > 40.0  # 8 N against 4.4 N of friction and the drag


def test_a_bad_value_is_refused_with_fmi3error_naming_it_and_the_instance_goes_on(plant3):
    status, _ = plant3.call("setFloat64", [plant3.vr["M"]], [-1.0])
    assert status == ERROR
    assert any("CranePlant 'instance': fmi3SetFloat64: M = -1.0 refused: cart mass must be a finite number in "
               "[0.01, 1e+06] kg" in line for line in plant3.errors()), plant3.log
    plant3.fmu.setFloat64([plant3.vr["theta0"]], [0.1])
    plant3.fmu.enterInitializationMode()
    plant3.fmu.exitInitializationMode()
    status, _ = plant3.call("setFloat64", [plant3.vr["F_a"]], [float("nan")])
    assert status == ERROR and "F_a = nan refused" in plant3.errors()[-1]
    status, _ = plant3.call("setFloat64", [plant3.vr["M"]], [7.0])  # fixed: before initialization only
    assert status == ERROR and "M is a fixed parameter; it can be set in instantiated or initialization mode, " \
                               "not in step mode" in plant3.errors()[-1]
    plant3.fmu.doStep(0.0, 0.005)
    assert plant3.get("theta")[0] == pytest.approx(0.1, abs=1e-4)


def test_illegal_call_sequences_are_refused_as_the_reference_fmus_refuse_them(plant3):
    status, _ = plant3.call("doStep", 0.0, 0.005)
    assert status == ERROR
    assert "fmi3DoStep: illegal call sequence" in plant3.errors()[-1]
    plant3.fmu.enterInitializationMode()
    plant3.fmu.exitInitializationMode()
    status, _ = plant3.call("doStep", 1.0, 0.005)  # not where the instance is
    assert status == ERROR and "a step must start where the last one ended" in plant3.errors()[-1]
    status, _ = plant3.call("fmi3SetFloat64", plant3.fmu.component, (ctypes.c_uint32 * 1)(4294967295), 1,
                            (ctypes.c_double * 1)(5.0), 1)  # the layer's own message to the model
    assert status == ERROR
    status, _ = plant3.call("getFloat32", [plant3.vr["x"]])
    assert status == ERROR and "Float32" in plant3.errors()[-1]
    plant3.fmu.doStep(0.0, 0.005)  # still usable
    plant3.fmu.terminate()
    status, _ = plant3.call("doStep", 0.005, 0.005)
    assert status == ERROR and "in state Terminated" in plant3.errors()[-1]


def test_model_exchange_checks_its_calls_and_applies_a_disturbance_at_an_event(fmus3):
    plant = Instance3(fmus3["CranePlant"], "ModelExchange")
    try:
        plant.fmu.enterInitializationMode()
        plant.fmu.exitInitializationMode()  # event mode
        assert plant.fmu.getNumberOfContinuousStates() == 4
        plant.fmu.setFloat64([plant.vr["theta_dist"]], [0.05])  # a discrete input: settable in event mode
        result = plant.fmu.updateDiscreteStates()
        plant.fmu.enterContinuousTimeMode()
        states = (ctypes.c_double * 4)()
        plant.fmu.getContinuousStates(states, 4)
        assert list(states) == [0.0, 0.0, 0.05, 0.0], result
        status, _ = plant.call("setFloat64", [plant.vr["theta_dist"]], [0.1])  # not in continuous-time mode
        assert status == ERROR and "theta_dist is a discrete input" in plant.errors()[-1]
        status, _ = plant.call("getContinuousStates", states, 3)
        assert status == ERROR and "4" in plant.errors()[-1] and "3" in plant.errors()[-1]
        derivatives = (ctypes.c_double * 4)()
        plant.fmu.setTime(0.0)
        plant.fmu.getContinuousStateDerivatives(derivatives, 4)
        assert derivatives[0] == 0.0 and derivatives[3] == pytest.approx(-9.8 / 0.75 * np.sin(0.05), rel=0.2)
    finally:
        plant.fmu.freeInstance()


def test_the_start_time_reaches_the_model(fmus3):
    trajectory = Instance3(fmus3["Trajectory44"])
    try:
        trajectory.fmu.enterInitializationMode(startTime=1.5)
        trajectory.fmu.exitInitializationMode()
        vr = trajectory.vr
        x_final, rate = trajectory.fmu.getFloat64([vr["x_final"], vr["rate"]])
        assert trajectory.fmu.getFloat64([vr["x_d"], vr["time"]]) == [x_final * (1 - np.exp(-rate * 1.5 ** 3)), 1.5]
        trajectory.fmu.doStep(1.5, 0.5)
        assert trajectory.fmu.getFloat64([vr["x_d"]])[0] == x_final * (1 - np.exp(-rate * 8.0))
    finally:
        trajectory.fmu.freeInstance()


INSTANCES = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
path = sys.argv[1]
description = read_model_description(path)
folder = str(extract(path))
for k in range(300):
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=folder, modelIdentifier="CranePlant", instanceName=f"i{k}")
    fmu.instantiate()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.005)
    fmu.terminate()
    fmu.freeInstance()
resources = [p for p in sys.path if p.startswith(folder)]
print(len(resources))
"""


def test_many_instances_in_one_process(fmus3):
    """pythonfmu3 imports the entry module once per process and puts the resources folder on
    sys.path at every instantiation; the slave keeps one entry of it."""
    done = subprocess.run([sys.executable, "-c", INSTANCES, str(fmus3["CranePlant"])], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split()[-1] == "1"


def test_the_fmi3_twins_close_e1_in_a_c_host_without_python(fmus, fmus3, host3, tmp_path):
    folders = {m: extract(fmus3[m]) for m in ("CranePlant", "CraneController")}
    md = {m: read_model_description(fmus3[m]) for m in folders}
    vr = {m: {v.name: v.valueReference for v in md[m].modelVariables} for m in folders}
    arguments = [host3, "4000", "0.005", folders["CranePlant"], "CranePlant", md["CranePlant"].guid,
                 folders["CraneController"], "CraneController", md["CraneController"].guid,
                 *(vr["CranePlant"][n] for n in STATES), *(vr["CraneController"][n] for n in STATES),
                 vr["CraneController"]["F_a"], vr["CranePlant"]["F_a"], vr["CraneController"]["x_d"], "0.6"]
    done = subprocess.run(list(map(str, arguments)), capture_output=True, text=True, env=c_host_environment())
    assert done.returncode == 0, done.stderr[-3000:]
    rows = np.loadtxt(done.stdout.splitlines()[1:], delimiter=",")
    master = _e1(tmp_path, "two", fmus["CranePlant"], fmus["CraneController"], "gauss-seidel")
    assert len(rows) == 4001
    for column, name in enumerate(STATES, start=1):
        assert np.max(np.abs(rows[:, column] - master[f"plant.{name}"])) <= 1e-12, name
    assert np.max(np.abs(rows[:, 5] - master["controller.F_a"])) <= 1e-12


def test_export_ssp_and_export_fmu_take_fmi_3(fmus3, tmp_path):
    ssp = tmp_path / "e1.ssp"
    done = cosim("export-ssp", "e1-proposed", ssp, "--fmi", "3")
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(ssp) as archive:
        inside = [name for name in archive.namelist() if name.endswith(".fmu")]
        assert inside and all(b'fmiVersion="3.0"' in zipfile.ZipFile(archive.open(name)).read("modelDescription.xml")
                              for name in inside)
    from_ssp = cosim("run", "--no-plot", "--system", ssp, "--out", tmp_path / "from-ssp")
    assert from_ssp.returncode == 0, from_ssp.stderr
    packed = tmp_path / "loop3.fmu"
    done = cosim("export-fmu", "e1-proposed", packed, "--fmi", "3")
    assert done.returncode == 0, done.stderr
    assert read_model_description(packed).fmiVersion == "3.0"
    assert validate_fmu(str(packed)) == []
    closed = simulate_fmu(packed, stop_time=20.0, output_interval=0.005, output=["plant.x"])
    ssp_run = recording.read(tmp_path / "from-ssp" / "results.csv")
    assert np.max(np.abs(closed["plant.x"] - ssp_run["plant.x"])) <= 1e-12
    refused = cosim("run", "--no-plot", "--system", ssp, "--fmi", "3", "--out", tmp_path / "no")
    assert refused.returncode == 2 and "the SSP system" in refused.stderr and "brings its own FMUs" in refused.stderr


def test_the_model_exchange_plant_alone_is_refused_by_the_master_naming_who_integrates_it(fmus3, tmp_path):
    only = tmp_path / "CranePlantME.fmu"
    with zipfile.ZipFile(fmus3["CranePlant"]) as source, zipfile.ZipFile(only, "w") as out:
        for name in source.namelist():
            data = source.read(name)
            if name == "modelDescription.xml":
                data = re.sub(rb"\s*<CoSimulation [^>]*/>", b"", data)
            out.writestr(name, data)
    assert read_model_description(only).coSimulation is None
    done = cosim("run", "--no-plot", "e1-proposed", "--swap", f"plant={only}", "--out", tmp_path / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "a model-exchange FMU only; this master steps co-simulation FMUs. Integrate it in a tool with its own " \
           "solver (fmpy simulate, OpenModelica, Dymola, Simulink)" in done.stderr
    assert not (tmp_path / "out").exists()
