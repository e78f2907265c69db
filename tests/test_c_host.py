"""Our FMUs in a host that is not Python: a small C importer (tests/c_importer/host.c: dlopen,
fmi2Instantiate ... fmi2DoStep) with no Python in its process and nothing preloaded. The FMU's
binary brings up a Python itself (fmu_framework/native/runtime/python_runtime.c); the loop equals the
master's, from any thread, across unloads of the FMU libraries, and with a standard library
that has no site-packages at all."""
import glob
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from conftest import c_host_environment
from cosim_helpers import cosim

NAMES = ("x", "x_dot", "theta", "theta_dot")
#: the variable a user names a Python with (docs/importing.md)
VARIABLE = "GANTRY_CRANE_FMUS_PYTHON"


@pytest.fixture(scope="module")
def user_config(tmp_path_factory):
    """A user configuration folder whose gantry-crane-fmus/pythons.txt names the Python the
    suite runs in, as a build writes it (runtime_record.remember_build_python)."""
    from fmu_framework import runtime_record
    folder = tmp_path_factory.mktemp("config")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CONFIG_HOME", str(folder))
        assert runtime_record.remember_build_python() == folder / "gantry-crane-fmus" / "pythons.txt"
    return folder


def _environment(config=None, **extra):
    """The C host's environment, with ``config`` as the user's configuration folder (an empty
    one where it is None, so that no pythons.txt of the machine's user is read)."""
    return c_host_environment(**{VARIABLE: None, "XDG_CONFIG_HOME": str(config or EMPTY_CONFIG), **extra})


#: a configuration folder with no pythons.txt
EMPTY_CONFIG = Path(__file__).resolve().parent / "c_importer"


@pytest.fixture(scope="module")
def loop(fmus, c_host, user_config):
    """``loop(*options, plant_dir=..., env=...)``: runs host.c's E1 loop; returns the process."""
    folders = {model: extract(fmus[model]) for model in ("CranePlant", "CraneController")}
    descriptions = {model: read_model_description(fmus[model]) for model in folders}
    plant, controller = ({v.name: v.valueReference for v in descriptions[m].modelVariables} for m in folders)

    def run(*options, plant_dir=None, env=None, steps=4000):
        arguments = [c_host, "loop", *options, str(steps), "0.005",
                     plant_dir or folders["CranePlant"], "CranePlant", descriptions["CranePlant"].guid,
                     folders["CraneController"], "CraneController", descriptions["CraneController"].guid,
                     *(str(plant[n]) for n in NAMES), *(str(controller[n]) for n in NAMES),
                     str(controller["F_a"]), str(plant["F_a"])]
        return subprocess.run(arguments, capture_output=True, text=True, env=env or _environment(user_config))
    run.plant_dir = folders["CranePlant"]
    return run


def _rows(done):
    """{run: array of (time, x, x_dot, theta, theta_dot, F_a)} from host.c's CSV."""
    assert done.returncode == 0, done.stderr[-3000:]
    table = np.loadtxt(done.stdout.splitlines()[1:], delimiter=",")
    return {int(run): table[table[:, 0] == run, 1:] for run in np.unique(table[:, 0])}


@pytest.fixture(scope="module")
def master_e1(tmp_path_factory):
    out = tmp_path_factory.mktemp("master")
    done = cosim("run", "--no-plot", "e1-proposed", "--out", out)
    assert done.returncode == 0, done.stderr
    return np.genfromtxt(out / "results.csv", delimiter=",", names=True, deletechars="")


def _assert_equals_master(rows, master):
    assert len(rows) == len(master) == 4001
    for column, name in enumerate(NAMES, start=1):
        assert np.max(np.abs(rows[:, column] - master[f"plant.{name}"])) < 1e-12, name
    assert np.max(np.abs(rows[:, 5] - master["controller.F_a"])) < 1e-12


def _hidden_record(fmus, tmp_path):
    """An extracted plant whose build record names Pythons that no machine has: it was built with
    3.98 and runs on 3.98 and 3.99."""
    folder = Path(extract(fmus["CranePlant"], unzipdir=tmp_path / "hidden"))
    record = folder / "resources" / "python-runtime.txt"
    lines = [line for line in record.read_text().splitlines() if not line.startswith(("version", "runs-on", "starters"))]
    record.write_text("\n".join([*lines, "version 3.98", "runs-on 3.98 3.99", "starters 3.98 3.99"]) + "\n")
    return folder


