"""What the commands of crane-cosim share: the results folder, loading a scenario or an SSP system
with the command line's overrides, warnings and progress on the terminal."""
import re
import sys
from pathlib import Path, PurePosixPath, PureWindowsPath

from .. import scenario
from ..paper import project_fmus
from ..system import ConfigurationError
from ..text import shown

RESULTS = Path.cwd() / "results"
#: what a name may not hold to be one folder of its own: a separator of any platform, NUL and the
#: other control characters
_UNSAFE = re.compile(r"[/\\\x00-\x1f\x7f-\x9f]")


def results_folder(name, where):
    """RESULTS / ``name``: the default folder of a run, ``name`` (the system's, from a file:
    ``where``) refused unless it is one plain path component. A name that climbs (".."), is
    absolute or holds a separator would write and delete results elsewhere; it is refused rather
    than changed, since a changed name writes where the user did not say and two names could
    become one folder, each run deleting the other's results."""
    text = str(name)
    if text in ("", ".", "..") or _UNSAFE.search(text) or PurePosixPath(text).is_absolute() or \
            PureWindowsPath(text).is_absolute() or PureWindowsPath(text).drive:
        raise ConfigurationError([f"{where}: the system name '{shown(text)}' cannot be the name of a results folder "
                                  "(it must be one folder name: not empty, '.' or '..', no '/', '\\', drive or "
                                  "control character); give --out FOLDER"])
    return RESULTS / text


def load_system(args):
    fmi = getattr(args, "fmi", None)
    if args.system:
        if fmi is not None:
            raise ConfigurationError([f"--fmi {fmi} chooses the version of the project's FMUs a scenario names; "
                                      f"the SSP system {args.system} brings its own FMUs"])
        from .. import ssp
        return ssp.read(args.system), Path(args.system).parent
    if not args.scenario:
        raise ConfigurationError(["name a SCENARIO (crane-cosim list) or --system FILE.ssp"])
    return scenario.load(args.scenario, project_fmus.resolver(fmi or "2")), scenario.file(args.scenario).parent


def _pairs(option, values):
    pairs = []
    for text in values or []:
        name, sep, value = text.partition("=")
        if not sep or not name or not value:
            raise ConfigurationError([f"{option} {text!r}: expected COMPONENT=PATH"])
        pairs.append((name, value))
    return pairs


def _apply_swaps(system, args, base_dir):
    from .. import swap
    swaps = _pairs("--swap", args.swap)
    maps = {}
    for text in args.map or []:
        name, sep, path = text.partition("=")
        if not sep:
            if len(swaps) != 1:
                raise ConfigurationError([f"--map {text}: say which component it is for (--map COMPONENT=MAP.json)"])
            name, path = swaps[0][0], text
        maps[name] = swap.load(path)
    unused = set(maps) - {name for name, _ in swaps}
    if unused:
        raise ConfigurationError([f"--map for {', '.join(sorted(unused))}: that component is not swapped"])
    for name, path in swaps:
        swap.swap(system, name, path, maps.get(name), base_dir)


def apply_overrides(system, args, base_dir="."):
    _apply_swaps(system, args, base_dir)
    from ..scenario import assignments
    for assignment in [text for path in args.set_file or [] for text in assignments(path)] + (args.set or []):
        system.set(assignment)
    if args.stop_time is not None:
        system.stop_time = args.stop_time
    if args.step is not None:
        system.step = args.step
    if args.output_interval is not None:
        system.output_interval = args.output_interval


def progress(fraction):
    print(f"\r  {fraction:4.0%} done", end="", file=sys.stderr, flush=True)


def warn(text):
    print(f"crane-cosim: warning: {text}", file=sys.stderr)


def checked(master):
    """The master, its warnings printed."""
    for text in master.warnings:
        warn(text)
    return master
