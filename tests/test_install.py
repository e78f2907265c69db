"""The project installed as a user installs it: a wheel and an sdist, each built by ``python -m
build`` from the repository's files and installed into a fresh virtual environment of its own
(the sdist's installation holds the wheel's files byte for byte), and every command run from a
folder outside the source tree with a fresh FMU cache.

No network: each environment is made without pip and given a .pth file that names this suite's
site-packages, so that the dependencies (and pip, setuptools) come from there; the install is
``pip install --no-deps --no-index --no-build-isolation``. A .pth line adds a folder but runs none
of that folder's own .pth files, so the editable install of the suite's environment stays out.
"""
import hashlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from c_testbed import build

from cosim_helpers import cosim

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("crane", "fmu_framework", "fmu_plant", "fmu_controller", "fmu_testbed", "fmu_blocks", "cosim", "testbed")
#: a report of two scenarios, one figure and one claim: the paper's full report takes minutes
MINI_REPORT = '''scenarios = ["e1-proposed", "e1-energy"]

[[figures]]
file = "fig7-e1-proposed.png"
title = "E1: the proposed law (32)"
scenarios = ["e1-proposed"]

[[claims]]
text = "E1: the proposed law swings less than the baseline"
scenario = "e1-proposed"
metric = "theta_max_deg"
below_scenario = "e1-energy"
'''

VERSION = importlib.metadata.version("gantry-crane-fmus")