def test_the_c_host_closes_e1_without_preloading_and_equals_the_master(loop, master_e1):
    done = loop("--log")
    _assert_equals_master(_rows(done)[1], master_e1)
    # the plant brought up the Python the build ran in (the user's pythons.txt); the controller
    # found it in the process
    said = [line for line in done.stderr.splitlines() if "runs in" in line]
    assert len(said) == 2, done.stderr[-2000:]
    assert f"the Python of this user's FMU builds" in said[0] and f"Python {sys.version.split()[0]}" in said[0]
    assert "the Python already in this process" in said[1]
    # two FMUs, one interpreter: a single libpython mapped in the process
    mapped = [line for line in done.stderr.splitlines() if line.startswith("mapped ")]
    assert len(mapped) == 1, mapped


def test_every_call_from_another_thread_than_the_instantiating_one(loop):
    """Each communication point's calls in a new thread (as libcosim's workers do): the GIL is
    taken around every call, and the results are those of one thread, bit for bit."""
    threaded, plain = _rows(loop("--threads")), _rows(loop())
    assert np.array_equal(threaded[1], plain[1])


def test_unloading_and_loading_the_fmus_again_five_times(loop):
    """Simulink unloads an FMU's library after a run and loads it for the next: the interpreter
    the FMU brought up and pythonfmu's library stay, and every run equals the first. The FMU
    loaded first (the plant) stays mapped: it holds the state all FMUs of the process share
    (native/runtime/process.c); the controller's library is unloaded each time."""
    done = loop("--runs", "5")
    runs = _rows(done)
    assert sorted(runs) == [1, 2, 3, 4, 5]
    for run in (2, 3, 4, 5):
        assert np.array_equal(runs[run], runs[1]), run
    unloaded = [line for line in done.stderr.splitlines() if line.startswith("unloaded ")]
    assert len(unloaded) == 10, unloaded
    for line in unloaded:
        assert line.endswith(": no, still mapped" if "CranePlant.so" in line else ": yes"), line


def _home_of_our_python(folder):
    """A Python home in ``folder``: this Python's standard library, linked, and an empty
    site-packages. Returns (the home, its site-packages)."""
    stdlib = Path(sys.base_prefix) / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    home = folder / "home"
    view = home / "lib" / stdlib.name
    (view / "site-packages").mkdir(parents=True)
    for entry in stdlib.iterdir():
        if entry.name != "site-packages":
            (view / entry.name).symlink_to(entry)
    return home, view / "site-packages"


def test_a_standard_library_without_site_packages_is_enough(loop, master_e1, tmp_path):
    """The FMU imports nothing from outside it but the standard library: a Python home whose
    site-packages is empty (the real standard library, linked) runs E1 as the master does."""
    home, _ = _home_of_our_python(tmp_path)
    done = loop("--log", env=_environment(PYTHONHOME=str(home), PYTHONNOUSERSITE="1"))
    _assert_equals_master(_rows(done)[1], master_e1)
    assert f"home {home}" in done.stderr


def test_a_pth_file_of_the_pythons_site_packages_is_never_run(loop, master_e1, tmp_path):
    """An installed Python starts without its site module: a .pth file in its site-packages that
    would end the process (as a broken package's can) is never run, and E1 runs as the master's."""
    home, site_packages = _home_of_our_python(tmp_path)
    (site_packages / "broken.pth").write_text("import os; os._exit(3)\n")
    done = loop("--log", env=_environment(PYTHONHOME=str(home), PYTHONNOUSERSITE="1"))
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_equals_master(_rows(done)[1], master_e1)


def test_no_python_found_is_one_message_with_every_place_tried(loop, fmus, tmp_path):
    done = loop(plant_dir=_hidden_record(fmus, tmp_path), env=_environment())
    assert done.returncode == 2, done.stderr[-2000:]  # the host's own "instantiation failed", not a signal
    message = done.stderr[done.stderr.index("cannot load the Python FMU library"):]
    assert "no Python could be loaded; tried, in this order:" in message
    assert "1. libpython3.98.so.1.0 on the loader's search path" in message
    assert "2. libpython3.99.so.1.0 on the loader's search path" in message
    assert f"Name a Python 3.98, 3.99 with the environment variable {VARIABLE}" in message


def test_a_named_python_that_cannot_be_used_is_not_replaced_by_another(loop, tmp_path):
    """GANTRY_CRANE_FMUS_PYTHON is the user's choice: where it names no usable Python, the FMU
    says so and starts no other (the build's Python would have been found)."""
    not_python = tmp_path / "libpython3.11.so.1.0"
    not_python.write_text("not a shared library\n")
    for named in (not_python, tmp_path / "missing" / "libpython3.11.so.1.0"):
        done = loop(env=_environment(**{VARIABLE: str(named)}))
        assert done.returncode == 2, done.stderr[-2000:]
        message = done.stderr[done.stderr.index("cannot load the Python FMU library"):]
        assert f"the Python named by {VARIABLE} cannot be used:\n  1. {VARIABLE}={named}: " in message
        assert f"or unset {VARIABLE} to let the FMU search" in message


