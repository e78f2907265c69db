"""Self-contained FMUs (build_fmus.py --self-contained, export-fmu --self-contained): the Python
runtime packed inside them (fmu_framework/packing.py), so that they run where no Python is.

The proof is a machine without Python: a private mount namespace (``unshare --mount``, as root)
in which every Python installation, every libpython and the suite's own virtual environment are
covered, and where the test first shows that no ``python3`` runs and that the loader finds no
libpython. There the C importer closes E1 with the self-contained FMUs, and runs the closed loop
of export-fmu, equal bit for bit to `crane-cosim run e1-proposed`; the plain FMUs fail there
with the message that lists where they looked."""
import glob
import re
import json
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu

import build_fmus
from conftest import c_host_environment
from cosim_helpers import cosim
from fmu_framework import packing

STATES = ("x", "x_dot", "theta", "theta_dot")
PAIR = ("CranePlant", "CraneController")
#: a program that asks the loader for every libpython a machine may have
LOADER_CHECK = r"""
#include <dlfcn.h>
#include <stdio.h>
int main(void) {
    int found = 0;
    char name[64];
    for (int minor = 0; minor <= 30; minor++) {
        const char *forms[] = {"libpython3.%d.so.1.0", "libpython3.%d.so", "libpython3.%dm.so.1.0"};
        for (int k = 0; k < 3; k++) {
            snprintf(name, sizeof(name), forms[k], minor);
            if (dlopen(name, RTLD_LAZY)) { printf("the loader finds %s\n", name); found = 1; }
        }
    }
    if (dlopen("libpython3.so", RTLD_LAZY)) { printf("the loader finds libpython3.so\n"); found = 1; }
    if (!found) printf("the loader finds no libpython\n");
    return 0;
}
"""


def _can_unshare():
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "--mount", "true"], capture_output=True).returncode == 0


needs_namespace = pytest.mark.skipif(not _can_unshare(), reason="a private mount namespace needs root and unshare "
                                                                  "(util-linux); the suite runs as root in CI")


@pytest.fixture(scope="session")
def contained(tmp_path_factory):
    """{fmi: {model: path}} of the self-contained CranePlant and CraneController."""
    out = tmp_path_factory.mktemp("self-contained")
    return {fmi: build_fmus.build_all(out, PAIR, log=lambda line: None, fmi=fmi, self_contained=True)
            for fmi in ("2", "3")}


@pytest.fixture(scope="session")
def closed_loop(tmp_path_factory):
    """E1's closed loop from export-fmu --self-contained."""
    path = tmp_path_factory.mktemp("closed-loop") / "e1.fmu"
    done = cosim("export-fmu", "e1-proposed", path, "--self-contained")
    assert done.returncode == 0, done.stderr
    return path


@pytest.fixture(scope="session")
def master_rows(tmp_path_factory):
    """crane-cosim run e1-proposed: time, the plant's four states and the controller's F_a."""
    out = tmp_path_factory.mktemp("master-e1")
    done = cosim("run", "--no-plot", "e1-proposed", "--out", out)
    assert done.returncode == 0, done.stderr
    table = np.genfromtxt(out / "results.csv", delimiter=",", names=True, deletechars="")
    return np.column_stack([table["time"], *(table[f"plant.{n}"] for n in STATES), table["controller.F_a"]])


