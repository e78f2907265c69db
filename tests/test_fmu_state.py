"""FMU state: every FMU but the testbed bridge saves, restores and serializes its state (FMI 2.0
and 3.0), through fmpy's API, and a state that does not fit is refused, leaving the instance usable.

The truth is the FMUs' own uninterrupted run: a second half run from a restored state, or from a
state deserialized in another process, equals it bit for bit."""
import json
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from fmi_instance import Unit

H = 0.005
HALF = 2000  # 10 s of 5 ms steps
STATES = ("x", "x_dot", "theta", "theta_dot")
PAIR = ("CranePlant", "CraneController")


@pytest.fixture
def units(fmus, fmus3):
    """``units(fmi)``: a fresh CranePlant and CraneController of FMI version ``fmi``, initialized."""
    made = []

    def make(fmi, models=PAIR):
        built = fmus if fmi == "2" else fmus3
        pair = [Unit(built[m], m.lower()) for m in models]
        for unit in pair:
            unit.start()
        made.extend(pair)
        return pair
    yield make
    for unit in made:
        unit.slave.freeInstance()


def run(plant, controller, first, last, algorithm):
    """Steps ``first`` to ``last`` of E1 (x_d at the controller's 0.6 m start value); the rows of
    the plant's states and the force at each point."""
    rows = []
    for k in range(first, last):
        y = plant.get(*STATES)
        if algorithm == "gauss-seidel":
            controller.set(**dict(zip(STATES, y)))
            F_a = controller.get("F_a")[0]
        else:  # Jacobi: the force of the previous point's inputs
            F_a = controller.get("F_a")[0]
            controller.set(**dict(zip(STATES, y)))
        plant.set(F_a=F_a)
        plant.step(k)
        controller.step(k)
        rows.append((*y, F_a))
    return np.array(rows)


