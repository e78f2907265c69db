"""Hardware-in-the-loop benchmark (not a test): the loopback round trip to crane-testbed, and the
lateness of real-time runs of hil-e1-proposed with and without each real-time measure, on an
idle machine and with every core kept busy, side by side in one table.

    python bench/hil.py [--seconds 60] [--round-trips 2000] [--measures all|none,default,...]
                        [--load idle,busy] [--no-watcher]

Each real-time run meets a fresh ``crane-testbed --clock realtime`` in its own process, started
with the same process measures as the master. The measures (docs/real-time.md):

    none       the collector running, normal priority, any core, pageable memory
    default    the collector collected, frozen and paused for the loop (crane-cosim's default)
    priority   default + SCHED_FIFO for the master and the emulator (--priority)
    pinning    default + the master on the last core, the emulator on the first (--cpu)
    memory     default + both processes' memory locked after set-up (--lock-memory)
    all        default + priority + pinning + memory

Before them, for each load, the floor of the machine: the same pacing loop with nothing in it
(no FMU, no testbed), with the default measures and with priority, which shows how late this
machine wakes, or how long it holds, a process that does nothing else.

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
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import host  # noqa: E402
from cosim.paper import project_fmus, runner
from cosim import scenario  # noqa: E402
from cosim.engine.realtime import Pacer, RealTime  # noqa: E402
from testbed import protocol  # noqa: E402

MEASURES = {
    "none": dict(pause_collector=False),
    "default": dict(),
    "priority": dict(priority=True),
    "pinning": dict(pin=True),
    "memory": dict(lock_memory=True),
    "all": dict(priority=True, pin=True, lock_memory=True),
}


def _start_testbed(priority=False, cpu=None, lock_memory=False):
    options = [*(["--priority"] if priority else []), *(["--cpu", str(cpu)] if cpu is not None else []),
               *(["--lock-memory"] if lock_memory else [])]
    process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", "--clock", "realtime", *options],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = int(re.search(r":(\d+)$", process.stdout.readline().strip()).group(1))
    return process, port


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


def round_trips(count):
    process, port = _start_testbed()
    link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    link.settimeout(1.0)
    times = []
    try:
        for k in range(count):
            started = time.perf_counter()
            link.sendto(protocol.encode_command(protocol.Command(k, 0.0, 0.0)), ("127.0.0.1", port))
            protocol.decode(link.recv(2048), protocol.STATE)
            times.append(time.perf_counter() - started)
            time.sleep(0.001)
    finally:
        process.kill()
    times.sort()
    return times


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


def real_time_run(seconds, measures, watched=False):
    """The real-time figures of one run of hil-e1-proposed with the named measures, with
    ``crane-cosim watch`` following it when ``watched``."""
    options = dict(MEASURES[measures])
    pin = options.pop("pin", False)
    cores = sorted(os.sched_getaffinity(0))
    master_core, emulator_core = (cores[-1], cores[0]) if pin and len(cores) > 1 else (None, None)
    process, port = _start_testbed(options.get("priority", False), emulator_core, options.get("lock_memory", False))
    try:
        system = scenario.load("hil-e1-proposed", project_fmus.resolve)
        system.components["plant"].parameters["port"] = port
        system.stop_time = seconds
        with tempfile.TemporaryDirectory() as out:
            with _watcher(out) if watched else contextlib.nullcontext():
                return runner.run(system, out, real_time=RealTime(cpu=master_core, **options))["real_time"]
    finally:
        process.kill()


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


def _row(load, label, figures):
    print(f"| {load} | {label} | {figures['overruns']} | {figures['overruns_from_work']} | "
          f"{figures['lateness_p99'] * 1e6:.1f} | {figures['lateness_max'] * 1e6:.1f} | {figures['work_p99'] * 1e6:.0f} | "
          f"{figures['work_max'] * 1e6:.0f} | {figures['page_faults']} | {figures['involuntary_switches']} |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--measures", default="all", help=f"comma-separated, of {', '.join(MEASURES)}; or all")
    parser.add_argument("--load", default="idle,busy", help="idle, busy or both")
    parser.add_argument("--watcher", action=argparse.BooleanOptionalAction, default=True,
                        help="also run default and all with crane-cosim watch following the run (needs a display or Xvfb)")
    args = parser.parse_args()
    chosen = list(MEASURES) if args.measures == "all" else args.measures.split(",")
    unknown = [name for name in chosen if name not in MEASURES]
    if unknown:
        parser.error(f"unknown measures {', '.join(unknown)}; they are {', '.join(MEASURES)}")
    print(f"machine: {host.describe()}")
    times = round_trips(args.round_trips)
    p = lambda q: times[min(len(times) - 1, int(q * len(times)))] * 1e6  # noqa: E731
    print(f"loopback round trip to crane-testbed (realtime), {len(times)} commands:")
    print(f"  p50 {p(0.5):7.1f} us   p99 {p(0.99):7.1f} us   max {times[-1] * 1e6:7.1f} us   "
          f"mean {statistics.mean(times) * 1e6:.1f} us")
    loads = args.load.split(",")
    runs = [(load, measures) for load in loads for measures in chosen]
    print(f"\nreal-time runs of {args.seconds:g} s at 5 ms ({int(args.seconds / 0.005) + 1} points) each: "
          f"the pacing loop alone (floor), then hil-e1-proposed against crane-testbed\n")
    print("| load | measures | overruns | of them slow work | lateness p99 [us] | lateness max [us] | work p99 [us] | "
          "work max [us] | page faults | involuntary switches |\n|---|---|---|---|---|---|---|---|---|---|")
    for load in loads:
        for measures in ("default", "priority"):
            with _load(load):
                _row(load, f"floor, {measures}", floor_run(args.seconds, measures))
    for load, measures in runs:
        with _load(load):
            _row(load, measures, real_time_run(args.seconds, measures))
    if args.watcher:
        # crane-cosim watch beside the run (its own process, reading results.csv): the same runs
        for load in loads:
            for measures in ("default", "all"):
                with _load(load):
                    _row(load, f"{measures}, watched", real_time_run(args.seconds, measures, watched=True))


if __name__ == "__main__":
    main()
