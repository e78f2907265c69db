"""Separate-process benchmark (not a test): what it costs to run each instance in a worker process
of its own (GANTRY_CRANE_FMUS_SEPARATE_PROCESS=1) beside running it in the host's process, in one
run, side by side.

    pip install -e '.[test]'
    python bench/separate_process.py [--calls 20000] [--repeats 5]

1. the round trip of an empty call (fmi2GetReal of no variable, through ctypes on the FMU's own
   binary: the layer, then pythonfmu and the model's get_real);
2. E1's six calls per step through fmpy, as the master makes them: the plant's states got, the
   controller's inputs set, its force got, the plant's set, and the two doSteps;
3. the whole of E1 through the master (crane-cosim's engine, in this process), 4000 steps;
4. two plant instances stepped from two threads of this process at once, against one after the
   other: wall time and the CPU time of this process and of its workers.

Medians of --repeats rounds; the figures belong to the machine that measured them (its load
included: run it on an idle machine).
"""
import argparse
import ctypes
import os
import resource
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import build_fmus  # noqa: E402
from cosim import scenario  # noqa: E402
from cosim.engine.master import Master  # noqa: E402
from cosim.paper import project_fmus  # noqa: E402
from fmi_instance import Unit  # noqa: E402
from test_fmu_state import HALF, run  # noqa: E402

VARIABLE = "GANTRY_CRANE_FMUS_SEPARATE_PROCESS"
WAYS = (("in the host's process", "0"), ("each in a worker process", "1"))


def _median(function, repeats):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def empty_call(fmus, calls, repeats):
    """[us] of one fmi2GetReal of no variable."""
    unit = Unit(fmus["CranePlant"], "plant")
    unit.start()
    get_real = unit.slave.dll.fmi2GetReal
    get_real.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    component, refs, values = unit.slave.component, (ctypes.c_uint * 1)(), (ctypes.c_double * 1)()

    def calls_():
        for _ in range(calls):
            get_real(component, refs, 0, values)
    seconds = _median(calls_, repeats)
    unit.slave.freeInstance()
    return seconds / calls * 1e6


def e1_steps(fmus, repeats):
    """[us] of one E1 step: the plant and the controller through fmpy, Gauss-Seidel."""
    pair = [Unit(fmus[m], m.lower()) for m in ("CranePlant", "CraneController")]
    for unit in pair:
        unit.start()
    steps = 2 * HALF
    seconds = _median(lambda: run(*pair, 0, steps, "gauss-seidel"), 1)
    for unit in pair:
        unit.slave.freeInstance()
    return seconds / steps * 1e6


def e1_master(repeats):
    """[s] of E1 through the master, instantiation and freeing included."""
    def once():
        system = scenario.load("e1-proposed", project_fmus.resolver(log=lambda line: None))
        Master(system).run(lambda time, values: None)
    return _median(once, repeats)


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def two_threads(fmus, steps):
    """{"sequential"|"threads": (wall [s], this process's CPU [s], the workers' CPU [s])}."""
    figures = {}
    for how in ("sequential", "threads"):
        units = [Unit(fmus["CranePlant"], f"plant{i}") for i in range(2)]
        for unit in units:
            unit.start()

        def stepping(unit):
            for k in range(steps):
                unit.set(F_a=2.5)
                unit.step(k)
        own, workers, started = time.process_time(), _children_cpu(), time.perf_counter()
        if how == "sequential":
            for unit in units:
                stepping(unit)
        else:
            threads = [threading.Thread(target=stepping, args=(unit,)) for unit in units]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
        wall = time.perf_counter() - started
        own = time.process_time() - own
        for unit in units:
            unit.slave.freeInstance()  # reaps the workers, whose CPU time then counts
        figures[how] = (wall, own, _children_cpu() - workers)
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=20000, help="empty calls per round (default 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="rounds (default 5)")
    parser.add_argument("--steps", type=int, default=4000, help="steps of each instance in section 4 (default 4000)")
    args = parser.parse_args()
    if min(args.calls, args.repeats, args.steps) < 1:
        parser.error("--calls, --repeats and --steps must be at least 1")
    with tempfile.TemporaryDirectory() as scratch:
        fmus = build_fmus.build_all(Path(scratch), ("CranePlant", "CraneController"), log=lambda line: None)
        results = {}
        for name, value in WAYS:
            os.environ[VARIABLE] = value
            print(f"measuring: {name}", file=sys.stderr, flush=True)
            results[value] = (empty_call(fmus, args.calls, args.repeats), e1_steps(fmus, args.repeats),
                              e1_master(args.repeats), two_threads(fmus, args.steps))
    inside, apart = results["0"], results["1"]
    print(f"# Separate-process benchmark ({os.cpu_count()} cores)\n")
    print("| figure | in the host's process | each instance in a worker process | ratio |")
    print("|---|---|---|---|")
    rows = (("1. empty call (fmi2GetReal, nvr = 0) [us]", 0, "{:.2f}"),
            ("2. E1 step through fmpy, six calls [us]", 1, "{:.1f}"),
            ("3. E1 through the master, 4000 steps, whole run [s]", 2, "{:.3f}"))
    for label, index, form in rows:
        print(f"| {label} | {form.format(inside[index])} | {form.format(apart[index])} | "
              f"{apart[index] / inside[index]:.2f} |")
    print(f"\n4. two instances, {args.steps} steps each: wall [s], this process's CPU [s], the workers' CPU [s]\n")
    print("| way | one after the other | from two threads at once | wall ratio |")
    print("|---|---|---|---|")
    for name, value in WAYS:
        figures = results[value][3]
        cells = [" / ".join(f"{x:.2f}" for x in figures[how]) for how in ("sequential", "threads")]
        print(f"| {name} | {cells[0]} | {cells[1]} | {figures['threads'][0] / figures['sequential'][0]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
