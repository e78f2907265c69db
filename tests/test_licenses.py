"""documentation/licenses/ in every FMU (fmu_framework/licenses.py): license.txt, the entry point
FMI 3.0 names, with the project's MIT licence first and then every other component, and beside it
each component's text, compared with the files they come from: the repository's LICENSE,
pythonfmu's installed licence, Zig's, the packed CPython's LICENSE.txt and, for each library packed
beside the extension modules, the copyright file of the Debian package dpkg says installed it."""
import importlib.metadata
import json
import re
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

import pytest

import build_fmus
from fmu_framework import licenses, packing
from fmu_framework.build import BuildError, PROJECT_ROOT

LICENSE = (PROJECT_ROOT / "LICENSE").read_bytes()


@pytest.fixture(scope="module")
def contained(tmp_path_factory):
    """{(fmi, model): path} of self-contained FMUs: CraneTestbed packs the most libraries (OpenSSL's)."""
    out = tmp_path_factory.mktemp("licensed")
    built = {}
    for fmi, models in (("2", ("CranePlant", "CraneTestbed")), ("3", ("CranePlant",))):
        for model, path in build_fmus.build_all(out, models, log=lambda line: None, fmi=fmi,
                                                self_contained=True).items():
            built[fmi, model] = path
    return built


def _files(path):
    with zipfile.ZipFile(path) as fmu:
        return {name: fmu.read(name) for name in fmu.namelist()}


def _installed_license(distribution, name):
    """The licence file ``name`` of an installed distribution, found through its RECORD."""
    found = importlib.metadata.distribution(distribution)
    path, = [file for file in found.files if file.parts[0].endswith(".dist-info") and file.as_posix().endswith(name)]
    return Path(found.locate_file(path)).read_bytes()


def _listed(entry):
    """The licence files license.txt names."""
    return re.findall(r"^    licence: (\S+)", entry, re.MULTILINE) + \
        [name for names in re.findall(r"the texts it refers to: (.*)\)$", entry, re.MULTILINE)
         for name in names.split(", ")]


def _check_entry_point(files):
    entry = files[licenses.ENTRY].decode()
    others = entry.index("The other components in this FMU")
    assert LICENSE.decode().strip() in entry[:others]  # the project's own licence first
    assert licenses.ENTRY == "documentation/licenses/license.txt"
    listed = _listed(entry)
    assert listed and all(f"documentation/licenses/{name}" in files for name in listed), listed
    assert {name for name in files if name.startswith("documentation/licenses/")} == \
        {licenses.ENTRY, *(f"documentation/licenses/{name}" for name in listed)}
    return entry, listed


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_a_plain_fmu_carries_the_licences_of_pythonfmu_and_zigs_parts(fmi, fmus, fmus3):
    runtime = "pythonfmu" if fmi == "2" else "pythonfmu3"
    for model, path in (fmus if fmi == "2" else fmus3).items():
        files = _files(path)
        entry, listed = _check_entry_point(files)
        assert files[f"documentation/licenses/{runtime}.txt"] == _installed_license(runtime, "LICENSE")
        assert f"{runtime} {importlib.metadata.version(runtime)}" in entry
        assert b"MIT License" in files[f"documentation/licenses/{runtime}.txt"]
        # binaries for both systems: Zig's compiler-rt, glibc's and mingw-w64's static parts
        assert files["documentation/licenses/zig.txt"] == _installed_license("ziglang", "ziglang/LICENSE")
        assert files["documentation/licenses/zig-glibc.txt"] == _installed_license("ziglang", "glibc/LICENSES")
        assert files["documentation/licenses/zig-mingw-w64.txt"] == _installed_license("ziglang", "mingw/COPYING")
        assert sorted(listed) == sorted([f"{runtime}.txt", "zig.txt", "zig-glibc.txt", "zig-mingw-w64.txt"]), model


