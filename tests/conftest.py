"""Fixtures shared by the tests: the FMUs, built once per test session."""
import atexit
import os
import shutil
import sys
import tempfile
import threading
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hypothesis import HealthCheck, settings  # noqa: E402

# No test depends on how fast the machine is: hypothesis neither fails an example that takes
# long (its default deadline is 200 ms) nor a strategy that draws slowly, on a loaded machine
settings.register_profile("any-machine", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("any-machine")

# Each build lists the Python it runs in in the user's gantry-crane-fmus/pythons.txt
# (fmu_framework/runtime_record.py): the suite's builds write a configuration folder of their own,
# never the user's, and the C hosts it starts read that one
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="gantry-crane-config-")

# The suite starts over a thousand Pythons (crane-cosim commands, study workers, the FMUs' own
# interpreters in the C hosts). Where the environment says PYTHONDONTWRITEBYTECODE (this
# machine's does), each would compile every module of the project afresh (0.25 s of a crane-cosim
# command's 0.65): one bytecode cache for the session instead, outside the sources and the FMUs'
# folders, made by the first process (pytest-xdist's workers and every command inherit it)
if "PYTHONPYCACHEPREFIX" not in os.environ:
    os.environ["PYTHONPYCACHEPREFIX"] = tempfile.mkdtemp(prefix="gantry-crane-pycache-")
    atexit.register(shutil.rmtree, os.environ["PYTHONPYCACHEPREFIX"], ignore_errors=True)
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode, sys.pycache_prefix = False, os.environ["PYTHONPYCACHEPREFIX"]

import build_fmus  # noqa: E402


def _served(make):
    """A fixture's body: yields ``start(*arguments)``, which makes a server (``serve()`` and
    ``stop()``) and serves it in a thread; all are stopped after the test."""
    running = []

    def start(*args, **kwargs):
        server = make(*args, **kwargs)
        thread = threading.Thread(target=server.serve, daemon=True)
        thread.start()
        running.append((server, thread))
        return server
    yield start
    for server, thread in running:
        server.stop()
        thread.join(2.0)


@pytest.fixture
def start_emulator():
    """Start testbed emulators in threads: ``start_emulator(**Emulator arguments)``; all stop after the test."""
    from testbed.emulator import Emulator
    yield from _served(Emulator)


@pytest.fixture
def start_relay():
    """Start impairment relays (testbed/relay.py) in threads: ``start_relay(target, impairment)``;
    all stop after the test."""
    from testbed.relay import Relay
    yield from _served(Relay)


@pytest.fixture
def plant(fmus):
    """An instance of the CranePlant FMU (fmi_instance.Instance), freed after the test."""
    from fmi_instance import Instance
    instance = Instance(fmus["CranePlant"])
    yield instance
    instance.slave.freeInstance()


@pytest.fixture(scope="session")
def c_host(tmp_path_factory):
    """tests/c_importer/host.c compiled: an FMI host in C with no Python in its process."""
    import subprocess

    import fmpy
    compiler = shutil.which("cc") or shutil.which("gcc")
    assert compiler, "the tests need the system C compiler (cc)"
    path = tmp_path_factory.mktemp("host") / "host"
    subprocess.run([compiler, "-O2", "-Wall", "-Werror", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", path,
                    Path(__file__).resolve().parent / "c_importer" / "host.c", "-ldl", "-lpthread"], check=True)
    return path


@pytest.fixture(scope="session")
def host3(tmp_path_factory):
    """tests/c_importer/host3.c compiled: the FMI 3.0 host in C."""
    import subprocess

    import fmpy
    path = tmp_path_factory.mktemp("host3") / "host3"
    subprocess.run(["cc", "-O2", "-Wall", "-Werror", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", path,
                    Path(__file__).resolve().parent / "c_importer" / "host3.c", "-ldl"], check=True)
    return path


def no_ipv6_loopback():
    """Why ::1 cannot be used here (None when it can): a container may run with IPv6 switched off."""
    import socket
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as probe:
            probe.bind(("::1", 0))
    except OSError as error:
        return f"this machine has no IPv6 loopback address (::1: {error.strerror or error})"
    return None


