"""The torture matrix of issue 36, "An FMU never takes its host down": what real hosts do to our
FMUs, each case run many times in fresh processes of the C host tests/c_importer/torture.c.

tests/test_host_torture.py runs it under pytest; run standalone, it prints the matrix as a table::

    .venv/bin/python tests/host_torture.py [--runs 50] [--only NAME ...] [--project DIR]

(case | runs | ok | refused as expected | crashed (signal) | exited unexpectedly | hung | wrong
result). ``--project`` builds the FMUs from another checkout of the project (its build_fmus.py);
the host and the cases are this file's.

A run is judged in this order: hung (past the timeout, or the host's own deadline, status 124),
crashed (ended by a signal), exited unexpectedly (any other status but 0), then its output
against what the case specifies: ok, refused as expected, or wrong result (with the reason).
The timeouts are generous and only catch hangs: no case depends on the machine's speed.
"""
import argparse
import dataclasses
import glob
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
SOURCE = TESTS / "c_importer" / "torture.c"
#: fresh processes per case, and how many run at once
RUNS = 50
PARALLEL = 2
#: [s] a process still running after this hangs; the host's own deadline comes first and names the phase
TIMEOUT = 120
DEADLINE = 100
VALGRIND_TIMEOUT = 1200
#: memcheck as the exit tests use it (here and tests/test_exit.py): what they judge is its invalid
#: reads, writes and frees, so it tracks no undefined values and checks no leaks at exit (a
#: quarter of its time)
VALGRIND_OPTIONS = ("--error-limit=no", "--num-callers=30", "--undef-value-errors=no", "--leak-check=no")
VARIABLE = "GANTRY_CRANE_FMUS_PYTHON"
#: the unprivileged user the unreadable-files cases run as (nobody)
NOBODY = 65534
PLAIN_MODELS = ("CranePlant", "CraneController", "EnergyController", "CraneTestbed")
FMI3_MODELS = ("CranePlant", "CraneController")
#: what the venv of another Python needs to build a self-contained FMU (the versions are ours):
#: the packages that are the same for every Python 3 (pure Python, and Zig's own binaries), taken
#: from the venv the tests run in, and the one with extension modules of that Python, installed
SHARED_PACKAGES = ("pythonfmu", "pythonfmu3", "fmpy", "attrs", "ziglang", "pyelftools", "pefile", "filelock",
                   "platformdirs")
INSTALLED_PACKAGES = ("numpy",)
#: the instance names and String values of the names-and-messages cases (no NUL: C strings)
TRICKY = {"percent": b"%s%n%x", "reference": b"#r0#", "hash-pair": b"a##b#", "10000-bytes": b"A" * 10000,
          "non-utf8": b"\xff\xfecrane\x80\xc3("}


class Unavailable(Exception):
    """A case cannot run on this machine; the text says why (pytest skips it)."""


class BuildFailed(Exception):
    """An FMU or a host the matrix needs could not be built (a failure, not a skip)."""


def host_environment(**extra):
    """A C host's environment as tests/conftest.py's c_host_environment makes it: nothing
    preloaded, no Python path of ours and no Python named; ``extra`` adds (None removes)."""
    drop = {"LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", VARIABLE}
    environment = {k: v for k, v in os.environ.items() if k not in drop}
    environment.update(extra)
    return {k: v for k, v in environment.items() if v is not None}


@dataclasses.dataclass
class Fmu:
    """An extracted FMU as the host takes it."""

    fmi: str
    model: str
    token: str
    folder: Path
    vr: dict
    path: Path

    def spec(self, folder=None):
        return f"{self.fmi}:{self.model}:{self.token}:{folder or self.folder}"


def _tail(text, n=1500):
    text = text.decode(errors="replace") if isinstance(text, bytes) else text
    return text[-n:]


