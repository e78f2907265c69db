"""fmu_framework/scrub.py: the RUNPATH and the compiled-in prefix of a packed ELF file removed,
shown on a small library compiled here with the system C compiler, read back by binutils'
readelf and run through ctypes."""
import ctypes
import shutil
import subprocess
from pathlib import Path

import pytest

from fmu_framework import scrub

SOURCE = r"""
const char *prefix(void) { return "/home/builder/.pyenv/versions/9.9.9"; }
const char *version(void) { return "9.9.9"; }
static const char other[] = "/home/builder/other/place";
const char *whole(void) { return other; }
const char *inside(void) { return other + 6; }
"""
PREFIX = "/home/builder/.pyenv/versions/9.9.9"
RUNPATH = "/home/builder/.pyenv/versions/9.9.9/lib"


@pytest.fixture
def library(tmp_path):
    compiler = shutil.which("cc")
    if compiler is None or shutil.which("readelf") is None:
        pytest.skip("the system C compiler (cc) and binutils' readelf are needed")
    (tmp_path / "names.c").write_text(SOURCE)
    path = tmp_path / "libnames.so"
    subprocess.run([compiler, "-shared", "-fPIC", "-O2", f"-Wl,-rpath,{RUNPATH}", "-Wl,--enable-new-dtags", "-o", path,
                    tmp_path / "names.c"], check=True)
    return path


def _dynamic(path):
    return subprocess.run(["readelf", "-d", path], capture_output=True, text=True, check=True).stdout


def _call(path, name):
    function = getattr(ctypes.CDLL(str(path)), name)
    function.restype = ctypes.c_char_p
    return function().decode()


def test_the_runpath_is_gone_from_the_dynamic_section_and_the_file(library):
    assert f"Library runpath: [{RUNPATH}]" in _dynamic(library)
    needed = [line for line in _dynamic(library).splitlines() if "(NEEDED)" in line]
    assert scrub.without_runpath(library) == [RUNPATH]
    assert "RUNPATH" not in _dynamic(library) and "RPATH" not in _dynamic(library)
    assert [line for line in _dynamic(library).splitlines() if "(NEEDED)" in line] == needed
    assert RUNPATH.encode() not in library.read_bytes()
    assert scrub.without_runpath(library) == []
    assert _call(library, "prefix") == PREFIX  # it still loads and runs


def test_the_prefix_is_slashes_but_for_its_last_name_and_the_other_strings_are_intact(library):
    assert scrub.without_prefix(library, PREFIX) == 1
    blanked = "/" * len("/home/builder/.pyenv/versions/") + "9.9.9"
    assert _call(library, "prefix") == blanked
    assert Path(blanked).parts == ("/", "9.9.9")
    assert _call(library, "version") == "9.9.9"
    assert _call(library, "whole") == "/home/builder/other/place"


def test_a_prefix_that_code_names_inside_is_refused_and_the_file_unchanged(library):
    before = library.read_bytes()
    with pytest.raises(scrub.ScrubError, match=r"libnames\.so: its code names 0x[0-9a-f]+, inside the prefix "
                                               r"/home/builder/other/place"):
        scrub.without_prefix(library, "/home/builder/other/place")
    assert library.read_bytes() == before
    assert _call(library, "inside") == "builder/other/place"


def test_a_file_of_another_machine_is_refused_by_name(tmp_path):
    path = tmp_path / "arm.so"
    path.write_bytes(b"\x7fELF\x01\x01\x01" + bytes(9) + b"\x03\x00\x28\x00" + bytes(36))  # 32-bit ARM header
    with pytest.raises(scrub.ScrubError, match="arm.so is not a 64-bit x86-64 ELF file"):
        scrub.without_runpath(path)
