"""Packing the Python runtime into an FMU, so that it needs no Python on the target machine.

``python build_fmus.py --self-contained`` adds, for the platform the build runs on::

    binaries/<platform>/libpython3.X.so.1.0     linux: the build's shared CPython, stripped (each
                                                 packed ELF file also loses its RUNPATH, and
                                                 libpython its compiled-in prefix: scrub.py)
    binaries/<platform>/python3X.dll, python3.dll   windows: the same, with vcruntime140*.dll
    binaries/<platform>/python3.X/python3X.zip  the standard-library modules the FMU imports,
                                                 as sources and unchecked-hash .pyc, stored
    binaries/<platform>/python3.X/lib-dynload/  their extension modules (windows: DLLs/, with
                                                 the DLLs they need beside them)
    binaries/<platform>/python3.X/libs/         linux: the shared libraries those need beyond the
                                                 C library (libffi for _ctypes), loaded first
    binaries/<platform>/python3.X/start.so      starts the interpreter isolated
                                                 (native/runtime/packed_python.c, built against this
                                                 Python's headers)
    resources/packed-python.json                what was packed: the version, every file with
                                                 its size, hash and licence, the modules, the
                                                 glibc floor
    resources/packed-python.sha256              every packed file's SHA-256 in sha256sum's format,
                                                 which the status layer checks the runtime
                                                 against (native/runtime/manifest.c)

The modules are found by running the model's FMU through its own binary in a bare interpreter
(probe.py), not from a list: whatever the interpreter, pythonfmu and the model import is packed,
and nothing of site-packages (the FMU carries its own packages in resources/). The binary looks
for this runtime after a Python already in the process and GANTRY_CRANE_FMUS_PYTHON, before the
build's own Python (native/runtime/python_runtime.c); resources/python-runtime.txt names it.

The selection works on a description of an installation (``Installation``), so that a Windows
install's layout (python3X.dll, Lib/, DLLs/*.pyd) takes the same path as a Linux one: only the
build's own platform is packed, since the packed files must be the ones the build ran.
"""
import dataclasses
import functools
import hashlib
import io
import json
import os
import platform as platform_module
import py_compile
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from . import licenses, scrub

#: the libraries every Linux system has (glibc's): never packed, their versions are the floor
GLIBC_LIBRARIES = ("libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1", "libutil.so.1",
                   "ld-linux-x86-64.so.2", "ld-linux-aarch64.so.1", "libresolv.so.2")
#: folders where a Linux extension module's other libraries are looked for, after its RUNPATH
LINUX_LIBRARY_FOLDERS = ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64", "/lib",
                         "/usr/lib", "/usr/local/lib")
#: Windows DLLs a .pyd may import that are the system's own, never packed
WINDOWS_SYSTEM = re.compile(r"^(api-ms-win-.*|ext-ms-.*|kernel32|user32|advapi32|ws2_32|ole32|oleaut32|shell32|"
                            r"bcrypt|crypt32|rpcrt4|version|shlwapi|iphlpapi|winmm|gdi32|comdlg32|secur32|ntdll|"
                            r"ucrtbase|msvcrt|setupapi|psapi|userenv|netapi32|mpr)\.dll$", re.IGNORECASE)
#: what the packed interpreter's runtime folder is called: python3.X
RECORD = "resources/packed-python.json"
#: the packed files' SHA-256, "HEX  path" a line (sha256sum's format): simple to read in C
DIGESTS = "resources/packed-python.sha256"
#: what the build changes in the CPython files it packs, by platform, for CPython's licence
#: (the PSF licence asks a work derived from Python for a summary of the changes)
CHANGES = {"linux": "changed by the build: the library and the extension modules stripped of their symbol tables "
                    "(GNU strip) and of their RUNPATH, the installation folder compiled into the library overwritten "
                    "with slashes, the standard-library modules zipped with their compiled .pyc; nothing else",
           "windows": "changed by the build: the standard-library modules zipped with their compiled .pyc; the DLLs "
                      "as installed"}


class PackingError(RuntimeError):
    """The runtime cannot be packed; the message says which file or module and why."""