class Workshop:
    """Builds what the cases need, once and only when a case asks: the FMUs (plain FMI 2.0 and
    3.0, self-contained, a second build of CranePlant, a self-contained one of another Python),
    the hosts, and the references. ``project`` is the checkout whose build_fmus.py builds them."""

    def __init__(self, scratch, project=ROOT, log=lambda line: None):
        self.scratch = Path(scratch)
        self.project = Path(project)
        self.log = log
        self.built = {}    # kind -> {model: Fmu} or the exception
        self.things = {}   # name -> a built thing or the exception
        self.public = None  # a folder the unprivileged user can reach

    def close(self):
        """Removes the folder made for the unprivileged user (its unreadable files made readable
        first, top down, so that a user who is not root can remove it too)."""
        if self.public and self.public.exists():
            self.public.chmod(0o755)
            for top, folders, files in os.walk(self.public):
                for name in folders + files:
                    path = Path(top, name)
                    if not path.is_symlink():
                        path.chmod(0o755)
            shutil.rmtree(self.public, ignore_errors=True)

    def _once(self, name, make):
        if name not in self.things:
            try:
                self.things[name] = make()
            except (Unavailable, BuildFailed) as error:
                self.things[name] = error
        found = self.things[name]
        if isinstance(found, Exception):
            raise found
        return found

    # --- FMUs -----------------------------------------------------------------------------
    def _build(self, kind, models, fmi="2", self_contained=False, python=None, project=None, env=None):
        out = self.scratch / "fmus" / kind
        project = project or self.project
        command = [python or sys.executable, str(project / "build_fmus.py"), "--out", str(out), "--fmi", fmi,
                   *(["--self-contained"] if self_contained else []), *models]
        started = time.monotonic()
        done = subprocess.run(command, capture_output=True, text=True, cwd=project, env=env)
        self.log(f"built {kind} ({', '.join(models)}) in {time.monotonic() - started:.0f} s")
        if done.returncode != 0:
            raise BuildFailed(f"building the {kind} FMUs failed ({' '.join(command)}):\n"
                              f"{_tail(done.stdout + done.stderr)}")
        folder = out if fmi == "2" else out / f"fmi{fmi}"
        return {model: self._extract(folder / f"{model}.fmu", kind) for model in models}

    def _extract(self, path, kind):
        from fmpy import read_model_description
        description = read_model_description(str(path))
        folder = self.scratch / "extracted" / kind / description.coSimulation.modelIdentifier
        with zipfile.ZipFile(path) as archive:
            archive.extractall(folder)
        for member in folder.rglob("*.so*"):
            member.chmod(0o755)
        return Fmu(description.fmiVersion[0], description.coSimulation.modelIdentifier, description.guid, folder,
                   {v.name: v.valueReference for v in description.modelVariables}, path)

    def fmus(self, kind):
        """{model: Fmu} of a kind: plain, fmi3, self-contained, second, other-python."""
        makers = {
            "plain": lambda: self._build("plain", PLAIN_MODELS),
            "fmi3": lambda: self._build("fmi3", FMI3_MODELS, fmi="3"),
            "self-contained": lambda: self._build("self-contained", PLAIN_MODELS, self_contained=True),
            "second": self._second_build,
            "other-python": self._other_python_build,
        }
        if kind not in self.built:
            try:
                self.built[kind] = makers[kind]()
            except (Unavailable, BuildFailed) as error:
                self.built[kind] = error
        found = self.built[kind]
        if isinstance(found, Exception):
            raise found
        return found

    def fmu(self, kind, model):
        return self.fmus(kind)[model]

    def _second_build(self):
        """CranePlant from a copy of the project whose model description differs by a few words:
        another GUID, another hash of the packed modules, the same status layer."""
        copy = self.scratch / "second-project"
        shutil.copytree(self.project, copy, symlinks=True, ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "__pycache__", "*.egg-info", ".pytest_cache", ".hypothesis"))
        source = copy / "fmu_plant" / "crane_plant.py"
        text = source.read_text()
        marker = 'description = ("Gantry crane'
        if marker not in text:
            raise BuildFailed(f"{source} no longer holds {marker!r}: the second build cannot be made different")
        source.write_text(text.replace(marker, 'description = ("A second build of the gantry crane: gantry crane'))
        second = self._build("second", ("CranePlant",), project=copy)
        first = self.fmu("plain", "CranePlant")
        packages = [{p.name for p in (f.folder / "resources").iterdir() if p.is_dir()}
                    for f in (first, second["CranePlant"])]
        if first.token == second["CranePlant"].token or packages[0] == packages[1]:
            raise BuildFailed(f"the second build of CranePlant is not different: GUIDs {first.token}, "
                              f"{second['CranePlant'].token}; packed packages {packages}")
        return second

    def other_python(self):
        """(minor, prefix) of an installed CPython 3 of another minor version than ours with a
        shared library and headers; Unavailable where there is none."""
        ours = sys.version_info[:2]
        prefixes = sorted(glob.glob(f"{Path(sys.base_prefix).parent}/3.*")) + ["/usr", "/usr/local"]
        for minor in (12, 13, 14, 11):
            if (3, minor) == ours:
                continue
            for prefix in prefixes:
                python = Path(prefix) / "bin" / f"python3.{minor}"
                library = Path(prefix) / "lib" / f"libpython3.{minor}.so.1.0"
                header = Path(prefix) / "include" / f"python3.{minor}" / "Python.h"
                if python.is_file() and library.is_file() and header.is_file():
                    return minor, Path(prefix)
        raise Unavailable(f"no CPython 3.x other than {ours[0]}.{ours[1]} with a shared libpython and headers on "
                          f"this machine (looked in {Path(sys.base_prefix).parent}/3.*, /usr, /usr/local)")

    def _other_python_build(self):
        """A self-contained CranePlant packing another Python (3.12 beside our 3.11): the build
        packs the Python it runs in (fmu_framework/packing.py: this_installation), so it runs in
        a venv of that Python made here once. What is the same for every Python 3 (SHARED_PACKAGES)
        is our own venv's, through a .pth file: pip would fetch them again with all of fmpy's
        dependencies (20 s), and a Zig of its own would rebuild its C library caches first, two
        minutes more; only numpy is installed (our pip, for that Python: 4 s). The build takes about 4 s."""
        import importlib.metadata
        minor, prefix = self.other_python()
        venv = self.scratch / f"venv-3.{minor}"
        started = time.monotonic()
        done = subprocess.run([str(prefix / "bin" / f"python3.{minor}"), "-m", "venv", "--without-pip", str(venv)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise Unavailable(f"no venv of Python 3.{minor} could be made: {_tail(done.stderr, 500)}")
        where = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
        site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", where], capture_output=True, text=True,
                                   check=True).stdout.strip())
        # our own pip, for that Python (a pip of its own would take as long again to start)
        pins = [f"{package}=={importlib.metadata.version(package)}" for package in INSTALLED_PACKAGES]
        done = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--only-binary=:all:",
                               "--python-version", f"3.{minor}", "--implementation", "cp", "--target", str(site),
                               "--disable-pip-version-check", *pins], capture_output=True, text=True)
        if done.returncode != 0:
            raise Unavailable(f"the build's packages could not be installed in a venv of Python 3.{minor} "
                              f"({' '.join(pins)}): {_tail(done.stdout + done.stderr, 800)}")
        shared = self.scratch / "shared-packages"
        shared.mkdir(exist_ok=True)
        for package in SHARED_PACKAGES:
            try:
                distribution = importlib.metadata.distribution(package)
            except importlib.metadata.PackageNotFoundError:
                raise BuildFailed(f"the {package} package is not installed in the Python that runs the tests") from None
            # its modules and its metadata (the build reads versions for the licence texts it carries)
            tops = {f.parts[0] for f in distribution.files if len(f.parts) > 1 and f.parts[0] not in ("..", "__pycache__")}
            tops |= {f.name for f in distribution.files if len(f.parts) == 1 and f.suffix == ".py"}
            for top in tops:
                if not (shared / top).exists():
                    (shared / top).symlink_to(distribution.locate_file(top))
        (site / "host-torture-shared.pth").write_text(f"{shared}\n")
        self.log(f"made a venv of Python 3.{minor} in {time.monotonic() - started:.0f} s")
        # no .pyc of Python 3.{minor} written into our own venv's packages
        built = self._build("other-python", ("CranePlant",), self_contained=True, python=str(venv / "bin" / "python"),
                            env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
        built["minor"] = minor
        return built

    # --- hosts ----------------------------------------------------------------------------
    def _compile(self, output, extra_before=(), extra_after=()):
        import fmpy
        compiler = shutil.which("cc") or shutil.which("gcc")
        if not compiler:
            raise BuildFailed("the torture host needs the system C compiler (cc)")
        command = [compiler, "-O2", "-Wall", "-Werror", f"-I{Path(fmpy.__file__).parent / 'c-code'}", *extra_before,
                   "-o", str(output), str(SOURCE), *extra_after, "-ldl", "-lpthread", "-lm"]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise BuildFailed(f"{' '.join(command)}:\n{done.stderr[-3000:]}")
        return output

    def host(self):
        """torture.c compiled: no Python in its process."""
        return self._once("host", lambda: self._compile(self.scratch / "torture"))

    def embedding_host(self):
        """torture.c compiled with -DTORTURE_EMBED and linked with our Python's libpython."""
        def make():
            if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
                raise Unavailable(f"this Python ({sys.executable}) has no shared libpython to link a host with")
            include = sysconfig.get_paths()["include"]
            libdir = sysconfig.get_config_var("LIBDIR")
            library = sysconfig.get_config_var("LDLIBRARY") or ""
            if not Path(include, "Python.h").is_file():
                raise Unavailable(f"no Python.h in {include} to build a host that embeds Python")
            name = re.sub(r"^lib(.*)\.so.*$", r"\1", library)
            try:
                return self._compile(self.scratch / "torture-embed", ["-DTORTURE_EMBED", f"-I{include}"],
                                     [f"-L{libdir}", f"-l{name}", f"-Wl,-rpath,{libdir}"])
            except BuildFailed as error:
                raise Unavailable(f"a host that embeds Python cannot be built here: {error}") from None
        return self._once("embedding-host", make)

    def public_folder(self):
        """A folder under /tmp that an unprivileged user can enter (the suite's temporary
        folders are root's own, mode 0700), with the host in it."""
        def make():
            self.public = Path(tempfile.mkdtemp(prefix="host-torture-"))
            self.public.chmod(0o755)
            shutil.copy2(self.host(), self.public / "torture")
            (self.public / "torture").chmod(0o755)
            return self.public
        return self._once("public", make)

    def unprivileged(self):
        """The command prefix that runs a host as the user nobody (the suite runs as root), []
        when it already runs unprivileged; Unavailable where neither works."""
        def make():
            if os.geteuid() != 0:
                return []
            if shutil.which("setpriv") is None:
                raise Unavailable("running a host as an unprivileged user needs setpriv (util-linux)")
            prefix = ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]
            done = subprocess.run([*prefix, "true"], capture_output=True, text=True)
            if done.returncode != 0:
                raise Unavailable(f"setpriv cannot switch to uid {NOBODY} here: {done.stderr.strip()}")
            return prefix
        return self._once("unprivileged", make)

    def stripped(self):
        """The plain CranePlant with its pythonfmu-export.so stripped (strip --strip-all)."""
        def make():
            if shutil.which("strip") is None:
                raise Unavailable("strip is missing (install binutils: apt-get install binutils)")
            plant = self.fmu("plain", "CranePlant")
            folder = self.scratch / "stripped" / "CranePlant"
            shutil.copytree(plant.folder, folder)
            library = folder / "binaries" / "linux64" / "pythonfmu-export.so"
            done = subprocess.run(["strip", "--strip-all", str(library)], capture_output=True, text=True)
            if done.returncode != 0:
                raise BuildFailed(f"strip --strip-all {library}: {done.stderr}")
            return dataclasses.replace(plant, folder=folder)
        return self._once("stripped", make)

    def step_reference(self, fmus):
        """The sequential run of ``step`` for these FMUs: {index: (final line, trace line)}."""
        key = "reference " + " ".join(f.spec() for f in fmus)
        def make():
            done = _run_once(self._step_command(fmus, sequential=True), host_environment(), TIMEOUT)
            if done.kind != "done":
                raise BuildFailed(f"the sequential reference run {done.kind}: {_tail(done.stderr)}")
            result = parse(done.stdout)
            if not result.end or any(result.steps.get(i) != STEPS_LONG for i in range(len(fmus))):
                raise BuildFailed(f"the sequential reference run did not step {STEPS_LONG} times: "
                                  f"{_tail(done.stdout)} {_tail(done.stderr)}")
            return {i: (result.finals[i], result.traces[i]) for i in range(len(fmus))}
        return self._once(key, make)

    def _step_command(self, fmus, sequential=False):
        plant = fmus[0]
        outputs = ",".join(str(plant.vr[n]) for n in ("x", "x_dot", "theta", "theta_dot"))
        return [str(self.host()), "step", "--deadline", str(DEADLINE), "--steps", str(STEPS_LONG), "--force", "2.5",
                "--in", str(plant.vr["F_a"]), "--out", outputs, *(["--sequential"] if sequential else []),
                *(f.spec() for f in fmus)]


