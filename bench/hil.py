"""Hardware-in-the-loop benchmark (not a test): the loopback round trip to each testbed, with and
without a flood of forgeries, and the lateness of real-time runs of hil-e1-proposed with and
without each real-time measure, against the Python emulator and the C testbed, on an idle
machine and with every core kept busy, side by side in one table.

    python bench/hil.py [--seconds 60] [--round-trips 2000] [--measures all|none,default,...]
                        [--testbeds python,c] [--load idle,busy] [--no-flood] [--no-watcher]
                        [--no-network | --only-network]

Each real-time run meets a fresh testbed in its own process, started with the same process
measures as the master: ``crane-testbed --clock realtime`` (python) or testbed/c's program,
built here with its simulated backend (c). The measures (docs/real-time.md):

    none       the collector running, normal priority, any core, pageable memory
    default    the collector collected, frozen and paused for the loop (crane-cosim's default)
    priority   default + SCHED_FIFO for the master and the testbed (--priority)
    pinning    default + the master on the last core, the testbed on the first (--cpu)
    memory     default + both processes' memory locked after set-up (--lock-memory)
    all        default + priority + pinning + memory

Before them, for each load, the floor of the machine: the same pacing loop with nothing in it
(no FMU, no testbed), with the default measures and with priority, which shows how late this
machine wakes, or how long it holds, a process that does nothing else.

Then the runs "default, flooded" and "all, flooded": the same while bench/flood.py sends the
testbed forged HELLOs as fast as one process can, each of which the testbed must check with an
HMAC; the round trips are measured under that flood as well.

Then a bad network (``--network``; ``--only-network`` runs this section alone): hil-e1-proposed in
real time through testbed/relay.py, in a process of its own, at 0, 1 and 5 % loss, each with 0
and 1 ms of jitter, against each testbed: the bridge's retries (answers it waited for in vain),
the overruns and the largest lateness of the master's loop, the testbed's watchdog trips, and
the largest difference of x and theta from the same scenario run in lockstep. A run whose
retries all went unanswered stops, and the table says where.

Last, the runs "default, watched" and "all, watched": the same with ``crane-cosim watch``
following the run in its own process (on an X server of Xvfb's where there is no display), which
shows what a live view costs the loop's deadlines.

"busy" runs one ``yes > /dev/null`` per core beside them, as a loaded laptop would. For every
run the table gives the overruns (points later than half a step), how many of them the previous
point's work caused (a slow answer), the 99th percentile and the maximum lateness, and the page
faults and involuntary context switches of the master's loop.
"""
import argparse
import contextlib
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import host  # noqa: E402
from c_testbed import build  # noqa: E402
from cosim_helpers import results  # noqa: E402
from cosim.paper import project_fmus, runner
from cosim.paper.runner import RunFailed  # noqa: E402
from cosim import scenario  # noqa: E402
from cosim.engine.realtime import Pacer, RealTime  # noqa: E402
from testbed.link import Link, LinkError  # noqa: E402

MEASURES = {
    "none": dict(pause_collector=False),
    "default": dict(),
    "priority": dict(priority=True),
    "pinning": dict(pin=True),
    "memory": dict(lock_memory=True),
    "all": dict(priority=True, pin=True, lock_memory=True),
}


HERE = Path(__file__).resolve().parent
#: the C testbed, built once per benchmark run (main)
C_TESTBED = None


def _start_testbed(kind, priority=False, cpu=None, lock_memory=False):
    """(process, port) of a real-time testbed, "python" (crane-testbed) or "c" (testbed/c)."""
    options = [*(["--priority"] if priority else []), *(["--cpu", str(cpu)] if cpu is not None else []),
               *(["--lock-memory"] if lock_memory else [])]
    program = [str(C_TESTBED.testbed)] if kind == "c" else [sys.executable, "-m", "testbed.cli"]
    process = subprocess.Popen([*program, "--port", "0", "--clock", "realtime", *options],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = int(re.search(r":(\d+)$", process.stdout.readline().strip()).group(1))
    return process, port


@contextlib.contextmanager
def _flood(port, enabled=True):
    """bench/flood.py against the testbed on ``port`` for the duration; yields a dict that gets
    the flood's figures (sent, rate) at the end."""
    figures = {}
    if not enabled:
        yield figures
        return
    flood = subprocess.Popen([sys.executable, str(HERE / "flood.py"), "127.0.0.1", str(port)], stdout=subprocess.PIPE,
                             text=True)
    try:
        time.sleep(0.5)  # at its full rate before the measurement starts
        yield figures
    finally:
        flood.terminate()
        figures.update(json.loads(flood.communicate(timeout=30)[0]))


@contextlib.contextmanager
def _load(kind):
    """``busy``: one process spinning per core for the duration; ``idle``: nothing."""
    spinners = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(os.cpu_count() if kind == "busy" else 0)]
    try:
        yield
    finally:
        for spinner in spinners:
            spinner.kill()
            spinner.wait()


