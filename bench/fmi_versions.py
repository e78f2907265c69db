"""FMI 2.0 against FMI 3.0 in the master (not a test): e1-proposed with the vendor plant of the
tests (tests/vendor_plant, C) and with its FMI 3.0 twin (tests/vendor_plant3, the same C
physics), the project's FMI 2.0 controller in both, side by side in one run.

    python bench/fmi_versions.py [--repeats 7] [--seconds 20]

The plant does the same arithmetic in both, so the difference is what each version's calls
cost the master: fmi2 or fmi3 getters, setters and doStep, bound once through ctypes
(cosim/engine/exchange.py). Prints the median, min and max wall time of the runs and the time per
communication point, and checks that both give the same rows.
"""
import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import host  # noqa: E402
from c_fmus import VENDOR, VENDOR3, c_fmu  # noqa: E402
from cosim import scenario, swap
from cosim.paper import project_fmus  # noqa: E402
from cosim.engine.master import Master  # noqa: E402


def _system(fmu, seconds):
    system = scenario.load("e1-proposed", project_fmus.resolve)
    swap.swap(system, "plant", str(fmu), swap.load(VENDOR / "map.json"), scenario.SCENARIOS)
    system.stop_time = seconds
    return system


def _run(fmu, seconds):
    """(wall time [s], rows) of one run."""
    master = Master(_system(fmu, seconds), base_dir=scenario.SCENARIOS)
    rows = []
    started = time.perf_counter()
    master.run(lambda t, values: rows.append((t, *values)))
    return time.perf_counter() - started, np.array(rows, dtype=float)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    print(f"machine: {host.describe()}")
    with tempfile.TemporaryDirectory() as scratch:
        fmus = {"FMI 2.0": c_fmu(Path(scratch), VENDOR, "VendorCrane"),
                "FMI 3.0": c_fmu(Path(scratch), VENDOR3, "VendorCrane3")}
        times, rows = {}, {}
        for _ in range(args.repeats):
            for version, fmu in fmus.items():  # alternated, so that a slow moment hits both
                seconds, rows[version] = _run(fmu, args.seconds)
                times.setdefault(version, []).append(seconds)
    points = int(round(args.seconds / 0.005)) + 1
    print(f"\ne1-proposed, {args.seconds:g} s at 5 ms ({points} points), the vendor plant in C, {args.repeats} runs each\n")
    print("| plant | median [s] | min [s] | max [s] | per point [us] | median / FMI 2.0 |\n|---|---|---|---|---|---|")
    base = statistics.median(times["FMI 2.0"])
    for version, measured in times.items():
        median = statistics.median(measured)
        print(f"| {version} | {median:.3f} | {min(measured):.3f} | {max(measured):.3f} | {median / points * 1e6:.1f} | "
              f"{median / base:.3f} |")
    print(f"\nlargest difference between the two runs' rows: {np.max(np.abs(rows['FMI 2.0'] - rows['FMI 3.0'])):.3g}")


if __name__ == "__main__":
    main()