def test_the_same_library_by_its_soname_where_no_build_ran(loop, master_e1):
    """On a machine where no build ran (no pythons.txt), the FMU finds the version it was built
    with on the loader's search path."""
    soname = f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0"
    found = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout if shutil.which("ldconfig") else ""
    if soname not in found:
        pytest.skip(f"the loader's search path has no {soname} on this machine (ldconfig -p)")
    done = loop("--log", env=_environment())
    _assert_equals_master(_rows(done)[1], master_e1)
    assert f"runs in {soname} on the loader's search path" in done.stderr


def _other_pythons():
    """Shared libraries of other Python 3 versions the FMUs run on, found on this machine."""
    found = {}
    for minor in (12, 13):
        for pattern in (f"{Path(sys.base_prefix).parent}/3.{minor}*/lib/libpython3.{minor}.so.1.0",
                        f"/usr/lib/*/libpython3.{minor}.so.1.0", f"/usr/local/lib/libpython3.{minor}.so.1.0"):
            hits = sorted(glob.glob(pattern))
            if hits:
                found.setdefault(minor, hits[0])
    return found


@pytest.mark.parametrize("minor", [12, 13])
def test_another_python_named_by_the_variable(loop, master_e1, minor):
    library = _other_pythons().get(minor)
    if library is None:
        pytest.skip(f"no shared libpython3.{minor} on this machine to name")
    done = loop("--log", env=_environment(**{VARIABLE: library}))
    _assert_equals_master(_rows(done)[1], master_e1)
    assert f"runs in {VARIABLE}={library}: Python 3.{minor}." in done.stderr


def _growth_per_cycle(c_host, fmu, model, config):
    """Resident memory growth [KiB] per cycle from cycle 20 to 100 of instantiate, initialize,
    10 steps, terminate and free in the C host."""
    done = subprocess.run([c_host, "cycles", "100", "10", extract(fmu), model, read_model_description(fmu).guid],
                          capture_output=True, text=True, env=_environment(config))
    assert done.returncode == 0, done.stderr[-2000:]
    resident = np.loadtxt(done.stdout.splitlines()[1:], delimiter=",")[:, 1]
    assert len(resident) == 100
    return (resident[-1] - resident[19]) / 80


def test_instantiate_and_free_100_times_in_a_c_host(fmus, vendor_fmu, c_host, user_config):
    """The C host itself stays flat: 100 cycles of the vendor plant (C, no Python) add nothing
    after warm-up. pythonfmu 0.7 keeps about 1.4 KiB of Python objects per instantiation (its
    class search never releases the list and the strings it makes of the class's MRO: 18 objects
    per fmi2Instantiate under tracemalloc), which with the allocator's rounding shows as 3 to 4
    KiB per cycle. What the FMU would add per instance beyond that, a second interpreter, a
    library loaded again (100 KiB and more each), fails the bound of 8 KiB per cycle."""
    assert _growth_per_cycle(c_host, vendor_fmu, "VendorCrane", user_config) < 0.5
    for model in ("CranePlant", "CraneController"):
        assert _growth_per_cycle(c_host, fmus[model], model, user_config) < 8.0, model


def test_an_exit_guard_that_cannot_be_armed_is_a_warning(loop, master_e1, fmus, tmp_path):
    """The exit guard finds pythonfmu's finalizer where the build recorded it, for the library whose
    code has the recorded hash; a record that does not match (another build of the library) arms
    nothing, and every instantiation says so at fmi2Warning. The run itself is unchanged."""
    folder = Path(extract(fmus["CranePlant"], unzipdir=tmp_path / "unguarded"))
    record = folder / "resources" / "python-runtime.txt"
    text = record.read_text()
    line = next(line for line in text.splitlines() if line.startswith("exit-guard "))
    _, digest, *rest = line.split()
    wrong = f"{int(digest, 16) ^ 1:016x}"
    record.write_text(text.replace(line, " ".join(["exit-guard", wrong, *rest])))
    done = loop("--log", plant_dir=folder)
    _assert_equals_master(_rows(done)[1], master_e1)
    warnings = [line for line in done.stderr.splitlines() if "no exit guard for pythonfmu's library" in line]
    assert len(warnings) == 1 and "status 1]" in warnings[0], done.stderr[-2000:]
    assert f"is not the library the build recorded (its code's hash is {digest}, the record's {wrong})" in warnings[0]