STEPS_LONG = 1000


# --- a run and its output ----------------------------------------------------------------------
@dataclasses.dataclass
class Done:
    kind: str            # done, hung, crashed, exited
    returncode: int
    stdout: bytes
    stderr: bytes
    seconds: float


def _run_once(command, env, timeout):
    started = time.monotonic()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                               start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        stdout, stderr = process.communicate()
        return Done("hung", process.returncode, stdout, stderr + f"\n(killed after {timeout} s)".encode(),
                    time.monotonic() - started)
    code = process.returncode
    kind = "hung" if code == 124 else "crashed" if code < 0 else "exited" if code != 0 else "done"
    return Done(kind, code, stdout, stderr, time.monotonic() - started)


@dataclasses.dataclass
class Log:
    index: int
    status: int
    category: bytes
    name: bytes
    text: bytes


@dataclasses.dataclass
class Output:
    outcomes: dict   # (index, round) -> ("ok"|"refused", errors)
    logs: list
    calls: dict      # (index, round, call) -> status
    stepped: dict    # (index, round) -> (steps, status)
    steps: dict
    finals: dict
    traces: dict
    cycles: dict     # thread -> (done, failed)
    lines: list      # every other line, as text
    end: bool

    def logs_of(self, index):
        return [log for log in self.logs if log.index == index]


