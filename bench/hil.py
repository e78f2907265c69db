"""Hardware-in-the-loop benchmark (not a test): the loopback round trip to crane-testbed, and the
lateness figures of a real-time run of hil-e1-proposed.

    python bench/hil.py [--round-trips N] [--seconds T]

Prints p50/p99/max of the round trip and the real-time run's overruns, p99 and maximum lateness.
"""
import argparse
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from cosim import project_fmus, runner, scenario  # noqa: E402
from testbed import protocol  # noqa: E402


def _start(clock):
    process = subprocess.Popen([sys.executable, "-m", "testbed.cli", "--port", "0", "--clock", clock],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    port = int(re.search(r":(\d+)$", process.stdout.readline().strip()).group(1))
    return process, port


def round_trips(count):
    process, port = _start("realtime")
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


def real_time_run(seconds):
    process, port = _start("realtime")
    try:
        system = scenario.load("hil-e1-proposed", project_fmus.resolve)
        system.components["plant"].parameters["port"] = port
        system.stop_time = seconds
        with tempfile.TemporaryDirectory() as out:
            return runner.run(system, out, real_time=True)["real_time"]
    finally:
        process.kill()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--round-trips", type=int, default=2000)
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    times = round_trips(args.round_trips)
    p = lambda q: times[min(len(times) - 1, int(q * len(times)))] * 1e6  # noqa: E731
    print(f"loopback round trip to crane-testbed (realtime), {len(times)} commands:")
    print(f"  p50 {p(0.5):7.1f} us   p99 {p(0.99):7.1f} us   max {times[-1] * 1e6:7.1f} us   "
          f"mean {statistics.mean(times) * 1e6:.1f} us")
    print(f"real-time run of hil-e1-proposed, {args.seconds:g} s at 5 ms ({int(args.seconds / 0.005)} points):")
    figures = real_time_run(args.seconds)
    print(f"  overruns {figures['overruns']} (later than {figures['overrun_tolerance'] * 1e3:.1f} ms)   "
          f"lateness p99 {figures['lateness_p99'] * 1e6:.1f} us   max {figures['lateness_max'] * 1e6:.1f} us")


if __name__ == "__main__":
    main()