@pytest.fixture(scope="session")
def loader_check(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loader-check")
    (folder / "check.c").write_text(LOADER_CHECK)
    subprocess.run(["cc", "-o", folder / "check", folder / "check.c", "-ldl"], check=True)
    return folder / "check"


def _pythons():
    """(folders, files) that hold a Python of this machine: installations, the suite's virtual
    environment, interpreters on PATH, and every libpython the loader's cache knows."""
    folders = {Path(sys.base_prefix), Path(sys.prefix), Path(sys.exec_prefix)}
    pyenv = next((p for p in Path(sys.base_prefix).parents if p.name == ".pyenv"), None)
    if pyenv:
        folders.add(pyenv)
    for pattern in ("/usr/lib/python3*", "/usr/local/lib/python3*", "/usr/lib64/python3*", "/opt/python*",
                    "/usr/local/python*"):
        folders.update(map(Path, glob.glob(pattern)))
    files = set()
    for pattern in ("/usr/bin/python*", "/usr/local/bin/python*", "/bin/python*", "/usr/lib/*/libpython*",
                    "/usr/lib/libpython*", "/usr/lib64/libpython*", "/usr/local/lib/libpython*"):
        files.update(map(Path, glob.glob(pattern)))
    cache = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout if shutil.which("ldconfig") else ""
    files.update(Path(line.split("=>")[-1].strip()) for line in cache.splitlines() if "libpython" in line)
    library = Path(sysconfig.get_config_var("LIBDIR") or "/") / (sysconfig.get_config_var("INSTSONAME") or "none")
    files.add(library)
    folders = {p.resolve() for p in folders if p.is_dir()}
    folders = sorted(f for f in folders if not any(f != other and f.is_relative_to(other) for other in folders))
    files = {p.resolve() for p in files if p.is_file()}
    return folders, sorted(f for f in files if not any(f.is_relative_to(folder) for folder in folders))


def _without_python(command, loader_check):
    """Runs ``command`` (a list) in a private mount namespace where every Python is covered; first
    it shows what a user would try: ``python3`` and the loader. Returns the CompletedProcess."""
    folders, files = _pythons()
    lines = ["set -e"]
    lines += [f"mount -t tmpfs -o size=1m,mode=0755 none {shlex.quote(str(folder))}" for folder in folders]
    lines += [f"mount --bind /dev/null {shlex.quote(str(file))}" for file in files]
    lines += ["set +e", "echo '--- check'",
              "for p in python3 python python3.11 python3.12 python3.13; do command -v $p >/dev/null && "
              "$p -c pass 2>/dev/null && echo \"$p runs\"; done; echo 'no python runs'",
              shlex.quote(str(loader_check)), "echo '--- run'", "exec " + " ".join(map(shlex.quote, map(str, command)))]
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", "\n".join(lines)],
                          capture_output=True, text=True, env=c_host_environment(GANTRY_CRANE_FMUS_PYTHON=None))


def _checked(done):
    """The run's output after the namespace's checks, having asserted that no Python was there."""
    check, _, run = done.stdout.partition("--- run\n")
    assert "--- check" in check, done.stderr[-3000:]
    assert " runs\n" not in check.replace("no python runs\n", ""), check
    assert "no python runs" in check and "the loader finds no libpython" in check, check
    return run


def _loop_arguments(c_host, folders, fmi):
    md = {m: read_model_description(folders[m]) for m in PAIR}
    vr = {m: {v.name: v.valueReference for v in md[m].modelVariables} for m in PAIR}
    common = [folders["CranePlant"], "CranePlant", md["CranePlant"].guid, folders["CraneController"],
              "CraneController", md["CraneController"].guid, *(vr["CranePlant"][n] for n in STATES),
              *(vr["CraneController"][n] for n in STATES), vr["CraneController"]["F_a"], vr["CranePlant"]["F_a"]]
    if fmi == "2":
        return [c_host, "loop", "--log", "4000", "0.005", *common]
    return [c_host, "4000", "0.005", *common, vr["CraneController"]["x_d"], "0.6"]


def _rows(text, fmi):
    """The host's CSV rows as (t, x, x_dot, theta, theta_dot, F_a)."""
    table = np.loadtxt(text.splitlines()[1:], delimiter=",")
    return table[:, 1:] if fmi == "2" else table


@needs_namespace
@pytest.mark.parametrize("fmi", ["2", "3"])
def test_no_python_on_the_machine_and_the_self_contained_fmus_close_e1_bit_for_bit(
        fmi, contained, c_host, host3, loader_check, master_rows, tmp_path):
    folders = {m: extract(contained[fmi][m], unzipdir=tmp_path / m) for m in PAIR}
    done = _without_python(_loop_arguments(c_host if fmi == "2" else host3, folders, fmi), loader_check)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = _rows(_checked(done), fmi)
    assert rows.shape == master_rows.shape
    assert np.array_equal(rows, master_rows)
    if fmi == "2":
        said = [line for line in done.stderr.splitlines() if "runs in" in line]
        assert "runs in the Python packed in this FMU: Python" in said[0] and "isolated" in said[0], said
        assert "runs in the Python already in this process" in said[1], said