def _unhex(field):
    return None if field == b"-" else b"" if field == b"=" else bytes.fromhex(field.decode())


def parse(stdout):
    out = Output({}, [], {}, {}, {}, {}, {}, {}, [], False)
    for raw in stdout.splitlines():
        words = raw.split(b" ")
        head = words[0]
        try:
            if head == b"logx" and len(words) == 6:
                out.logs.append(Log(int(words[1]), int(words[2]), _unhex(words[3]), _unhex(words[4]), _unhex(words[5])))
            elif head == b"fmu":
                out.outcomes[int(words[1]), int(words[2])] = (words[3].decode(), int(words[4]))
            elif head == b"call":
                out.calls[int(words[1]), int(words[2]), words[3].decode()] = int(words[4])
            elif head == b"stepped":
                out.stepped[int(words[1]), int(words[2])] = (int(words[3]), int(words[4]))
            elif head == b"steps":
                out.steps[int(words[1])] = int(words[2])
            elif head == b"final":
                out.finals[int(words[1])] = b" ".join(words[2:]).decode()
            elif head == b"trace":
                out.traces[int(words[1])] = words[2].decode()
            elif head == b"cycles":
                out.cycles[int(words[1])] = (int(words[2]), int(words[3]))
            elif head == b"end":
                out.end = True
            else:
                out.lines.append(raw.decode(errors="replace"))
        except (ValueError, IndexError):
            out.lines.append(raw.decode(errors="replace"))
    return out


class Wrong(Exception):
    """The run ended normally but not as the case specifies."""


def _expect(condition, reason):
    if not condition:
        raise Wrong(reason)


# --- the checks --------------------------------------------------------------------------------
def _all_ok(count, rounds=1):
    def check(out):
        _expect(out.end, "the host did not reach its end")
        for r in range(1, rounds + 1):
            for i in range(count):
                outcome = out.outcomes.get((i, r))
                _expect(outcome is not None, f"no outcome for FMU {i} (round {r})")
                if outcome[0] != "ok":
                    said = [log.text.decode(errors="replace") for log in out.logs_of(i) if log.status >= 3]
                    raise Wrong(f"FMU {i} refused: {said[-1][:600] if said else '(nothing logged)'}")
        return "ok"
    return check


def _quoted_name_ok(text, model, name):
    """Whether every "<model> '<...>" in ``text`` quotes ``name`` exactly (or a prefix of it where
    the message is cut at its end)."""
    opening = model.encode() + b" '"
    start = text.find(opening)
    while start >= 0:
        rest = text[start + len(opening):]
        if not (rest.startswith(name + b"'") or name.startswith(rest)):
            return False
        start = text.find(opening, start + 1)
    return True


def _name_check(name, may_refuse):
    def check(out):
        _expect(out.end, "the host did not reach its end")
        outcome = out.outcomes.get((0, 1))
        _expect(outcome is not None, "no outcome for the FMU")
        logs = out.logs_of(0)
        for log in logs:
            _expect(log.name == name, f"the logger got the instance name {log.name[:80]!r}..., not the one given")
            _expect(_quoted_name_ok(log.text, "CranePlant", name),
                    f"a message quotes the name otherwise than given: {log.text[:300]!r}")
        errors = [log for log in logs if log.status >= 3]
        if outcome[0] == "refused":
            _expect(may_refuse, "the FMU refused to instantiate")
            _expect(errors, "refused without a message")
            return "refused"
        status = out.calls.get((0, 1, "SetReal-NaN"))
        _expect(status is not None and status >= 3, f"fmi2SetReal(F_a = NaN) returned {status}, not fmi2Error")
        _expect(errors, "fmi2SetReal(NaN) refused without a message")
        return "ok"
    return check