@dataclasses.dataclass(frozen=True)
class Installation:
    """The parts of a CPython installation a self-contained FMU takes its runtime from.

    Attributes
    ----------
    platform : str
        "linux" or "windows".
    version : tuple of int
        (major, minor), e.g. (3, 11).
    libraries : tuple of Path
        The interpreter's shared library and what must lie beside it (windows: python3X.dll,
        python3.dll and the C runtime DLLs in the installation's folder).
    stdlib : Path
        The folder of the standard library's modules (lib/python3.X, Lib).
    extensions : Path
        The folder of its extension modules (lib-dynload, DLLs).
    include : Path or None
        The folder of Python.h, for the starter; None where the headers are not installed.
    prefixes : tuple of str
        The folders compiled into the interpreter's library as its installation (configure's
        --prefix and --exec-prefix; linux), which the packed copy does not name (scrub.py).
    """

    platform: str
    version: tuple
    libraries: tuple
    stdlib: Path
    extensions: Path
    include: Path = None
    prefixes: tuple = ()

    @property
    def runtime(self):
        """The folder name of the packed runtime beside the interpreter's library: python3.X."""
        return f"python{self.version[0]}.{self.version[1]}"

    @property
    def zip_name(self):
        """python3X.zip, the name CPython itself gives a zipped standard library."""
        return f"python{self.version[0]}{self.version[1]}.zip"

    @property
    def extension_folder(self):
        """The packed extension modules' folder, named as in the installation."""
        return "lib-dynload" if self.platform == "linux" else "DLLs"


def this_installation():
    """The installation of the Python this build runs in; PackingError where it has no shared
    library to pack."""
    version = sys.version_info[:2]
    include = Path(sysconfig.get_paths()["include"])
    include = include if (include / "Python.h").is_file() else None
    if sys.platform == "win32":
        return windows_installation(Path(sys.base_prefix), version, include)
    if not sys.platform.startswith("linux"):
        raise PackingError(f"a self-contained FMU packs a Linux or Windows Python; this build runs on {sys.platform}")
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise PackingError(f"this Python ({sys.executable}) has no shared library (it was built without "
                           "--enable-shared), and a self-contained FMU packs libpython3.X.so: build with a Python "
                           "that has one (pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared pyenv install 3.X)")
    library = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    if not library.is_file():
        raise PackingError(f"this Python's shared library {library} is missing")
    prefixes = tuple(dict.fromkeys(sysconfig.get_config_var(name) for name in ("prefix", "exec_prefix")))
    return Installation("linux", version, (library,), Path(sysconfig.get_paths()["stdlib"]),
                        Path(sysconfig.get_config_var("DESTSHARED")), include, prefixes)


def windows_installation(prefix, version, include=None):
    """The installation of a Windows CPython in ``prefix`` (python3X.dll, python3.dll, Lib\\,
    DLLs\\), as the python.org installer lays it out."""
    prefix = Path(prefix)
    versioned = prefix / f"python{version[0]}{version[1]}.dll"
    missing = [path.name for path in (versioned, prefix / "python3.dll", prefix / "Lib" / "os.py") if not path.is_file()]
    if missing:
        raise PackingError(f"{prefix} is not a Windows Python {version[0]}.{version[1]} installation: it has no "
                           f"{', '.join(missing)}")
    runtime = tuple(sorted(prefix.glob("vcruntime140*.dll")))
    return Installation("windows", version, (versioned, prefix / "python3.dll", *runtime), prefix / "Lib",
                        prefix / "DLLs", include)


@dataclasses.dataclass
class Selection:
    """What of an installation an FMU needs, as (source file, path in the FMU's runtime folder).

    ``modules`` go into the zip (paths inside it), ``extensions`` and ``dependencies`` beside it;
    ``dependencies`` come before what they need, and a Linux build loads them in the reverse
    order before the interpreter starts."""

    modules: list
    extensions: list
    dependencies: list


