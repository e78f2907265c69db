"""Scenarios name the project's FMUs by model; they are built when missing or stale."""
import os
from pathlib import Path

from cosim.paper import project_fmus


def test_built_on_first_use_and_rebuilt_when_older_than_the_sources(tmp_path):
    lines = []
    path = Path(project_fmus.resolve("CranePlant", tmp_path, log=lines.append))
    assert path == tmp_path / "CranePlant.fmu" and path.is_file() and len(lines) == 1
    project_fmus.resolve("CranePlant", tmp_path, log=lines.append)
    assert len(lines) == 1  # up to date: not built again
    os.utime(path, (0, 0))
    project_fmus.resolve("CranePlant", tmp_path, log=lines.append)
    assert len(lines) == 2 and path.stat().st_mtime > 0


def test_a_path_is_used_as_given():
    assert project_fmus.resolve("/somewhere/Vendor.fmu") == "/somewhere/Vendor.fmu"
