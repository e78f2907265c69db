"""Fixtures shared by the tests: the FMUs, built once per test session."""
import os
import sys
import threading
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import build_fmus  # noqa: E402
from cosim import scratch  # noqa: E402


@pytest.fixture
def start_emulator():
    """Start testbed emulators in threads: ``start_emulator(**Emulator arguments)``; all stop after the test."""
    from testbed.emulator import Emulator
    running = []

    def start(**kwargs):
        server = Emulator(**kwargs)
        thread = threading.Thread(target=server.serve, daemon=True)
        thread.start()
        running.append((server, thread))
        return server
    yield start
    for server, thread in running:
        server.stop()
        thread.join(2.0)


@pytest.fixture
def plant(fmus):
    """An instance of the CranePlant FMU (fmi_instance.Instance), freed after the test."""
    from fmi_instance import Instance
    instance = Instance(fmus["CranePlant"])
    yield instance
    instance.slave.freeInstance()


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """{model identifier: path} of freshly built FMUs."""
    return build_fmus.build_all(tmp_path_factory.mktemp("fmus"), log=lambda line: None)


_exit_status = [0]


def pytest_sessionfinish(session, exitstatus):
    _exit_status[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process without the interpreter's teardown, as crane-cosim does (see
    cosim.cli.entry): the results are reported by now. The teardown of processes that load the
    FMUs stays under test in test_instances.py (a subprocess that must exit cleanly)."""
    scratch.remove_all()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[0])