def round_trips(kind, count, flooded=False):
    """(sorted round-trip times [s], answers lost, the flood's figures) of ``count`` commands to a
    real-time testbed, one per millisecond, each waiting at most the bridge's 50 ms."""
    process, port = _start_testbed(kind)
    link = Link("127.0.0.1", port, timeout=0.05, retries=0)
    times, lost = [], 0
    try:
        link.handshake()
        with _flood(port, flooded) as flood:
            for k in range(count):
                started = time.perf_counter()
                try:
                    link.exchange(0.0, 0.0, "a round trip")
                    times.append(time.perf_counter() - started)
                except LinkError:
                    lost += 1
                time.sleep(0.001)
    finally:
        link.close()
        process.kill()
    times.sort()
    return times, lost, flood


@contextlib.contextmanager
def _watcher(out):
    """``crane-cosim watch`` following ``out`` in a process of its own, on this display or on an
    X server of Xvfb's started for it."""
    server, environment = None, dict(os.environ)
    if not environment.get("DISPLAY"):
        read, write = os.pipe()
        server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24"], pass_fds=(write,),
                                  stderr=subprocess.DEVNULL)
        os.close(write)
        with os.fdopen(read) as answer:
            environment["DISPLAY"] = f":{answer.readline().strip()}"
    watcher = subprocess.Popen([sys.executable, "-m", "cosim.cli", "watch", str(out), "--since", repr(time.time())],
                               env=environment, stdout=subprocess.DEVNULL)
    try:
        yield
    finally:
        watcher.wait(timeout=30)  # it ends when the run's metrics.json appears
        if server is not None:
            server.kill()


def real_time_run(seconds, measures, testbed="python", watched=False, flooded=False):
    """The real-time figures of one run of hil-e1-proposed with the named measures against a
    ``testbed`` ("python" or "c"), with ``crane-cosim watch`` following it when ``watched`` and
    bench/flood.py flooding the testbed when ``flooded``."""
    options = dict(MEASURES[measures])
    pin = options.pop("pin", False)
    cores = sorted(os.sched_getaffinity(0))
    master_core, testbed_core = (cores[-1], cores[0]) if pin and len(cores) > 1 else (None, None)
    process, port = _start_testbed(testbed, options.get("priority", False), testbed_core,
                                   options.get("lock_memory", False))
    try:
        system = scenario.load("hil-e1-proposed", project_fmus.resolve)
        system.components["plant"].parameters["port"] = port
        system.stop_time = seconds
        with tempfile.TemporaryDirectory() as out, _flood(port, flooded):
            with _watcher(out) if watched else contextlib.nullcontext():
                try:
                    return runner.run(system, out, real_time=RealTime(cpu=master_core, **options))["real_time"]
                except RunFailed as failure:
                    return failure
    finally:
        process.kill()


#: the bad network's conditions: (loss, jitter [s])
NETWORKS = [(loss, jitter) for loss in (0.0, 0.01, 0.05) for jitter in (0.0, 0.001)]


def _stopped_counters(process):
    """The counters a testbed prints when it stops (SIGTERM): the C program's JSON, the emulator's dict."""
    import ast
    process.terminate()
    stdout, _ = process.communicate(timeout=30)
    line = next((text for text in stdout.splitlines() if "stopped; " in text), None)
    return ast.literal_eval(line.split("stopped; ", 1)[1]) if line else {}


