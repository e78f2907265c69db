"""Endurance benchmark (not a test): the resident memory of one process over 1000
instantiate/free cycles and 1000 resets of each FMU, and over a one-hour run (720,000 steps of
5 ms), to tell a leak from warm-up.

    pip install -e '.[test]'         # pytest and scipy, as for the tests (it runs their cycles)
    python bench/endurance.py [--cycles 1000] [--resets 1000] [--hours 1] [--every 20]

It builds the FMUs into a temporary folder and runs each section in a process of its own, so
that no section inherits another's memory. The sections do what tests/test_endurance.py does,
with its functions: the cycles of set A of each FMU (instantiate, start values, initialize, six
steps, terminate, free), the resets of one instance with sets A and B in turn, and the hour of
E1 with x_d a square wave (180 moves of 20 s between 0 and 0.6 m), run through
``cosim.paper.runner.run`` as ``crane-cosim run`` does: every row streamed to results.csv, then the
file read back for the metrics and the plot. Each CraneTestbed run meets a fresh lockstep
emulator in a thread of the same process.

The resident set size (VmRSS of /proc/self/status) is sampled every --every cycles, and in the
hour every 18 s simulated from Master.run's progress callback. Per section it prints: RSS at the
start (imports done, FMU extracted, nothing run), after warm-up (a tenth of the cycles; 6 min of
the hour), at the end; the growth from warm-up to the end per 1000 cycles (per simulated hour);
and the least-squares slope of the samples over the second half, which stays near zero after
warm-up and keeps the growth's value for a leak. Also the open file descriptors, the wall time,
whether every run gave the outputs the test expects, and for the hour the peak resident memory
(VmHWM) of the loop and after runner.run returned. No tracemalloc: it slows these FMUs down
by orders of magnitude. The figures belong to the machine that measured them.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

import host

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import build_fmus  # noqa: E402
import test_endurance as endurance  # noqa: E402
from cosim.paper import runner
from cosim.engine import scratch  # noqa: E402
from testbed.emulator import Emulator  # noqa: E402

WARM_UP = 0.1  # the share of a section after which it is warm
HOUR_SAMPLE = 18.0  # [s] simulated between samples of the hour


def _status(*keys):
    """Values of /proc/self/status [bytes for the kB fields]."""
    found = {}
    with open("/proc/self/status") as status:
        for line in status:
            key, _, value = line.partition(":")
            if key in keys:
                found[key] = int(value.split()[0]) * 1024
    return [found[key] for key in keys]


def _rss():
    return _status("VmRSS")[0]


def _fds():
    return len(os.listdir("/proc/self/fd"))


def _start_emulator(**kwargs):
    """As the tests' start_emulator fixture: an emulator serving in a thread (stopped by the cycle)."""
    server = Emulator(**kwargs)
    threading.Thread(target=server.serve, daemon=True).start()
    return server


def _fmus(folder):
    return {model: Path(folder) / f"{model}.fmu" for model in endurance.MODELS}


# --- the workers: one section each, in a process of its own ------------------------------------
def cycles_worker(kind, model, folder, count, every):
    """JSON: the samples [(cycles done, RSS, fds)], wall time and checks of one section."""
    endurance.read_descriptions_once()
    path = _fmus(folder)[model]
    unzip_dir = scratch.fmu_folder(path)
    plans = endurance.EXERCISES[model]
    expected = None
    if kind == "resets":
        expected = [endurance.instantiate_run_free(path, unzip_dir, "fresh", plan, _start_emulator)[0] for plan in plans]
        runs = endurance.resets(path, unzip_dir, plans, _start_emulator, count)
    else:
        runs = ((cycle + 1, 0, rows, log) for cycle, rows, log in
                endurance.cycles(path, unzip_dir, plans[0], _start_emulator, count))
    samples = [(0, _rss(), _fds())]
    mismatches = logged = 0
    started = time.perf_counter()
    for done, chosen, rows, log in runs:
        if expected is None:
            expected = [rows]  # the first cycle's
        mismatches += rows.tobytes() != expected[chosen].tobytes()
        logged = len(endurance.problems(log)) if kind == "resets" else logged + len(endurance.problems(log))
        if done > 0 and done % every == 0:
            samples.append((done, _rss(), _fds()))
    wall = time.perf_counter() - started
    return {"samples": samples, "wall": wall, "mismatches": mismatches, "logged": logged, "count": count}


