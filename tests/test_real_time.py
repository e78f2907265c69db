"""Real time on loopback with crane-testbed in its own process: a short paced run without
overruns, the emulator killed mid-run, the master killed mid-run."""
import json
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from cosim import project_fmus, runner, scenario
from cosim.runner import RunFailed
from cosim_helpers import cosim, results


@pytest.fixture
def testbed():
    started = []

    def start(*options):
        process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", "--clock", "realtime", *options],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = process.stdout.readline()
        port = int(re.search(r":(\d+)$", line.strip()).group(1))
        started.append(process)
        return process, port
    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
        process.wait()


def _system(port, stop_time):
    system = scenario.load("hil-e1-proposed", project_fmus.resolve)
    system.components["plant"].parameters["port"] = port
    system.stop_time = stop_time
    return system


def test_a_short_real_time_run_has_no_overruns(testbed, tmp_path):
    process, port = testbed()
    started = time.monotonic()
    metrics = runner.run(_system(port, 2.0), tmp_path, real_time=True)
    elapsed = time.monotonic() - started
    figures = metrics["real_time"]
    assert elapsed >= 2.0  # paced to the wall clock
    # A point later than half a step is an overrun. This 2-core machine is shared with the
    # emulator and the test process, and its scheduler has been seen to hold a process for up to
    # 7 ms now and then (0 to 2 such points in a run of 401); more than 1 % would be a fault of
    # the pacing, not of the machine. The benchmark reports the figures of a 60 s run.
    assert figures["overruns"] <= 4, figures
    assert figures["lateness_p99"] < 0.1 * 0.005, figures  # jitter: a tenth of a step at most
    assert len(results(tmp_path / "results.csv")["lateness"]) == 401
    assert json.loads((tmp_path / "metrics.json").read_text())["real_time"] == figures  # written as returned


def test_the_emulator_killed_mid_run_stops_the_run_within_a_second(testbed, tmp_path):
    process, port = testbed()
    killed = {}

    def kill():
        time.sleep(1.0)
        process.kill()
        killed["at"] = time.monotonic()
    threading.Thread(target=kill, daemon=True).start()
    with pytest.raises(RunFailed) as failure:
        runner.run(_system(port, 20.0), tmp_path, real_time=True)
    stopped = time.monotonic()
    assert stopped - killed["at"] < 1.0
    assert f"127.0.0.1:{port} did not answer" in str(failure.value)
    rows = len(results(tmp_path / "results.csv"))
    assert 150 < rows < 260  # every point before the kill, about 1 s of 5 ms steps


def test_the_master_killed_mid_run_leaves_the_emulator_at_zero_force(testbed, tmp_path):
    process, port = testbed()
    master = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "hil-e1-proposed", "--real-time",
                               "--set", f"plant.port={port}", "--out", tmp_path / "run"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.5)  # FMUs loaded, the loop running
    assert master.poll() is None
    master.kill()
    master.wait()
    time.sleep(0.3)
    process.send_signal(signal.SIGTERM)
    log = process.communicate(timeout=5)[0]
    trip = re.search(r"watchdog: no valid command for ([\d.]+) ms \(limit 50 ms\), drive force set to zero", log)
    assert trip, log
    assert float(trip.group(1)) < 52.0  # within the 50 ms watchdog (its 1 kHz loop adds up to 1 ms)
    assert "'watchdog_trips': 1" in log
    assert len(results(tmp_path / "run" / "results.csv")) > 100  # and the master's rows so far are on disk
