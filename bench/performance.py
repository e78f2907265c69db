"""Performance benchmark (not a test): what a 20 s crane run costs, and where the time goes.

    pip install -e '.[test]'          # libcosimpy and scipy, as for the tests
    python bench/performance.py [--repeats 7] [--memory-runs 200] [--before REF]

1. The e1-proposed closed loop (20 s at 5 ms) five ways: (a) plain Python over the project's
   own law and plant functions with the plant's integrator settings, no FMI; (b) the master
   with the two FMUs, Gauss-Seidel; (c) the master, Jacobi; (d) libcosim on the SSP that
   export-ssp writes; (e) fmpy's SSP runner on the same SSP. Median, min and max of the wall
   time over the repeats, and the ratio of each median to (a)'s.
2. The latency of each doStep call of the controller and of the plant through fmpy's
   FMU2Slave in the same loop, and through FMU3Slave with their FMI 3.0 twins: p50, p99, max.
3. The peak memory of one run and the resident memory over consecutive runs in one process.
4. The trajectories of (b) with the sources at REF (before the speed-ups) and now.
5. The master's own cost per step on a cheap C FMU (tests/all_types without its Strings: each
   output a product, a sum or a negation of its input; every output recorded at every 1 ms step): crane-cosim's master with its CSV recording (the
   compiled core, and its Python loop), fmpy's ``simulate_fmu`` and libcosim on an SSP of the
   same FMU, each as the time of 2N steps minus that of N (start-up cancels), and the ratio of
   each to ours. ``--only 5`` runs this section alone.
6. The FMU tax (issue 39's target): E1 (b) against (a), with the FMI 2.0 FMUs and with their
   FMI 3.0 twins, the three ways in turn in each repeat, and each median's ratio to (a)'s.
   ``--only 6`` runs this section alone.
7. A long run's whole command: ``crane-cosim run`` of the same cheap C FMU (its SSP) for 400,000
   steps of 1 ms, per step, against the master's own cost per step measured as in section 5; its
   CPU time, and the cost of its steps beyond the command's start (400,000 against 200,000).
   ``--only 7`` runs this section alone.

Prints the tables and writes them to bench/RESULTS.md with the machine and the versions. The
figures belong to the machine that measured them, so RESULTS.md is not committed.
"""
import argparse
import ctypes
import importlib.metadata
import json
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import tracemalloc
from datetime import datetime, timezone
from io import BytesIO
from pathlib import Path

import numpy as np

import host

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from cosim.paper import project_fmus
from cosim import scenario, ssp  # noqa: E402
from cosim.engine.master import Master  # noqa: E402
from crane import parameters  # noqa: E402
from crane.closed_loop import proposed_loop  # noqa: E402
from fmu_plant.crane_plant import MAX_SUBSTEPS  # noqa: E402

SCENARIO = "e1-proposed"
#: the last commit before the speed-ups of issue 6: what "before" means in section 4
BEFORE = "795afad"
STATES = ("x", "x_dot", "theta", "theta_dot")
LIBCOSIM_RUN = ROOT / "tests" / "libcosim_run.py"


def _system():
    return scenario.load(SCENARIO, project_fmus.resolve)


def _seconds(function):
    started = time.perf_counter()
    result = function()
    return time.perf_counter() - started, result


def _recorded_run(system, algorithm):
    """One master run; returns the plant's states at every point as an array."""
    rows = []
    master = Master(system, algorithm)
    columns = master.columns()
    master.run(lambda t, values: rows.append(values))
    index = [columns.index(f"plant.{name}") for name in STATES]
    return np.array(rows)[:, index]


def _plain(system):
    steps = int(round(system.stop_time / system.step))
    states, _ = proposed_loop(parameters.TESTBED, parameters.PROPOSED_TESTBED_GAINS, 0.6, steps, system.step,
                              1e-10, MAX_SUBSTEPS)
    return np.array(states)