def _string_check(value):
    def check(out):
        _expect(out.end, "the host did not reach its end")
        _expect(out.outcomes.get((0, 1), ("",))[0] == "ok", "CraneTestbed did not instantiate")
        errors = [log for log in out.logs_of(0) if log.status >= 3]
        status = out.calls.get((0, 1, "SetString"))
        _expect(status is not None, "no fmi2SetString status")
        if status >= 3:  # refused at once: only bytes that are no text may be
            _expect(not _utf8(value), f"fmi2SetString refused a UTF-8 string ({status})")
            _expect(errors, "fmi2SetString refused without a message")
            return "refused"
        initialized = out.calls.get((0, 1, "initialize"))
        _expect(initialized is not None and initialized >= 3,
                f"initialization with key_file = the given bytes returned {initialized}, not fmi2Error")
        texts = [log.text for log in errors]
        cut = value[:1000]
        _expect(any(value in text or (b"key file " + cut) in text for text in texts),
                f"no message names the key file exactly as given: {[t[:200] for t in texts]}")
        return "ok"
    return check


def _utf8(value):
    try:
        value.decode("utf-8")
        return True
    except UnicodeDecodeError:
        return False


def _environment_check(rounds, words):
    """Each round refused with exactly one message at error or worse that holds all ``words``."""
    def check(out):
        _expect(out.end, "the host did not reach its end")
        errors = [log for log in out.logs_of(0) if log.status >= 3]
        for r in range(1, rounds + 1):
            outcome = out.outcomes.get((0, r))
            _expect(outcome is not None, f"no outcome in round {r}")
            _expect(outcome[0] == "refused", f"fmi2Instantiate was not refused in round {r}")
            _expect(outcome[1] == 1, f"round {r}: {outcome[1]} messages at error or worse, not one")
        for log in errors:
            text = log.text.decode(errors="replace")
            missing = [w for w in words if w not in text]
            _expect(not missing, f"the message does not name {missing}: {text[:600]}")
        return "refused"
    return check


def _unreadable_check(out):
    _expect(out.end, "the host did not reach its end")
    outcome = out.outcomes.get((0, 1))
    _expect(outcome is not None, "no outcome for the FMU")
    errors = [log for log in out.logs_of(0) if log.status >= 3]
    _expect(errors, "no message at error or worse")
    if outcome[0] == "refused":
        return "refused"
    status = out.calls.get((0, 1, "initialize"))
    _expect(status is not None and status >= 3, f"instantiated and initialized ({status}) with unreadable files")
    return "refused"


# --- the cases ---------------------------------------------------------------------------------
@dataclasses.dataclass
class Plan:
    command: list
    env: dict
    check: object
    timeout: float = dataclasses.field(default_factory=lambda: TIMEOUT)
    valgrind: bool = False  # judge memcheck's report on stderr too


@dataclasses.dataclass
class Case:
    name: str
    prepare: object        # Workshop -> Plan
    runs: int = RUNS


def _instantiate(workshop, fmus, *options, check=None, env=None):
    command = [str(workshop.host()), "instantiate", "--deadline", str(DEADLINE), *options, *(f.spec() for f in fmus)]
    return Plan(command, env or host_environment(), check or _all_ok(len(fmus)))


def _threads(*members):
    """members: (kind, model) ..."""
    return lambda w: _instantiate(w, [w.fmu(kind, model) for kind, model in members])


def _step(w):
    plant = w.fmu("plain", "CranePlant")
    fmus = [plant] * 4  # four instances of one FMU, each with its own force
    reference = w.step_reference(fmus)

    def check(out):
        _expect(out.end, "the host did not reach its end")
        for i in range(len(fmus)):
            _expect(out.steps.get(i) == STEPS_LONG, f"instance {i} stepped {out.steps.get(i)} times, not {STEPS_LONG}")
            _expect((out.finals.get(i), out.traces.get(i)) == reference[i],
                    f"instance {i} differs from the sequential run: {out.finals.get(i)} {out.traces.get(i)} "
                    f"instead of {reference[i][0]} {reference[i][1]}")
        return "ok"
    return Plan(w._step_command(fmus), host_environment(), check)


def _cycles(w):
    fmus = [w.fmu("plain", "CranePlant"), w.fmu("plain", "CraneController")]
    threads, cycles = 4, 10

    def check(out):
        _expect(out.end, "the host did not reach its end")
        for t in range(threads):
            _expect(out.cycles.get(t) == (cycles, 0), f"thread {t}: (done, failed) = {out.cycles.get(t)}")
        return "ok"
    command = [str(w.host()), "cycles", "--deadline", str(DEADLINE), "--threads", str(threads), "--cycles",
               str(cycles), "--steps", "2", *(f.spec() for f in fmus)]
    return Plan(command, host_environment(), check)


def _order(*members, step=None):
    def prepare(w):
        fmus = [w.fmu(kind, model) for kind, model in members]
        options = ["--sequential", "--log"]
        if step is not None:
            options += ["--step", "3", str(step)]
        ok = _all_ok(len(fmus))

        def check(out):
            ok(out)
            if step is not None:
                _expect(out.stepped.get((step, 1), (0, 9))[1] <= 1, f"stepping FMU {step} afterwards: "
                                                                      f"{out.stepped.get((step, 1))}")
            return "ok"
        return _instantiate(w, fmus, *options, check=check)
    return prepare