@needs_namespace
def test_no_python_on_the_machine_and_the_self_contained_closed_loop_runs_bit_for_bit(
        closed_loop, c_host, loader_check, master_rows, tmp_path):
    folder = extract(closed_loop, unzipdir=tmp_path / "closed-loop")
    md = read_model_description(folder)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert md.coSimulation.needsExecutionTool is False
    command = [c_host, "single", "4000", "0.005", folder, md.coSimulation.modelIdentifier, md.guid,
               *(vr[f"plant.{n}"] for n in STATES), vr["controller.F_a"]]
    done = _without_python(command, loader_check)
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(np.loadtxt(_checked(done).splitlines(), delimiter=","), master_rows)


@needs_namespace
def test_without_python_the_plain_fmus_fail_with_every_place_tried(fmus, c_host, loader_check, tmp_path):
    folders = {m: extract(fmus[m], unzipdir=tmp_path / m) for m in PAIR}
    done = _without_python(_loop_arguments(c_host, folders, "2"), loader_check)
    _checked(done)
    assert done.returncode == 2, done.stderr[-3000:]  # the host's "instantiation failed", not a signal
    message = done.stderr[done.stderr.index("no Python could be loaded"):]
    assert "tried, in this order:" in message
    assert "1. the Python of this user's FMU builds" in message
    assert "on the loader's search path" in message
    assert "GANTRY_CRANE_FMUS_PYTHON" in message


def test_a_broken_pythonpath_and_pythonhome_do_not_reach_the_packed_interpreter(
        contained, c_host, master_rows, tmp_path):
    """The packed interpreter starts isolated: an os.py and an encodings package that raise, on
    PYTHONPATH and as PYTHONHOME, are never imported, and no .pyc is written into the FMU."""
    broken = tmp_path / "broken"
    (broken / "encodings").mkdir(parents=True)
    for path in (broken / "os.py", broken / "encodings" / "__init__.py", broken / "site.py"):
        path.write_text("raise SystemExit('the user environment reached the packed interpreter')\n")
    folders = {m: extract(contained["2"][m], unzipdir=tmp_path / m) for m in PAIR}
    before = {p for m in PAIR for p in Path(folders[m]).rglob("*")}
    done = subprocess.run(list(map(str, _loop_arguments(c_host, folders, "2"))), capture_output=True, text=True,
                          env=c_host_environment(GANTRY_CRANE_FMUS_PYTHON=None, PYTHONPATH=str(broken),
                                                 PYTHONHOME=str(broken), PYTHONSTARTUP=str(broken / "os.py"),
                                                 PYTHONNOUSERSITE=None))
    assert done.returncode == 0, done.stderr[-3000:]
    assert np.array_equal(_rows(done.stdout, "2"), master_rows)
    assert "runs in the Python packed in this FMU" in done.stderr
    assert {p for m in PAIR for p in Path(folders[m]).rglob("*")} == before  # nothing written, no __pycache__


