"""Exit benchmark (not a test): how many of 1000 `fmpy simulate` runs of the closed-loop FMU abort
at exit, with both cores busy.

    pip install -e .
    python bench/exit.py [--runs 1000] [--fmu FILE.fmu] [--workers 2] [--load 2] [--stop-time 20]

Without --fmu it writes the closed loop of E1 (`crane-cosim export-fmu e1-proposed`) into a
temporary folder and runs that. Each run is its own process, `python -m fmpy simulate FMU`, as a
user types it; --workers runs go at once, and --load processes spin beside them, so that the
machine is as busy as a loaded CI machine (the exits' timing is what made the abort rare). A run
counts as an abort when it ends by a signal (SIGABRT of glibc's "corrupted double-linked list",
SIGSEGV) and as a failure when it exits with another non-zero status; a run that ends well but
prints a heap-corruption message counts as an abort too. Prints the counts, the signals, the
first messages, the wall time, and the machine. The figures belong to the machine that measured
them. The cause, and its fix: fmu_framework/native/runtime/exit_guard.c; the test: tests/test_exit.py.
"""
import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import host

ROOT = Path(__file__).resolve().parent.parent
#: what glibc's heap checks print before they abort
CORRUPTION = ("corrupted", "double free", "free(): invalid", "malloc(): ", "munmap_chunk")


def spin():
    """A busy loop: one core's load."""
    while True:
        pass


def closed_loop(folder):
    """The closed loop of E1 as one FMU, written by crane-cosim export-fmu into ``folder``."""
    path = Path(folder) / "e1-proposed.fmu"
    subprocess.run([sys.executable, "-c", "from cosim.cli import entry; entry()", "export-fmu", "e1-proposed",
                    str(path)], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return path


def one_run(fmu, stop_time, output):
    """(kind, detail) of one `fmpy simulate` process: "ok", "abort" or "failure"."""
    command = [sys.executable, "-m", "fmpy", "simulate", str(fmu), "--output-file", output]
    if stop_time is not None:
        command += ["--stop-time", str(stop_time)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode < 0:
        return "abort", signal.Signals(-done.returncode).name + " " + done.stderr.strip()[-200:]
    if any(word in done.stderr for word in CORRUPTION):
        return "abort", done.stderr.strip()[-200:]
    if done.returncode != 0:
        return "failure", f"exit status {done.returncode}: {done.stderr.strip()[-200:]}"
    return "ok", ""


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--fmu", type=Path, help="the FMU to simulate (default: E1's closed loop, exported)")
    parser.add_argument("--workers", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--load", type=int, default=2, help="busy processes beside them (default 2)")
    parser.add_argument("--stop-time", type=float, help="stop time of every run [s] (default: the FMU's own)")
    args = parser.parse_args()
    for name in ("runs", "workers"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1, not {getattr(args, name)}")
    if args.load < 0:
        parser.error(f"--load must be 0 or more, not {args.load}")
    if args.fmu is not None and not args.fmu.is_file():
        parser.error(f"--fmu {args.fmu}: no such file")

    with tempfile.TemporaryDirectory(prefix="bench_exit_") as scratch:
        fmu = args.fmu or closed_loop(scratch)
        print(f"{host.describe()}\n{args.runs} runs of `python -m fmpy simulate {fmu.name}`, {args.workers} at once, "
              f"{args.load} busy processes beside them", flush=True)
        spinners = [multiprocessing.Process(target=spin, daemon=True) for _ in range(args.load)]
        for process in spinners:
            process.start()
        counts, details, start = Counter(), Counter(), time.monotonic()
        try:
            with ThreadPoolExecutor(args.workers) as pool:
                outputs = [os.path.join(scratch, f"run{k % args.workers}-{k}.csv") for k in range(args.runs)]
                for k, (kind, detail) in enumerate(pool.map(lambda out: one_run(fmu, args.stop_time, out), outputs)):
                    counts[kind] += 1
                    if detail:
                        details[(kind, detail.splitlines()[0][:120])] += 1
                    Path(outputs[k]).unlink(missing_ok=True)
                    if (k + 1) % 50 == 0 or k + 1 == args.runs:
                        print(f"  {k + 1}/{args.runs}: {counts['abort']} aborts, {counts['failure']} other failures",
                              file=sys.stderr, flush=True)
        finally:
            for process in spinners:
                process.terminate()
        elapsed = time.monotonic() - start
    print(f"\n| runs | ended well | aborted at exit | other failures | wall time |\n|---|---|---|---|---|\n"
          f"| {args.runs} | {counts['ok']} | {counts['abort']} | {counts['failure']} | {elapsed:.0f} s "
          f"({elapsed / args.runs * args.workers:.2f} s a run) |")
    for (kind, detail), n in details.most_common(5):
        print(f"  {n} x {kind}: {detail}")


if __name__ == "__main__":
    main()