def _other_python(w):
    ours = w.fmu("plain", "CranePlant")
    other = w.fmus("other-python")
    minor = other["minor"]
    ours_version = f"3.{sys.version_info[1]}"

    def check(out):
        _expect(out.end, "the host did not reach its end")
        _expect(out.outcomes.get((0, 1), ("",))[0] == "ok", "our FMU did not instantiate first")
        _expect(out.outcomes.get((1, 1), ("",))[0] == "ok",
                f"the FMU of Python 3.{minor} did not instantiate (in a worker process) in a process that runs "
                f"{ours_version}")
        warned = [log.text.decode(errors="replace") for log in out.logs_of(1) if log.status == 1]
        _expect(len(warned) == 1, f"{len(warned)} warnings for the worker process, not one")
        _expect("worker process" in warned[0] and f"3.{minor}" in warned[0] and ours_version in warned[0],
                f"the warning does not say why it runs apart, naming both Pythons (3.{minor} needed, "
                f"{ours_version} running): {warned[0][:600]}")
        for index in (0, 1):
            _expect(out.stepped.get((index, 1), (0, 9))[1] <= 1, f"FMU {index} does not step: {out.stepped.get((index, 1))}")
        return "ok"
    return _instantiate(w, [ours, other["CranePlant"]], "--sequential", "--log", "--step", "3", "0,1", check=check)


def _names(key):
    name = TRICKY[key]

    def prepare(w):
        plant = w.fmu("plain", "CranePlant")
        return _instantiate(w, [plant], "--log", "--name", name.hex(), "--nan", str(plant.vr["F_a"]),
                            check=_name_check(name, may_refuse=not _utf8(name)))
    return prepare


def _strings(key):
    value = TRICKY[key]

    def prepare(w):
        testbed = w.fmu("plain", "CraneTestbed")
        return _instantiate(w, [testbed], "--string", str(testbed.vr["key_file"]), value.hex(), "--init",
                            check=_string_check(value))
    return prepare


def _broken_pythonpath(w):
    broken = w.scratch / "broken-pythonpath"
    (broken / "encodings").mkdir(parents=True, exist_ok=True)
    (broken / "encodings" / "__init__.py").write_text("raise ImportError('a broken encodings package on PYTHONPATH')\n")
    return _instantiate(w, [w.fmu("plain", "CranePlant")], "--rounds", "2",
                        env=host_environment(PYTHONPATH=str(broken)), check=_environment_check(2, ["PYTHONPATH"]))


def _broken_pythonhome(w):
    minor = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    home = w.scratch / "broken-home"
    (home / "lib" / minor / "encodings").mkdir(parents=True, exist_ok=True)
    (home / "lib" / minor / "os.py").write_text("")  # the landmark of a home is there
    (home / "lib" / minor / "encodings" / "__init__.py").write_text("raise ImportError('a broken home')\n")
    return _instantiate(w, [w.fmu("plain", "CranePlant")], "--rounds", "2", env=host_environment(PYTHONHOME=str(home)),
                        check=_environment_check(2, ["PYTHONHOME"]))


def _named_python_missing(w):
    missing = w.scratch / "no-such-python" / f"libpython3.{sys.version_info[1]}.so.1.0"
    return _instantiate(w, [w.fmu("plain", "CranePlant")], "--rounds", "2",
                        env=host_environment(**{VARIABLE: str(missing)}),
                        check=_environment_check(2, [VARIABLE, str(missing)]))


def _unreadable(what):
    """The plain plant extracted where nobody can reach it, with ``what`` unreadable: the whole
    resources folder, or only the model's files in it (the build's record stays readable)."""
    def prepare(w):
        prefix = w.unprivileged()
        public = w.public_folder()
        plant = w.fmu("plain", "CranePlant")
        folder = public / f"plant-{what}"
        if not folder.exists():
            shutil.copytree(plant.folder, folder)
            for path in [folder, *folder.rglob("*")]:
                path.chmod(0o755 if path.is_dir() or path.suffix == ".so" else 0o644)
            resources = folder / "resources"
            targets = [resources] if what == "resources" else [p for p in resources.iterdir()
                                                                if p.name != "python-runtime.txt"]
            for target in targets:
                target.chmod(0)
        command = [*prefix, str(public / "torture"), "instantiate", "--deadline", str(DEADLINE), "--log", "--init",
                   plant.spec(folder)]
        return Plan(command, host_environment(HOME=str(public)), _unreadable_check)
    return prepare


def _late_unload(w):
    def check(out):
        _expect(out.end, "the host did not reach its end")
        _expect("instantiated ok" in out.lines, "the first instantiation failed")
        _expect(any(line.startswith("late instantiate ") for line in out.lines), "no late instantiation")
        return "ok"
    command = [str(w.host()), "late-unload", "--deadline", str(DEADLINE), w.fmu("plain", "CranePlant").spec()]
    return Plan(command, host_environment(), check)


def _late_embed(w):
    plant = w.fmu("plain", "CranePlant")

    def check(out):
        _expect(out.end, "the host did not reach its end")
        _expect("instantiated ok" in out.lines, "the FMU did not instantiate in the host's Python")
        joined = [log.text for log in out.logs_of(0) if b"runs in" in log.text]
        _expect(joined and b"already in this process" in joined[0], f"the FMU did not join the host's Python: {joined}")
        late = [line for line in out.lines if line.startswith("late step ")]
        _expect(late and int(late[0].split()[-1]) >= 3, f"fmi2DoStep after Py_FinalizeEx returned {late}, not an error")
        _expect("late free done" in out.lines, "fmi2FreeInstance after Py_FinalizeEx did not return")
        return "ok"
    command = [str(w.embedding_host()), "late-embed", "--deadline", str(DEADLINE), "--log", "--in",
               str(plant.vr["F_a"]), plant.spec()]
    return Plan(command, host_environment(), check)


