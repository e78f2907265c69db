"""Real-time runs. The pacing's logic and bookkeeping are tested with a clock the test controls
(deadlines, late points, the overrun count and its causes, the figures in results.csv and
metrics.json, --on-overrun abort); the measures a real-time run asks of the process are checked
while the loop runs and after it; and real runs on loopback with crane-testbed in its own process
check what does not depend on the machine's speed: a run takes at least its simulated time, a
testbed or master that dies mid-run. No test asserts a bound on lateness: bench/hil.py measures it.
"""
import gc
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from cosim.paper import project_fmus, runner
from cosim.engine import realtime
from cosim import scenario
from cosim.engine.realtime import OVERRUN_TOLERANCE, SPIN, Pacer, RealTime
from cosim.paper.runner import RunFailed
from cosim.system import ConfigurationError
from cosim_helpers import cosim, results

H = 0.005


class Clock:
    """A monotonic clock the test controls. A sleep moves it on by the time asked plus the
    oversleep the test scripts for the point being waited for; each reading moves it on by
    ``TICK``, so that a spin on it ends. ``during(callback)`` runs a check at every sleep."""

    TICK = 1e-7

    def __init__(self, oversleep=None, during=None):
        self.now = 1000.0
        self.origin = None
        self.oversleep = oversleep or {}
        self.during = during
        self.sleeps = []  # (point, time asked) of every sleep

    def __call__(self):
        if self.origin is None:
            self.origin = self.now
        self.now += self.TICK
        return self.now

    def sleep(self, seconds):
        # the point whose deadline comes next: a sleep begins a step or less before it
        point = round((self.now - self.origin) / H + 0.5)
        self.sleeps.append((point, seconds))
        if self.during is not None:
            self.during()
        self.now += seconds + self.oversleep.get(point, 0.0)


def _simulated(stop_time=0.5):
    system = scenario.load("e1-proposed", project_fmus.resolve)
    system.stop_time = stop_time
    return system


def _run(tmp_path, clock, **settings):
    return runner.run(_simulated(), tmp_path, real_time=RealTime(clock=clock, sleep=clock.sleep, **settings), plot=False)


def test_each_point_waits_for_its_deadline(tmp_path):
    clock = Clock()
    figures = _run(tmp_path, clock)["real_time"]
    lateness = results(tmp_path / "results.csv")["lateness"]
    assert len(lateness) == 101 and np.all(lateness < 10 * Clock.TICK)
    assert figures["overruns"] == 0 and figures["overruns_from_work"] == 0
    assert figures["work_max"] < 10 * Clock.TICK  # the FMUs' calls take no time on this clock
    # one sleep per point after the first, ending the spin time before the point's deadline
    assert [point for point, _ in clock.sleeps] == list(range(1, 101))
    for point, asked in clock.sleeps:
        assert asked == pytest.approx(H - SPIN, abs=1e-5)
    assert clock.now - clock.origin >= 0.5  # the run took at least its simulated time


def test_late_points_are_written_counted_and_explained(tmp_path, capsys):
    """The sleep before point 50 overshoots by 1 ms (0.5 ms late: jitter), before 60 by 3.5 ms and
    before 70 by 9 ms (overruns); 70 is so late that point 71 starts its wait after its own
    deadline: an overrun from work, not from waking."""
    clock = Clock(oversleep={50: 0.001, 60: 0.0035, 70: 0.009})
    figures = _run(tmp_path, clock)["real_time"]
    lateness = results(tmp_path / "results.csv")["lateness"]
    expected = np.zeros(101)
    expected[[50, 60, 70, 71]] = [0.001 - SPIN, 0.0035 - SPIN, 0.009 - SPIN, 0.009 - SPIN - H]
    assert np.max(np.abs(lateness - expected)) < 1e-5
    assert figures["overruns"] == 3 and figures["overruns_from_work"] == 1
    assert figures["overrun_tolerance"] == OVERRUN_TOLERANCE * H
    assert figures["lateness_max"] == pytest.approx(0.009 - SPIN, abs=1e-5)
    assert figures["lateness_p99"] == pytest.approx(np.percentile(lateness, 99, method="inverted_cdf"), abs=1e-12)
    assert json.loads((tmp_path / "metrics.json").read_text())["real_time"] == figures
    # the first overrun is reported once, the others counted
    said = [line for line in capsys.readouterr().err.splitlines() if "real time" in line]
    assert said == ["crane-cosim: real time: point 60 (t = 0.3 s) started 3.00 ms after its deadline; further "
                    "overruns are counted in metrics.json"]