def c_host_environment(**extra):
    """The C host's environment: nothing preloaded and no Python path of ours; ``extra`` adds
    variables (None removes one)."""
    drop = {"LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"}
    environment = {k: v for k, v in os.environ.items() if k not in drop}
    environment.update(extra)
    return {k: v for k, v in environment.items() if v is not None}


from c_fmus import ALL_TYPES, ALL_TYPES3, VENDOR, VENDOR3, c_fmu  # noqa: E402,F401  (the tests import them from here)


@pytest.fixture(scope="session")
def vendor_fmu(tmp_path_factory):
    """tests/vendor_plant/ as an FMU."""
    return c_fmu(tmp_path_factory.mktemp("vendor"), VENDOR, "VendorCrane")


@pytest.fixture(scope="session")
def vendor3_fmu(tmp_path_factory):
    """tests/vendor_plant3/ as an FMU: the vendor plant's FMI 3.0 twin (the same C physics)."""
    return c_fmu(tmp_path_factory.mktemp("vendor3"), VENDOR3, "VendorCrane3")


def _misbehaving(tmp_path_factory, fmi):
    from fmpy import extract, read_model_description
    from fmu_framework.build import build_fmu
    path = build_fmu("misbehaving.models", "Misbehaving", tmp_path_factory.mktemp(f"misbehaving{fmi}"),
                     log=lambda line: None, fmi=fmi)
    description = read_model_description(path)
    return extract(path), description.guid, {v.name: v.valueReference for v in description.modelVariables}


@pytest.fixture(scope="session")
def misbehaving(tmp_path_factory):
    """tests/misbehaving/ as an FMU, extracted: (folder, GUID, value references by name)."""
    return _misbehaving(tmp_path_factory, "2")


@pytest.fixture(scope="session")
def misbehaving3(tmp_path_factory):
    """tests/misbehaving/ as an FMI 3.0 FMU, extracted: (folder, instantiation token, value references)."""
    return _misbehaving(tmp_path_factory, "3")


@pytest.fixture(scope="session")
def all_types_fmu(tmp_path_factory):
    """tests/all_types/ as an FMU."""
    return c_fmu(tmp_path_factory.mktemp("all-types"), ALL_TYPES, "AllTypes")


@pytest.fixture(scope="session")
def all_types3_fmu(tmp_path_factory):
    """tests/all_types3/ as an FMU: the FMI 3.0 twin of all_types."""
    return c_fmu(tmp_path_factory.mktemp("all-types3"), ALL_TYPES3, "AllTypes3")


def _built_once(tmp_path_factory, name, build):
    """``build(folder)``'s {model identifier: path}, built once in the session: pytest-xdist's
    workers share the session's temporary root, and the first to ask builds while the others wait
    (each built the same FMUs again before)."""
    import json

    from filelock import FileLock
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    record = root / f"{name}.json"
    with FileLock(str(root / f"{name}.lock")):
        if not record.exists():
            record.write_text(json.dumps({model: str(path) for model, path in build(root / name).items()}))
    return {model: Path(path) for model, path in json.loads(record.read_text()).items()}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """{model identifier: path} of freshly built FMUs."""
    return _built_once(tmp_path_factory, "fmus", lambda folder: build_fmus.build_all(folder, log=lambda line: None))


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """{model identifier: path} of freshly built FMI 3.0 FMUs (build_fmus.py --fmi 3)."""
    return _built_once(tmp_path_factory, "fmus3",
                       lambda folder: build_fmus.build_all(folder, log=lambda line: None, fmi="3"))


@pytest.fixture(scope="session")
def c_testbed(tmp_path_factory):
    """The C testbed of testbed/c/ (simulated backend) and its self-test program, built once
    with the system C compiler (or Zig's): a c_testbed.Build."""
    from c_testbed import build
    return build(tmp_path_factory.mktemp("c-testbed"))
