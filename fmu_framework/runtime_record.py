"""What an FMU's binary needs to know to run on a Python, written by the build.

``resources/python-runtime.txt`` (read by native/runtime/python_runtime.c and exit_guard.c)
holds no path of the build machine: which Python versions the FMU runs on and has starters for,
and where pythonfmu's library keeps the function the exit guard calls. Where the build's own
Python is, the binary learns from the user's ``pythons.txt`` instead (``remember_build_python``),
so an FMU on the machine that built it finds that Python, and an FMU handed on carries nothing of
that machine.

The starters (native/runtime/packed_python.c compiled against one Python version's headers,
``binaries/<platform>/python-start/3.X.so``) start an installed Python with
Py_InitializeFromConfig, whose failure is a status; Py_InitializeEx, which needs no headers,
calls exit() on failure. So a plain FMU runs on the versions whose headers the build found
(``starter_headers``): its own, always, and the other versions of ``RUNTIME_PYTHONS`` installed
beside it or in the system's include folder.
"""
import functools
import hashlib
import sys
import sysconfig
from pathlib import Path

import platformdirs
from elftools.elf.elffile import ELFFile

#: the Python versions the project's FMUs run on: from the project's lowest (requires-python)
#: to the newest tried here with pythonfmu 0.7's export library
RUNTIME_PYTHONS = ("3.11", "3.12", "3.13")
#: the export library's function whose address anchors the exit guard's record, by FMI version
GUARD_ANCHORS = {"2": "fmi2Instantiate", "3": "fmi3InstantiateCoSimulation"}
STARTER_SOURCE = Path(__file__).resolve().parent / "native" / "runtime" / "packed_python.c"


class RecordError(RuntimeError):
    """A record cannot be made; the message names the file and why."""


def _include(prefix, minor):
    """The folder of Python.h of Python 3.minor under ``prefix``, or None."""
    folder = Path(prefix) / "include" / f"python3.{minor}"
    return folder if (folder / "Python.h").is_file() else None


def starter_headers():
    """{"3.X": include folder} of the ``RUNTIME_PYTHONS`` whose headers this machine has: the
    build's own Python (required: RecordError names the package to install), then the others
    installed beside it (pyenv's and uv's layout: sibling folders named 3.X...) or in /usr and
    /usr/local."""
    own = f"{sys.version_info.major}.{sys.version_info.minor}"
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").is_file():
        raise RecordError(f"the headers of this Python {own} (Python.h in {include}) are not installed; the FMU's "
                          f"starter is compiled against them (Debian: apt-get install python{own}-dev)")
    found = {own: include}
    parent = Path(sys.base_prefix).parent
    for version in RUNTIME_PYTHONS:
        minor = version.split(".")[1]
        if version in found:
            continue
        candidates = sorted(parent.glob(f"{version}*"), reverse=True) + [Path("/usr/local"), Path("/usr")]
        for prefix in candidates:
            if prefix.name.startswith(f"{version}t"):  # a free-threaded build: another ABI
                continue
            hit = _include(prefix, minor)
            if hit:
                found[version] = hit
                break
    return dict(sorted(found.items(), key=lambda item: int(item[0].split(".")[1])))


@functools.lru_cache(maxsize=None)  # one export library for every FMU of a build: read it once
def exit_guard_line(library, fmi):
    """The record's ``exit-guard`` line for pythonfmu's (pythonfmu3's) Linux export ``library``:
    the FNV-1a 64 hash of its executable segment, the address of finalizePythonInterpreter and
    of the anchor function (native/runtime/exit_guard.c)."""
    anchor = GUARD_ANCHORS[fmi]
    with open(library, "rb") as file:
        elf = ELFFile(file)
        symbols = elf.get_section_by_name(".symtab")
        if symbols is None:
            raise RecordError(f"{library} has no symbol table: the exit guard needs the unstripped library of the "
                              "pythonfmu wheel")
        address = {}
        for name in ("finalizePythonInterpreter", anchor):
            found = [s for s in symbols.get_symbol_by_name(name) or () if s["st_shndx"] != "SHN_UNDEF"]
            if not found:
                raise RecordError(f"{library} defines no {name}: a pythonfmu other than the version the exit guard "
                                  "was made for")
            address[name] = found[0]["st_value"]
        code = [s for s in elf.iter_segments() if s["p_type"] == "PT_LOAD" and s["p_flags"] & 1]
        if not code:
            raise RecordError(f"{library} has no executable segment")
        file.seek(code[0]["p_offset"])
        data = file.read(code[0]["p_filesz"])
    digest = 14695981039346656037
    for byte in data:
        digest = ((digest ^ byte) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return f"exit-guard {digest:016x} {address['finalizePythonInterpreter']:x} {anchor} {address[anchor]:x}"


def python_record(starters, guard_line):
    """The text of resources/python-runtime.txt: the build's Python version, the versions the
    FMU runs on (``runs-on``, for a host's Python found on Windows) and has Linux starters for
    (``starters``), and the exit guard's ``guard_line`` (or None)."""
    lines = ["# What the FMU's binary needs to run on a Python (fmu_framework/runtime_record.py)",
             f"version {sys.version_info.major}.{sys.version_info.minor}", f"runs-on {' '.join(RUNTIME_PYTHONS)}",
             f"starters {' '.join(starters)}"]
    if guard_line:
        lines.append(guard_line)
    return "\n".join(lines) + "\n"


def user_pythons_file():
    """The user's list of the Pythons builds ran in: <config>/gantry-crane-fmus/pythons.txt."""
    return Path(platformdirs.user_config_dir("gantry-crane-fmus", appauthor=False)) / "pythons.txt"


def remember_build_python():
    """Add this Python's shared library to the user's ``pythons.txt`` (if it has one and it is not
    listed): an FMU run on this machine by a host without Python starts it. Returns the file, or
    None where there is nothing to add or the file cannot be written (the FMU then needs
    GANTRY_CRANE_FMUS_PYTHON or a libpython on the loader's path, as on any other machine)."""
    if not sys.platform.startswith("linux") or not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    library = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    if not library.is_file():
        return None
    line = f"{sys.version_info.major}.{sys.version_info.minor}\t{library}\t{sys.base_prefix}"
    path = user_pythons_file()
    try:
        known = path.read_text().splitlines() if path.is_file() else []
        if line not in known:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("\n".join([line, *known]) + "\n")
    except OSError:
        return None
    return path


def starter_digest(include, platform, flags):
    """A short hash naming a starter compiled against ``include`` for ``platform`` with ``flags``."""
    return hashlib.sha256(STARTER_SOURCE.read_bytes() + str(include).encode() + platform.encode()
                          + " ".join(flags).encode()).hexdigest()[:16]
