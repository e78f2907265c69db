"""``crane-cosim``: the command line over the cosim library (argument parsing only)."""
import argparse
import os
import sys
from pathlib import Path

import build_fmus
from fmu_framework import cache

from . import limits, scenario
from .commands.common import RESULTS, apply_overrides, checked, load_system, progress, results_folder, warn
from .commands.fmus import command_fmus, version
from .commands.studies import command_identify, command_montecarlo, command_sweep, command_tune
from .engine.master import ALGORITHMS
from .paper import drawing, project_fmus, runner
from .studies.study import StudyStopped
from .system import ConfigurationError
from .text import EscapingStream, shown

def command_list(args):
    for name in scenario.names():
        print(f"{name:18} {scenario.load(name).description}")
    return 0


def _real_time(args):
    """The real-time settings of ``run`` (False without --real-time); its options need it."""
    from .engine.realtime import RealTime
    given = [option for option, value in (("--on-overrun", args.on_overrun), ("--priority", args.priority),
                                          ("--cpu", args.cpu), ("--lock-memory", args.lock_memory))
             if value is not None and value is not False]
    if not args.real_time:
        if given:
            raise ConfigurationError([f"{', '.join(given)}: only with --real-time"])
        return False
    return RealTime(on_overrun=args.on_overrun or "warn", priority=args.priority, cpu=args.cpu,
                    lock_memory=args.lock_memory)


def command_run(args):
    real_time = _real_time(args)
    # one figure in this process: matplotlib is imported by a process of its own, beside the run
    plot = False if args.no_plot else drawing.Drawer()
    try:
        return _run(args, real_time, plot)
    finally:
        if plot:
            plot.cancel()  # nothing if it has drawn


def _run(args, real_time, plot):
    system, base_dir = load_system(args)
    apply_overrides(system, args, base_dir)
    out = args.out or results_folder(system.name, args.system or scenario.file(args.scenario))
    print(f"{system.name}: {system.description}")
    watcher = None
    if args.watch:
        from .view.watch import check_display
        check_display()  # before the run: a watcher that cannot open a window is said at once
        watcher = _start_watcher(out)

    try:
        summary = runner.run(system, out, args.algorithm, base_dir, progress=progress if sys.stderr.isatty() else None,
                             real_time=real_time, lenient=args.lenient, warn=warn, save_state=args.save_state,
                             from_state=args.from_state, plot=plot)
    except BaseException:
        if watcher is not None:  # the run did not end: nothing will tell the watcher
            watcher.terminate()
        raise
    if sys.stderr.isatty():
        print("\r" + " " * 12 + "\r", end="", file=sys.stderr)
    ended = (summary or {}).pop("ended", None)
    if ended:
        print(f"  {ended['component']} ended the simulation at t = {ended['time']:.6g} s (fmi2Terminated); the "
              "metrics are those of the rows up to there")
    if summary:
        for key, value in summary.items():
            print(f"  {key:14} {value:.6g}" if isinstance(value, float) else f"  {key:14} {value}")
    print(f"  results in {out}")
    return 0


def command_export_ssp(args):
    from . import ssp
    from .engine.master import Master
    system, base_dir = load_system(args)
    apply_overrides(system, args, base_dir)
    # FMI 3.0 FMUs are described in SSP 2.0's types; libcosim reads SSP 1.0's only, so FMI 2.0 stays there
    version = f"{args.ssp or ('2' if args.fmi == '3' else '1')}.0"
    master = checked(Master(system, base_dir=base_dir, lenient=args.lenient))
    path = ssp.write(master, args.output, version, project_fmus.signal_block, log=warn)
    print(f"{system.name}: wrote {path} (SSP {version})")
    return 0


