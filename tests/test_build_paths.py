"""No file of an FMU names a folder of the machine that built it: not the repository, the
virtual environment (sys.prefix), the Python installation (sys.base_prefix), the home folder,
the folder the FMU was written to, nor the temporary folders of the build. Plain and
self-contained FMUs, FMI 2.0 and 3.0, every member read (the packed python3X.zip's members too)."""
import io
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

import build_fmus
from fmu_framework.build import PROJECT_ROOT

#: folders every Linux machine has: they name nothing of this build
SYSTEM = {Path("/"), Path("/usr"), Path("/usr/local")}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(the build machine's folders, [FMU paths]) of FMUs built with the temporary folder moved
    to one whose name is unique, so that any trace of it is found."""
    out = tmp_path_factory.mktemp("fmus-for-paths")
    scratch = tmp_path_factory.mktemp("build-scratch-7f3c91")
    before, tempfile.tempdir = tempfile.tempdir, str(scratch)
    try:
        paths = []
        for fmi in ("2", "3"):
            paths += build_fmus.build_all(out / "plain", ("CranePlant", "CraneController"), log=lambda line: None,
                                          fmi=fmi).values()
            paths += build_fmus.build_all(out / "contained", ("CranePlant", "CraneTestbed"), log=lambda line: None,
                                          fmi=fmi, self_contained=True).values()
    finally:
        tempfile.tempdir = before
    folders = {PROJECT_ROOT, Path(sys.prefix), Path(sys.base_prefix), Path.home(), out, scratch,
               Path(PROJECT_ROOT).resolve(), Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve()}
    return sorted(str(folder) for folder in folders - SYSTEM), paths


def _members(archive, prefix=""):
    """(name, bytes) of every member of a zip file, the members of the zip files in it too."""
    for info in archive.infolist():
        data = archive.read(info)
        yield prefix + info.filename, data
        if info.filename.endswith(".zip"):
            with zipfile.ZipFile(io.BytesIO(data)) as inner:
                yield from _members(inner, f"{prefix}{info.filename}!")


def test_the_build_machines_folders_are_named_nowhere_in_an_fmu(built):
    folders, paths = built
    assert len(paths) == 8 and str(Path.home()) in folders
    found = []
    for path in paths:
        with zipfile.ZipFile(path) as fmu:
            for name, data in _members(fmu):
                found += [f"{path.parent.name}/{path.name}: {name} names {folder}" for folder in folders
                          if folder.encode() in data]
    assert found == []


def test_the_self_contained_fmus_were_checked_with_their_packed_runtime(built):
    """The check above read the packed libraries, not only the plain FMUs' files."""
    _, paths = built
    contained = [path for path in paths if "contained" in path.parts]
    for path in contained:
        with zipfile.ZipFile(path) as fmu:
            names = dict(_members(fmu))
        assert any(name.endswith(".so.1.0") and "libpython" in name for name in names), path
        assert any("python3" in name and ".zip!" in name for name in names), path
