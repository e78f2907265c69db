"""``crane-cosim``: the command line over the cosim library (argument parsing only)."""
import argparse
import os
import sys
from pathlib import Path

from . import project_fmus, runner, scenario, scratch
from .master import ALGORITHMS
from .system import ConfigurationError

RESULTS = Path.cwd() / "results"


def _load_system(args):
    if args.system:
        from . import ssp
        return ssp.read(args.system), Path(args.system).parent
    if not args.scenario:
        raise ConfigurationError(["name a SCENARIO (crane-cosim list) or --system FILE.ssp"])
    system = scenario.load(args.scenario, project_fmus.resolve)
    return system, scenario.SCENARIOS


def _pairs(option, values):
    pairs = []
    for text in values or []:
        name, sep, value = text.partition("=")
        if not sep or not name or not value:
            raise ConfigurationError([f"{option} {text!r}: expected COMPONENT=PATH"])
        pairs.append((name, value))
    return pairs


def _apply_swaps(system, args, base_dir):
    from . import mapping, swap
    swaps = _pairs("--swap", args.swap)
    maps = {}
    for text in args.map or []:
        name, sep, path = text.partition("=")
        if not sep:
            if len(swaps) != 1:
                raise ConfigurationError([f"--map {text}: say which component it is for (--map COMPONENT=MAP.json)"])
            name, path = swaps[0][0], text
        maps[name] = mapping.load(path)
    unused = set(maps) - {name for name, _ in swaps}
    if unused:
        raise ConfigurationError([f"--map for {', '.join(sorted(unused))}: that component is not swapped"])
    for name, path in swaps:
        swap.swap(system, name, path, maps.get(name), base_dir)


def _apply_overrides(system, args, base_dir="."):
    _apply_swaps(system, args, base_dir)
    for assignment in args.set or []:
        system.set(assignment)
    if args.stop_time is not None:
        system.stop_time = args.stop_time
    if args.step is not None:
        system.step = args.step


def _progress(fraction):
    print(f"\r  {fraction:4.0%} done", end="", file=sys.stderr, flush=True)


def command_list(args):
    for name in scenario.names():
        print(f"{name:18} {scenario.load(name).description}")
    return 0


def command_run(args):
    system, base_dir = _load_system(args)
    _apply_overrides(system, args, base_dir)
    out = args.out or RESULTS / system.name
    print(f"{system.name}: {system.description}")

    summary = runner.run(system, out, args.algorithm, base_dir, progress=_progress if sys.stderr.isatty() else None,
                         real_time=args.real_time, on_overrun=args.on_overrun)
    if sys.stderr.isatty():
        print("\r" + " " * 12 + "\r", end="", file=sys.stderr)
    if summary:
        for key, value in summary.items():
            print(f"  {key:14} {value:.6g}" if isinstance(value, float) else f"  {key:14} {value}")
    print(f"  results in {out}")
    return 0


def command_export_ssp(args):
    from . import ssp
    from .master import Master
    system, base_dir = _load_system(args)
    _apply_overrides(system, args, base_dir)
    path = ssp.write(Master(system, base_dir=base_dir), args.output)
    print(f"{system.name}: wrote {path}")
    return 0


def command_report(args):
    from . import report
    _, claims = report.report(args.out or RESULTS / "report")
    failed = [claim["text"] for claim, _, holds in claims if not holds]
    print(f"{len(claims) - len(failed)} of {len(claims)} claims of the paper hold" +
          "".join(f"\n  does not hold: {text}" for text in failed))
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(prog="crane-cosim", description="Co-simulation of the gantry crane FMUs.")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the paper's scenarios").set_defaults(handler=command_list)
    run = commands.add_parser("run", help="run a scenario or an SSP system")
    run.add_argument("scenario", nargs="?", help="a scenario name (see 'list') or a scenario .toml file")
    run.add_argument("--system", help="an SSP system (.ssp archive or .ssd file) instead of a scenario")
    run.add_argument("--out", type=Path, help="output folder (default: results/SCENARIO)")
    run.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a start value")
    run.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu", help="replace a component's FMU")
    run.add_argument("--map", action="append", metavar="[COMPONENT=]MAP.json",
                     help="how our names translate to the swapped FMU's (see cosim/mapping.py)")
    run.add_argument("--stop-time", type=float, metavar="T", help="stop time [s]")
    run.add_argument("--step", type=float, metavar="H", help="communication step [s] (default 0.005)")
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    run.add_argument("--real-time", action="store_true", help="pace every step to the wall clock (hardware in the loop)")
    run.add_argument("--on-overrun", choices=("warn", "abort"), default="warn",
                     help="in real time, what a step that starts late does (default %(default)s)")
    run.set_defaults(handler=command_run)
    export = commands.add_parser("export-ssp", help="write a scenario as an SSP system (.ssp archive or .ssd)")
    export.add_argument("scenario", nargs="?", help="a scenario name or .toml file")
    export.add_argument("output", type=Path, help="OUT.ssp (FMUs inside) or OUT.ssd")
    export.add_argument("--system", help=argparse.SUPPRESS)
    export.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a start value")
    export.add_argument("--swap", action="append", metavar="COMPONENT=PATH.fmu", help="replace a component's FMU")
    export.add_argument("--map", action="append", metavar="[COMPONENT=]MAP.json",
                     help="how our names translate to the swapped FMU's (see cosim/mapping.py)")
    export.add_argument("--stop-time", type=float, metavar="T")
    export.add_argument("--step", type=float, metavar="H")
    export.set_defaults(handler=command_export_ssp)
    report = commands.add_parser("report", help="run every scenario and write a Markdown report with figures")
    report.add_argument("--out", type=Path, help="output folder (default: results/report)")
    report.set_defaults(handler=command_report)
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except ConfigurationError as error:
        print(f"crane-cosim: cannot run:\n{error}" if len(error.problems) > 1 else f"crane-cosim: {error}", file=sys.stderr)
        return 2
    except runner.RunFailed as failure:
        print(f"crane-cosim: {failure}", file=sys.stderr)
        return 1


def entry():
    """The ``crane-cosim`` command: ``main``, then an exit that skips the interpreter's teardown.

    With pythonfmu's native library loaded, interpreter teardown has, now and then, ended in a
    heap-corruption abort ("corrupted double-linked list") after all work was done and written
    (three times in about forty runs here; the cause is inside pythonfmu's library and not yet
    found). The command's output is complete before it, so the process ends with os._exit once
    its streams are flushed, and its exit code says what ``main`` said.
    """
    code = main()
    scratch.remove_all()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
