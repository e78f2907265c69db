"""Assembling an FMU from a model class: the packed sources, the XML, the binaries.

The layout of an FMI 2.0 FMU built here (an FMI 3.0 one differs where noted in ``VERSIONS``)::

    modelDescription.xml              pythonfmu's XML completed (model_description.py);
                                      FMI 3.0: written whole (model_description3.py)
    binaries/linux64/<Model>.so       the status layer (native/layers/status_layer.c, with what both
                                      versions' layers share, native/layers/layer_common.c, the
                                      guard of pythonfmu's exit, native/runtime/exit_guard.c, and the
                                      check of a packed runtime, native/runtime/manifest.c), which loads
    binaries/linux64/pythonfmu-export.so   pythonfmu's own export library
    binaries/win64/<Model>.dll, binaries/win64/pythonfmu-export.dll   the same for Windows (a
                                      self-contained FMU has the build's platform only)
                                      (FMI 3.0: binaries/x86_64-linux and x86_64-windows, the
                                      layer native/layers/status_layer3.c and pythonfmu3's library)
    resources/python-runtime.txt      the Python the build ran in, for a host that has none
                                      (native/runtime/python_runtime.c reads it); a self-contained
                                      FMU's also names the Python packed in it (packing.py:
                                      binaries/<platform>/libpython..., python3.X/, and
                                      resources/packed-python.json)
    resources/slavemodule.txt         "<unique>_entry", the module pythonfmu imports
    resources/<unique>_entry.py       defines the model class as a subclass of the packed one
                                      (pythonfmu looks for the class in this file itself, and
                                      this file works around pythonfmu issue 228)
    resources/<unique>/...            the model's package, crane/, the runtime of
                                      fmu_framework/ with the version's slave (fmi2.py or
                                      fmi3.py) and pythonfmu's (pythonfmu3's) runtime modules
    documentation/README.md           the model package's README
    documentation/index.html          the same as a page (readme_html.py), the entry point both
                                      standards name, with this FMU's own variable table
    documentation/licenses/           license.txt, the project's licence and the list of the other
                                      components, and each one's licence text (licenses.py)

``<unique>`` is the model identifier with a hash of everything packed, so two FMUs, or two
builds of one FMU, never share a Python module name in one process (pythonfmu issue 228). The
packed modules import the project's packages by absolute names in the source tree; the build
rewrites exactly those imports to relative ones. pythonfmu's FmuBuilder is not used because it
packs modules under their own names and ships its export library as the model binary.

The status layer is compiled with Zig's C compiler (the ``ziglang`` package), which
cross-compiles for every platform from any host, so the build needs no system toolchain.
"""
import ast
import dataclasses
import hashlib
import importlib
import py_compile
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
import pythonfmu
import pythonfmu3

from . import licenses, model_description, model_description3, packing, readme, readme_html, runtime_record, zig
from .project import PROJECT_ROOT, project_version  # noqa: F401  (build's users name them here)

NATIVE = Path(__file__).resolve().parent / "native"
#: the native code by concern: the FMI status layers, the Python runtime they bring up, and the
#: process boundary of the separate-process mode
LAYERS, RUNTIME, BOUNDARY = NATIVE / "layers", NATIVE / "runtime", NATIVE / "boundary"
#: the worker program of the separate-process mode, in binaries/<platform>/ of every FMU
WORKER = "gantry-crane-fmus-worker"
FMI_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"

#: the project's packages, whose absolute imports are made relative when packed
PROJECT_PACKAGES = ("crane", "fmu_framework", "fmu_plant", "fmu_controller", "fmu_testbed", "fmu_blocks", "testbed",
                    "pythonfmu", "pythonfmu3")