@pytest.mark.parametrize("damage", ["modified", "truncated"])
def test_a_packed_file_changed_after_the_build_is_refused_by_name(contained, c_host, tmp_path, damage):
    """The binary checks every packed file against the SHA-256 the build recorded before it loads
    any: a changed byte or a cut file in the packed standard library is refused, named, and the
    host goes on (the C host's "instantiation failed" status)."""
    folders = {m: extract(contained["2"][m], unzipdir=tmp_path / m) for m in PAIR}
    zipped = next((Path(folders["CranePlant"]) / "binaries" / "linux64").glob("python3.*/python3*.zip"))
    data = bytearray(zipped.read_bytes())
    if damage == "modified":
        data[len(data) // 2] ^= 0x01
    else:
        del data[len(data) // 2:]
    zipped.write_bytes(bytes(data))
    done = subprocess.run(list(map(str, _loop_arguments(c_host, folders, "2"))), capture_output=True, text=True,
                          env=c_host_environment(GANTRY_CRANE_FMUS_PYTHON=None))
    assert done.returncode == 2, done.stderr[-3000:]
    relative = zipped.relative_to(folders["CranePlant"]).as_posix()
    assert "the Python packed in this FMU is not as its build packed it" in done.stderr, done.stderr[-3000:]
    assert f"{relative} was modified after the build" in done.stderr, done.stderr[-3000:]


def test_fmpy_runs_a_self_contained_fmu_in_its_own_interpreter_equal_to_the_plain_one(contained, fmus):
    log = []
    start = {"theta0": 0.1, "x_dot0": -0.2}
    packed = simulate_fmu(contained["2"]["CranePlant"], start_values=start, stop_time=2.0, debug_logging=True,
                          logger=lambda component, name, status, category, message: log.append(message.decode()))
    plain = simulate_fmu(fmus["CranePlant"], start_values=start, stop_time=2.0)
    assert packed.dtype.names == plain.dtype.names
    for name in plain.dtype.names:
        assert np.array_equal(packed[name], plain[name]), name
    assert any("runs in the Python already in this process" in line for line in log), log


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_each_self_contained_fmu_records_what_it_packed_and_stays_under_10_mb(fmi, contained):
    for model, path in contained[fmi].items():
        assert path.stat().st_size <= 10 * 2**20, (model, path.stat().st_size)
        with zipfile.ZipFile(path) as fmu:
            record = json.loads(fmu.read(packing.RECORD))
            description = fmu.read("modelDescription.xml").decode()
            for entry in record["files"]:
                assert fmu.getinfo(entry["path"]).file_size == entry["bytes"], entry["path"]
            runtime = fmu.read("resources/python-runtime.txt").decode()
        assert 'needsExecutionTool="false"' in description and 'needsExecutionTool="true"' not in description
        assert record["python"] == ".".join(map(str, sys.version_info[:3]))
        assert "json" in record["modules"] and "ctypes" in record["modules"]
        assert not any("site-packages" in name for name in record["modules"])
        assert f"packed . {sys.version_info[0]}.{sys.version_info[1]}" in runtime
        assert record["glibc"] and tuple(map(int, record["glibc"].split("."))) >= (2, 17)


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_every_binary_a_self_contained_fmu_carries_has_the_packed_runtime_beside_it(fmi, contained):
    """needsExecutionTool="false" holds for each binary: there is only the build's platform."""
    for model, path in contained[fmi].items():
        with zipfile.ZipFile(path) as fmu:
            names = set(fmu.namelist())
            record = json.loads(fmu.read(packing.RECORD))
            description = fmu.read("modelDescription.xml").decode()
        folders = {name.split("/")[1] for name in names if name.startswith("binaries/")}
        assert folders == {record["platform"]} == {"linux64" if fmi == "2" else "x86_64-linux"}, (model, folders)
        assert f"binaries/{record['platform']}/{model}.so" in names
        assert f"binaries/{record['platform']}/libpython{sys.version_info[0]}.{sys.version_info[1]}.so.1.0" in names
        assert 'needsExecutionTool="false"' in description


def test_the_plain_fmus_say_they_need_an_execution_tool(fmus, fmus3):
    for models in (fmus, fmus3):
        with zipfile.ZipFile(models["CranePlant"]) as fmu:
            description = fmu.read("modelDescription.xml").decode()
        assert 'needsExecutionTool="true"' in description and 'needsExecutionTool="false"' not in description


def test_the_closed_loop_has_one_runtime_for_the_fmus_inside(closed_loop):
    with zipfile.ZipFile(closed_loop) as fmu:
        names = fmu.namelist()
        records = [n for n in names if n.endswith("resources/python-runtime.txt")]
        texts = [fmu.read(n).decode() for n in records]
        record = json.loads(fmu.read(packing.RECORD))
    assert sum(n.endswith(".so.1.0") and "libpython" in n for n in names) == 1
    assert packing.RECORD in names and not any(n.endswith(packing.RECORD) and n != packing.RECORD for n in names)
    assert len(records) == 2 and all("packed ../../../../binaries/linux64 " in text for text in texts)
    assert all(entry["license"] in names for entry in record["files"])  # in the embedded FMUs' documentation/
    # the container has the platforms of the FMUs inside: those have linux64 only
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
    assert {n.split("/")[3] for n in names if re.match(r"resources/[^/]+/binaries/", n)} == {"linux64"}


# --- the selection of a Windows installation (it cannot run here; its layout can) ---------------
def _windows_install(root, fmus):
    """A folder laid out as python.org's Windows installer lays out Python 3.11: real PE files
    where their imports matter (a .pyd that imports MSVCP140.dll, and that DLL)."""
    with zipfile.ZipFile(fmus["CranePlant"]) as fmu:
        pyd = fmu.read("binaries/win64/pythonfmu-export.dll")  # imports python3.dll, MSVCP140.dll, ...
        dll = fmu.read("binaries/win64/CranePlant.dll")        # imports KERNEL32.dll, ADVAPI32.dll
    for name in ("python311.dll", "python3.dll", "vcruntime140.dll"):
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(dll)
    files = {"Lib/os.py": "", "Lib/json/__init__.py": "", "Lib/json/decoder.py": "", "Lib/encodings/__init__.py": "",
             "Lib/encodings/utf_8.py": "", "Lib/site-packages/numpy/__init__.py": ""}
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    (root / "DLLs").mkdir()
    (root / "DLLs" / "_ctypes.pyd").write_bytes(pyd)
    (root / "DLLs" / "MSVCP140.dll").write_bytes(dll)
    return root


def test_a_windows_installation_is_selected_as_a_linux_one(fmus, tmp_path):
    root = _windows_install(tmp_path / "Python311", fmus)
    installation = packing.windows_installation(root, (3, 11))
    assert [p.name for p in installation.libraries] == ["python311.dll", "python3.dll", "vcruntime140.dll"]
    assert (installation.runtime, installation.zip_name, installation.extension_folder) == \
        ("python3.11", "python311.zip", "DLLs")
    carried = tmp_path / "fmu" / "resources"
    (carried / "model").mkdir(parents=True)
    (carried / "model" / "__init__.py").write_text("")
    imported = {"sys": "", "os": str(root / "Lib/os.py"), "json.decoder": str(root / "Lib/json/decoder.py"),
                "encodings.utf_8": str(root / "Lib/encodings/utf_8.py"), "_ctypes": str(root / "DLLs/_ctypes.pyd"),
                "model": str(carried / "model" / "__init__.py")}
    selection = packing.select(installation, imported, carried)
    assert [name for name, _ in selection.modules] == ["encodings/__init__.py", "encodings/utf_8.py",
                                                        "json/__init__.py", "json/decoder.py", "os.py"]
    assert [name for _, name in selection.extensions] == ["_ctypes.pyd"]
    # MSVCP140.dll lies in DLLs\ and is packed beside the .pyd; python3.dll and vcruntime140.dll
    # are the installation's own, KERNEL32.dll and the api-ms-win-crt DLLs are Windows'
    assert [name for _, name in selection.dependencies] == ["MSVCP140.dll"]


def test_a_module_from_site_packages_is_refused_by_name(fmus, tmp_path):
    root = _windows_install(tmp_path / "Python311", fmus)
    installation = packing.windows_installation(root, (3, 11))
    with pytest.raises(packing.PackingError, match=r"numpy \(.*site-packages.*numpy.*__init__\.py\)"):
        packing.select(installation, {"numpy": str(root / "Lib/site-packages/numpy/__init__.py")}, tmp_path / "none")


def test_a_folder_that_is_no_windows_python_is_refused_naming_what_it_lacks(tmp_path):
    (tmp_path / "Lib").mkdir()
    with pytest.raises(packing.PackingError, match="it has no python311.dll, python3.dll, os.py"):
        packing.windows_installation(tmp_path, (3, 11))


def test_a_python_without_a_shared_library_is_refused_with_how_to_get_one(monkeypatch):
    real = sysconfig.get_config_var
    monkeypatch.setattr(sysconfig, "get_config_var", lambda name: 0 if name == "Py_ENABLE_SHARED" else real(name))
    with pytest.raises(packing.PackingError, match="has no shared library.*--enable-shared"):
        packing.this_installation()


def test_a_build_without_strip_is_refused_naming_binutils(monkeypatch, tmp_path):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(packing.PackingError, match="GNU strip, which is not on PATH: install binutils"):
        packing._strip(Path(sys.executable), tmp_path / "stripped")


def test_the_recorded_glibc_floor_is_what_objdump_reads(contained, tmp_path):
    """A second reader of the symbol versions: binutils' objdump over every packed ELF file."""
    objdump = shutil.which("objdump")
    if objdump is None:
        pytest.skip("objdump (binutils) is not installed")
    folder = Path(extract(contained["2"]["CranePlant"], unzipdir=tmp_path / "plant"))
    with zipfile.ZipFile(contained["2"]["CranePlant"]) as fmu:
        record = json.loads(fmu.read(packing.RECORD))
    newest = (0, 0)
    for entry in record["files"]:
        if ".so" in entry["path"]:
            table = subprocess.run([objdump, "-T", folder / entry["path"]], capture_output=True, text=True).stdout
            for major, minor in (tuple(map(int, v.split("."))) for v in
                                 re.findall(r"GLIBC_(\d+\.\d+)", table)):
                newest = max(newest, (major, minor))
    assert record["glibc"] == f"{newest[0]}.{newest[1]}"