def command_export_fmu(args):
    from .export import container
    from .engine.master import Master
    container.check_output(args.output, args.force)  # before anything is built or written
    system, base_dir = load_system(args)
    apply_overrides(system, args, base_dir)
    master = checked(Master(system, args.algorithm, base_dir, lenient=args.lenient))
    path = container.export(master, args.output, args.algorithm, args.force, fmi=args.fmi or "2",
                            self_contained=args.self_contained)
    print(f"{system.name}: wrote {path} ({args.algorithm}, step {system.step:g} s, stop time {system.stop_time:g} s)")
    return 0


def command_animate(args):
    from .view import animate, runs
    out = args.out or Path(args.runs[0]) / "animation.gif"
    animate.check(out, args.fps, args.speed)  # before anything is read or drawn
    loaded = [runs.load(folder, args.length) for folder in args.runs]
    frames = animate.write(loaded, out, args.fps, args.speed, progress=animate.progress_bar)
    print(f"wrote {out}: {frames} frames at {args.fps:g} fps, {len(loaded)} lane{'s' * (len(loaded) > 1)}, "
          f"{out.stat().st_size / 1e6:.2f} MB")
    return 0


def command_watch(args):
    from .view import watch
    rows = watch.watch(args.run, args.length, wait=args.wait, since=args.since)
    print(f"the run ended; {rows} rows drawn")
    return 0


def _start_watcher(out):
    """A ``crane-cosim watch`` process beside the run, following the run about to start in ``out``."""
    import subprocess
    import time
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "watch", str(out), "--since", repr(time.time())])


def command_report(args):
    from . import report
    _, claims = report.report(args.out or RESULTS / "report", config=args.config)
    failed = [claim["text"] for claim, _, holds in claims if not holds]
    print(f"{len(claims) - len(failed)} of {len(claims)} claims of the paper hold" +
          "".join(f"\n  does not hold: {text}" for text in failed))
    return 0


def _study_options(parser):
    parser.add_argument("--out", type=Path, help="the study's folder; an existing one is resumed")
    parser.add_argument("--workers", type=int, help="worker processes (default: the machine's cores)")
    parser.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS, or 'local' for a LocalCluster")
    parser.add_argument("--stop-time", type=float, metavar="T", help="stop time of every run [s]")


def _override_options(parser):
    """The options that change a system before it runs or is exported."""
    parser.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a start value")
    parser.add_argument("--set-file", action="append", metavar="identified.json",
                        help="set the parameters crane-cosim identify found (before any --set)")
    parser.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu", help="replace a component's FMU")
    parser.add_argument("--map", action="append", metavar="[COMPONENT=]MAP.json",
                        help="how our names translate to the swapped FMU's (see cosim/swap.py)")
    parser.add_argument("--stop-time", type=float, metavar="T", help="stop time [s]")
    parser.add_argument("--step", type=float, metavar="H", help="communication step [s] (default 0.005)")
    parser.add_argument("--lenient", action="store_true",
                        help="load FMUs whose model description fmpy's validation rejects, with a warning")
    parser.add_argument("--fmi", choices=("2", "3"),
                        help="the FMI version of the project's FMUs a scenario names (default 2; export-fmu: "
                             "also the container's)")