def lockstep_reference(seconds):
    """x and theta of hil-e1-proposed against a lockstep emulator in a process of its own."""
    process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", "--clock", "lockstep"],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = int(re.search(r":(\d+)$", process.stdout.readline().strip()).group(1))
    try:
        system = scenario.load("hil-e1-proposed", project_fmus.resolve)
        system.components["plant"].parameters.update(port=port, timeout=2.0)
        system.stop_time = seconds
        with tempfile.TemporaryDirectory() as out:
            runner.run(system, out)
            rows = results(Path(out) / "results.csv")
        return rows["plant.x"], rows["plant.theta"]
    finally:
        process.kill()


def network_run(seconds, testbed, loss, jitter, reference):
    """One real-time run through the relay: (retries, overruns, lateness max [s], watchdog trips,
    late commands the testbed dropped, largest |x - x_lockstep| [m] and |theta - theta_lockstep|
    [rad]), or the RunFailed."""
    import numpy as np
    process, port = _start_testbed(testbed)
    relay = subprocess.Popen([sys.executable, "-m", "testbed.relay", "--to", f"127.0.0.1:{port}", "--loss", str(loss),
                              "--jitter", str(jitter), "--seed", "1"], stdout=subprocess.PIPE, text=True)
    relay_port = int(re.search(r"on 127\.0\.0\.1:(\d+),", relay.stdout.readline()).group(1))
    try:
        system = scenario.load("hil-e1-proposed", project_fmus.resolve)
        system.components["plant"].parameters["port"] = relay_port
        system.stop_time = seconds
        with tempfile.TemporaryDirectory() as out:
            try:
                figures = runner.run(system, out, real_time=RealTime())["real_time"]
            except RunFailed as failure:
                return failure
            rows = results(Path(out) / "results.csv")
    finally:
        relay.terminate()
        relay.wait(timeout=30)
        counters = _stopped_counters(process)
    x, theta = reference
    return (int(rows["plant.lost_answers"][-1]), figures["overruns"], figures["lateness_max"],
            counters.get("watchdog_trips", 0), counters.get("late", 0), float(np.max(np.abs(rows["plant.x"] - x))),
            float(np.max(np.abs(rows["plant.theta"] - theta))))


def network_section(seconds, testbeds):
    print(f"\nhil-e1-proposed in real time through testbed/relay.py ({seconds:g} s), against the lockstep run:\n")
    print("| testbed | loss | jitter [ms] | retries | overruns | lateness max [ms] | watchdog trips | late commands | "
          "max abs x diff [mm] | max abs theta diff [deg] |\n|---|---|---|---|---|---|---|---|---|---|")
    reference = lockstep_reference(seconds)
    for testbed in testbeds:
        for loss, jitter in NETWORKS:
            result = network_run(seconds, testbed, loss, jitter, reference)
            head = f"| {testbed} | {loss:.0%} | {jitter * 1e3:g} |"
            if isinstance(result, RunFailed):
                print(f"{head} stopped: {str(result).splitlines()[0][:160]} |", flush=True)
                continue
            retries, overruns, late, trips, dropped, dx, dtheta = result
            print(f"{head} {retries} | {overruns} | {late * 1e3:.2f} | {trips} | {dropped} | {dx * 1e3:.3f} | "
                  f"{dtheta * 180 / 3.141592653589793:.3f} |", flush=True)


def floor_run(seconds, measures):
    """The real-time figures of the pacing loop alone: no FMU, no testbed."""
    options = dict(MEASURES[measures])
    pin = options.pop("pin", False)
    pacer = Pacer(0.005, RealTime(cpu=sorted(os.sched_getaffinity(0))[-1] if pin else None, **options))
    pacer.begin()
    try:
        for k in range(int(round(seconds / 0.005)) + 1):
            pacer.wait(k, k * 0.005)
    finally:
        pacer.end()
    return pacer.figures()


def _row(load, testbed, label, figures):
    if isinstance(figures, RunFailed):  # a testbed that lost too many answers: the run stopped
        print(f"| {load} | {testbed} | {label} | {str(figures).splitlines()[0].split(': ', 1)[1]} |", flush=True)
        return
    print(f"| {load} | {testbed} | {label} | {figures['overruns']} | {figures['overruns_from_work']} | "
          f"{figures['lateness_p99'] * 1e6:.1f} | {figures['lateness_max'] * 1e6:.1f} | {figures['work_p99'] * 1e6:.0f} | "
          f"{figures['work_max'] * 1e6:.0f} | {figures['page_faults']} | {figures['involuntary_switches']} |", flush=True)