def test_abort_stops_at_the_first_overrun_and_keeps_the_rows(tmp_path):
    clock = Clock(oversleep={60: 0.0035})
    with pytest.raises(RunFailed) as failure:
        _run(tmp_path, clock, on_overrun="abort")
    assert "stopped at step 60 (t = 0.3 s)" in str(failure.value)
    assert "point 60 (t = 0.3 s) started 3.00 ms after its deadline, more than 50% of the 5 ms step" in str(failure.value)
    assert len(results(tmp_path / "results.csv")) == 60  # the points 0 to 59


def _vm_locked():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmLck:"))


def test_the_loop_runs_with_the_measures_asked_for_and_the_process_is_restored(tmp_path):
    """While the loop runs: no garbage collection, the real-time scheduling class, one core,
    locked memory; after it, the process as it was."""
    if os.sched_getscheduler(0) != os.SCHED_OTHER:
        pytest.skip("the test process does not run in the normal scheduling class")
    core = max(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    seen = []
    clock = Clock(during=lambda: seen.append((gc.isenabled(), os.sched_getscheduler(0), os.sched_getaffinity(0),
                                              _vm_locked())))
    runner.run(_simulated(0.05), tmp_path, real_time=RealTime(priority=True, cpu=core, lock_memory=True, clock=clock,
                                                              sleep=clock.sleep), plot=False)
    collector, scheduler, cores, locked = seen[0]
    assert not collector and cores == {core}
    refused = []
    if scheduler != os.SCHED_FIFO:
        refused.append("SCHED_FIFO")
    if locked == 0:
        refused.append("mlockall")
    assert gc.isenabled() and os.sched_getscheduler(0) == os.SCHED_OTHER and os.sched_getaffinity(0) == before
    assert _vm_locked() == 0
    if refused:
        pytest.skip(f"this machine refuses {', '.join(refused)} to the tests (the warning path has its own test)")


def test_a_refused_measure_is_a_warning_and_the_run_goes_on(tmp_path, monkeypatch, capsys):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(realtime, "_mlockall", lambda: "Cannot allocate memory")
    clock = Clock()
    figures = runner.run(_simulated(0.05), tmp_path, real_time=RealTime(priority=True, lock_memory=True, clock=clock,
                                                                        sleep=clock.sleep), plot=False)["real_time"]
    assert figures["overruns"] == 0
    err = capsys.readouterr().err
    assert "--priority: the real-time scheduling class SCHED_FIFO was refused (Operation not permitted)" in err
    assert "--lock-memory: mlockall was refused (Cannot allocate memory)" in err


def test_bad_real_time_options_are_refused():
    with pytest.raises(ConfigurationError, match=r"--cpu 4096: this process may run on cores"):
        runner.run(_simulated(), "unused", real_time=RealTime(cpu=4096), plot=False)
    done = cosim("run", "--no-plot", "e1-proposed", "--priority", "--cpu", "0")
    assert done.returncode == 2 and "--priority, --cpu: only with --real-time" in done.stderr
    with pytest.raises(ConfigurationError, match="on_overrun 'stop' is not one of warn, abort"):
        runner.run(_simulated(), "unused", real_time=RealTime(on_overrun="stop"), plot=False)


def test_the_pacer_never_sleeps_a_negative_time():
    clock = Clock()
    pacer = Pacer(H, RealTime(clock=clock, sleep=clock.sleep))
    pacer.begin()
    clock.now += 0.02  # four steps of work
    assert pacer.wait(1, H) == pytest.approx(0.015, abs=1e-5)
    assert clock.sleeps == [] and pacer.from_work == 1
    pacer.end()


# --- on loopback, with crane-testbed in its own process -------------------------------------------
@pytest.fixture
def testbed():
    started = []

    def start(*options):
        process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", "--clock", "realtime", *options],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        started.append(process)  # stopped after the test even when its first line is not the expected one
        line = process.stdout.readline()
        port = int(re.search(r":(\d+)$", line.strip()).group(1))
        return process, port
    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
        process.wait()


def _hil(port, stop_time):
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    system.components["plant"].parameters["port"] = port
    # an answer counts as lost after 1 s, not the scenario's 50 ms: a busy machine may hold a
    # process that long, and these tests are about what happens, not how fast
    system.components["plant"].parameters["timeout"] = 1.0
    system.stop_time = stop_time
    return system


def test_a_real_time_run_takes_at_least_its_simulated_time(testbed, tmp_path):
    process, port = testbed()
    started = time.monotonic()
    metrics = runner.run(_hil(port, 1.0), tmp_path, real_time=True, plot=False)
    assert time.monotonic() - started >= 1.0
    assert len(results(tmp_path / "results.csv")["lateness"]) == 201
    assert json.loads((tmp_path / "metrics.json").read_text())["real_time"] == metrics["real_time"]
    figures = metrics["real_time"]
    assert set(figures) == {"overruns", "lateness_p99", "lateness_max", "overrun_tolerance", "overruns_from_work",
                            "work_p99", "work_max", "page_faults", "involuntary_switches"}
    assert 0 < figures["work_p99"] <= figures["work_max"]  # each point's work: the bridge's round trip and more


def _rows(path):
    try:
        return len(path.read_text().splitlines()) - 1
    except FileNotFoundError:
        return 0


def _until(condition, what, alive=None):
    """Wait for ``condition()``; a guard of two minutes against a hang, not a bound on speed."""
    deadline = time.monotonic() + 120
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not within two minutes"
        assert alive is None or alive.poll() is None, f"{what}: the process ended first"
        time.sleep(0.01)


def test_the_emulator_killed_mid_run_stops_the_run_keeping_its_rows(testbed, tmp_path):
    process, port = testbed()

    def kill_after_100_rows():
        _until(lambda: _rows(tmp_path / "results.csv") >= 100, "100 rows")
        process.kill()
    threading.Thread(target=kill_after_100_rows, daemon=True).start()
    with pytest.raises(RunFailed) as failure:
        runner.run(_hil(port, 600.0), tmp_path, real_time=True, plot=False)
    message = str(failure.value)
    assert f"127.0.0.1:{port} did not answer" in message and "4 attempts of 1 s each" in message
    stopped_at = int(re.search(r"stopped at step (\d+)", message).group(1))
    assert len(results(tmp_path / "results.csv")) == stopped_at + 1 >= 100  # the points up to the failed step


def test_the_master_killed_mid_run_leaves_the_emulator_at_zero_force(testbed, tmp_path):
    process, port = testbed()
    log = []
    threading.Thread(target=lambda: log.extend(iter(process.stdout.readline, "")), daemon=True).start()
    master = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "hil-e1-proposed", "--real-time",
                               "--set", f"plant.port={port}", "--set", "plant.timeout=1.0", "--out", tmp_path / "run"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _until(lambda: _rows(tmp_path / "run" / "results.csv") >= 100, "100 rows", master)  # the loop running
    master.kill()
    master.wait()
    _until(lambda: any("watchdog:" in line for line in log), "the watchdog trip", process)
    process.send_signal(signal.SIGTERM)
    process.wait()
    trip = re.search(r"watchdog: no valid command for ([\d.]+) ms \(limit 50 ms\), drive force set to zero", "".join(log))
    assert trip and float(trip.group(1)) >= 50.0  # never before its time (how soon after: bench); printed to 0.1 ms
    assert any("'watchdog_trips': 1" in line for line in log)
    assert len(results(tmp_path / "run" / "results.csv")) >= 100  # and the master's rows so far are on disk