def _guard_check(out):
    _expect(out.end, "the host did not reach its end")
    _expect(out.outcomes.get((0, 1), ("",))[0] == "ok", "the stripped FMU did not instantiate")
    said = [text for text in (log.text.decode(errors="replace") for log in out.logs_of(0)) if "runs in" in text]
    _expect(said, "no logAll message saying where the FMU runs")
    _expect("no exit guard" not in said[0], f"the FMU runs without an exit guard: {said[0][:600]}")
    return "ok"


def _stripped(w):
    return _instantiate(w, [w.stripped()], "--log", "--init", check=_guard_check)


#: a memcheck error block starts with one of these; a frame in one of the FMU's libraries is ours
VALGRIND_ERRORS = re.compile(rb"^==\d+== (Invalid (read|write|free\(\) / delete / delete\[\] / realloc\(\))|"
                             rb"Mismatched free\(\) / delete / delete \[\])")
OURS = re.compile(rb"\(in [^)]*/binaries/[^/)]+/[^/)]+\.so\)")


def valgrind_errors(report):
    """The memcheck error blocks with a frame in an FMU's library (as tests/test_exit.py)."""
    found, block = [], None
    for line in report.splitlines() + [b""]:
        if VALGRIND_ERRORS.match(line):
            block = [line]
        elif block is not None and re.match(rb"^==\d+== +(at|by|Address|Block) ", line):
            block.append(line)
        elif block is not None:
            if any(OURS.search(frame) for frame in block[1:]):
                found.append(b"\n".join(block).decode(errors="replace"))
            block = None
    return found


def _stripped_valgrind(w):
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise Unavailable("valgrind is not installed (Debian: apt-get install valgrind)")
    plan = _instantiate(w, [w.stripped()], "--log", "--init", check=_guard_check)
    plan.command[plan.command.index("--deadline") + 1] = str(VALGRIND_TIMEOUT - 60)
    plan.command = [valgrind, *VALGRIND_OPTIONS, *plan.command]
    plan.env = {**plan.env, "PYTHONMALLOC": "malloc"}  # CPython's blocks as valgrind sees them
    plan.timeout = VALGRIND_TIMEOUT
    plan.valgrind = True
    return plan


CASES = [
    Case("threads-2-plain", _threads(("plain", "CranePlant"), ("plain", "CraneController"))),
    Case("threads-4-plain", _threads(*(("plain", m) for m in PLAIN_MODELS))),
    Case("threads-2-self-contained", _threads(("self-contained", "CranePlant"), ("self-contained", "CraneController"))),
    Case("threads-4-self-contained", _threads(*(("self-contained", m) for m in PLAIN_MODELS))),
    Case("threads-2-plain+self-contained", _threads(("plain", "CranePlant"), ("self-contained", "CraneController"))),
    Case("threads-4-plain+self-contained", _threads(("plain", "CranePlant"), ("self-contained", "CraneController"),
                                                    ("plain", "EnergyController"), ("self-contained", "CraneTestbed"))),
    Case("threads-2-fmi2+fmi3", _threads(("plain", "CranePlant"), ("fmi3", "CraneController"))),
    Case("threads-4-fmi2+fmi3", _threads(("plain", "CranePlant"), ("fmi3", "CranePlant"), ("plain", "CraneController"),
                                         ("fmi3", "CraneController"))),
    Case("threads-2-two-builds", _threads(("plain", "CranePlant"), ("second", "CranePlant"))),
    Case("threads-4-two-builds", _threads(("plain", "CranePlant"), ("second", "CranePlant"), ("plain", "CranePlant"),
                                          ("second", "CranePlant"))),
    Case(f"step-threads-{STEPS_LONG}", _step),
    Case("cycles-threads", _cycles),
    Case("order-sc-plant-then-sc-testbed", _order(("self-contained", "CranePlant"), ("self-contained", "CraneTestbed"),
                                                  step=0)),
    Case("order-sc-testbed-then-sc-plant", _order(("self-contained", "CraneTestbed"), ("self-contained", "CranePlant"),
                                                  step=1)),
    Case("order-sc-plant-then-plain-testbed", _order(("self-contained", "CranePlant"), ("plain", "CraneTestbed"),
                                                     step=0)),
    Case("order-plain-testbed-then-sc-plant", _order(("plain", "CraneTestbed"), ("self-contained", "CranePlant"),
                                                     step=1)),
    Case("order-ours-then-other-python", _other_python),
    *(Case(f"name-{key}", _names(key)) for key in TRICKY),
    *(Case(f"string-{key}", _strings(key)) for key in TRICKY if key != "hash-pair"),
    Case("env-pythonpath-broken-encodings", _broken_pythonpath),
    Case("env-pythonhome-broken", _broken_pythonhome),
    Case("env-named-python-missing", _named_python_missing),
    Case("env-resources-unreadable", _unreadable("resources")),
    Case("env-model-files-unreadable", _unreadable("model-files")),
    Case("late-calls-after-dlclose", _late_unload),
    Case("late-calls-after-py-finalize", _late_embed),
    Case("stripped-export-library", _stripped),
    # valgrind runs a host 20 to 50 times slower: a few runs, beside the 50 without it above
    Case("stripped-export-library-valgrind", _stripped_valgrind, runs=2),
]
BY_NAME = {case.name: case for case in CASES}