def select(installation, imported, carried):
    """The files of ``installation`` that the modules ``imported`` ({name: file or ""}) need.

    A module built into the interpreter or frozen in it (no file) needs nothing; one whose file
    lies under ``carried`` (the FMU's own resources folder) is in the FMU already. Any other
    module from outside the standard library is refused by name: a self-contained FMU packs
    nothing of site-packages.
    """
    carried = Path(carried).resolve()
    stdlib, extensions = installation.stdlib.resolve(), installation.extensions.resolve()
    modules, found, outside = {}, {}, []
    for name, file in sorted(imported.items()):
        if not file:
            continue
        path = Path(file).resolve()
        if path.is_relative_to(carried):
            continue
        if path.is_relative_to(extensions) or (path.suffix in (".so", ".pyd") and path.is_relative_to(stdlib)):
            found[path.name] = path
        elif path.is_relative_to(stdlib) and "site-packages" not in path.relative_to(stdlib).parts:
            modules[path.relative_to(stdlib).as_posix()] = path
        else:
            outside.append(f"{name} ({file})")
    if outside:
        raise PackingError(f"the FMU imports modules from outside the standard library and its own resources: "
                           f"{', '.join(outside)}; a self-contained FMU packs only the standard library")
    for path in list(modules.values()):  # a package's __init__ for every package of a module
        for parent in path.relative_to(stdlib).parents:
            init = stdlib / parent / "__init__.py"
            if parent.parts and init.is_file():
                modules.setdefault((parent / "__init__.py").as_posix(), init)
    dependencies = {}
    for path in found.values():
        for needed in _needed_libraries(installation, path):
            dependencies.setdefault(needed.name, needed)
    return Selection(sorted(modules.items()), sorted((p, p.name) for p in found.values()),
                     [(p, p.name) for p in dependencies.values()])


def _needed_libraries(installation, path, seen=None):
    """The shared libraries ``path`` loads, and what they load, that are neither the system's
    nor the interpreter itself."""
    seen = set() if seen is None else seen
    own = {library.name.lower() for library in installation.libraries}
    found = []
    for name, folders in _imports(installation, path):
        key = name.lower()
        if key in seen or key in own:
            continue
        seen.add(key)
        located = next((Path(folder) / name for folder in folders if (Path(folder) / name).is_file()), None)
        if installation.platform == "linux" and name in GLIBC_LIBRARIES:
            continue
        if located is None:
            if installation.platform == "windows":
                continue  # not in the installation: a DLL of Windows itself
            raise PackingError(f"{path.name} needs {name}, which is in none of {', '.join(map(str, folders))}")
        if installation.platform == "windows" and WINDOWS_SYSTEM.match(name):
            continue
        found.append(located)
        found += _needed_libraries(installation, located, seen)
    return found


def _imports(installation, path):
    """[(name of a library ``path`` imports, the folders it is looked for in)]."""
    if installation.platform == "windows":
        import pefile
        image = pefile.PE(str(path), fast_load=True)
        image.parse_data_directories(directories=[pefile.DIRECTORY_ENTRY["IMAGE_DIRECTORY_ENTRY_IMPORT"]])
        folders = (path.parent, installation.extensions, installation.libraries[0].parent)
        return [(entry.dll.decode(), folders) for entry in getattr(image, "DIRECTORY_ENTRY_IMPORT", [])]
    from elftools.elf.dynamic import DynamicSection
    from elftools.elf.elffile import ELFFile
    with open(path, "rb") as stream:
        elf = ELFFile(stream)
        needed, runpath = [], []
        for section in elf.iter_sections():
            if isinstance(section, DynamicSection):
                for tag in section.iter_tags():
                    if tag.entry.d_tag == "DT_NEEDED":
                        needed.append(tag.needed)
                    elif tag.entry.d_tag in ("DT_RUNPATH", "DT_RPATH"):
                        text = tag.runpath if tag.entry.d_tag == "DT_RUNPATH" else tag.rpath
                        runpath += [part.replace("$ORIGIN", str(path.parent)) for part in text.split(":") if part]
    folders = (*runpath, str(installation.libraries[0].parent), *LINUX_LIBRARY_FOLDERS)
    return [(name, folders) for name in needed]


def glibc_floor(paths):
    """The newest GLIBC_x.y symbol version any of the ELF files ``paths`` needs, as "x.y"."""
    newest = (0, 0)
    for path in paths:
        data = Path(path).read_bytes()
        digest = hashlib.sha256(data).digest()
        if digest not in _NEWEST_GLIBC:  # every FMU of a build packs the same libraries
            _NEWEST_GLIBC[digest] = _newest_glibc(data)
        newest = max(newest, _NEWEST_GLIBC[digest])
    return f"{newest[0]}.{newest[1]}"


_NEWEST_GLIBC = {}  # SHA-256 of an ELF file: the newest (x, y) of GLIBC_x.y it needs, once per process