#: what a model package needs beyond crane/ and the framework: package -> [(package, modules)]
EXTRA_SOURCES = {"fmu_testbed": [("testbed", ("__init__.py", "protocol.py", "keys.py", "addresses.py", "link.py"))]}
#: the runtime part of the framework common to both versions (build-time modules stay out of FMUs)
FRAMEWORK_RUNTIME = ("__init__.py", "units.py", "variables.py", "model.py")
#: Zig target, library suffix and extra flags of each operating system
#: (advapi32: the registry, where python_runtime.c finds a Python on Windows)
_LINUX = ("x86_64-linux-gnu.2.17", ".so", ["-fPIC", "-ldl", "-lpthread"])
_WINDOWS = ("x86_64-windows-gnu", ".dll", ["-ladvapi32"])
#: the flags of every compilation; -s strips the symbol tables and the debug information, which
#: name the build machine's folders (the sources' and Zig's C library's paths)
COMPILE_FLAGS = ("-shared", "-O2", "-s", "-Wall", "-Wextra", "-Werror")


@dataclasses.dataclass(frozen=True)
class Version:
    """What an FMU of one FMI version is built from.

    Attributes
    ----------
    fmi : str
        "2" or "3".
    slave : str
        The framework's module of the version's slave class ("fmi2.py", "fmi3.py").
    runtime : module
        The package whose runtime modules are packed (pythonfmu, pythonfmu3).
    runtime_modules : tuple of str
        Those modules.
    layer : Path
        The status layer's C source.
    remote : Path
        Its separate-process mode's C source (the table of pythonfmu's functions carried to a
        worker process).
    platforms : dict
        FMI platform folder -> (Zig target, suffix, flags, the export library's name in the runtime's wheel,
        the folder of the wheel's binaries).
    """

    fmi: str
    slave: str
    runtime: object
    runtime_modules: tuple
    layer: Path
    remote: Path
    platforms: dict

    @property
    def native_sources(self):
        """The status layer's sources, compiled into one library per platform."""
        return (self.layer, self.layer.with_name(f"inner{self.fmi}.h"), LAYERS / "layer_common.c",
                LAYERS / "layer_common.h", LAYERS / "fmu_state.c", LAYERS / "fmu_state.h", LAYERS / "model_calls.c",
                LAYERS / "model_calls.h", RUNTIME / "python_runtime.c", RUNTIME / "python_runtime.h",
                RUNTIME / "exit_guard.c", RUNTIME / "exit_guard.h", RUNTIME / "process.c", RUNTIME / "process.h",
                RUNTIME / "manifest.c", RUNTIME / "manifest.h", RUNTIME / "sha256.c", RUNTIME / "sha256.h",
                self.remote, BOUNDARY / "remote.c", BOUNDARY / "remote.h", BOUNDARY / "channel.c",
                BOUNDARY / "channel.h")

    def export_library(self, platform):
        """The runtime's export library for a platform, from its wheel."""
        *_, name, folder = self.platforms[platform]
        return Path(self.runtime.__file__).resolve().parent / "resources" / "binaries" / folder / name


VERSIONS = {
    "2": Version("2", "fmi2.py", pythonfmu,
                 ("fmi2slave.py", "enums.py", "variables.py", "logmsg.py", "default_experiment.py", "_version.py"),
                 LAYERS / "status_layer.c", BOUNDARY / "remote2.c",
                 {"linux64": (*_LINUX, "libpythonfmu-export.so", "linux64"),
                  "win64": (*_WINDOWS, "pythonfmu-export.dll", "win64")}),
    "3": Version("3", "fmi3.py", pythonfmu3,
                 ("fmi3slave.py", "enums.py", "variables.py", "variable_types.py", "unit.py", "logmsg.py",
                  "default_experiment.py", "cosimulation.py", "modelexchange.py", "_version.py"),
                 LAYERS / "status_layer3.c", BOUNDARY / "remote3.c",
                 {"x86_64-linux": (*_LINUX, "libpythonfmu-export.so", "x86_64-linux"),
                  "x86_64-windows": (*_WINDOWS, "pythonfmu-export.dll", "x86_64-windows")}),
}
INNER_LIBRARY = "pythonfmu-export"


