"""Fixtures shared by the tests: the FMUs, built once per test session."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import build_fmus  # noqa: E402


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """{model identifier: path} of freshly built FMUs."""
    return build_fmus.build_all(tmp_path_factory.mktemp("fmus"), log=lambda line: None)