def _newest_glibc(data):
    """(x, y) of the newest GLIBC_x.y the ELF file of bytes ``data`` needs."""
    from elftools.elf.elffile import ELFFile
    from elftools.elf.gnuversions import GNUVerNeedSection
    newest = (0, 0)
    for section in ELFFile(io.BytesIO(data)).iter_sections():
        if isinstance(section, GNUVerNeedSection):
            for _, auxiliaries in section.iter_versions():
                for auxiliary in auxiliaries:
                    match = re.fullmatch(r"GLIBC_(\d+)\.(\d+)(?:\.\d+)?", auxiliary.name)
                    if match:
                        newest = max(newest, (int(match[1]), int(match[2])))
    return newest


def probe(folder, model, fmi, token, step):
    """{module name: file or ""} of what the extracted FMU in ``folder`` imports when run through
    its own binary in a bare interpreter (probe.py), and whether it initialized."""
    command = [sys.executable, "-I", "-S", "-X", "utf8", str(Path(__file__).with_name("probe.py")), str(folder),
               model, fmi, token, repr(step)]
    environment = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    # in the probe's own interpreter, whatever the user's environment or the FMU's default says: a
    # model run in a worker process imports nothing the probe could see
    environment["GANTRY_CRANE_FMUS_SEPARATE_PROCESS"] = "0"
    done = subprocess.run(command, capture_output=True, text=True, env=environment)
    if done.returncode != 0 or not done.stdout.startswith("initialized "):
        raise PackingError(f"running {model} to find the modules it imports failed (exit status "
                           f"{done.returncode}):\n{done.stderr[-3000:]}")
    lines = done.stdout.splitlines()
    imported = dict(line.split("\t", 1) for line in lines[1:])
    imported.pop("__main__", None)
    return imported, lines[0] == "initialized yes"


def _strip(source, destination):
    """``source`` without its symbol tables and debug sections (GNU strip) at ``destination``."""
    tool = shutil.which("strip")
    if tool is None:
        raise PackingError("a self-contained build strips the packed libraries (libpython: 23 MB to 6 MB) with "
                           "GNU strip, which is not on PATH: install binutils (Debian: apt-get install binutils)")
    done = subprocess.run([tool, "--strip-all", "-o", str(destination), str(source)], capture_output=True, text=True)
    if done.returncode != 0:
        raise PackingError(f"strip {source} failed: {done.stderr.strip()}")


@functools.lru_cache(maxsize=None)
def _stripped(source, version, prefixes):
    """The bytes of the ELF file ``source`` stripped, without its RUNPATH and the ``prefixes``
    compiled into it (scrub.py); once per process and ``version`` of the file (its mtime and
    size): every FMU of a build packs the same libraries, and stripping and scrubbing them cost
    3.7 s an FMU."""
    with tempfile.TemporaryDirectory(prefix="stripped-") as scratch:
        target = Path(scratch) / Path(source).name
        _strip(source, target)
        try:
            scrub.without_runpath(target)
            for prefix in prefixes:
                scrub.without_prefix(target, prefix)
        except scrub.ScrubError as error:
            raise PackingError(f"{source}: {error}") from None
        return target.read_bytes()