class BuildError(RuntimeError):
    """An FMU could not be built; the message says which file and why."""


def relocate_imports(source, depth, filename):
    """Rewrite ``from <project package>... import`` into a relative import ``depth`` levels up."""
    tree = ast.parse(source, filename)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PROJECT_PACKAGES:
                    raise BuildError(f"{filename}:{node.lineno}: 'import {alias.name}' cannot be packed; "
                                     f"write 'from {alias.name.rpartition('.')[0] or alias.name} import ...'")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] in PROJECT_PACKAGES:
            line = lines[node.lineno - 1]
            pattern = rf"^(\s*from\s+){re.escape(node.module)}\b"
            lines[node.lineno - 1], count = re.subn(pattern, rf"\g<1>{'.' * depth}{node.module}", line)
            if count != 1:
                raise BuildError(f"{filename}:{node.lineno}: cannot rewrite the import of {node.module}")
    return "".join(lines)


def package_folder(model_module):
    """The folder of the package a model module is in (the project's, or one of a user's on the
    Python path)."""
    return Path(importlib.import_module(model_module.split(".")[0]).__file__).resolve().parent


def packed_sources(model_module, version=VERSIONS["2"]):
    """{path inside the unique package: source text} for one model module, e.g. 'fmu_plant.crane_plant'."""
    package = model_module.split(".")[0]
    files = {}
    folders = [(PROJECT_ROOT / "crane", None), (PROJECT_ROOT / "fmu_framework", (*FRAMEWORK_RUNTIME, version.slave)),
               (package_folder(model_module), None)]
    folders += [(PROJECT_ROOT / extra, modules) for extra, modules in EXTRA_SOURCES.get(package, [])]
    for folder, names in folders:
        for path in sorted(folder.glob("*.py")):
            if names is None or path.name in names:
                files[f"{folder.name}/{path.name}"] = path.read_text(encoding="utf-8")
    runtime_dir = Path(version.runtime.__file__).resolve().parent
    for name in version.runtime_modules:
        files[f"{runtime_dir.name}/{name}"] = (runtime_dir / name).read_text(encoding="utf-8")
    files[f"{runtime_dir.name}/__init__.py"] = f'"""{runtime_dir.name}\'s runtime modules (MIT licence), packed by the build."""\n'
    files["__init__.py"] = ""
    return {path: relocate_imports(text, path.count("/") + 1, path) for path, text in files.items()}