def hour_worker(folder, hours):
    """JSON: the samples [(simulated s, RSS, fds)] of the hour through runner.run, and its figures."""
    system = endurance.hour_system(_fmus(folder), hours * 3600.0)
    steps = int(round(system.stop_time / system.step))
    every = int(round(HOUR_SAMPLE / system.step))
    samples, last = [(0.0, _rss(), _fds())], {}

    def progress(fraction):  # called every 200 steps
        k = int(round(fraction * steps))
        if k % every == 0 and k > 0:
            samples.append((k * system.step, _rss(), _fds()))
        if k + 200 >= steps:
            last.update(time=time.perf_counter(), hwm=_status("VmHWM")[0], rss=_rss())
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        runner.run(system, out, progress=progress)
        finished = time.perf_counter()
        after_rss, after_hwm = _status("VmRSS", "VmHWM")
        results = Path(out) / "results.csv"
        size = results.stat().st_size
        columns = results.open().readline().strip().split(",")
        x = np.loadtxt(results, delimiter=",", skiprows=1, usecols=columns.index("plant.x"))
    per_move = int(round(endurance.MOVE / system.step))
    ends = x[per_move::per_move]
    targets = np.array([endurance.HIGH if j % 2 == 0 else endurance.LOW for j in range(len(ends))])
    return {"samples": samples, "steps": steps, "loop": last["time"] - started, "after_loop": finished - last["time"],
            "hwm_loop": last["hwm"], "rss_loop_end": last["rss"], "rss_after": after_rss, "hwm_after": after_hwm,
            "rows": len(x), "csv_bytes": size, "moves": len(ends),
            "settled": int(np.sum(np.abs(ends - targets) <= endurance.PAPER_POSITION_ERROR))}


def worker(argv):
    kind = argv[0]
    result = hour_worker(argv[1], float(argv[2])) if kind == "hour" else \
        cycles_worker(kind, argv[1], argv[2], int(argv[3]), int(argv[4]))
    print(json.dumps(result))