def main():
    global C_TESTBED
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--measures", default="all", help=f"comma-separated, of {', '.join(MEASURES)}; or all")
    parser.add_argument("--testbeds", default="python,c", help="python (crane-testbed), c (testbed/c) or both")
    parser.add_argument("--load", default="idle,busy", help="idle, busy or both")
    parser.add_argument("--flood", action=argparse.BooleanOptionalAction, default=True,
                        help="also measure round trips and run default and all under a flood of forgeries")
    parser.add_argument("--network", action=argparse.BooleanOptionalAction, default=True,
                        help="also run hil-e1-proposed through the impairment relay at 0, 1 and 5 %% loss")
    parser.add_argument("--only-network", action="store_true", help="run the bad network's section alone")
    parser.add_argument("--watcher", action=argparse.BooleanOptionalAction, default=True,
                        help="also run default and all with crane-cosim watch following the run (needs a display or Xvfb)")
    args = parser.parse_args()
    chosen = list(MEASURES) if args.measures == "all" else args.measures.split(",")
    unknown = [name for name in chosen if name not in MEASURES]
    if unknown:
        parser.error(f"unknown measures {', '.join(unknown)}; they are {', '.join(MEASURES)}")
    testbeds = args.testbeds.split(",")
    if not set(testbeds) <= {"python", "c"}:
        parser.error(f"--testbeds {args.testbeds!r}: expected python, c or python,c")
    print(f"machine: {host.describe()}")
    workspace = tempfile.TemporaryDirectory()
    if "c" in testbeds:
        C_TESTBED = build(Path(workspace.name))
    if args.only_network:
        network_section(args.seconds, testbeds)
        workspace.cleanup()
        return
    print("loopback round trips to each real-time testbed, one command a millisecond:")
    for testbed in testbeds:
        for flooded in (False, True) if args.flood else (False,):
            times, lost, flood = round_trips(testbed, args.round_trips, flooded)
            p = lambda q: times[min(len(times) - 1, int(q * len(times)))] * 1e6  # noqa: E731
            under = f", flood of {flood['rate']:,.0f} forged HELLOs/s" if flooded else ""
            print(f"  {testbed:6} {len(times)} answered, {lost} lost (50 ms){under}: p50 {p(0.5):7.1f} us   "
                  f"p99 {p(0.99):7.1f} us   max {times[-1] * 1e6:7.1f} us   mean {statistics.mean(times) * 1e6:.1f} us",
                  flush=True)
    loads = args.load.split(",")
    print(f"\nreal-time runs of {args.seconds:g} s at 5 ms ({int(args.seconds / 0.005) + 1} points) each: "
          f"the pacing loop alone (floor), then hil-e1-proposed against each testbed\n")
    print("| load | testbed | measures | overruns | of them slow work | lateness p99 [us] | lateness max [us] | "
          "work p99 [us] | work max [us] | page faults | involuntary switches |\n|---|---|---|---|---|---|---|---|---|---|---|")
    for load in loads:
        for measures in ("default", "priority"):
            with _load(load):
                _row(load, "none", f"floor, {measures}", floor_run(args.seconds, measures))
    for load in loads:
        for measures in chosen:
            for testbed in testbeds:
                with _load(load):
                    _row(load, testbed, measures, real_time_run(args.seconds, measures, testbed))
    for extra, enabled in (("flooded", args.flood), ("watched", args.watcher)):
        if not enabled:
            continue
        for load in loads:
            for measures in ("default", "all"):
                for testbed in testbeds if extra == "flooded" else testbeds[:1]:
                    with _load(load):
                        _row(load, testbed, f"{measures}, {extra}",
                             real_time_run(args.seconds, measures, testbed, watched=extra == "watched",
                                           flooded=extra == "flooded"))
    if args.network:
        network_section(args.seconds, testbeds)
    workspace.cleanup()


if __name__ == "__main__":
    main()