def bytecode(modules):
    """{path in the FMU: .pyc} for ``modules`` ({path in the FMU: source bytes}): each compiled by
    the Python of this build into the ``__pycache__`` beside it, as checked-hash bytecode.

    An FMU's interpreter would otherwise compile every module of its model at each start (a
    self-contained one writes no bytecode, and a plain one may not write into the FMU's folder):
    37 ms of the 126 ms of CPU a C host takes to bring up a self-contained CranePlant. Checked
    against the source's hash, a .pyc of a source changed since is not used; an interpreter of
    another version looks for its own tag and compiles as before. Its file name is the module's
    path in the FMU (the interpreter names the real path in tracebacks, and no folder of the build
    machine is in it)."""
    compiled = {}
    with tempfile.TemporaryDirectory(prefix="bytecode_") as scratch:
        for name, text in modules.items():
            source, target = Path(scratch) / "module.py", Path(scratch) / "module.pyc"
            source.write_bytes(text)
            py_compile.compile(str(source), str(target), dfile=name, doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
            folder, _, file = name.rpartition("/")
            compiled[f"{folder}/__pycache__/{file[:-3]}.{sys.implementation.cache_tag}.pyc"] = target.read_bytes()
    return compiled


def entry_module(unique, model_module, class_name):
    """The source of the module pythonfmu imports: the model class, defined in this very file.

    pythonfmu 0.7 finds the class by running this file's source again at every instantiation
    with the module's globals, and then releases one reference to those globals that it never
    took (``Py_DECREF`` of the borrowed ``PyModule_GetDict``). After a few instances the
    module's namespace is freed, and the next instance fails or the process crashes (pythonfmu
    issue 228). The first statements take one reference per run, which balances that release.
    It must be a bare reference count, not a container holding the namespace: the garbage
    collector would see more holders than references and free live objects.

    The search runs the source with the module's globals and a new dict for its locals, which
    it never releases, and takes the class it finds among those locals. A class statement
    would make a new class at every instantiation and keep it alive (two per E1 run); the
    class is therefore defined once, at the import, and later runs bind the same class in
    their locals. pythonfmu also puts the resources folder at the front of ``sys.path`` at
    every instantiation; the module keeps one entry of it. So a process that instantiates the
    FMU thousands of times stays flat.
    """
    package, _, module = model_module.rpartition(".")
    return (f'"""Entry module of the {class_name} FMU, written by the build (see build.entry_module)."""\n'
            "import ctypes as _ctypes\n"
            "_ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))\n"
            "import os as _os, sys as _sys\n"
            "_resources = _os.path.dirname(_os.path.abspath(__file__))\n"
            "while _sys.path.count(_resources) > 1:\n"
            "    _sys.path.remove(_resources)\n"
            f"from {unique}.{package} import {module} as _packed\n"
            f"from {unique}.fmu_framework import fmi2 as _fmi2, model as _model\n\n"
            "try:\n"
            f"    {class_name}\n"
            "except NameError:  # the import: define the class\n"
            f"    {class_name} = _model.fmu_class(_packed.{class_name}, _fmi2.Fmi2Slave)\n"
            "else:  # pythonfmu's search at an instantiation: show it the class defined at the import\n"
            f"    {class_name} = {class_name}\n")


def entry_module3(unique, model_module, class_name):
    """The source of the module pythonfmu3 imports: the model class joined with ``fmi3.Fmi3Slave``.

    pythonfmu3 imports the module once per process (so its name is unique to the build) and
    finds the class by a regular expression over this file's lines: a class statement whose
    bases name Fmi3Slave.
    """
    package, _, module = model_module.rpartition(".")
    return (f'"""Entry module of the {class_name} FMU (FMI 3.0), written by the build (see build.entry_module3)."""\n'
            f"from {unique}.{package} import {module} as _packed\n"
            f"from {unique}.fmu_framework import fmi3 as _fmi3\n\n\n"
            f"class {class_name}(_packed.{class_name}, _fmi3.Fmi3Slave):\n"
            f"    __doc__ = _packed.{class_name}.__doc__\n")


def compile_library(target, sources, destination, flags=(), program=False):
    """Compile C ``sources`` into a shared library (a ``program`` if asked) at ``destination`` for
    a Zig ``target``, with the FMI headers and warnings as errors."""
    with tempfile.TemporaryDirectory(prefix="native_") as scratch:
        output = Path(scratch) / destination.name
        compile_flags = [flag for flag in COMPILE_FLAGS if not (program and flag == "-shared")]
        command = [*zig.COMMAND, "-target", target, *compile_flags, f"-I{FMI_HEADERS}",
                   "-o", str(output), *map(str, sources), *flags]
        result = subprocess.run(command, capture_output=True, text=True, env=zig.environment())
        if result.returncode != 0:
            raise BuildError(f"compiling {destination.name} for {target} failed:\n{' '.join(command)}\n"
                             f"{result.stdout}{result.stderr}")
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(output, destination)
        if program:
            destination.chmod(0o755)


def compile_status_layer(platform, destination, version=VERSIONS["2"]):
    """Compile a version's status layer for an FMI platform into ``destination`` (a file path)."""
    target, _, flags, *_ = version.platforms[platform]
    compile_library(target, (path for path in version.native_sources if path.suffix == ".c"), destination, flags)


def _compiled_once(cache, stem, platform, sources, extension, compile_into):
    """``cache``/STEM-PLATFORM-DIGEST.EXT, made by ``compile_into(path)`` unless a compilation of
    the same ``sources`` for the platform with the same flags is there already."""
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources) + platform.encode()
                            + " ".join(COMPILE_FLAGS).encode()).hexdigest()[:16]
    path = cache / f"{stem}-{platform}-{digest}{extension}"
    if not path.exists():
        compile_into(path)
    return path