@pytest.mark.parametrize("fmi", ["2", "3"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_restored_state_runs_the_second_half_again_bit_for_bit(units, fmi, algorithm):
    plant, controller = units(fmi)
    run(plant, controller, 0, HALF, algorithm)
    saved = [unit.slave.getFMUState() if fmi == "3" else unit.slave.getFMUstate() for unit in (plant, controller)]
    first = run(plant, controller, HALF, 2 * HALF, algorithm)
    for unit, state in zip((plant, controller), saved):
        (unit.slave.setFMUState if fmi == "3" else unit.slave.setFMUstate)(state)
    again = run(plant, controller, HALF, 2 * HALF, algorithm)
    assert np.array_equal(first, again)
    assert abs(first[-1, 0] - 0.6) < 0.01  # the cart arrived: the second half is a real run
    for unit, state in zip((plant, controller), saved):
        (unit.slave.freeFMUState if fmi == "3" else unit.slave.freeFMUstate)(state)


CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    from test_fmu_state import HALF, Unit, run
    paths, states, algorithm = json.loads(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[4]
    pair = [Unit(path, name) for path, name in zip(paths, ("plant", "controller"))]
    for unit, hexed in zip(pair, states):  # fresh instances, never initialized: the state is all
        restore = unit.slave.deserializeFMUState if unit.fmi == "3" else unit.slave.deSerializeFMUstate
        state = restore(bytes.fromhex(hexed))
        (unit.slave.setFMUState if unit.fmi == "3" else unit.slave.setFMUstate)(state)
    print(json.dumps(run(*pair, HALF, 2 * HALF, algorithm).tolist()))
""")


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_serialized_state_continues_in_another_process_bit_for_bit(units, fmus, fmus3, fmi):
    plant, controller = units(fmi)
    run(plant, controller, 0, HALF, "gauss-seidel")
    serialized = []
    for unit in (plant, controller):
        state = unit.slave.getFMUState() if fmi == "3" else unit.slave.getFMUstate()
        serialized.append(bytes(unit.slave.serializeFMUState(state) if fmi == "3"
                                else unit.slave.serializeFMUstate(state)).hex())
    uninterrupted = run(plant, controller, HALF, 2 * HALF, "gauss-seidel")
    built = fmus if fmi == "2" else fmus3
    done = subprocess.run([sys.executable, "-c", CHILD, str(Path(__file__).parent),
                           json.dumps([str(built[m]) for m in PAIR]), json.dumps(serialized), "gauss-seidel"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(np.array(json.loads(done.stdout.splitlines()[-1])), uninterrupted)


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_master_that_rolls_back_every_step_gives_the_plain_run(units, fmi):
    """At every point: save both, step, restore both, step again (as a master with step
    rejection retries a step): the run equals the plain one."""
    plant, controller = units(fmi)
    plain = run(plant, controller, 0, 400, "gauss-seidel")
    plant2, controller2 = units(fmi)
    get = "getFMUState" if fmi == "3" else "getFMUstate"
    put = "setFMUState" if fmi == "3" else "setFMUstate"
    free = "freeFMUState" if fmi == "3" else "freeFMUstate"
    rows = []
    for k in range(400):
        saved = [getattr(unit.slave, get)() for unit in (plant2, controller2)]
        rejected = run(plant2, controller2, k, k + 1, "gauss-seidel")
        for unit, state in zip((plant2, controller2), saved):
            getattr(unit.slave, put)(state)
            getattr(unit.slave, free)(state)
        rows.append(run(plant2, controller2, k, k + 1, "gauss-seidel")[0])
        assert np.array_equal(rejected[0], rows[-1])
    assert np.array_equal(np.array(rows), plain)


def _serialized(unit):
    fmi3 = unit.fmi == "3"
    state = unit.slave.getFMUState() if fmi3 else unit.slave.getFMUstate()
    data = bytes(unit.slave.serializeFMUState(state) if fmi3 else unit.slave.serializeFMUstate(state))
    (unit.slave.freeFMUState if fmi3 else unit.slave.freeFMUstate)(state)
    return data


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_serialized_state_ends_in_zlibs_crc_32_of_its_bytes(units, fmi):
    """The format's checksum is the CRC-32 of zlib (and of zip and PNG), computed here by zlib
    itself: states of several lengths, so that each remainder of the layer's eight bytes at a
    time is met."""
    plant, controller = units(fmi)
    lengths = set()
    for k in range(12):
        for unit in (plant, controller):
            data = _serialized(unit)
            assert data[-4:] == zlib.crc32(data[:-4]).to_bytes(4, "little")
            lengths.add(len(data) % 8)
        run(plant, controller, k, k + 1, "gauss-seidel")
    assert len(lengths) >= 4


def _still_usable(plant, controller):
    run(plant, controller, 0, 1, "gauss-seidel")


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_states_that_do_not_fit_are_refused_naming_why_and_the_instance_goes_on(units, fmi):
    plant, controller = units(fmi)
    deserialize = "deserializeFMUState" if fmi == "3" else "deSerializeFMUstate"
    put = "setFMUState" if fmi == "3" else "setFMUstate"
    data = _serialized(plant)
    message = controller.refused(deserialize, data)
    assert "the serialized FMU state is of CranePlant, not of CraneController" in message
    state = plant.slave.getFMUState() if fmi == "3" else plant.slave.getFMUstate()
    assert "the FMU state is of CranePlant" in controller.refused(put, state)
    message = plant.refused(deserialize, data[:len(data) // 2])
    assert f"cut short or too long: {len(data) // 2} bytes, where its header says {len(data)}" in message
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x01
    assert "corrupted: its checksum (CRC-32) does not match" in plant.refused(deserialize, bytes(flipped))
    assert "no serialized FMU state of this project's FMUs" in plant.refused(deserialize, b"\0" * len(data))
    _still_usable(plant, controller)


def test_a_state_of_the_fmi2_twin_is_refused_by_the_fmi3_one(units):
    plant2, _ = units("2")
    plant3, _ = units("3")
    message = plant3.refused("deserializeFMUState", _serialized(plant2))
    assert "the serialized FMU state is of an FMI 2.0 FMU (CranePlant); this is the FMI 3.0 CranePlant" in message
    message = plant2.refused("deSerializeFMUstate", _serialized(plant3))
    assert "of an FMI 3.0 FMU (CranePlant); this is the FMI 2.0 CranePlant" in message


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_the_testbed_bridge_cannot_save_its_state_and_says_why(fmus, fmus3, fmi):
    bridge = Unit((fmus if fmi == "2" else fmus3)["CraneTestbed"], "bridge")
    try:
        message = bridge.refused("getFMUState" if fmi == "3" else "getFMUstate")
        assert "cannot be rewound" in message
    finally:
        bridge.slave.freeInstance()
    flags = bridge.description.coSimulation
    assert (flags.canGetAndSetFMUstate, flags.canSerializeFMUstate) == (False, False)


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_every_other_fmu_declares_its_state(fmus, fmus3, fmi):
    for name, path in (fmus if fmi == "2" else fmus3).items():
        if name != "CraneTestbed":
            flags = read_model_description(path).coSimulation
            assert (flags.canGetAndSetFMUstate, flags.canSerializeFMUstate) == (True, True), name


def test_the_state_reference_is_not_an_importers(units):
    plant, _ = units("2")
    assert "is no variable of this FMU" in plant.refused("getString", [4294967280])


MEMORY = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from test_fmu_state import Unit
    def resident():
        return int(next(l for l in open("/proc/self/status") if l.startswith("VmRSS")).split()[1])
    plant = Unit(sys.argv[2], "plant")
    plant.start()
    get, free = ("getFMUState", "freeFMUState") if plant.fmi == "3" else ("getFMUstate", "freeFMUstate")
    for cycle in range(10000):
        getattr(plant.slave, free)(getattr(plant.slave, get)())
        if cycle == 999:
            warm = resident()
    print(warm, resident())
""")


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_10000_get_and_free_cycles_do_not_grow_memory(fmus, fmus3, fmi):
    done = subprocess.run([sys.executable, "-c", MEMORY, str(Path(__file__).parent),
                           str((fmus if fmi == "2" else fmus3)["CranePlant"])], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    warm, end = map(int, done.stdout.split())
    # a state kept by mistake (its 0.6 KB text, its snapshot) would add 5 MB over the 9000 cycles
    assert end - warm < 512, (warm, end)


def test_model_exchange_saves_and_restores_the_plant_between_solver_steps(fmus3):
    """CranePlant for model exchange (FMI 3.0): explicit Euler steps of the importer's own, 200 of
    them after a saved state and again after restoring it, give the same states bit for bit."""
    import ctypes

    from test_fmi3_fmus import Instance3
    plant = Instance3(fmus3["CranePlant"], "ModelExchange")
    fmu = plant.fmu
    try:
        fmu.setFloat64([plant.vr["theta0"]], [0.1])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        x, dx = (ctypes.c_double * 4)(), (ctypes.c_double * 4)()

        def euler(first, steps):
            for k in range(first, first + steps):
                fmu.setTime(k * 1e-3)
                fmu.getContinuousStates(x, 4)
                fmu.getContinuousStateDerivatives(dx, 4)
                fmu.setContinuousStates((ctypes.c_double * 4)(*(a + 1e-3 * b for a, b in zip(x, dx))), 4)
            fmu.getContinuousStates(x, 4)
            return list(x)

        euler(0, 100)
        saved = fmu.getFMUState()
        first = euler(100, 200)
        fmu.setFMUState(saved)
        assert euler(100, 200) == first and first[2] != 0.1
        fmu.freeFMUState(saved)
    finally:
        fmu.freeInstance()


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_c_host_serializes_both_states_and_a_fresh_c_host_continues_bit_for_bit(fmus, fmus3, c_host, host3, fmi,
                                                                                  tmp_path):
    """No Python host: the C importer (FMI 2.0, tests/c_importer/host.c) and the FMI 3.0 C host
    write both states at 10 s, and a second process of theirs starts from the files."""
    from conftest import c_host_environment
    built = fmus if fmi == "2" else fmus3
    folders = {m: extract(built[m], unzipdir=tmp_path / m) for m in PAIR}
    md = {m: read_model_description(folders[m]) for m in PAIR}
    vr = {m: {v.name: v.valueReference for v in md[m].modelVariables} for m in PAIR}
    tokens = {m: md[m].guid if fmi == "2" else md[m].instantiationToken for m in PAIR}
    common = [folders["CranePlant"], "CranePlant", tokens["CranePlant"], folders["CraneController"],
              "CraneController", tokens["CraneController"], *(vr["CranePlant"][n] for n in STATES),
              *(vr["CraneController"][n] for n in STATES), vr["CraneController"]["F_a"], vr["CranePlant"]["F_a"]]
    files = [tmp_path / "plant.state", tmp_path / "controller.state"]

    def host(mode):
        if fmi == "2":
            arguments = [c_host, "loop", f"--{mode}-state", HALF, *files, 2 * HALF, H, *common]
        else:
            arguments = [host3, 2 * HALF, H, *common, vr["CraneController"]["x_d"], 0.6, mode, HALF, *files]
        done = subprocess.run(list(map(str, arguments)), capture_output=True, text=True, env=c_host_environment())
        assert done.returncode == 0, done.stderr[-3000:]
        table = np.loadtxt(done.stdout.splitlines()[1:], delimiter=",")
        return table[:, 1:] if fmi == "2" else table

    whole = host("save")
    assert all(path.stat().st_size > 300 for path in files)
    continued = host("from")
    assert len(whole) == 2 * HALF + 1 and len(continued) == HALF + 1
    assert np.array_equal(continued, whole[HALF:])


# --- crane-cosim run --save-state T=FILE, --from-state FILE ---------------------------------------
@pytest.mark.parametrize("options", [(), ("--algorithm", "jacobi"), ("--fmi", "3")])
def test_a_run_from_a_saved_state_gives_the_rest_of_the_run_byte_for_byte(options, tmp_path):
    from cosim_helpers import cosim
    state = tmp_path / "e1.state"
    done = cosim("run", "--no-plot", "e1-proposed", *options, "--out", tmp_path / "whole", "--save-state", f"10={state}")
    assert done.returncode == 0, done.stderr
    document = json.loads(state.read_text())
    assert document["step"] == HALF and sorted(document["states"]) == ["controller", "plant"]
    done = cosim("run", "--no-plot", "e1-proposed", *options, "--out", tmp_path / "rest", "--from-state", state)
    assert done.returncode == 0, done.stderr
    whole = (tmp_path / "whole" / "results.csv").read_text().splitlines()
    rest = (tmp_path / "rest" / "results.csv").read_text().splitlines()
    assert rest[0] == whole[0] and rest[1:] == whole[1 + HALF:]


def test_a_state_of_another_system_is_refused_naming_the_differences(tmp_path):
    from cosim_helpers import cosim
    state = tmp_path / "e1.state"
    assert cosim("run", "--no-plot", "e1-proposed", "--out", tmp_path / "a", "--save-state", f"5={state}").returncode == 0
    done = cosim("run", "--no-plot", "e1-proposed", "--out", tmp_path / "b", "--from-state", state, "--set", "controller.k_p=3.0")
    assert done.returncode == 2, done.stderr
    assert "controller.k_p is 2.8 in the file, 3.0 here" in done.stderr
    assert not (tmp_path / "b").exists()  # refused before anything was written
    done = cosim("run", "--no-plot", "g1-proposed-xd1", "--out", tmp_path / "c", "--from-state", state)
    assert done.returncode == 2 and "the system differ: 'e1-proposed' in the file, 'g1-proposed-xd1' here" in done.stderr


@pytest.mark.parametrize("option, expected", [
    ("--save-state=10.001=STATE", "T = 10.001 s is not a communication point of this run"),
    ("--save-state=30=STATE", "T = 30 s is not a communication point of this run"),
    ("--save-state=ten=STATE", "expected T=FILE"),
    ("--from-state=STATE", "not a state file of crane-cosim"),
])
def test_bad_state_options_are_refused_before_anything_runs(tmp_path, option, expected):
    from cosim_helpers import cosim
    (tmp_path / "STATE").write_text('{"format": "something else"}')
    done = cosim("run", "--no-plot", "e1-proposed", "--out", tmp_path / "out", option.replace("STATE", str(tmp_path / "STATE")))
    assert done.returncode == 2 and expected in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_the_hil_scenario_cannot_save_the_testbed_and_says_so(tmp_path):
    from cosim_helpers import cosim
    done = cosim("run", "--no-plot", "hil-e1-proposed", "--out", tmp_path / "out", "--save-state", f"1={tmp_path / 'x'}")
    assert done.returncode == 2, done.stderr
    assert "plant" in done.stderr and 'declares canGetAndSetFMUstate="false"' in done.stderr


def _forged(data, offset, replacement):
    """``data`` with ``replacement`` at ``offset`` and its CRC-32 made right again (zlib's CRC-32 is
    the same IEEE one), so that only the changed field can refuse it."""
    import zlib
    body = bytearray(data[:-4])
    body[offset:offset + len(replacement)] = replacement
    return bytes(body) + zlib.crc32(bytes(body)).to_bytes(4, "little")


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_another_format_version_model_or_build_is_refused_by_its_header(units, fmi):
    plant, controller = units(fmi)
    deserialize = "deserializeFMUState" if fmi == "3" else "deSerializeFMUstate"
    data = _serialized(plant)
    assert "has format version 2; this FMU reads version 1" in plant.refused(
        deserialize, data[:8] + (2).to_bytes(4, "little") + data[12:])
    assert "is of CraneFake, not of CranePlant" in plant.refused(
        deserialize, _forged(data, 16, b"CraneFake\0\0\0\0\0\0\0\0\0\0\0\0"))
    # a character of the GUID (the token) changed: to one it is not, whatever this build's is
    assert "is of another build of CranePlant" in plant.refused(
        deserialize, _forged(data, 80, b"1" if data[80:81] == b"0" else b"0"))
    _still_usable(plant, controller)


def test_a_null_or_foreign_state_pointer_is_refused(units):
    plant, controller = units("2")
    state = plant.slave.getFMUstate()
    plant.slave.freeFMUstate(state)
    assert "the FMU state is NULL" in plant.refused("setFMUstate", None)
    other = controller.slave.getFMUstate()
    assert "the FMU state is of CraneController (FMI 2.0" in plant.refused("setFMUstate", other)
    controller.slave.freeFMUstate(other)
    _still_usable(plant, controller)


#: where the model's text begins in the serialized form (docs/importing.md, "The serialized form")
TEXT_AT = 8 + 4 + 4 + 64 + 64 + 4 * 4 + 4 * 8 + 8


def _with_text(data, change):
    """``data`` with its model text (JSON) changed by ``change(document)`` and its length and
    CRC-32 made right again: a well-formed state that only the model's own checks can refuse."""
    import zlib
    length = int.from_bytes(data[TEXT_AT - 8:TEXT_AT], "little")
    document = json.loads(data[TEXT_AT:TEXT_AT + length])
    change(document)
    text = json.dumps(document, separators=(",", ":")).encode()
    body = data[:TEXT_AT - 8] + len(text).to_bytes(8, "little") + text
    return body + zlib.crc32(body).to_bytes(4, "little")


def _set(key, name, value):
    return lambda document: document[key].__setitem__(name, value)


@pytest.mark.parametrize("fmi", ["2", "3"])
@pytest.mark.parametrize("model, change, expected", [
    ("CranePlant", _set("variables", "M", "6.5"), 'M (a Real) the value "6.5", which is not a float'),
    ("CranePlant", _set("variables", "M", 6), "M (a Real) the value 6, which is not a float"),
    ("CranePlant", _set("variables", "x", True), "x (a Real) the value true, which is not a float"),
    ("CranePlant", _set("variables", "M", -1.0), "M = -1.0 refused"),
    ("CraneController", _set("variables", "estimate_rates", 1), "estimate_rates (a Boolean) the value 1, which is not a bool"),
    ("CraneController", _set("variables", "saturation", 2), "saturation (an Enumeration) the value 2, which is not a str"),
    ("CraneController", _set("variables", "saturation", "none of them"), 'saturation the item "none of them"'),
    ("CranePlant", lambda document: document["variables"].pop("M"), "the FMU state's variables are not CranePlant's"),
    ("CranePlant", _set("attributes", "state", [0.0, 0.0]), "the attribute state the value [0.0, 0.0]"),
    ("CranePlant", _set("attributes", "state", {"tuple": [{}]}), "the attribute state the value"),
    ("CranePlant", lambda document: document.__setitem__("mode", "flying"), 'the mode "flying"'),
    ("CranePlant", lambda document: document.clear(), "is not a snapshot of a model"),
])
def test_a_restored_state_whose_values_have_the_wrong_type_is_refused_by_the_model(units, fmi, model, change,
                                                                                    expected):
    plant, controller = units(fmi)
    unit = plant if model == "CranePlant" else controller
    deserialize, put, free = (("deserializeFMUState", "setFMUState", "freeFMUState") if fmi == "3"
                              else ("deSerializeFMUstate", "setFMUstate", "freeFMUstate"))
    state = getattr(unit.slave, deserialize)(_with_text(_serialized(unit), change))  # well-formed: taken
    message = unit.refused(put, state)
    getattr(unit.slave, free)(state)
    assert f"{model.lower()}': fmi{fmi}Set" in message and expected in message, message
    _still_usable(plant, controller)


def test_every_kind_of_a_restored_value_is_checked():
    """Integer and String, which the crane's models do not have, as Real and Boolean: the model's
    ``restore`` refuses a value of another type before it applies anything."""
    from itertools import count
    from fmu_framework.model import Model, Refused
    from fmu_framework.variables import Variable
    references = count()

    class Typed(Model):
        VARIABLES = (Variable("r", "parameter", "a real", 1.0), Variable("n", "parameter", "an integer", 2, "1",
                                                                         kind="Integer"),
                     Variable("b", "parameter", "a flag", False, "", kind="Boolean"),
                     Variable("s", "parameter", "a text", "a", "", kind="String"))
        SLAVE_SNAPSHOT = ()

        def register(self, variable):
            return next(references)

    model = Typed()
    text = model.snapshot()
    for name, wrong, kind in (("r", 1, "float"), ("n", 2.0, "int"), ("n", True, "int"), ("b", 0, "bool"),
                              ("s", 1, "str")):
        document = json.loads(text)
        document["variables"][name] = wrong
        with pytest.raises(Refused, match=f"{name} .* which is not a {kind}"):
            model.restore(json.dumps(document))
    model.restore(text)  # the state as it was written is taken
    assert (model.r, model.n, model.b, model.s) == (1.0, 2, False, "a")


def test_a_state_that_could_change_in_place_is_refused_at_the_get():
    """In memory an FMU state keeps the model's values as they are (Model.captured): a SNAPSHOT
    attribute that holds a list, which a later step could change under the saved state, is refused
    by name when the state is taken; numbers, texts, None and tuples of them are kept."""
    from fmu_framework import model
    from fmu_framework.fmi2 import Fmi2Slave
    from fmu_framework.variables import Variable

    class Keeper(model.Model):
        VARIABLES = (Variable("y", "output", "a value", 0.0, "1"),)
        SNAPSHOT = ("history",)

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.history = []

        def compute_outputs(self):
            self.y = float(len(self.history))

    keeper = model.fmu_class(Keeper, Fmi2Slave)(instance_name="keeper")
    assert keeper.captured("fmi2GetFMUstate") is None
    assert ("fmi2GetFMUstate: an attribute of history holds a value that can change in place"
            in keeper.log_queue[-1].msg)
    keeper.history = (1.0, ("two", None), 3)
    captured = keeper.captured("fmi2GetFMUstate")
    keeper.history = ()
    keeper.applied(captured)
    assert keeper.history == (1.0, ("two", None), 3)
    assert keeper.text_of(captured) == keeper.snapshot()  # the serialized text of the state in memory
    keeper.history = ((1.0, [2.0]),)  # a list deeper in a tuple
    assert keeper.captured("fmi2GetFMUstate") is None
    del keeper.history
    assert keeper.captured("fmi2GetFMUstate") is None
    assert "fmi2GetFMUstate: history of its FMU state is not set" in keeper.log_queue[-1].msg

    class Managed(Keeper):
        """A state attribute that the class manages cannot be put back into the instance's __dict__."""
        history = property(lambda self: (), lambda self, value: None)

    with pytest.raises(TypeError, match="history of its FMU state is managed by its class"):
        model.fmu_class(Managed, Fmi2Slave)(instance_name="managed").captured("fmi2GetFMUstate")