def _run_worker(*args):
    done = subprocess.run([sys.executable, __file__, "--worker", *map(str, args)], stdout=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise SystemExit(f"endurance: the worker {' '.join(map(str, args))} ended with {done.returncode}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# --- the figures --------------------------------------------------------------------------------
MIB = 1024.0 * 1024.0
KIB = 1024.0


def _at(samples, x):
    """The sample at the first abscissa >= x."""
    return next(s for s in samples if s[0] >= x)


def _figures(samples, total, per):
    """(start, warm, end, growth, slope) with growth and slope in bytes per ``per`` of the abscissa."""
    x = np.array([s[0] for s in samples], dtype=float)
    rss = np.array([s[1] for s in samples], dtype=float)
    warm = _at(samples, WARM_UP * total)
    growth = (rss[-1] - warm[1]) / (x[-1] - warm[0]) * per
    half = x >= total / 2
    slope = np.polyfit(x[half], rss[half], 1)[0] * per
    return rss[0], warm[1], rss[-1], growth, slope


def _load():
    return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=endurance.CYCLES, help="instantiate/free cycles per FMU")
    parser.add_argument("--resets", type=int, default=endurance.RESETS, help="resets of one instance per FMU")
    parser.add_argument("--hours", type=float, default=1.0, help="simulated hours of the E1 square wave")
    parser.add_argument("--every", type=int, default=20, help="cycles between samples of the resident memory")
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args.worker)
    for name in ("cycles", "resets"):
        count = getattr(args, name)
        if count < 10 * args.every or count % args.every:
            parser.error(f"--{name} {count}: at least ten samples, a whole multiple of --every {args.every}")

    print("# Endurance benchmark")
    print()
    print(f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; {host.describe()}; {_load()} at the start")
    print(f"Command: python bench/{Path(__file__).name} " + " ".join(sys.argv[1:]))
    print()
    with tempfile.TemporaryDirectory() as folder:
        print("  building the FMUs", file=sys.stderr)
        build_fmus.build_all(folder, log=lambda line: None)
        sections = {}
        for kind, count in (("cycles", args.cycles), ("resets", args.resets)):
            for model in endurance.MODELS:
                print(f"  {kind} of {model}", file=sys.stderr)
                sections[kind, model] = _run_worker(kind, model, folder, count, args.every)
        print(f"  {args.hours:g} h of E1 moves", file=sys.stderr)
        hour = _run_worker("hour", folder, args.hours)

    print("## 1. Instantiate/free cycles and resets, one process per row")
    print()
    print("RSS [MiB] at the start, after warm-up (the first tenth) and at the end; growth from warm-up to the end "
          "and least-squares slope over the second half [KiB per 1000 cycles].")
    print()
    print("| FMU | what | cycles | wall [s] | per cycle [ms] | RSS start | after warm-up | end | growth | "
          "slope, 2nd half | open fds start -> end | outputs as the test expects | warnings or errors logged |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (kind, model), found in sections.items():
        start, warm, end, growth, slope = _figures(found["samples"], found["count"], 1000)
        fds = f"{found['samples'][0][2]} -> {found['samples'][-1][2]}"
        what = "instantiate ... free" if kind == "cycles" else "reset, A and B in turn"
        checked = "all" if found["mismatches"] == 0 else f"{found['mismatches']} runs differ"
        print(f"| {model} | {what} | {found['count']} | {found['wall']:.1f} | {1000 * found['wall'] / found['count']:.2f} "
              f"| {start / MIB:.1f} | {warm / MIB:.1f} | {end / MIB:.1f} | {growth / KIB:+.0f} | {slope / KIB:+.0f} "
              f"| {fds} | {checked} | {found['logged']} |")
    print()
    print("RSS [MiB] along each section (at 0, 10, 25, 50, 75 and 100 % of its cycles):")
    print()
    print("| FMU | what | 0 % | 10 % | 25 % | 50 % | 75 % | 100 % |")
    print("|---|---|---|---|---|---|---|---|")
    for (kind, model), found in sections.items():
        points = [_at(found["samples"], q * found["count"])[1] / MIB for q in (0, 0.1, 0.25, 0.5, 0.75, 1.0)]
        print(f"| {model} | {kind} | " + " | ".join(f"{p:.1f}" for p in points) + " |")
    print()

    samples, total = hour["samples"], hour["samples"][-1][0]
    start, warm, end, growth, slope = _figures(samples, total, 3600.0)
    print(f"## 2. {args.hours:g} h of E1 with x_d a square wave ({hour['steps']} steps of 5 ms), one process, "
          "through cosim.paper.runner.run")
    print()
    print("| figure | value |")
    print("|---|---|")
    print(f"| wall time of the loop (master, FMUs, every row streamed to CSV) | {hour['loop']:.1f} s "
          f"({1e6 * hour['loop'] / hour['steps']:.0f} us per step) |")
    print(f"| wall time after the loop (results.csv read back, metrics, plot) | {hour['after_loop']:.1f} s |")
    print(f"| RSS at the start / after warm-up (t = {_at(samples, WARM_UP * total)[0]:g} s) / at t = {total:g} s | "
          f"{start / MIB:.1f} / {warm / MIB:.1f} / {end / MIB:.1f} MiB |")
    print(f"| growth from warm-up to the end, per simulated hour | {growth / MIB:+.2f} MiB |")
    print(f"| least-squares slope over the second half, per simulated hour | {slope / MIB:+.2f} MiB |")
    print("| RSS along the run (0, 10, 25, 50, 75, 100 %) | " + ", ".join(
        f"{_at(samples, q * total)[1] / MIB:.1f}" for q in (0, 0.1, 0.25, 0.5, 0.75, 1.0)) + " MiB |")
    print(f"| peak RSS (VmHWM) at the end of the loop | {hour['hwm_loop'] / MIB:.1f} MiB |")
    print(f"| RSS / peak RSS after runner.run returned | {hour['rss_after'] / MIB:.1f} / {hour['hwm_after'] / MIB:.1f} MiB |")
    print(f"| open fds at the start -> the end of the loop | {samples[0][2]} -> {samples[-1][2]} |")
    print(f"| results.csv | {hour['rows']} rows, {hour['csv_bytes'] / MIB:.0f} MiB |")
    print(f"| moves ending within 1 cm of their target | {hour['settled']} of {hour['moves']} |")
    print()
    print(f"{_load()} at the end")


if __name__ == "__main__":
    main()