def status_layer(platform, cache, version=VERSIONS["2"]):
    """The compiled status layer for a platform, compiled once per source version into ``cache``."""
    return _compiled_once(cache, version.layer.stem, platform, version.native_sources, version.platforms[platform][1],
                          lambda path: compile_status_layer(platform, path, version))


def worker_program(platform, cache, version=VERSIONS["2"]):
    """native/boundary/worker.c compiled for a platform, once per source version into ``cache``;
    returns (the file, its name in binaries/<platform>/)."""
    target, suffix, flags, *_ = version.platforms[platform]
    extension = ".exe" if suffix == ".dll" else ""
    path = _compiled_once(cache, WORKER, platform, (BOUNDARY / "worker.c", BOUNDARY / "channel.h"), extension,
                          lambda path: compile_library(target, [BOUNDARY / "worker.c"], path,
                                                       [flag for flag in flags if flag != "-fPIC"], program=True))
    return path, f"{WORKER}{extension}"


def build_platform(version):
    """The FMI platform folder of the machine the build runs on, for a version ("linux64" ...)."""
    suffix = {"linux": ".so", "win32": ".dll"}.get(sys.platform)
    for platform, (_, library_suffix, *_) in version.platforms.items():
        if library_suffix == suffix:
            return platform
    raise BuildError(f"a self-contained FMU packs the Python of a Linux or Windows build; this build runs on "
                     f"{sys.platform}")


def packed_starter(installation, platform, cache, version):
    """native/runtime/packed_python.c compiled against ``installation``'s headers, once per Python into
    ``cache``."""
    target, suffix, flags, *_ = version.platforms[platform]
    path = cache / f"packed_python-{installation.runtime}-{platform}-{runtime_record.starter_digest(installation.include, platform, COMPILE_FLAGS)}{suffix}"
    if not path.exists():
        packing.starter(installation, runtime_record.STARTER_SOURCE, path, lambda sources, out, extra: compile_library(
            target, sources, out, [*extra, *(flag for flag in flags if flag.startswith("-f"))]))
    return path


def installed_starters(platform, cache, version):
    """{"3.X": compiled starter} for an installed Python of each version whose headers this
    machine has (runtime_record.starter_headers), for a Linux ``platform``; {} for Windows, whose
    CPython headers no build here has (docs/importing.md)."""
    target, suffix, flags, *_ = version.platforms[platform]
    if suffix != ".so":
        return {}
    try:
        headers = runtime_record.starter_headers()
    except runtime_record.RecordError as error:
        raise BuildError(str(error)) from None
    starters = {}
    for python, include in headers.items():
        path = cache / f"python_start-{python}-{platform}-{runtime_record.starter_digest(include, platform, COMPILE_FLAGS)}{suffix}"
        if not path.exists():
            compile_library(target, [runtime_record.STARTER_SOURCE], path,
                            [f"-I{include}", *(flag for flag in flags if flag.startswith("-f"))])
        starters[python] = path
    return starters


#: the file in resources/ that makes a worker process per instance the FMU's default
SEPARATE_PROCESS_FILE = "resources/separate-process.txt"


def separate_process_default():
    """The text of SEPARATE_PROCESS_FILE: its first character is what the FMU's binary reads."""
    return ("1\n# Each instance of this FMU runs in a worker process of its own (built with --separate-process).\n"
            "# GANTRY_CRANE_FMUS_SEPARATE_PROCESS=0 in the importer's environment runs them in its own process.\n")


