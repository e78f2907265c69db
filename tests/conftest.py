"""Fixtures shared by the tests: the FMUs, built once per test session."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import build_fmus  # noqa: E402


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
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[0])