def _zipped_standard_library(selection):
    """The bytes of python3X.zip: each module's source and its unchecked-hash .pyc (so that the
    interpreter neither compiles nor checks them at every start), uncompressed (zipimport then
    needs no zlib; the FMU's own compression packs it)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for name, source in selection.modules:
            archive.write(source, name)
            if name.endswith(".py"):
                entry = zipfile.ZipInfo.from_file(source, name[:-3] + ".pyc")  # dated as its source
                status = Path(source).stat()
                archive.writestr(entry, _compiled(str(source), name, (status.st_mtime_ns, status.st_size)))
    return buffer.getvalue()


@functools.lru_cache(maxsize=None)
def _compiled(source, name, version):
    """The unchecked-hash .pyc of the module ``source`` (known in tracebacks as ``name``), once
    per process and ``version`` of the file (its mtime and size)."""
    with tempfile.TemporaryDirectory(prefix="packed-pyc-") as scratch:
        compiled = Path(scratch) / "module.pyc"
        py_compile.compile(source, str(compiled), dfile=name, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
        return compiled.read_bytes()


def starter(installation, source, destination, compile_c):
    """Compile ``source`` (native/runtime/packed_python.c) against ``installation``'s headers into
    ``destination`` with ``compile_c(sources, destination, flags)``."""
    if installation.include is None:
        raise PackingError(f"the Python {installation.version[0]}.{installation.version[1]} headers (Python.h) are "
                           "not installed, and the starter of the packed interpreter is built against them (Debian: "
                           f"apt-get install python{installation.version[0]}.{installation.version[1]}-dev)")
    compile_c([source], destination, [f"-I{installation.include}"])


def pack(fmu, platform, installation, imported, carried, starter_library, initialized):
    """Write the runtime into the open ``fmu`` (a ZipFile) for the FMI platform folder ``platform``
    (linux64, x86_64-linux ...); returns the lines it adds to resources/python-runtime.txt and
    the licenses.License of each component packed (their texts are written by the caller, with
    the entry point that lists them).

    ``imported`` and ``carried`` are as ``select`` takes them; ``starter_library`` is the compiled
    native/runtime/packed_python.c; ``initialized`` says whether the probe ran the FMU's steps."""
    selection = select(installation, imported, carried)
    binaries = f"binaries/{platform}"
    runtime = f"{binaries}/{installation.runtime}"
    files = []
    dependency_folder = "libs" if installation.platform == "linux" else installation.extension_folder
    try:
        python = licenses.cpython(installation, platform_module.python_version(), CHANGES[installation.platform])
        # python.org's Windows LICENSE.txt carries the licences of the DLLs its installer puts in DLLs\
        owners = [licenses.debian_library(source, f"{runtime}/{dependency_folder}/{name}")
                  if installation.platform == "linux" else python for source, name in selection.dependencies]
    except licenses.LicenseError as error:
        raise PackingError(str(error)) from None

    def add(arcname, license, data=None, source=None):
        """Pack a file, recorded with its size, its hash and the path of its licence in the FMU."""
        data = data if data is not None else Path(source).read_bytes()
        fmu.writestr(arcname, data)
        files.append({"path": arcname, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(),
                      "license": license})

    with tempfile.TemporaryDirectory(prefix="packed-") as scratch:
        def stripped(source, prefixes=()):
            """``source`` stripped, without its RUNPATH and the ``prefixes`` compiled into it (scrub.py)."""
            if installation.platform != "linux":
                return Path(source)  # python.org's DLLs carry no symbols to strip
            target = Path(scratch) / Path(source).name
            status = Path(source).stat()
            target.write_bytes(_stripped(str(source), (status.st_mtime_ns, status.st_size), tuple(prefixes)))
            return target

        shipped = []  # the ELF files as packed, for the glibc floor
        for library in installation.libraries:
            shipped.append(stripped(library, installation.prefixes if library == installation.libraries[0] else ()))
            add(f"{binaries}/{library.name}", python.path, source=shipped[-1])
        add(f"{runtime}/{installation.zip_name}", python.path, data=_zipped_standard_library(selection))
        for source, name in selection.extensions:
            shipped.append(stripped(source))
            add(f"{runtime}/{installation.extension_folder}/{name}", python.path, source=shipped[-1])
        for (source, name), owner in zip(selection.dependencies, owners):
            shipped.append(stripped(source))
            add(f"{runtime}/{dependency_folder}/{name}", owner.path, source=shipped[-1])
        shipped.append(Path(starter_library))
        # the starter is the project's own (native/runtime/packed_python.c): its MIT licence heads the entry point
        add(f"{runtime}/start{Path(starter_library).suffix}", licenses.ENTRY, source=starter_library)
        floor = glibc_floor(shipped) if installation.platform == "linux" else None

    record = {
        "python": platform_module.python_version(),
        "platform": platform,
        "glibc": floor,
        "bytes": sum(entry["bytes"] for entry in files),
        "modules": sorted(name for name, file in imported.items() if file and not Path(file).resolve()
                          .is_relative_to(Path(carried).resolve())),
        "probe": "instantiated, initialized, three steps, terminated, freed" if initialized else
                 "instantiated and freed (the model does not initialize without its peer)",
        "files": files,
        "licenses": {entry.path: entry.component for entry in [python, *owners]},
    }
    fmu.writestr(RECORD, json.dumps(record, indent=2) + "\n")
    fmu.writestr(DIGESTS, _digests(files))
    lines = [f"packed . {installation.version[0]}.{installation.version[1]}"]
    if installation.platform == "linux":
        lines += [f"preload {installation.runtime}/libs/{name}" for _, name in reversed(selection.dependencies)]
    return lines, [python, *owners]


def _digests(files):
    """The text of resources/packed-python.sha256 for the record's ``files``: paths from the FMU's root."""
    return "".join(f"{entry['sha256']}  {entry['path']}\n" for entry in files)