def with_separate_process(source, destination):
    """A copy of the FMU ``source`` at ``destination`` whose instances run in worker processes of
    their own by default (SEPARATE_PROCESS_FILE added); the rest is the FMU's, byte for byte."""
    destination = Path(destination)
    partial = destination.with_name(destination.name + ".part")
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as copy:
        for info in original.infolist():
            if info.filename != SEPARATE_PROCESS_FILE:
                copy.writestr(info, original.read(info))
        copy.writestr(SEPARATE_PROCESS_FILE, separate_process_default())
    partial.replace(destination)
    return destination


def build_fmu(model_module, class_name, out_dir, log=print, fmi="2", self_contained=False, separate_process=False):
    """Build one FMU into ``out_dir``; returns its path.

    Parameters
    ----------
    model_module : str
        The module that defines the model class, e.g. "fmu_plant.crane_plant".
    class_name : str
        The model class; also the FMU's model identifier and file name.
    out_dir : path
        Folder for the FMU; the compiled status layers are cached in its ``.native`` subfolder.
    log : callable
        Receives one line per stage.
    fmi : str
        The FMI version, "2" or "3" (a key of ``VERSIONS``).
    self_contained : bool
        Also pack the Python runtime this build runs in, for the build's platform (packing.py):
        the FMU then needs no Python on the target machine. It carries that platform's binaries
        only, since another platform's would need an installed Python, and its modelDescription
        declares needsExecutionTool="false" for every binary it has.
    separate_process : bool
        Make a worker process per instance the FMU's default (SEPARATE_PROCESS_FILE): each
        instance then runs its Python in a process of its own (docs/importing.md, "A process of
        its own"); an importer's GANTRY_CRANE_FMUS_SEPARATE_PROCESS overrides it.
    """
    if fmi not in VERSIONS:
        raise BuildError(f"FMI version {fmi!r} is not built here; the versions are {', '.join(VERSIONS)}")
    version = VERSIONS[fmi]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    installation, platforms = None, list(version.platforms)
    if self_contained:
        try:
            installation = packing.this_installation()
        except packing.PackingError as error:
            raise BuildError(f"{class_name}: {error}") from None
        platforms = [build_platform(version)]
    model_class = getattr(importlib.import_module(model_module), class_name)
    sources = packed_sources(model_module, version)
    digest = hashlib.sha256()
    for path in sorted(sources):
        digest.update(path.encode() + b"\0" + sources[path].encode() + b"\0")
    for path in version.native_sources:
        digest.update(path.read_bytes())
    if installation is not None:  # another FMU: another GUID, and Python module names of its own
        digest.update(f"self-contained {sys.version}".encode())
    unique = f"{class_name.lower()}_{digest.hexdigest()[:10]}"
    if fmi == "2":
        xml = model_description.model_description(model_class, digest.hexdigest(), project_version(),
                                                  needs_execution_tool=not self_contained)
        entry = entry_module(unique, model_module, class_name)
    else:
        tool = f"gantry-crane-fmus {project_version()} (pythonfmu3 {pythonfmu3.__version__})"
        xml = model_description3.model_description(model_class, digest.hexdigest(), project_version(), tool,
                                                   needs_execution_tool=not self_contained)
        entry = entry_module3(unique, model_module, class_name)

    contents = {"modelDescription.xml": xml}  # path in the FMU -> bytes, or the file to copy
    starters, guard = [], None
    for platform in platforms:
        suffix = version.platforms[platform][1]
        log(f"  {class_name}: status layer for {platform}")
        contents[f"binaries/{platform}/{class_name}{suffix}"] = status_layer(platform, out_dir / ".native", version)
        contents[f"binaries/{platform}/{INNER_LIBRARY}{suffix}"] = version.export_library(platform)
        worker, worker_name = worker_program(platform, out_dir / ".native", version)
        contents[f"binaries/{platform}/{worker_name}"] = worker
        for python, starter in installed_starters(platform, out_dir / ".native", version).items():
            contents[f"binaries/{platform}/python-start/{python}{suffix}"] = starter
            starters.append(python)
        if suffix == ".so":
            try:
                guard = runtime_record.exit_guard_line(version.export_library(platform), fmi)
            except runtime_record.RecordError as error:
                raise BuildError(f"{class_name}: {error}") from None
    runtime_record.remember_build_python()
    if separate_process:
        contents[SEPARATE_PROCESS_FILE] = separate_process_default().encode()
    contents["resources/slavemodule.txt"] = f"{unique}_entry".encode()
    contents[f"resources/{unique}_entry.py"] = entry.encode()
    for path in sorted(sources):
        contents[f"resources/{unique}/{path}"] = sources[path].encode()
    contents.update(bytecode({name: text for name, text in contents.items()
                              if name.startswith("resources/") and name.endswith(".py")}))
    readme_file = package_folder(model_module) / "README.md"
    if not readme_file.is_file():
        raise BuildError(f"{class_name}: {readme_file} is missing; an FMU's documentation/index.html is made from "
                         "its model package's README.md")
    contents["documentation/README.md"] = readme_file
    # the entry point of the documentation in both standards, with this FMU's own variable table
    contents["documentation/index.html"] = readme_html.document(
        readme.for_fmu(readme_file.read_text(encoding="utf-8"), class_name, xml), class_name).encode()

    try:
        project_license = licenses.project_text(PROJECT_ROOT)
        carried = licenses.carried(version.runtime.__name__, INNER_LIBRARY,
                                   [version.platforms[platform][1] for platform in platforms])
    except licenses.LicenseError as error:
        raise BuildError(f"{class_name}: {error}") from None

    fmu_path = out_dir / f"{class_name}.fmu"
    partial = fmu_path.with_suffix(".fmu.part")
    with tempfile.TemporaryDirectory(prefix="probe_") as scratch, \
            zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
        record = runtime_record.python_record(sorted(set(starters), key=lambda v: int(v.split(".")[1])), guard)
        for name, content in contents.items():
            fmu.write(content, name) if isinstance(content, Path) else fmu.writestr(name, content)
        if installation is not None:
            lines, packed = _pack_runtime(fmu, contents, record, class_name, fmi, out_dir, installation, Path(scratch),
                                          log)
            record += lines
            carried += packed
        fmu.writestr("resources/python-runtime.txt", record)
        licenses.write(fmu, project_license, carried)
    partial.replace(fmu_path)  # never leave a half-written FMU under the final name
    log(f"  {class_name}: {fmu_path}")
    return fmu_path


