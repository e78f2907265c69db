"""FMU state benchmark (not a test): the size of each FMU's serialized state, and what a
get/set pair and a serialize/deserialize pair cost, through fmpy, FMI 2.0 and 3.0 side by side.

    pip install -e '.[test]'
    python bench/fmu_state.py [--pairs 2000]

It builds the FMUs into a temporary folder, initializes each, takes ten steps, then times
--pairs cycles of get, set and free (and of serialize and deserialize); it prints the median of
five rounds per pair in microseconds. The figures belong to the machine that measured them.
"""
import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import host

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import build_fmus  # noqa: E402
from fmi_instance import Unit  # noqa: E402

MODELS = ("CranePlant", "CraneController", "EnergyController", "Trajectory44", "SwingDisturbance",
          "LinearTransformation")


def measure(unit, pairs):
    """(serialized bytes, us per get/set/free, us per serialize/deserialize/free)."""
    v3 = unit.fmi == "3"
    get, put, free = (("getFMUState", "setFMUState", "freeFMUState") if v3 else
                      ("getFMUstate", "setFMUstate", "freeFMUstate"))
    serialize, deserialize = ("serializeFMUState", "deserializeFMUState") if v3 else \
        ("serializeFMUstate", "deSerializeFMUstate")
    slave = unit.slave
    state = getattr(slave, get)()
    data = bytes(getattr(slave, serialize)(state))
    rounds = {"get/set": [], "serialize": []}
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(pairs):
            saved = getattr(slave, get)()
            getattr(slave, put)(saved)
            getattr(slave, free)(saved)
        rounds["get/set"].append((time.perf_counter() - start) / pairs * 1e6)
        start = time.perf_counter()
        for _ in range(pairs):
            getattr(slave, free)(getattr(slave, deserialize)(bytes(getattr(slave, serialize)(state))))
        rounds["serialize"].append((time.perf_counter() - start) / pairs * 1e6)
    getattr(slave, free)(state)
    return len(data), statistics.median(rounds["get/set"]), statistics.median(rounds["serialize"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=2000)
    args = parser.parse_args()
    if args.pairs < 1:
        parser.error(f"--pairs must be at least 1, not {args.pairs}")
    print(host.describe())
    print("| FMU | FMI | serialized state | get + set + free | serialize + deserialize + free |\n|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench_fmu_state_") as scratch:
        for fmi in ("2", "3"):
            built = build_fmus.build_all(scratch, MODELS, log=lambda line: None, fmi=fmi)
            for model in MODELS:
                unit = Unit(built[model], model.lower())
                unit.start()
                for k in range(10):
                    unit.step(k)
                size, pair, serialized = measure(unit, args.pairs)
                unit.slave.freeInstance()
                print(f"| {model} | {fmi}.0 | {size} B | {pair:.1f} us | {serialized:.1f} us |", flush=True)


if __name__ == "__main__":
    main()