def _libcosim(archive, stop_time):
    done = subprocess.run([sys.executable, str(LIBCOSIM_RUN), str(archive), str(stop_time),
                           *(f"plant.{name}" for name in STATES)], capture_output=True, text=True, check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    seconds = out["seconds"]["setup"] + out["seconds"]["simulate"]
    steps = np.array(out["plant.x"]["steps"])
    trajectory = np.zeros((steps.max() + 1, len(STATES)))  # the rest state at t_0, which it does not observe
    trajectory[steps] = np.column_stack([out[f"plant.{name}"]["values"] for name in STATES])
    return seconds, trajectory


def _fmpy_ssp(archive, stop_time, step):
    from fmpy.ssp.simulation import simulate_ssp
    result = simulate_ssp(str(archive), stop_time=stop_time, step_size=step)
    # fmpy records each row after the step from t; shift by one point to compare at t_k
    return np.vstack([np.zeros(len(STATES)), np.column_stack([result[f"plant.{n}"] for n in STATES])])


def _c_host(scratch):
    """tests/c_importer/host.c compiled, and its E1 loop as a function of the number of steps:
    the FMUs' own cost, with a master in C around them."""
    import shutil
    from fmpy import extract, read_model_description
    import fmpy
    compiler = shutil.which("cc") or shutil.which("gcc")
    path = scratch / "host"
    subprocess.run([compiler, "-O2", f"-I{Path(fmpy.__file__).parent / 'c-code'}", "-o", str(path),
                    str(ROOT / "tests" / "c_importer" / "host.c"), "-ldl", "-lpthread"], check=True)
    system = _system()
    sources = {name: system.components[name].source for name in ("plant", "controller")}
    folders = {name: extract(source) for name, source in sources.items()}
    descriptions = {name: read_model_description(source) for name, source in sources.items()}
    vr = {name: {v.name: v.valueReference for v in d.modelVariables} for name, d in descriptions.items()}
    environment = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")}

    def run(steps):
        arguments = [str(path), "loop", str(steps), repr(system.step),
                     folders["plant"], "CranePlant", descriptions["plant"].guid,
                     folders["controller"], "CraneController", descriptions["controller"].guid,
                     *(str(vr["plant"][n]) for n in STATES), *(str(vr["controller"][n]) for n in STATES),
                     str(vr["controller"]["F_a"]), str(vr["plant"]["F_a"])]
        started = time.perf_counter()
        subprocess.run(arguments, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment)
        return time.perf_counter() - started
    return run


def closed_loop(repeats, scratch, parts):
    """Section 1: {way: (times [s], trajectory)}, and the parts of (b)'s time, measured in turn
    with the ways so that a slow spell of the machine hits every figure alike."""
    system = _system()
    archive = ssp.write(Master(system), scratch / "e1.ssp")
    ways = {
        "(a) plain Python, no FMI": lambda: _seconds(lambda: _plain(system)),
        "(b) master, Gauss-Seidel": lambda: _seconds(lambda: _recorded_run(system, "gauss-seidel")),
        "(c) master, Jacobi": lambda: _seconds(lambda: _recorded_run(system, "jacobi")),
        "(d) libcosim on the SSP": lambda: _libcosim(archive, system.stop_time),
        "(e) fmpy's SSP runner": lambda: _seconds(lambda: _fmpy_ssp(archive, system.stop_time, system.step)),
    }
    ways.update({name: (lambda part=part: _seconds(part)) for name, part in parts.items()})
    found = {name: ([], None) for name in ways}
    for k in range(repeats):
        for name, way in ways.items():
            seconds, trajectory = way()
            found[name] = (found[name][0] + [seconds], trajectory)
        print(f"  closed loop: repeat {k + 1} of {repeats} done", file=sys.stderr)
    return ({name: found.pop(name) for name in list(found) if name not in parts},
            {name: statistics.median(found[name][0]) for name in parts})


def _long_run_section(say, repeats, scratch, steps=400_000, h=0.001):
    """Section 7: a long run's whole command (`crane-cosim run` of the cheap C FMU's SSP, startup,
    results.csv, metrics and plot.png included) per step, against the master's own cost per step
    (section 5's way, measured here too); and what the command's steps cost beyond its start (the
    command of ``steps`` against that of half as many), and its CPU time (plot.png is drawn in a
    process of its own beside the run)."""
    import resource
    fmu = _cheap_fmu(scratch)
    archive = ssp.write(Master(_cheap_system(fmu, 1000, h)), scratch / "long.ssp", log=lambda line: None)

    def command(n):
        """(wall time, CPU time of the command and its children) [s] of the command for n steps."""
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--system", str(archive), "--stop-time",
                        repr(n * h), "--step", repr(h), "--out", str(scratch / "long")], check=True, capture_output=True)
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    def master_cost():
        return (_ours_cheap(fmu, 2 * 5000, h, scratch / "own.csv") - _ours_cheap(fmu, 5000, h, scratch / "own.csv")) / 5000

    # the master's own cost measured right before and after each command: this machine's speed
    # drifts within minutes, and a ratio of figures taken minutes apart shows the drift
    whole, half, cpu, own, ratios = [], [], [], [], []
    for k in range(repeats):
        before = master_cost()
        wall, used = command(steps)
        after = master_cost()
        whole.append(wall / steps)
        cpu.append(used / steps)
        own.extend((before, after))
        ratios.append(wall / steps / ((before + after) / 2))
        half.append(command(steps // 2)[0])
        print(f"  long run: repeat {k + 1} of {repeats} done", file=sys.stderr)
    master = statistics.median(own)
    ratio = statistics.median(ratios)
    beyond = (statistics.median(whole) * steps - statistics.median(half)) / (steps - steps // 2)
    say(f"## 7. A long run's whole command: crane-cosim run of tests/all_types (C) for {steps} steps of "
        f"{h * 1e3:g} ms, medians of {repeats}")
    say()
    say("| | per step [us] | / the master's own |")
    say("|---|---|---|")
    say(f"| the whole command (start, run, results.csv, metrics, plot.png), wall | {statistics.median(whole) * 1e6:.2f} | "
        f"{statistics.median(whole) / master:.2f} |")
    say(f"| the whole command, CPU of all its processes | {statistics.median(cpu) * 1e6:.2f} | "
        f"{statistics.median(cpu) / master:.2f} |")
    say(f"| the command's steps beyond its start ({steps // 2} to {steps} steps), wall | {beyond * 1e6:.2f} | "
        f"{beyond / master:.2f} |")
    say(f"| the master's own cost (section 5's crane-cosim way) | {master * 1e6:.2f} | 1.00 |")
    say()
    say(f"Ratio (the median of each repeat's command over the master's own cost around it) {ratio:.2f}, "
        f"{min(ratios):.2f} to {max(ratios):.2f}; target <= 1.5: {'yes' if ratio <= 1.5 else 'no'}. The start "
        f"(Python, imports, the FMU, the figure's drawing) is {(statistics.median(whole) * steps - beyond * steps):.2f} s.")
    say()


def _fmu_tax_section(say, repeats):
    """Section 6: what being an FMU costs E1, FMI 2.0 and the FMI 3.0 twins side by side: (a)
    plain Python against (b) the master with the two FMUs, Gauss-Seidel, in turn in each repeat."""
    systems = {fmi: scenario.load(SCENARIO, project_fmus.resolver(fmi=fmi, log=lambda line: None)) for fmi in ("2", "3")}
    steps = int(round(systems["2"].stop_time / systems["2"].step))
    ways = {"(a) plain Python, no FMI": lambda: _plain(systems["2"]),
            "(b) master, FMI 2.0 FMUs": lambda: _recorded_run(systems["2"], "gauss-seidel"),
            "(b) master, FMI 3.0 twins": lambda: _recorded_run(systems["3"], "gauss-seidel")}
    times = {name: [] for name in ways}
    for k in range(repeats):
        for name, way in ways.items():
            times[name].append(_seconds(way)[0])
        print(f"  FMU tax: repeat {k + 1} of {repeats} done", file=sys.stderr)
    base = statistics.median(times["(a) plain Python, no FMI"])
    say(f"## 6. The FMU tax: {SCENARIO}, {steps} steps, {repeats} runs of each way in turn")
    say()
    say("| way | median per step [us] | min per step [us] | median / (a) | target <= 1.3 |")
    say("|---|---|---|---|---|")
    for name, found in times.items():
        ratio = statistics.median(found) / base
        target = "-" if name.startswith("(a)") else "yes" if ratio <= 1.3 else "no"
        say(f"| {name} | {statistics.median(found) / steps * 1e6:.1f} | {min(found) / steps * 1e6:.1f} | "
            f"{ratio:.2f} | {target} |")
    say()


def _median_seconds(function, repeats):
    return statistics.median(_seconds(function)[0] for _ in range(repeats))


def parts_of_the_run(steps):
    """Where (b)'s time goes: the parts that can be run apart, as functions of no argument, and
    the time of one call through the FMI boundary that does nothing [s] (median)."""
    from fmu_controller.crane_controller import CraneController
    from fmu_framework.fmi2 import Fmi2Slave
    from fmu_framework.model import fmu_class
    from fmu_plant.crane_plant import CranePlant
    from crane.integrate import advance
    from crane.plant import state_derivative
    system = _system()
    p, h = parameters.TESTBED, system.step
    _, forces = proposed_loop(p, parameters.PROPOSED_TESTBED_GAINS, 0.6, steps, h, 1e-10, MAX_SUBSTEPS)
    args = (p["M"], p["m"], p["l"], p["g"], p["F_r0"], p["epsilon"], p["k_r"])

    def physics():
        y = (0.0, 0.0, 0.0, 0.0)
        for F_a in forces:
            y = advance(lambda z: state_derivative(z, F_a, *args), y, h, 1e-10, 1e-10, MAX_SUBSTEPS)[0]

    def model_classes():
        """The master's Gauss-Seidel sequence of calls on the model classes, no FMI between."""
        plant, controller = (fmu_class(CranePlant, Fmi2Slave)(instance_name="plant"),
                             fmu_class(CraneController, Fmi2Slave)(instance_name="controller"))
        vr = [{v.name: r for r, v in model._by_reference.items()} for model in (plant, controller)]
        measured, into_controller = [vr[0][n] for n in (*STATES, "F_r")], [vr[1][n] for n in STATES]
        F_a_controller, F_a_plant = [vr[1]["F_a"], vr[1]["F"]], [vr[0]["F_a"]]
        controller.set_real([vr[1]["x_d"]], [0.6])
        for model in (plant, controller):
            model.enter_initialization_mode()
            model.exit_initialization_mode()
        for k in range(steps):
            controller.set_real(into_controller, plant.get_real(measured)[:4])
            plant.set_real(F_a_plant, controller.get_real(F_a_controller)[:1])
            controller.do_step(k * h, h)
            plant.do_step(k * h, h)

    sys.path.insert(0, str(ROOT / "tests"))
    from fmi_instance import Instance
    from cosim.engine.exchange import _array_call
    boundary = []
    for name in ("plant", "controller"):
        instance = Instance(system.components[name].source, name)
        get_real = _array_call(ctypes.c_double, "2.0")(("fmi2GetReal", instance.slave.dll))
        refs, values = (ctypes.c_uint * 1)(), (ctypes.c_double * 1)()
        calls = 20000

        def empty_calls():
            for _ in range(calls):
                get_real(instance.slave.component, refs, 0, values)
        boundary.append(_median_seconds(empty_calls, 5) / calls)
        instance.slave.freeInstance()
    return {"physics": physics, "model classes": model_classes}, statistics.mean(boundary)


class _Loop:
    """E1 driven through fmpy's FMU2Slave or FMU3Slave calls, timing every doStep (section 2)."""

    def __init__(self, system, fmi="2"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        self.fmi = fmi
        self.instances, self.vr = {}, {}
        for name in ("plant", "controller"):
            source = system.components[name].source
            if fmi == "3":
                source = project_fmus.resolve(Path(source).stem, fmi="3", log=lambda line: None)
            description = read_model_description(source)
            kind = FMU2Slave if fmi == "2" else FMU3Slave
            self.instances[name] = kind(guid=description.guid, unzipDirectory=extract(source), instanceName=name,
                                        modelIdentifier=description.coSimulation.modelIdentifier)
            self.instances[name].instantiate()
            self.vr[name] = {v.name: v.valueReference for v in description.modelVariables}

    def run(self, steps, h):
        plant, controller = self.instances["plant"], self.instances["controller"]
        get, set_ = ("getReal", "setReal") if self.fmi == "2" else ("getFloat64", "setFloat64")
        for instance in (plant, controller):
            if self.fmi == "2":
                instance.setupExperiment(startTime=0.0)
            instance.enterInitializationMode()
            instance.exitInitializationMode()
        measured = [self.vr["plant"][n] for n in STATES]
        into_controller = [self.vr["controller"][n] for n in STATES]
        F_a_controller, F_a_plant = [self.vr["controller"]["F_a"]], [self.vr["plant"]["F_a"]]
        getattr(controller, set_)([self.vr["controller"]["x_d"]], [0.6])
        times = {"controller": [], "plant": []}
        clock = time.perf_counter_ns
        for k in range(steps):
            t = k * h
            getattr(controller, set_)(into_controller, getattr(plant, get)(measured))
            getattr(plant, set_)(F_a_plant, getattr(controller, get)(F_a_controller))
            for name, instance in (("controller", controller), ("plant", plant)):
                started = clock()
                instance.doStep(t, h)
                times[name].append(clock() - started)
        for instance in (plant, controller):
            instance.terminate()
            instance.freeInstance()
        return times


def call_latency(fmi="2"):
    """{FMU: doStep times [ns]} of E1 through fmpy with the FMUs of FMI version ``fmi``."""
    system = _system()
    steps = int(round(system.stop_time / system.step))
    return _Loop(system, fmi).run(steps, system.step)


def _rss():
    """Resident memory of this process [bytes] (Linux /proc)."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def memory_worker(runs):
    """Section 3, in a process of its own: JSON with tracemalloc's peak of one run and the
    resident memory after each run."""
    system = _system()
    _recorded_run(system, "gauss-seidel")  # imports, first loads
    tracemalloc.start()
    _recorded_run(system, "gauss-seidel")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = []
    for k in range(runs):
        _recorded_run(system, "gauss-seidel")
        rss.append(_rss())
        if (k + 1) % 20 == 0:
            print(f"  memory: run {k + 1} of {runs}", file=sys.stderr)
    print(json.dumps({"python_peak": peak, "rss": rss}))


def memory(runs):
    done = subprocess.run([sys.executable, __file__, "--memory-worker", str(runs)], stdout=subprocess.PIPE,
                          text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _run_tree(tree, out):
    """crane-cosim run of the scenario with the sources in ``tree``; returns results.csv as an array."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    subprocess.run([sys.executable, "-m", "cosim.cli", "run", SCENARIO, "--out", str(out)], cwd=tree, env=env,
                   check=True, stdout=subprocess.DEVNULL)
    return np.genfromtxt(out / "results.csv", delimiter=",", names=True, deletechars="", dtype=float)


def before_after(reference, scratch):
    """Section 4: the largest difference of any recorded column between REF and now."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", reference], capture_output=True, check=True).stdout
    tree = scratch / "before"
    with tarfile.open(fileobj=BytesIO(archive)) as files:
        files.extractall(tree, filter="data")
    before = _run_tree(tree, scratch / "run-before")
    now = _run_tree(ROOT, scratch / "run-now")
    columns = [c for c in before.dtype.names if c in now.dtype.names]
    return max(float(np.max(np.abs(before[c] - now[c]))) for c in columns), len(columns), len(before)


def _cheap_fmu(scratch):
    """tests/all_types compiled without its Strings: an FMU whose own cost per step is next to nothing."""
    sys.path.insert(0, str(ROOT / "tests"))
    from c_fmus import all_types_without_strings
    return all_types_without_strings(scratch)


def _cheap_system(fmu, steps, h):
    from cosim.system import Component, System
    return System("cheap", {"a": Component("a", str(fmu), {"real_in": 1.0})}, stop_time=steps * h, step=h)


def _ours_cheap(fmu, steps, h, out, compiled=True):
    """What crane-cosim run does per step: the master, every output recorded into results.csv."""
    from cosim.engine.recording import CsvRecorder
    started = time.perf_counter()
    master = Master(_cheap_system(fmu, steps, h))
    with CsvRecorder(out, master.columns()) as recorder:
        master.run(recorder, compiled=compiled)
    return time.perf_counter() - started


def _fmpy_cheap(fmu, steps, h):
    from fmpy import simulate_fmu
    started = time.perf_counter()
    simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=steps * h, step_size=h, output_interval=h,
                 start_values={"real_in": 1.0})
    return time.perf_counter() - started


def _libcosim_cheap(archive, steps, h):
    """libcosim's own setup and simulation (its process's start excluded), observing the position."""
    done = subprocess.run([sys.executable, str(LIBCOSIM_RUN), str(archive), str(steps * h), "a.real_out",
                           "--step", str(h)], capture_output=True, text=True, check=True)
    seconds = json.loads(done.stdout.strip().splitlines()[-1])["seconds"]
    return seconds["setup"] + seconds["simulate"]


def master_cost(repeats, scratch, steps=5000, h=0.001):
    """Section 5: {way: per-step cost [s]} (medians of (T(2N) - T(N)) / N over the repeats)."""
    fmu = _cheap_fmu(scratch)
    archive = ssp.write(Master(_cheap_system(fmu, 1000, h)), scratch / "cheap.ssp", log=lambda line: None)
    ways = {"crane-cosim (master and results.csv)": lambda n: _ours_cheap(fmu, n, h, scratch / "cheap.csv"),
            "crane-cosim, its Python loop (compiled=False)": lambda n: _ours_cheap(fmu, n, h, scratch / "cheap.csv",
                                                                                 False),
            "fmpy simulate_fmu": lambda n: _fmpy_cheap(fmu, n, h),
            "libcosim (libcosimpy), SSP of the FMU": lambda n: _libcosim_cheap(archive, n, h)}
    found = {name: [] for name in ways}
    for k in range(repeats):
        for name, way in ways.items():
            found[name].append((way(2 * steps) - way(steps)) / steps)
        print(f"  master cost: repeat {k + 1} of {repeats} done", file=sys.stderr)
    return {name: statistics.median(values) for name, values in found.items()}, steps, h


def _percentile(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, int(np.ceil(q / 100 * len(ordered))) - 1))]


def _machine():
    cpu = host.cpu()
    versions = {"python": platform.python_version()}
    for package in ("gantry-crane-fmus", "fmpy", "pythonfmu", "numpy", "libcosimpy"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return cpu, os.cpu_count(), versions


def _master_cost_section(say, repeats, scratch):
    costs, steps, h = master_cost(repeats, scratch)
    ours = costs["crane-cosim (master and results.csv)"]
    say(f"## 5. The master's own cost per step: tests/all_types without its Strings (C), {h * 1e3:g} ms steps, "
        "every output recorded")
    say()
    say(f"(T({2 * steps} steps) - T({steps} steps)) / {steps}, median of {repeats}; the FMU's own work is next "
        "to nothing, so this is each master's cost.")
    say()
    say("| master | per step [us] | ours / it |")
    say("|---|---|---|")
    for name, seconds in costs.items():
        say(f"| {name} | {seconds * 1e6:.2f} | {ours / seconds:.2f} |")
    say()
    say("| target | measured | met |")
    say("|---|---|---|")
    fmpy = costs["fmpy simulate_fmu"]
    say(f"| ours <= 3 us per step | {ours * 1e6:.2f} us | {'yes' if ours <= 3e-6 else 'no'} |")
    say(f"| ours <= fmpy's simulate_fmu | {ours * 1e6:.2f} vs {fmpy * 1e6:.2f} us | {'yes' if ours <= fmpy else 'no'} |")
    say()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="runs of each way (default 7; at least 5)")
    parser.add_argument("--memory-runs", type=int, default=200, help="consecutive runs for the memory figure")
    parser.add_argument("--before", default=BEFORE, help="git revision of the sources before the speed-ups")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "RESULTS.md")
    parser.add_argument("--memory-worker", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--only", choices=("5", "6", "7"), help="run section 5, 6 or 7 alone")
    args = parser.parse_args()
    if args.memory_worker is not None:
        return memory_worker(args.memory_worker)
    if args.repeats < 5:
        parser.error(f"--repeats {args.repeats}: the figures are medians of at least 5 runs")

    lines = []

    def say(line=""):
        print(line)
        lines.append(line)

    cpu, cores, versions = _machine()
    say("# Performance benchmark")
    say()
    say(f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; {cpu}, {cores} cores; "
        + ", ".join(f"{k} {v}" for k, v in versions.items()))
    say(f"Command: python bench/{Path(__file__).name} " + " ".join(sys.argv[1:]))
    say()
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        if args.only:
            sections = {"5": _master_cost_section, "6": lambda say, repeats, _: _fmu_tax_section(say, repeats),
                        "7": _long_run_section}
            sections[args.only](say, args.repeats, scratch)
            args.out.write_text("\n".join(lines) + "\n")
            return 0
        system = _system()
        steps = int(round(system.stop_time / system.step))
        parts, empty_call = parts_of_the_run(steps)
        ways, parts = closed_loop(args.repeats, scratch, parts)
        say(f"## 1. {SCENARIO}, {steps} steps of 5 ms, {args.repeats} runs each")
        say()
        say("| way | median [s] | min [s] | max [s] | per step [us] | median / (a) | max difference of the states from (b) or (c) |")
        say("|---|---|---|---|---|---|---|")
        base = statistics.median(ways["(a) plain Python, no FMI"][0])
        reference = {"(a)": "(b)", "(b)": "(a)", "(c)": "(d)", "(d)": "(c)", "(e)": "(c)"}
        medians = {}
        for name, (times, trajectory) in ways.items():
            key = name[:3]
            other = next(v[1] for n, v in ways.items() if n.startswith(reference[key]))
            length = min(len(trajectory), len(other))
            difference = float(np.max(np.abs(trajectory[:length] - other[:length])))
            medians[key] = statistics.median(times)
            say(f"| {name} | {medians[key]:.3f} | {min(times):.3f} | {max(times):.3f} | "
                f"{medians[key] / steps * 1e6:.0f} | {medians[key] / base:.2f} | {difference:.1e} vs {reference[key]} |")
        say()
        host = _c_host(scratch)
        in_c = statistics.median((host(2 * steps) - host(steps)) for _ in range(args.repeats)) / steps
        fmus = parts["model classes"] - parts["physics"]
        master = medians["(b)"] / steps - in_c
        say()
        say("Where (b)'s time goes, per step (medians). The FMUs' own cost is that of the same loop in a C host "
            "(tests/c_importer/host.c: dlopen and the FMI calls, 2N steps minus N); the master's part is (b) less it:")
        say()
        say("| part | per step [us] | share of (b) |")
        say("|---|---|---|")
        for label, seconds in (
                ("the plant's physics (advance over E1's forces, as in (a)), measured apart", parts["physics"] / steps),
                ("our FMU classes beyond the physics: checks, law, outputs (the same calls, in-process), measured apart",
                 fmus / steps),
                (f"the FMI boundary: an fmi2GetReal of no variable through ctypes, {empty_call * 1e6:.2f} us a call "
                 "(what the Python loop pays six times a step)", empty_call),
                ("the FMUs in a C host: their own cost, the FMI boundary included", in_c),
                ("the master: exchange, units, recording ((b) less the C host)", master)):
            say(f"| {label} | {seconds * 1e6:.1f} | {seconds / (medians['(b)'] / steps):.0%} |")
        say()
        say("(d) is libcosim's setup and simulation inside its own process, Python start excluded. (e) applies "
            "no SSP parameter bindings and sets every unconnected input to 0 at each step, so it runs E1 with "
            "x_d = 0: the crane stays at rest (hence the difference); its time is that run's.")
        say()
        say("| target | measured | met |")
        say("|---|---|---|")
        for label, value, limit, better in (
                ("(b) per step <= 45 us", medians["(b)"] / steps * 1e6, 45.0, "le"),
                ("the master's part of (b) <= 5 us a step", master * 1e6, 5.0, "le"),
                ("(b) / (a) <= 3", medians["(b)"] / base, 3.0, "le"),
                ("(d) / (b) >= 10", medians["(d)"] / medians["(b)"], 10.0, "ge"),
                ("(e) / (b) >= 3", medians["(e)"] / medians["(b)"], 3.0, "ge")):
            met = value <= limit if better == "le" else value >= limit
            say(f"| {label} | {value:.2f} | {'yes' if met else 'no'} |")
        say()

        latency = {fmi: call_latency(fmi) for fmi in ("2", "3")}
        say(f"## 2. doStep through fmpy, {steps} calls each, the FMI 2.0 FMUs and their FMI 3.0 twins")
        say()
        say("| FMU | FMI | p50 [us] | p99 [us] | max [us] | p50 / FMI 2.0's | target p99 <= 50 us |")
        say("|---|---|---|---|---|---|---|")
        for name in latency["2"]:
            for fmi, found in latency.items():
                p50, p99, top = (_percentile(found[name], q) / 1e3 for q in (50, 99, 100))
                ratio = p50 / (_percentile(latency["2"][name], 50) / 1e3)
                target = ("yes" if p99 <= 50 else "no") if name == "controller" else "-"
                say(f"| {name} | {fmi}.0 | {p50:.1f} | {p99:.1f} | {top:.1f} | {ratio:.2f} | {target} |")
        say()

        found = memory(args.memory_runs)
        rss = np.array(found["rss"]) / 2**20
        warm = min(20, len(rss) - 1)
        slope = np.polyfit(np.arange(warm, len(rss)), rss[warm:], 1)[0] * 1024 if len(rss) - warm > 1 else 0.0
        say(f"## 3. Memory, {args.memory_runs} consecutive runs of (b) in one process")
        say()
        say(f"- Python allocations at the peak of one run (tracemalloc): {found['python_peak'] / 2**20:.2f} MiB")
        say(f"- resident memory after run 1: {rss[0]:.1f} MiB, after run {warm + 1}: {rss[warm]:.1f} MiB, "
            f"after run {len(rss)}: {rss[-1]:.1f} MiB")
        say(f"- growth from run {warm + 1} on (least squares): {slope:.1f} KiB per run")
        say()

        say(f"## 4. Results before ({args.before}) and after the speed-ups")
        say()
        try:
            difference, columns, rows = before_after(args.before, scratch)
            verdict = "agree to 1e-12" if difference <= 1e-12 else "DIFFER by more than 1e-12"
            say(f"- crane-cosim run {SCENARIO}: {columns} columns x {rows} rows, largest difference "
                f"{difference:.1e}: {verdict}")
        except (subprocess.CalledProcessError, OSError) as error:
            say(f"- not measured: the sources at {args.before} could not be run ({error})")
        say()
        _master_cost_section(say, args.repeats, scratch)
        _fmu_tax_section(say, args.repeats)
        _long_run_section(say, args.repeats, scratch)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"written to {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