class _Version(argparse.Action):
    """--version as one line (argparse's own action wraps it to the terminal's width)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(version())
        parser.exit()


def main(argv=None):
    parser = argparse.ArgumentParser(prog="crane-cosim", description="Co-simulation of the gantry crane FMUs.")
    parser.add_argument("--version", action=_Version, nargs=0, help="the package's version, its FMI versions and exporters")
    parser.add_argument("--fmu-cache", type=Path, metavar="DIR",
                        help=f"the folder the project's FMUs are built into on first use (default: {cache.VARIABLE}, "
                             f"else {cache.folder()})")
    parser.add_argument("--limit", action="append", default=[], metavar="NAME=VALUE",
                        help="raise a limit on what a file may make the command do, for a file you trust "
                             f"(docs/security.md; the limits: {', '.join(limits.DEFAULTS)})")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the paper's scenarios").set_defaults(handler=command_list)
    run = commands.add_parser("run", help="run a scenario or an SSP system")
    run.add_argument("scenario", nargs="?", help="a scenario name (see 'list') or a scenario .toml file")
    run.add_argument("--system", help="an SSP system (.ssp archive or .ssd file) instead of a scenario")
    run.add_argument("--out", type=Path, help="output folder (default: results/SCENARIO)")
    _override_options(run)
    run.add_argument("--output-interval", type=float, metavar="DT",
                     help="time between recorded rows [s], a multiple of the step (default: every step)")
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    run.add_argument("--watch", action="store_true", help="follow the run in a window (crane-cosim watch) beside it")
    run.add_argument("--no-plot", action="store_true",
                     help="write no plot.png (batch runs: the plot costs more than a 20 s crane run)")
    run.add_argument("--save-state", metavar="T=FILE",
                     help="write every component's FMU state at time T [s] into FILE (docs/importing.md, FMU state)")
    run.add_argument("--from-state", metavar="FILE",
                     help="start the run from the FMU states in FILE (--save-state of the same system)")
    run.add_argument("--real-time", action="store_true", help="pace every step to the wall clock (hardware in the loop)")
    run.add_argument("--on-overrun", choices=("warn", "abort"),
                     help="in real time, what a step that starts late does (default warn)")
    run.add_argument("--priority", action="store_true",
                     help="in real time, run the loop in the real-time scheduling class (docs/real-time.md)")
    run.add_argument("--cpu", type=int, metavar="N", help="in real time, pin the run to core N (docs/real-time.md)")
    run.add_argument("--lock-memory", action="store_true",
                     help="in real time, lock the process's memory after set-up (docs/real-time.md)")
    run.set_defaults(handler=command_run)
    export = commands.add_parser("export-ssp", help="write a scenario as an SSP system (.ssp archive or .ssd)")
    export.add_argument("scenario", nargs="?", help="a scenario name or .toml file")
    export.add_argument("output", type=Path, help="OUT.ssp (FMUs inside) or OUT.ssd")
    export.add_argument("--system", help=argparse.SUPPRESS)
    _override_options(export)
    export.add_argument("--output-interval", type=float, metavar="DT")
    export.add_argument("--ssp", choices=("1", "2"),
                        help="the SSP version to write (default 1; 2 with --fmi 3: FMI 3.0's types)")
    export.set_defaults(handler=command_export_ssp)
    packed = commands.add_parser("export-fmu", help="write a scenario's closed loop as one FMI 2.0 co-simulation FMU")
    packed.add_argument("scenario", nargs="?", help="a scenario name or .toml file")
    packed.add_argument("output", type=Path, help="OUT.fmu")
    packed.add_argument("--system", help="an SSP system (.ssp archive or .ssd file) instead of a scenario")
    _override_options(packed)
    packed.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel",
                        help="the schedule inside: sequential, equal to run's gauss-seidel (default), or jacobi")
    packed.add_argument("--force", action="store_true", help="overwrite OUT.fmu if it exists")
    packed.add_argument("--self-contained", action="store_true",
                        help="embed the project's FMUs with one packed Python runtime for all: the FMU then needs no "
                             "Python on the target machine (docs/importing.md)")
    packed.set_defaults(handler=command_export_fmu, output_interval=None)
    fitting = commands.add_parser("identify", help="fit plant parameters to a recorded run (force, x, theta)")
    fitting.add_argument("recording", help="a CSV file: a run's results.csv or a testbed's log (SI units)")
    fitting.add_argument("--plant", help="the plant: a model of this project or an FMU file (default CranePlant, "
                         "or the --scenario's plant)")
    fitting.add_argument("--scenario", metavar="NAME_OR_FILE",
                         help="take the plant's parameters from a scenario: the fitted ones as starts, the others as "
                              "they are there")
    fitting.add_argument("--params", required=True, metavar="plant.A,plant.B", help="the parameters to fit")
    fitting.add_argument("--fixed", action="append", metavar="plant.PARAM=VALUE", help="a parameter held at a value")
    fitting.add_argument("--start", action="append", metavar="plant.PARAM=VALUE",
                         help="where the fit of a parameter starts (default: the FMU's start value)")
    fitting.add_argument("--columns", metavar="time=T,F_a=F,x=X,theta=TH",
                         help="the recording's columns for our names (default: time, controller.F_a or plant.F_a "
                              "or F_a, plant.x or x, plant.theta or theta)")
    fitting.add_argument("--map", metavar="MAP.json", help="how our names translate to the plant FMU's (as for --swap)")
    fitting.add_argument("--step", type=float, default=0.005, metavar="H", help="the plant's communication step "
                         "(default 0.005 s); the recording's time step must be a multiple of it")
    fitting.add_argument("--resample", type=float, metavar="DT",
                         help="resample the recording to a step of DT s (a multiple of H): positions linearly, the "
                              "force held")
    fitting.add_argument("--max-evaluations", type=int, default=200, help="of the plant, at most (default 200)")
    fitting.add_argument("--out", type=Path, help="output folder (default: results/identify-NAME, NAME the "
                         "recording's, or its folder's for a results.csv)")
    fitting.set_defaults(handler=command_identify)
    animate = commands.add_parser("animate", help="draw runs as an animated crane, stacked lanes on one time base")
    animate.add_argument("runs", nargs="+", metavar="RUN_DIR", help="a folder crane-cosim run wrote")
    animate.add_argument("--out", type=Path, help="FILE.gif or FILE.mp4 (default: RUN_DIR/animation.gif)")
    animate.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    animate.add_argument("--speed", type=float, default=1.0, help="run seconds per animation second (default 1, real time)")
    animate.add_argument("--length", type=float, metavar="L", help="rope length [m] where the run does not give it")
    animate.set_defaults(handler=command_animate)
    watch = commands.add_parser("watch", help="follow a run being written, in a window: the crane and the last 10 s")
    watch.add_argument("run", type=Path, metavar="RUN_DIR")
    watch.add_argument("--length", type=float, metavar="L", help="rope length [m] where the run does not give it")
    watch.add_argument("--wait", type=float, default=60.0, metavar="S", help="how long to wait for the run to start [s]")
    watch.add_argument("--since", type=float, help=argparse.SUPPRESS)  # run --watch: only a run started after it
    watch.set_defaults(handler=command_watch)
    report = commands.add_parser("report", help="run every scenario and write a Markdown report with figures")
    report.add_argument("--out", type=Path, help="output folder (default: results/report)")
    report.add_argument("--config", type=Path, metavar="REPORT.toml",
                        help="the figures, studies and claims to make (default: the paper's, cosim/report.toml)")
    report.set_defaults(handler=command_report)
    sweep = commands.add_parser("sweep", help="the full grid of some start values; a CSV of every run and a figure")
    sweep.add_argument("scenario")
    sweep.add_argument("--grid", action="append", required=True, metavar="COMPONENT.PARAM=START:STOP:N")
    _study_options(sweep)
    sweep.set_defaults(handler=command_sweep)
    montecarlo = commands.add_parser("montecarlo", help="Latin-hypercube samples of uncertain plant parameters")
    montecarlo.add_argument("scenario")
    montecarlo.add_argument("--samples", type=int, default=100)
    montecarlo.add_argument("--uncertain", action="append", metavar="COMPONENT.PARAM=P%")
    montecarlo.add_argument("--seed", type=int, default=1)
    montecarlo.add_argument("--controllers", metavar="A,B",
                            help="scenarios to compare on the same samples (default: the scenario); e.g. e1-proposed,e1-energy")
    montecarlo.add_argument("--swing-bound", type=float, default=5.0, metavar="DEG",
                            help="the summary's swing bound (default %(default)s deg)")
    _study_options(montecarlo)
    montecarlo.set_defaults(handler=command_montecarlo)
    tune_parser = commands.add_parser("tune", help="search gains for the shortest transport time under constraints")
    tune_parser.add_argument("--scenarios", required=True, metavar="A,B,...")
    tune_parser.add_argument("--params", required=True, metavar="COMPONENT.PARAM,...")
    tune_parser.add_argument("--constraint", action="append", metavar="METRIC<=LIMIT")
    tune_parser.add_argument("--max-evaluations", type=int, default=60)
    _study_options(tune_parser)
    tune_parser.set_defaults(handler=command_tune)
    fmus = commands.add_parser("fmus", help="copy the project's FMUs, built or from the FMU cache, to a folder")
    fmus.add_argument("models", nargs="*", metavar="MODEL", help=f"models (default: all of {', '.join(build_fmus.MODELS)})")
    fmus.add_argument("--out", type=Path, default=Path("fmus"),
                      help="the folder to copy them to (default: fmus/ here; FMI 3.0 ones to OUT/fmi3/)")
    fmus.add_argument("--fmi", type=build_fmus.fmi_versions, default=("2",), metavar="VERSIONS",
                      help="FMI versions, 2, 3 or 2,3 (default: 2)")
    fmus.add_argument("--self-contained", action="store_true",
                      help="with the Python runtime packed, for machines without Python (docs/importing.md)")
    fmus.add_argument("--separate-process", action="store_true",
                      help="each instance runs in a worker process of its own by default (docs/importing.md, "
                           "\"A process of its own\")")
    fmus.add_argument("--cross-check", type=Path, metavar="DIR", help="also write the FMI cross-check files into DIR")
    fmus.set_defaults(handler=command_fmus)
    args = parser.parse_args(argv)
    if args.fmu_cache is not None:  # in the environment, so that worker processes build there too
        os.environ[cache.VARIABLE] = str(args.fmu_cache.expanduser().resolve())
    try:
        limits.raise_to(args.limit)  # in the environment, so that worker processes keep them too
        return args.handler(args)
    except ConfigurationError as error:
        # each problem one line: what a file put in it (a name, a key) cannot break or recolour it
        problems = [shown(problem) for problem in error.problems]
        print("crane-cosim: cannot run:\n" + "\n".join(f"  - {p}" for p in problems) if len(problems) > 1
              else f"crane-cosim: {problems[0]}", file=sys.stderr)
        return 2
    except runner.RunFailed as failure:
        print(f"crane-cosim: {failure}", file=sys.stderr)
        return 1
    except StudyStopped as stopped:
        print(f"crane-cosim: the study stopped: {stopped}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader of the output went away (crane-cosim list | head): nothing to say
        sys.stdout = None  # no flush at exit into the closed pipe
        return 1
    except OSError as error:  # a folder that cannot be made or written to
        where = f": {error.filename}" if error.filename else ""
        print(f"crane-cosim: {error.strerror or error}{where}; choose another --out folder, or check its "
              "permissions and the free space", file=sys.stderr)
        return 2


def entry():
    """The ``crane-cosim`` command: ``main``, and its exit status.

    The command used to end with ``os._exit`` to skip the interpreter's teardown, after which
    pythonfmu's library aborted now and then ("corrupted double-linked list"); the cause, the
    library's state released twice at exit, is mended by the status layer's exit guard
    (fmu_framework/native/runtime/exit_guard.c), so the command exits as any Python program does.

    Its output goes through ``EscapingStream``: whatever a file's text reaches (a log line of an
    FMU, a table of names), no control character of it reaches the terminal.
    """
    sys.stdout, sys.stderr = EscapingStream(sys.stdout), EscapingStream(sys.stderr)
    sys.exit(main())


if __name__ == "__main__":
    entry()