def share_runtime(container):
    """Give the FMUs embedded in the closed-loop FMU ``container`` (export-fmu's, a zip file
    rewritten in place) one packed runtime instead of one each.

    Each embedded self-contained FMU (resources/NN/) brings its runtime; the container keeps one,
    at its own binaries/<platform>/, whose zip and extension folders are the union of theirs, and
    each embedded record names it (``packed ../../../../binaries/<platform>``: from
    resources/NN/binaries/<platform>/ up to the container's root). Returns the merged record, or
    None when no embedded FMU carries a runtime."""
    container = Path(container)
    with zipfile.ZipFile(container) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist()}
    embedded = sorted({name.split("/")[1] for name in entries if re.fullmatch(r"resources/[^/]+/" + RECORD, name)})
    if not embedded:
        return None
    kept, zips, records, texts, preloads, licensed = {}, {}, [], {}, [], {}
    runtime_line = re.compile(r"^(?:packed|preload) .*\n?", re.MULTILINE)
    for folder in embedded:
        prefix = f"resources/{folder}/"
        record = json.loads(entries.pop(prefix + RECORD))
        entries.pop(prefix + DIGESTS, None)  # the container's own lists the shared runtime (older builds had none)
        records.append(record)
        for entry in record["files"]:  # the licence texts stay in the embedded FMUs' documentation/
            licensed.setdefault(entry["path"], prefix + entry["license"])
        for path in {entry["path"] for entry in record["files"]}:
            data = entries.pop(prefix + path)
            if path.endswith(".zip"):
                with zipfile.ZipFile(io.BytesIO(data)) as inner:
                    zips.setdefault(path, {}).update({info.filename: inner.read(info) for info in inner.infolist()})
            else:
                kept.setdefault(path, data)
        texts[prefix] = entries[prefix + "resources/python-runtime.txt"].decode()
        preloads += [line for line in re.findall(r"^preload .*$", texts[prefix], re.MULTILINE) if line not in preloads]
    # whichever embedded FMU is instantiated first starts the runtime for all: each names every preload
    version = re.search(r"^packed \. (\S+)$", next(iter(texts.values())), re.MULTILINE)[1]
    shared = [f"packed ../../../../binaries/{records[0]['platform']} {version}", *preloads]
    for prefix, text in texts.items():
        entries[prefix + "resources/python-runtime.txt"] = (runtime_line.sub("", text) + "\n".join(shared)
                                                             + "\n").encode()
    for path, members in zips.items():
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as merged:
            for name in sorted(members):
                merged.writestr(name, members[name])
        kept[path] = buffer.getvalue()
    files = [{"path": path, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(), "license": licensed[path]}
             for path, data in sorted(kept.items())]
    merged_record = {**records[0], "bytes": sum(entry["bytes"] for entry in files),
                     "licenses": {f"resources/{folder}/{license}": component
                                  for folder, record in zip(embedded, records)
                                  for license, component in record["licenses"].items()
                                  if f"resources/{folder}/{license}" in licensed.values()},
                     "modules": sorted({name for record in records for name in record["modules"]}),
                     "probe": "; ".join(sorted({record["probe"] for record in records})),
                     "shared by": embedded, "files": files}
    description = ElementTree.fromstring(entries["modelDescription.xml"])
    if _all_carry_runtime(entries, embedded):
        for interface in description:
            if interface.tag in ("CoSimulation", "ModelExchange"):
                interface.set("needsExecutionTool", "false")
    entries["modelDescription.xml"] = ElementTree.tostring(description, encoding="UTF-8", xml_declaration=True)
    partial = container.with_name(container.name + ".part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
        for path, data in kept.items():
            archive.writestr(path, data)
        archive.writestr(RECORD, json.dumps(merged_record, indent=2) + "\n")
        archive.writestr(DIGESTS, _digests(files))
    partial.replace(container)
    return merged_record


def _all_carry_runtime(entries, embedded):
    """Whether every FMU embedded in a container needs no execution tool now: each of ours has
    the shared runtime, and any other FMU says so itself."""
    folders = sorted({name.split("/")[1] for name in entries
                      if re.fullmatch(r"resources/[^/]+/modelDescription\.xml", name)})
    for folder in folders:
        if folder in embedded:
            continue
        root = ElementTree.fromstring(entries[f"resources/{folder}/modelDescription.xml"])
        if any(child.get("needsExecutionTool") == "true" for child in root):
            return False
    return True