def _tracked():
    """The repository's files as git knows them (a wheel is built from these, not from what a
    working tree may hold besides)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("building the wheel needs the project as a git checkout (git ls-files)")
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [name for name in listed.decode().split("\0") if name and (ROOT / name).is_file()]


@pytest.fixture(scope="module")
def dists(tmp_path_factory):
    """(wheel, sdist, the files of the packages in the repository)."""
    work = tmp_path_factory.mktemp("dist")
    source = work / "source"
    tracked = _tracked()
    for name in tracked:
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, source / name)
    done = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--wheel", "--sdist", "--outdir",
                           work / "out", source], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    wheel, = (work / "out").glob("*.whl")
    sdist, = (work / "out").glob("*.tar.gz")
    packaged = [n for n in tracked if n.split("/")[0] in PACKAGES or n == "build_fmus.py"]
    return wheel, sdist, packaged


def test_the_wheel_and_the_sdist_hold_every_file_of_the_packages(dists):
    wheel, sdist, packaged = dists
    with zipfile.ZipFile(wheel) as archive:
        in_wheel = {n for n in archive.namelist() if ".dist-info/" not in n}
    assert set(packaged) - in_wheel == set(), "files of the packages that the wheel lacks"
    assert {n for n in in_wheel if n.split("/")[0] not in PACKAGES and n != "build_fmus.py"} == set()
    with tarfile.open(sdist) as archive:
        top = archive.getnames()[0].split("/")[0]
        in_sdist = {n.partition("/")[2] for n in archive.getnames()}
    assert set(packaged) | {"pyproject.toml", "README.md"} <= in_sdist - {""}, f"missing from {top}"


def test_the_wheel_and_the_sdist_carry_the_licence_text(dists):
    wheel, sdist, _ = dists
    text = (ROOT / "LICENSE").read_bytes()
    assert text.startswith(b"MIT License") and b"Copyright (c) 2026 The gantry-crane FMU developers" in text
    with zipfile.ZipFile(wheel) as archive:
        # setuptools 72 and later write .dist-info/licenses/LICENSE, older ones .dist-info/LICENSE
        copies = [n for n in archive.namelist() if n.split("/")[0].endswith(".dist-info") and n.endswith("/LICENSE")]
        assert len(copies) == 1, archive.namelist()
        assert archive.read(copies[0]) == text
        assert "License-File: LICENSE" in archive.read(copies[0].split("/")[0] + "/METADATA").decode()
    with tarfile.open(sdist) as archive:
        top = archive.getnames()[0].split("/")[0]
        assert archive.extractfile(f"{top}/LICENSE").read() == text


def _environment(tmp_path, dist):
    """A fresh venv with ``dist`` installed (see the module docstring); returns its python."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "suite-dependencies.pth").write_text("".join(f"{folder}\n" for folder in sorted(ours)))
    done = subprocess.run([python, "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--no-build-isolation",
                           "--force-reinstall", dist], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return python, site


def _installed(site):
    """{file: (size, sha256)} of every file the installation's RECORD lists."""
    record, = site.glob("gantry_crane_fmus-*.dist-info/RECORD")
    files = {}
    for line in record.read_text().splitlines():
        name = line.split(",")[0]
        path = (site / name).resolve()
        if path.is_file() and "__pycache__" not in name:
            files[name] = (path.stat().st_size, hashlib.sha256(path.read_bytes()).hexdigest())
    return files


def test_the_sdist_installs_the_wheels_files_byte_for_byte(dists, tmp_path):
    """pip builds a wheel of its own from the sdist and installs it: every file of the packages
    is the wheel's, byte for byte, so the commands run from the wheel's installation (below)
    run from the sdist's as well."""
    wheel, sdist, _ = dists
    installed = {}
    for kind, dist in (("wheel", wheel), ("sdist", sdist)):
        (tmp_path / kind).mkdir()
        _, site = _environment(tmp_path / kind, dist)
        # the packages' files and the declared commands; the scripts in bin/ name their venv's
        # Python, and the compiled .pyc their folder
        installed[kind] = {name: digest for name, digest in _installed(site).items()
                           if not name.startswith("../") and not name.endswith(".pyc")
                           and (".dist-info/" not in name or name.endswith("/entry_points.txt"))}
    assert len(installed["wheel"]) > 100 and installed["sdist"] == installed["wheel"]


def test_every_command_works_from_the_installed_package(dists, tmp_path):
    wheel, _, _ = dists
    python, site = _environment(tmp_path, wheel)
    # every package is the installed copy, none the source tree's
    where = subprocess.run([python, "-c", "import importlib, json; print(json.dumps({n: importlib.import_module(n)"
                            f".__file__ for n in {PACKAGES + ('build_fmus',)!r}}}))"],
                           capture_output=True, text=True, check=True, cwd=tmp_path)
    for name, path in json.loads(where.stdout).items():
        assert Path(path).is_relative_to(site), (name, path)
    before = _installed(site)
    work, fmu_cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    env = {**os.environ, "GANTRY_CRANE_FMUS_CACHE": str(fmu_cache), "PATH": f"{python.parent}{os.pathsep}"
           f"{os.environ['PATH']}"}
    env.pop("PYTHONPATH", None)

    def run(*args):
        done = subprocess.run(["crane-cosim", *map(str, args)], capture_output=True, text=True, cwd=work, env=env)
        assert done.returncode == 0, (args, done.stdout[-2000:], done.stderr[-3000:])
        return done.stdout

    assert run("--version").startswith(f"crane-cosim {VERSION} (gantry-crane-fmus): FMI 2.0 and 3.0 FMUs, made with "
                                       "pythonfmu 0.7.0, pythonfmu3 0.3.4")
    assert "e1-proposed" in run("list")
    run("run", "e1-proposed", "--out", "e1")
    editable = tmp_path / "editable"
    assert cosim("run", "--no-plot", "e1-proposed", "--out", editable).returncode == 0
    ours = json.loads((work / "e1" / "metrics.json").read_text())
    theirs = json.loads((editable / "metrics.json").read_text())
    assert {k: v for k, v in ours.items() if k != "settings"} == {k: v for k, v in theirs.items() if k != "settings"}
    assert "wrote" in run("animate", "e1", "--out", "e1.gif", "--fps", "2", "--speed", "10")
    assert "wrote" in run("export-ssp", "e1-proposed", "e1.ssp")
    assert "wrote" in run("export-fmu", "e1-proposed", "e1.fmu")
    assert "1 FMU in" in run("fmus", "--out", "fmus", "CranePlant")
    run("run", "e1-proposed", "--stop-time", "2", "--out", "short")
    assert "evaluations" in run("identify", "short/results.csv", "--scenario", "e1-proposed", "--params", "plant.F_r0",
                                "--max-evaluations", "20", "--out", "fit")
    (work / "mini.toml").write_text(MINI_REPORT)
    assert "1 of 1 claims of the paper hold" in run("report", "--config", "mini.toml", "--out", "report")
    done = subprocess.run([python, "-m", "cosim", "list"], capture_output=True, text=True, cwd=work, env=env)
    assert done.returncode == 0 and "e1-proposed" in done.stdout
    keygen = subprocess.run(["crane-testbed", "keygen", "rig.key"], capture_output=True, text=True, cwd=work, env=env)
    assert keygen.returncode == 0 and (work / "rig.key").stat().st_mode & 0o777 == 0o600, keygen.stderr
    for made in ("e1/results.csv", "e1.gif", "e1.ssp", "e1.fmu", "fmus/CranePlant.fmu", "fit/identified.json",
                 "report/report.md", "report/fig7-e1-proposed.png"):
        assert (work / made).is_file(), made
    # the FMUs went to the cache, and nothing into the installation
    assert {p.name for p in fmu_cache.glob("*.fmu")} >= {"CranePlant.fmu", "CraneController.fmu", "EnergyController.fmu"}
    assert _installed(site) == before
    assert not (site / "build").exists()


def test_the_c_testbed_builds_from_the_wheels_copy_of_its_sources(dists, tmp_path):
    """A rig owner with the package installed has testbed/c's sources, and they build (into a
    folder of the user's, never the installation)."""
    wheel, _, _ = dists
    with zipfile.ZipFile(wheel) as archive:
        members = [name for name in archive.namelist() if name.startswith("testbed/c/")]
        archive.extractall(tmp_path / "site", members)
    assert {Path(name).name for name in members} >= {"Makefile", "README.md", "hardware.h", "hardware_sim.c",
                                                     "crane_testbed.c", "protocol.c", "receiver.c", "selftest.c"}
    programs = build(tmp_path / "out", source=tmp_path / "site" / "testbed" / "c")
    assert programs.testbed.is_file() and programs.selftest.is_file()


def test_an_installed_package_builds_into_the_users_cache_and_names_one_it_cannot_write(dists, tmp_path):
    wheel, _, _ = dists
    python, site = _environment(tmp_path, wheel)
    env = {k: v for k, v in os.environ.items() if k not in ("GANTRY_CRANE_FMUS_CACHE", "PYTHONPATH")}
    # the platform's rule (platformdirs) on Linux; zig keeps its own cache where it was (under a
    # fresh one it first compiles its C library for minutes)
    zig = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "zig"
    env.update(XDG_CACHE_HOME=str(tmp_path / "xdg"), ZIG_GLOBAL_CACHE_DIR=os.environ.get("ZIG_GLOBAL_CACHE_DIR", str(zig)))
    crane_cosim = python.parent / "crane-cosim"
    done = subprocess.run([crane_cosim, "fmus", "--out", tmp_path / "fmus", "CranePlant"], capture_output=True,
                          text=True, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "xdg" / "gantry-crane-fmus" / VERSION / "fmus" / "CranePlant.fmu").is_file()
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    for extra in (["--fmu-cache", blocked / "cache"], []):
        environment = env if extra else {**env, "GANTRY_CRANE_FMUS_CACHE": str(blocked / "cache")}
        done = subprocess.run([crane_cosim, *map(str, extra), "run", "e1-proposed", "--out", tmp_path / "out"],
                              capture_output=True, text=True, cwd=tmp_path, env=environment)
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and f"the FMU cache {blocked / 'cache'} cannot be written" in lines[0], lines
        assert "set GANTRY_CRANE_FMUS_CACHE (or crane-cosim --fmu-cache DIR)" in lines[0]
