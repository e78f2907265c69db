"""Each instance in a worker process of its own (GANTRY_CRANE_FMUS_SEPARATE_PROCESS=1, or the
build's default): fmu_framework/native/boundary/.

The truth is the in-process run: E1 and G2 through the master, E1 in the C host and through
fmpy, FMU state and its serialization (FMI 2.0 and 3.0) give the same bytes either way. A worker
that aborts, segfaults, exits or hangs ends its instance with fmi2Fatal and the host lives; no
worker outlives its instance or its host (SIGKILL included); two instances stepped from two
threads run in two processes, neither of them the host's, and equal the sequential run."""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from conftest import c_host_environment
from cosim_helpers import cosim
from fmu_framework.build import WORKER, build_fmu
from fmi_instance import Unit
from test_fmu_state import HALF, run

VARIABLE = "GANTRY_CRANE_FMUS_SEPARATE_PROCESS"
TIMEOUT_VARIABLE = "GANTRY_CRANE_FMUS_CALL_TIMEOUT"
NAMES = ("x", "x_dot", "theta", "theta_dot")
TORTURE = Path(__file__).resolve().parent / "c_importer" / "torture.c"


def _workers(parent=None, folder=None):
    """{pid: (state, CPU time [clock ticks])} of the worker processes there are (children of
    ``parent`` only, and of the FMU extracted in ``folder`` only, if given)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            exe = Path(os.readlink(entry / "exe"))
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if exe.name == WORKER and (parent is None or int(fields[1]) == parent) and \
                (folder is None or exe.parent.parent.parent == Path(folder).resolve()):
            found[int(entry.name)] = (fields[0], int(fields[11]) + int(fields[12]))
    return found


def _running(pids):
    """Those of ``pids`` that still run (a zombie has ended: it holds nothing but its status)."""
    return {pid for pid, (state, _) in _workers().items() if state != "Z"} & set(pids)


@pytest.mark.parametrize("name", ["e1-proposed", "g2-proposed"])
def test_the_master_with_both_fmus_in_worker_processes_writes_the_same_results(name, tmp_path):
    apart, together = tmp_path / "apart", tmp_path / "together"
    done = cosim("run", "--no-plot", name, "--out", apart, env={VARIABLE: "1"})
    assert done.returncode == 0, done.stderr
    done = cosim("run", "--no-plot", name, "--out", together, env={VARIABLE: "0"})
    assert done.returncode == 0, done.stderr
    assert (apart / "results.csv").read_bytes() == (together / "results.csv").read_bytes()


def test_the_c_host_closes_e1_with_both_fmus_in_worker_processes_byte_for_byte(fmus, c_host):
    folders = {model: extract(fmus[model]) for model in ("CranePlant", "CraneController")}
    descriptions = {model: read_model_description(fmus[model]) for model in folders}
    plant, controller = ({v.name: v.valueReference for v in descriptions[m].modelVariables} for m in folders)
    worker = Path(folders["CranePlant"]) / "binaries" / "linux64" / WORKER
    assert not os.access(worker, os.X_OK)  # fmpy's extract drops the modes: the layer makes it executable

    def loop(separate):
        arguments = [c_host, "loop", "--log", "2000", "0.005",
                     folders["CranePlant"], "CranePlant", descriptions["CranePlant"].guid,
                     folders["CraneController"], "CraneController", descriptions["CraneController"].guid,
                     *(str(plant[n]) for n in NAMES), *(str(controller[n]) for n in NAMES),
                     str(controller["F_a"]), str(plant["F_a"])]
        done = subprocess.run(arguments, capture_output=True, text=True,
                              env=c_host_environment(**{VARIABLE: separate}))
        assert done.returncode == 0, done.stderr[-3000:]
        return done
    apart, together = loop("1"), loop("0")
    assert apart.stdout == together.stdout and len(apart.stdout.splitlines()) == 2002
    assert apart.stderr.count("runs in a worker process of its own (pid ") == 2, apart.stderr[-3000:]
    assert "mapped " in together.stderr and "mapped " not in apart.stderr  # no Python in the host at all
    assert os.access(worker, os.X_OK)


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_e1_through_fmpy_with_fmu_state_across_the_boundary_equals_the_in_process_run(fmi, fmus, fmus3, monkeypatch):
    """In this very process (a Python host): the first half, a saved state, the second half; the
    state restored and the second half again; the state serialized, deserialized into instances
    that were never initialized (new workers) and the second half once more."""
    built = fmus if fmi == "2" else fmus3
    results = {}
    for separate in ("0", "1"):
        monkeypatch.setenv(VARIABLE, separate)
        plant, controller = (Unit(built[m], m.lower()) for m in ("CranePlant", "CraneController"))
        pair = (plant, controller)
        assert len(_workers(os.getpid())) == (2 if separate == "1" else 0)
        for unit in pair:
            unit.start()
        first = run(plant, controller, 0, HALF, "gauss-seidel")
        get = [unit.slave.getFMUState if fmi == "3" else unit.slave.getFMUstate for unit in pair]
        saved = [g() for g in get]
        serialize = [unit.slave.serializeFMUState if fmi == "3" else unit.slave.serializeFMUstate for unit in pair]
        serialized = [s(state) for s, state in zip(serialize, saved)]
        second = run(plant, controller, HALF, 2 * HALF, "gauss-seidel")
        for unit, state in zip(pair, saved):
            (unit.slave.setFMUState if fmi == "3" else unit.slave.setFMUstate)(state)
        again = run(plant, controller, HALF, 2 * HALF, "gauss-seidel")
        fresh = [Unit(built[m], m.lower()) for m in ("CranePlant", "CraneController")]
        for unit, data in zip(fresh, serialized):
            restore = unit.slave.deserializeFMUState if fmi == "3" else unit.slave.deSerializeFMUstate
            (unit.slave.setFMUState if fmi == "3" else unit.slave.setFMUstate)(restore(data))
        restored = run(*fresh, HALF, 2 * HALF, "gauss-seidel")
        children = set(_workers(os.getpid()))
        for unit in (*pair, *fresh):
            unit.slave.freeInstance()
        assert len(children) == (4 if separate == "1" else 0) and not _running(children)  # each freed with its worker
        results[separate] = (first, second, again, restored, serialized)
    (first, second, again, restored, serialized), inside = results["1"], results["0"]
    assert np.array_equal(second, again) and np.array_equal(second, restored)
    assert np.array_equal(first, inside[0]) and np.array_equal(second, inside[1])
    assert serialized == inside[4]  # the same bytes: the layer's snapshot, whichever process the model is in
    assert abs(second[-1, 0] - 0.6) < 0.01


def test_the_fmi3_plant_as_model_exchange_in_a_worker_process_equals_it_in_process(fmus3, monkeypatch):
    """fmpy's own solver over the FMI 3.0 plant's model exchange interface: states, derivatives
    and event indicators cross the boundary at every evaluation."""
    from fmpy import simulate_fmu
    runs = {}
    for separate in ("0", "1"):
        monkeypatch.setenv(VARIABLE, separate)
        runs[separate] = simulate_fmu(fmus3["CranePlant"], fmi_type="ModelExchange", stop_time=2.0,
                                      output_interval=0.01, start_values={"F_a": 5.0})
    assert len(runs["1"]) == 201 and runs["1"].tobytes() == runs["0"].tobytes()
    assert runs["1"]["x"][-1] > 0.1  # the cart moved


DRIVER = Path(__file__).parent / "misbehaving" / "driver.py"


@pytest.mark.parametrize("how, said", [("abort", "signal 6 (SIGABRT"), ("segfault", "signal 11 (SIGSEGV"),
                                       ("exit", "SystemExit"), ("hang", f"did not answer within 2 s ({TIMEOUT_VARIABLE})")])
def test_a_worker_that_aborts_segfaults_exits_or_hangs_ends_its_instance_and_the_host_lives(misbehaving, how, said):
    folder, guid, vr = misbehaving
    from misbehaving.models import WAYS
    env = {**os.environ, VARIABLE: "1", TIMEOUT_VARIABLE: "2"}
    done = subprocess.run([sys.executable, DRIVER, folder, guid, str(vr["how"]), str(WAYS.index(how) + 1),
                           str(vr["y"])], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in done.stdout.splitlines() if line.startswith(("step ", "alive "))]  # not fmpy's log
    # at == 0.01 s: steps 0 and 1 are fine, step 2 misbehaves, and it and every later call are fatal
    assert lines[:4] == ["step 0 ok", "step 1 ok", "step 2 status 4", "step 3 status 4"], done.stdout
    assert lines[4].startswith("alive "), done.stdout
    assert said in done.stdout + done.stderr, done.stdout[-3000:]
    assert not _workers(folder=folder)  # none left, not even a zombie: the host reaped it


def _compile_torture(folder):
    import fmpy
    path = folder / "torture"
    subprocess.run(["cc", "-O2", "-Wall", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", path, TORTURE,
                    "-ldl", "-lpthread", "-lm"], check=True)
    return path


def test_two_instances_stepped_from_two_threads_run_in_two_workers_and_equal_the_sequential_run(fmus, tmp_path):
    torture = _compile_torture(tmp_path)
    description = read_model_description(fmus["CranePlant"])
    vr = {v.name: v.valueReference for v in description.modelVariables}
    spec = f"2:CranePlant:{description.guid}:{extract(fmus['CranePlant'])}"
    command = [str(torture), "step", "--steps", "4000", "--force", "2.5", "--in", str(vr["F_a"]),
               "--out", ",".join(str(vr[n]) for n in NAMES), spec, spec]
    sequential = subprocess.run([*command, "--sequential"], capture_output=True, text=True,
                                env=c_host_environment(**{VARIABLE: "0"}), timeout=600)
    assert sequential.returncode == 0, sequential.stderr[-2000:]
    host = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=c_host_environment(**{VARIABLE: "1"}))
    seen, maps = {}, []
    while host.poll() is None:  # the workers' CPU time as the kernel counts it, not the wall clock
        for pid, (state, ticks) in _workers(host.pid).items():
            seen[pid] = max(seen.get(pid, 0), ticks)
        try:
            maps.append(Path(f"/proc/{host.pid}/maps").read_text())
        except OSError:
            pass
        time.sleep(0.02)
    stdout, stderr = host.communicate()
    assert host.returncode == 0, stderr[-2000:]
    result = sorted(line for line in stdout.splitlines() if line.startswith(("final", "trace")))
    assert result == sorted(line for line in sequential.stdout.splitlines() if line.startswith(("final", "trace")))
    assert len(result) == 4
    assert len(seen) == 2 and all(ticks > 0 for ticks in seen.values()), seen  # each worker computed its own
    assert maps and not any("libpython" in text for text in maps)  # and the host has no Python: no GIL between them


def test_a_host_killed_with_sigkill_leaves_no_worker_and_no_shared_memory(fmus, c_host):
    folders = {model: extract(fmus[model]) for model in ("CranePlant", "CraneController")}
    descriptions = {model: read_model_description(fmus[model]) for model in folders}
    plant, controller = ({v.name: v.valueReference for v in descriptions[m].modelVariables} for m in folders)
    before = set(os.listdir("/dev/shm"))
    arguments = [c_host, "loop", "400000", "0.005",
                 folders["CranePlant"], "CranePlant", descriptions["CranePlant"].guid,
                 folders["CraneController"], "CraneController", descriptions["CraneController"].guid,
                 *(str(plant[n]) for n in NAMES), *(str(controller[n]) for n in NAMES),
                 str(controller["F_a"]), str(plant["F_a"])]
    host = subprocess.Popen(arguments, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=c_host_environment(**{VARIABLE: "1"}))
    workers = {}
    for _ in range(3000):  # until both workers serve (a deadline against a hang only)
        workers = _workers(host.pid)
        if len(workers) == 2 or host.poll() is not None:
            break
        time.sleep(0.02)
    assert len(workers) == 2, host.stderr.read() if host.poll() is not None else workers
    host.send_signal(signal.SIGKILL)
    host.wait()
    for _ in range(3000):  # each sees its lifeline close and ends
        if not _running(workers):
            break
        time.sleep(0.02)
    assert not _running(workers)
    assert set(os.listdir("/dev/shm")) <= before


def test_the_builds_default_the_variable_over_it_and_its_bad_values(fmus, tmp_path, monkeypatch):
    from fmu_framework.build import with_separate_process
    apart = with_separate_process(fmus["CranePlant"], tmp_path / "CranePlant.fmu")
    monkeypatch.delenv(VARIABLE, raising=False)
    assert "runs in a worker process of its own (pid " in _instantiated(apart)[0]
    monkeypatch.setenv(VARIABLE, "0")
    assert "runs in the Python" in _instantiated(apart)[0]
    for name, value in ((VARIABLE, "maybe"), (TIMEOUT_VARIABLE, "-1")):
        monkeypatch.setenv(VARIABLE, "1")
        monkeypatch.setenv(name, value)
        said = _instantiated(fmus["CranePlant"], instantiates=False)
        assert len(said) == 1 and f"{name} is '{value}'" in said[0], said


def test_the_build_option_and_the_fmus_command_make_it_the_default(tmp_path):
    import zipfile
    import build_fmus
    built = build_fmus.build_all(tmp_path / "built", ["CranePlant"], log=lambda line: None, separate_process=True)
    done = cosim("fmus", "CranePlant", "--separate-process", "--out", tmp_path / "copied")
    assert done.returncode == 0, done.stderr
    assert "each instance in a process of its own" in done.stdout
    for path in (built["CranePlant"], tmp_path / "copied" / "CranePlant.fmu"):
        with zipfile.ZipFile(path) as fmu:
            assert fmu.read("resources/separate-process.txt").startswith(b"1\n")
            assert "binaries/linux64/gantry-crane-fmus-worker" in fmu.namelist()
        assert "runs in a worker process of its own (pid " in _instantiated(path)[0]


def test_a_self_contained_fmu_built_to_run_apart_packs_what_its_model_imports(tmp_path, monkeypatch):
    """The build finds the modules to pack by running the FMU: in its own interpreter, even with
    the variable set and the FMU's default a worker process (a worker's imports it cannot see)."""
    monkeypatch.setenv(VARIABLE, "1")
    path = build_fmu("fmu_plant.crane_plant", "CranePlant", tmp_path, log=lambda line: None, self_contained=True,
                     separate_process=True)
    said = _instantiated(path)
    assert "runs in a worker process of its own (pid " in said[0] and "the Python packed in this FMU" in said[0], said
    assert not [line for line in said[1:] if "Error" in line or "No module" in line], said


def _instantiated(path, instantiates=True):
    """The messages of an instantiation of ``path`` with logging on (freed again)."""
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    description = read_model_description(path)
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(path), instanceName="logged",
                      modelIdentifier="CranePlant")
    said = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: said.append(message.decode()))
    if instantiates:
        slave.instantiate(callbacks=callbacks, loggingOn=True)
        slave.freeInstance()
    else:
        with pytest.raises(Exception, match="instantiate"):
            slave.instantiate(callbacks=callbacks, loggingOn=True)
    return said