def _debian_copyright(name):
    """The Debian copyright file of the package that installed the library ``name``, by dpkg -S
    itself (a /usr-merged system lists a library under /lib or /usr/lib, as its package has it)."""
    folders = ("/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu")
    for candidate in (*(f"{folder}/{name}" for folder in folders), *(str(Path(f"{folder}/{name}").resolve())
                                                                     for folder in folders)):
        done = subprocess.run(["dpkg", "-S", candidate], capture_output=True, text=True)
        if done.returncode == 0:
            package = done.stdout.split(":")[0]
            return package, Path(f"/usr/share/doc/{package}/copyright")
    raise AssertionError(f"dpkg knows no package of {name}")


@pytest.mark.skipif(shutil.which("dpkg") is None, reason="the packed libraries' licences come from dpkg (Debian)")
def test_every_packed_file_has_its_licence_and_each_library_its_packages_copyright(contained):
    stdlib_license = (Path(sysconfig.get_paths()["stdlib"]) / "LICENSE.txt").read_bytes()
    libraries = set()
    for (fmi, model), path in contained.items():
        files = _files(path)
        entry, listed = _check_entry_point(files)
        record = json.loads(files[packing.RECORD])
        assert files["documentation/licenses/cpython.txt"] == stdlib_license
        assert "PYTHON SOFTWARE FOUNDATION LICENSE" in stdlib_license.decode()
        assert "changed by the build" in entry and "GNU strip" in entry  # the PSF licence's summary of changes
        assert not any(name.startswith("zig-mingw") for name in listed)  # no Windows binary in it
        for packed in record["files"]:
            license = packed["license"]
            assert license in files, (model, packed["path"], license)
            name = packed["path"].rsplit("/", 1)[1]
            if "/libs/" in packed["path"]:
                libraries.add(name)
                package, copyright_file = _debian_copyright(name)
                assert files[license] == copyright_file.read_bytes(), name
                assert record["licenses"][license].startswith(f"{name} (Debian package {package} ")
                text = copyright_file.read_text(errors="replace")
                for common in Path("/usr/share/common-licenses").iterdir():  # each one named plainly
                    if re.search(rf"/usr/share/common-licenses/{re.escape(common.name)}(?![\w+-]|\.\w)", text):
                        assert files[f"documentation/licenses/common-{common.name}.txt"] == common.read_bytes()
            elif name.startswith("start."):
                assert license == licenses.ENTRY  # the project's own starter
            else:
                assert license == "documentation/licenses/cpython.txt", packed["path"]
        for name in listed:
            if name.startswith("common-"):
                assert files[f"documentation/licenses/{name}"] == \
                    Path(f"/usr/share/common-licenses/{name[7:-4]}").read_bytes()
    assert {"libffi.so.8", "libcrypto.so.3"} <= libraries


def test_a_library_no_debian_package_installed_is_refused_by_name(tmp_path):
    library = tmp_path / "libbuilt-by-hand.so.1"
    library.write_bytes(b"\x7fELF")
    if shutil.which("dpkg-query") is None:
        pytest.skip("dpkg-query (Debian) is not installed")
    with pytest.raises(licenses.LicenseError, match=r"libbuilt-by-hand\.so\.1 \(.*\): no Debian package installed "
                                                     r"it .* so its licence text cannot be found"):
        licenses.debian_library(library, "binaries/linux64/python3.11/libs/libbuilt-by-hand.so.1")


def test_a_self_contained_build_stops_naming_a_library_without_a_licence(monkeypatch, tmp_path):
    monkeypatch.setattr(licenses, "_usr_merged", lambda path: [f"/nowhere/{path.name}"])
    with pytest.raises(BuildError, match=r"CranePlant: libffi\.so\.8 \(.*\): no Debian package installed it"):
        build_fmus.build_all(tmp_path, ("CranePlant",), log=lambda line: None, self_contained=True)
    assert not list(tmp_path.glob("*.fmu"))
