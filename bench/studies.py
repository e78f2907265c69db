"""Study throughput benchmark (not a test): a Monte Carlo of e1-proposed with 1 and 2 worker
processes.

    python bench/studies.py [--runs 1000] [--stop-time T]

Prints the wall time of each, runs per second, the speed-up of 2 workers over 1 and the
issue's targets (the runs in at most 60 s on this 2-core machine; 2 workers at least 1.8 times
faster than 1). Each study runs in a fresh folder, so nothing is resumed.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from cosim.studies.montecarlo import montecarlo  # noqa: E402
from cosim.studies.study import Pool, check_parameters, progress_printer  # noqa: E402

SCENARIO = "e1-proposed"
UNCERTAIN = [("plant.m", 0.2), ("plant.l", 0.1)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--stop-time", type=float, help="stop time of every run [s] (default: the scenario's 20 s)")
    args = parser.parse_args()
    check_parameters(SCENARIO, [name for name, _ in UNCERTAIN])  # builds the FMUs first
    seconds = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as out:
            started = time.monotonic()
            with Pool(workers) as pool:  # the workers' start-up counts: a user pays it too
                result = montecarlo(SCENARIO, args.runs, UNCERTAIN, out, pool, stop_time=args.stop_time,
                                    progress=progress_printer(f"{workers} worker(s)"))
            seconds[workers] = time.monotonic() - started
        failed = result["controllers"][SCENARIO]["failed"]
        print(f"{workers} worker(s): {args.runs} runs in {seconds[workers]:.1f} s, "
              f"{args.runs / seconds[workers]:.1f} runs/s, {failed} failed")
    speedup = seconds[1] / seconds[2]
    print(f"2 workers over 1: {speedup:.2f}x")
    print(f"target: {args.runs} runs in <= 60 s with 2 workers: {'met' if seconds[2] <= 60 else 'not met'} "
          f"({seconds[2]:.1f} s); 2 workers >= 1.8x faster: {'met' if speedup >= 1.8 else 'not met'} ({speedup:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
