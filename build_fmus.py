"""Build the project's FMUs: ``python build_fmus.py [--out DIR] [--fmi 2,3] [--self-contained]``.

CranePlant (fmu_plant/), CraneController and EnergyController (fmu_controller/), the
hardware-in-the-loop bridge CraneTestbed (fmu_testbed/) and the blocks a closed loop packed as
one FMU is assembled from (fmu_blocks/: Trajectory44, SwingDisturbance, LinearTransformation),
each an FMI 2.0 co-simulation FMU made with pythonfmu, written to the FMU cache by default
(build/fmus/ in the source tree; fmu_framework/cache.py); with ``--fmi 3`` also (or only) as FMI
3.0 FMUs made with pythonfmu3, written to its fmi3/ subfolder: co-simulation, and for CranePlant
model exchange as well. ``--self-contained`` packs the Python the build runs in into each FMU
(fmu_framework/packing.py), written to its self-contained/ subfolder. An installed package has
the same command as ``crane-cosim fmus``.
"""
import argparse
import sys
from pathlib import Path

from fmu_framework import cache
from fmu_framework.project import FMI_VERSIONS, PROJECT_ROOT

#: model identifier -> the module that defines it
MODELS = {
    "CranePlant": "fmu_plant.crane_plant",
    "CraneController": "fmu_controller.crane_controller",
    "EnergyController": "fmu_controller.energy_controller",
    "CraneTestbed": "fmu_testbed.crane_testbed",
    "Trajectory44": "fmu_blocks.signals",
    "SwingDisturbance": "fmu_blocks.signals",
    "LinearTransformation": "fmu_blocks.transformation",
}
#: models without cross-check files of their own, and why
NO_CROSS_CHECK = {
    "CraneTestbed": "it needs a testbed to run",
    "Trajectory44": "a block of the closed-loop FMU (crane-cosim export-fmu)",
    "SwingDisturbance": "a block of the closed-loop FMU (crane-cosim export-fmu)",
    "LinearTransformation": "a block of the closed-loop FMU (crane-cosim export-fmu)",
}
READMES = (PROJECT_ROOT / "fmu_plant" / "README.md", PROJECT_ROOT / "fmu_controller" / "README.md",
           PROJECT_ROOT / "fmu_testbed" / "README.md", PROJECT_ROOT / "fmu_blocks" / "README.md",
           PROJECT_ROOT / "docs" / "importing.md")


def default_out(self_contained=False, separate_process=False):
    """Where FMUs are built unless a folder is named: the FMU cache, for self-contained FMUs its
    self-contained/ subfolder, for FMUs that run each instance in a process of its own a
    separate-process/ subfolder of either."""
    folder = cache.folder() / "self-contained" if self_contained else cache.folder()
    return folder / "separate-process" if separate_process else folder


def fmi_folder(out_dir, fmi):
    """Where the FMUs of an FMI version go: ``out_dir`` for 2.0, its subfolder fmi3/ for 3.0."""
    return Path(out_dir) if fmi == "2" else Path(out_dir) / f"fmi{fmi}"


def build_all(out_dir=None, models=tuple(MODELS), log=print, fmi="2", self_contained=False, separate_process=False):
    """Build the named FMUs of one FMI version ("2" or "3") into ``fmi_folder(out_dir, fmi)``
    (``out_dir`` by default ``default_out(self_contained, separate_process)``),
    ``self_contained`` with the Python runtime packed (fmu_framework/packing.py),
    ``separate_process`` with a worker process per instance as their default; returns
    {model identifier: FMU path}."""
    from fmu_framework.build import BuildError, build_fmu  # the build machinery, only when something is built
    unknown = [name for name in models if name not in MODELS]
    if unknown:
        raise BuildError(f"unknown model(s) {', '.join(unknown)}; the models are {', '.join(MODELS)}")
    out_dir = out_dir or default_out(self_contained, separate_process)
    kinds = "".join((", self-contained" if self_contained else "", ", separate-process" if separate_process else ""))
    paths = {}
    for number, name in enumerate(models, start=1):
        log(f"[{number}/{len(models)}] building {name} (FMI {fmi}.0{kinds})")
        paths[name] = build_fmu(MODELS[name], name, fmi_folder(out_dir, fmi), log=log, fmi=fmi,
                                self_contained=self_contained, separate_process=separate_process)
    return paths


def fmi_versions(text):
    """The value of --fmi: "2", "3" or "2,3" -> ("2",), ("3",), ("2", "3")."""
    versions = tuple(dict.fromkeys(part.strip() for part in text.split(",")))
    wrong = [v for v in versions if v not in FMI_VERSIONS]
    if wrong or not versions:
        raise argparse.ArgumentTypeError(f"{text!r}: the FMI versions built are {', '.join(FMI_VERSIONS)} "
                                         "(e.g. --fmi 2,3)")
    return versions