def _pack_runtime(fmu, contents, record, class_name, fmi, out_dir, installation, scratch, log):
    """Pack the runtime of ``installation`` into ``fmu``, the modules found by running the FMU's
    ``contents`` (its python-runtime.txt so far: ``record``) extracted into ``scratch``; returns
    the lines to add to python-runtime.txt and the licences of what was packed."""
    version = VERSIONS[fmi]
    platform = build_platform(version)
    for name, content in contents.items():
        target = scratch / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(content, target) if isinstance(content, Path) else target.write_bytes(content)
    (scratch / "resources" / "python-runtime.txt").write_text(record)
    root = ElementTree.fromstring(contents["modelDescription.xml"])
    token = root.get("guid") or root.get("instantiationToken")
    log(f"  {class_name}: running it to find the modules it imports")
    try:
        imported, initialized = packing.probe(scratch, class_name, fmi, token, 0.005)
        starter = packed_starter(installation, platform, out_dir / ".native", version)
        log(f"  {class_name}: packing Python {installation.version[0]}.{installation.version[1]} for {platform}")
        lines, packed = packing.pack(fmu, platform, installation, imported, scratch / "resources", starter,
                                     initialized)
        return "".join(f"{line}\n" for line in lines), packed
    except packing.PackingError as error:
        raise BuildError(f"{class_name}: {error}") from None
