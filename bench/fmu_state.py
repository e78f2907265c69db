"""FMU state benchmark (not a test): the size of each FMU's serialized state, and what a
get/set pair and a serialize/deserialize pair cost, through fmpy, FMI 2.0 and 3.0 side by side.

    pip install -e '.[test]'
    python bench/fmu_state.py [--pairs 2000] [--rounds 7]

It builds the FMUs into a temporary folder, initializes each, takes ten steps, then times
--pairs cycles of get, set and free (and of serialize and deserialize), every FMU once a round,
--rounds rounds in turn; it prints the median and the least of the rounds per pair in
microseconds, and the serialize pair once more with the FMU's functions called directly (what
fmpy's wrappers add apart). The figures belong to the machine that measured them.
"""
import argparse
import ctypes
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
    """One round of a unit: (us per get/set/free, us per serialize/deserialize/free)."""
    v3 = unit.fmi == "3"
    get, put, free = (("getFMUState", "setFMUState", "freeFMUState") if v3 else
                      ("getFMUstate", "setFMUstate", "freeFMUstate"))
    serialize, deserialize = ("serializeFMUState", "deserializeFMUState") if v3 else \
        ("serializeFMUstate", "deSerializeFMUstate")
    slave = unit.slave
    state = getattr(slave, get)()
    start = time.perf_counter()
    for _ in range(pairs):
        saved = getattr(slave, get)()
        getattr(slave, put)(saved)
        getattr(slave, free)(saved)
    pair = (time.perf_counter() - start) / pairs * 1e6
    start = time.perf_counter()
    for _ in range(pairs):
        getattr(slave, free)(getattr(slave, deserialize)(bytes(getattr(slave, serialize)(state))))
    serialized = (time.perf_counter() - start) / pairs * 1e6
    own = _own_serialize(unit, state, pairs)
    getattr(slave, free)(state)
    return pair, serialized, own


def _own_serialize(unit, state, pairs):
    """us per size + serialize + deserialize + free of ``state`` with the FMU's functions called
    through ctypes prototypes of their own and buffers made once: the FMU's cost without fmpy's
    wrappers (FMI 3.0's cast each buffer to a pointer, 2 us a cast)."""
    v3 = unit.fmi == "3"
    names = (("SerializedFMUStateSize", "SerializeFMUState", "DeserializeFMUState", "FreeFMUState") if v3 else
             ("SerializedFMUstateSize", "SerializeFMUstate", "DeSerializeFMUstate", "FreeFMUstate"))
    pointer, size_p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t)
    prototypes = (ctypes.CFUNCTYPE(ctypes.c_int, pointer, pointer, size_p),
                  ctypes.CFUNCTYPE(ctypes.c_int, pointer, pointer, ctypes.c_char_p, ctypes.c_size_t),
                  ctypes.CFUNCTYPE(ctypes.c_int, pointer, ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(pointer)),
                  ctypes.CFUNCTYPE(ctypes.c_int, pointer, ctypes.POINTER(pointer)))
    size_of, serialize, deserialize, free = (prototype((("fmi3" if v3 else "fmi2") + name, unit.slave.dll))
                                             for prototype, name in zip(prototypes, names))
    component, size, made = unit.slave.component, ctypes.c_size_t(), pointer()
    size_of(component, state, ctypes.byref(size))
    buffer, at_size, at_made = ctypes.create_string_buffer(size.value), ctypes.byref(size), ctypes.byref(made)
    start = time.perf_counter()
    for _ in range(pairs):
        size_of(component, state, at_size)
        serialize(component, state, buffer, size.value)
        deserialize(component, buffer, size.value, at_made)
        free(component, at_made)
    return (time.perf_counter() - start) / pairs * 1e6


def _size(unit):
    v3 = unit.fmi == "3"
    slave = unit.slave
    state = slave.getFMUState() if v3 else slave.getFMUstate()
    size = len(bytes(slave.serializeFMUState(state) if v3 else slave.serializeFMUstate(state)))
    (slave.freeFMUState if v3 else slave.freeFMUstate)(state)
    return size


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    if args.pairs < 1:
        parser.error(f"--pairs must be at least 1, not {args.pairs}")
    if args.rounds < 3:
        parser.error(f"--rounds must be at least 3 (the figures are medians and minima), not {args.rounds}")
    print(host.describe())
    with tempfile.TemporaryDirectory(prefix="bench_fmu_state_") as scratch:
        units = []
        for fmi in ("2", "3"):
            built = build_fmus.build_all(Path(scratch) / fmi, MODELS, log=lambda line: None, fmi=fmi)
            for model in MODELS:
                unit = Unit(built[model], model.lower())
                unit.start()
                for k in range(10):
                    unit.step(k)
                units.append((model, fmi, unit))
        # every unit once a round, the rounds in turn: a slow spell of the machine hits all alike
        found = {id(unit): [] for _, _, unit in units}
        for r in range(args.rounds):
            for _, _, unit in units:
                found[id(unit)].append(measure(unit, args.pairs))
            print(f"  round {r + 1} of {args.rounds} done", file=sys.stderr)
        print("| FMU | FMI | serialized state | get + set + free, median (min) | serialize + deserialize + free, "
              "median (min) | the same, the FMU's own (ctypes) |\n|---|---|---|---|---|---|")
        for model, fmi, unit in units:
            pairs, serialized, own = zip(*found[id(unit)])
            print(f"| {model} | {fmi}.0 | {_size(unit)} B | {statistics.median(pairs):.1f} us ({min(pairs):.1f}) | "
                  f"{statistics.median(serialized):.1f} us ({min(serialized):.1f}) | "
                  f"{statistics.median(own):.1f} us ({min(own):.1f}) |", flush=True)
            unit.slave.freeInstance()


if __name__ == "__main__":
    main()