def update_readmes(paths, log=print):
    """Rewrite the variable tables of the model READMEs from the built FMUs."""
    from fmu_framework import readme
    for path in READMES:
        text = path.read_text(encoding="utf-8")
        updated = readme.update(text, paths)
        if updated != text:
            path.write_text(updated, encoding="utf-8")
            log(f"updated the variable tables of {path.relative_to(PROJECT_ROOT)}")


def cross_check_inputs(model, stop_time=10.0, step=0.005):
    """The input signals of each model's cross-check experiment (numpy structured arrays).

    The plant gets a held force that reverses again and again (the friction is stiff near zero
    velocity); the controllers get piecewise-constant states that change every 0.5 s.
    """
    import numpy as np
    t = np.arange(0.0, stop_time + step / 2, step)
    if model == "CranePlant":
        signal = np.zeros(len(t), dtype=[("time", float), ("F_a", float)])
        signal["F_a"] = 10.0 * np.cos(1.7 * t) + 2.0 * np.sign(np.sin(0.6 * t))
    else:
        names = ("x", "x_dot", "theta", "theta_dot", "x_d")
        signal = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
        segment = np.floor(t / 0.5)
        signal["x"] = 0.03 * segment
        signal["x_dot"] = 0.2 * np.sin(segment)
        signal["theta"] = 0.05 * np.cos(1.3 * segment)
        signal["theta_dot"] = 0.1 * np.sin(0.7 * segment)
        signal["x_d"] = 0.6
    signal["time"] = t
    return signal


def write_cross_check(out_dir, paths, log=print):
    """Write the FMI cross-check files of the built FMUs into ``out_dir``."""
    from fmu_framework import cross_check
    from fmu_framework.build import project_version
    for name, path in paths.items():
        if name in NO_CROSS_CHECK:
            log(f"cross-check files of {name}: none, {NO_CROSS_CHECK[name]}")
            continue
        folder = cross_check.write(path, out_dir, project_version(), cross_check_inputs(name), 10.0, 0.005)
        log(f"cross-check files of {name}: {folder}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help=f"folder for the FMUs (default: the FMU cache, {default_out()}; with "
                                                 "--self-contained its self-contained/ subfolder)")
    parser.add_argument("models", nargs="*", default=list(MODELS), metavar="MODEL",
                        help=f"models to build (default: all of {', '.join(MODELS)})")
    parser.add_argument("--fmi", type=fmi_versions, default=("2",), metavar="VERSIONS",
                        help="FMI versions to build, 2, 3 or 2,3 (default: 2); FMI 3.0 FMUs go to OUT/fmi3/")
    parser.add_argument("--cross-check", type=Path, metavar="DIR",
                        help="also write the FMI cross-check files (<Model>_in.csv, _ref.csv, _ref.opt) into DIR")
    parser.add_argument("--self-contained", action="store_true",
                        help="pack the Python this build runs in into each FMU, so that it needs no Python on the "
                             "target machine (docs/importing.md)")
    parser.add_argument("--separate-process", action="store_true",
                        help="make each instance run in a worker process of its own the FMUs' default (default folder: "
                             "the cache's separate-process/ subfolder; docs/importing.md, \"A process of its own\")")
    parser.add_argument("--update-readmes", action="store_true",
                        help="rewrite the variable tables in the model READMEs and docs/importing.md")
    args = parser.parse_args(argv)
    if args.update_readmes and (set(args.models) != set(MODELS) or "2" not in args.fmi):
        parser.error("--update-readmes needs all models built as FMI 2.0")
    if args.update_readmes and not cache.in_source_tree():
        parser.error("--update-readmes rewrites files of the source tree; run it in a clone of the project")
    for option in ("self_contained", "separate_process"):
        if getattr(args, option) and (args.update_readmes or args.cross_check):
            parser.error(f"--update-readmes and --cross-check use the plain FMUs; build them without "
                         f"--{option.replace('_', '-')}")
    from fmu_framework.build import BuildError
    out = args.out or default_out(args.self_contained, args.separate_process)
    if args.cross_check and "2" not in args.fmi:
        parser.error("--cross-check writes the files of the FMI 2.0 FMUs; build them (--fmi 2 or 2,3)")
    try:
        built = {fmi: build_all(out, args.models, fmi=fmi, self_contained=args.self_contained,
                                separate_process=args.separate_process) for fmi in args.fmi}
        paths = built.get("2")
        if args.update_readmes:
            update_readmes(paths)
        if args.cross_check:
            write_cross_check(args.cross_check, paths)
    except BuildError as error:
        print(f"build_fmus: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