@dataclasses.dataclass
class Tally:
    case: str
    runs: int = 0
    ok: int = 0
    refused: int = 0
    crashed: int = 0
    exited: int = 0
    hung: int = 0
    wrong: int = 0
    failures: list = dataclasses.field(default_factory=list)
    note: str = ""
    seconds: float = 0.0
    requested: int = 0

    @property
    def passed(self):
        return self.runs > 0 and self.crashed == self.exited == self.hung == self.wrong == 0

    def summary(self, limit=3):
        counts = (f"{self.case}: {self.runs} runs, {self.ok} ok, {self.refused} refused as expected, "
                  f"{self.crashed} crashed, {self.exited} exited unexpectedly, {self.hung} hung, {self.wrong} wrong"
                  + (f" (stopped after {self.runs} of {self.requested} runs)" if self.runs < self.requested else ""))
        return "\n\n".join([counts, *self.failures[:limit]])


def judge(plan, done):
    """(column, detail) of one run."""
    if done.kind != "done":
        column = {"hung": "hung", "crashed": "crashed", "exited": "exited"}[done.kind]
        what = (f"signal {-done.returncode} ({signal.Signals(-done.returncode).name})" if done.kind == "crashed"
                else f"status {done.returncode}")
        return column, f"{column} ({what}); stderr:\n{_tail(done.stderr)}\nstdout:\n{_tail(done.stdout, 600)}"
    if plan.valgrind:
        problems = valgrind_errors(done.stderr)
        if problems:
            return "wrong", "valgrind: an invalid access in an FMU's library:\n" + "\n\n".join(problems)[:3000]
    try:
        return plan.check(parse(done.stdout)), ""
    except Wrong as wrong:
        return "wrong", f"wrong result: {wrong}\nstderr:\n{_tail(done.stderr, 1200)}"


def run_case(case, workshop, runs=None, parallel=PARALLEL, stop_after=None):
    """Runs a case ``runs`` times (``parallel`` processes at a time); returns its Tally. With
    ``stop_after``, no run is started once that many have failed (a failing case costs little,
    even where its runs hang). Raises Unavailable where it cannot run here and BuildFailed where
    what it needs does not build."""
    import threading
    plan = case.prepare(workshop)
    count = case.runs if runs is None else min(runs, case.runs) if case.runs < RUNS else runs
    tally = Tally(case.name, requested=count)
    lock = threading.Lock()
    started = time.monotonic()

    def worker():
        while True:
            with lock:
                failed = tally.crashed + tally.exited + tally.hung + tally.wrong
                if tally.runs >= count or (stop_after is not None and failed >= stop_after):
                    return
                tally.runs += 1
                number = tally.runs
            column, detail = judge(plan, _run_once(plan.command, plan.env, plan.timeout))
            with lock:
                setattr(tally, column, getattr(tally, column) + 1)
                if detail:
                    tally.failures.append(f"run {number}: {detail}")

    threads = [threading.Thread(target=worker) for _ in range(max(1, parallel))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    tally.seconds = time.monotonic() - started
    return tally


COLUMNS = ("case", "runs", "ok", "refused as expected", "crashed (signal)", "exited unexpectedly", "hung",
           "wrong result")


def table(tallies):
    rows = [COLUMNS] + [(t.case + (f" ({t.note})" if t.note else ""), *map(str, (t.runs, t.ok, t.refused, t.crashed,
                                                                                  t.exited, t.hung, t.wrong)))
                        for t in tallies]
    widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
    lines = ["| " + " | ".join(cell.ljust(w) for cell, w in zip(row, widths)) + " |" for row in rows]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


def main(argv=None):
    global DEADLINE, TIMEOUT
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=None,
                        help=f"fresh processes per case (default: each case's, {RUNS})")
    parser.add_argument("--parallel", type=int, default=PARALLEL, help="processes at a time (default 2)")
    parser.add_argument("--only", action="append", default=[], help="run the cases whose name holds this (repeatable)")
    parser.add_argument("--project", type=Path, default=ROOT, help="the checkout whose build_fmus.py builds the FMUs")
    parser.add_argument("--keep", action="store_true", help="keep the scratch folder")
    parser.add_argument("--details", type=int, default=1, help="failures shown per case (default 1)")
    parser.add_argument("--stop-after", type=int, default=None, help="start no run of a case once this many failed")
    parser.add_argument("--deadline", type=int, default=DEADLINE,
                        help=f"[s] the host's own deadline (default {DEADLINE}; a run is killed 20 s later)")
    arguments = parser.parse_args(argv)
    DEADLINE, TIMEOUT = arguments.deadline, arguments.deadline + 20
    cases = [c for c in CASES if not arguments.only or any(word in c.name for word in arguments.only)]
    scratch = Path(tempfile.mkdtemp(prefix="host-torture-matrix-"))
    workshop = Workshop(scratch, arguments.project.resolve(), log=lambda line: print(f"# {line}", flush=True))
    started = time.monotonic()
    tallies = []
    try:
        for case in cases:
            try:
                tally = run_case(case, workshop, arguments.runs, arguments.parallel, arguments.stop_after)
            except Unavailable as reason:
                tally = Tally(case.name, note=f"skipped: {reason}")
            except BuildFailed as failure:
                tally = Tally(case.name, note="not built")
                tally.failures.append(str(failure))
            tallies.append(tally)
            print(f"# {tally.case}: {tally.runs} runs in {tally.seconds:.1f} s"
                  + (f"; {tally.note}" if tally.note else ""), flush=True)
    finally:
        workshop.close()
        if not arguments.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    print(table(tallies))
    print(f"\n{len(cases)} cases in {time.monotonic() - started:.0f} s")
    for tally in tallies:
        if tally.failures and arguments.details:
            print(f"\n--- {tally.case}: first of {len(tally.failures)} failure(s)")
            for failure in tally.failures[:arguments.details]:
                print(failure[:2500])
    return 0 if all(t.passed or t.note.startswith("skipped") for t in tallies) else 1


if __name__ == "__main__":
    sys.exit(main())
