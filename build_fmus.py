"""Build the project's FMUs: ``python build_fmus.py [--out DIR]``.

CranePlant (fmu_plant/), CraneController and EnergyController (fmu_controller/), each an
FMI 2.0 co-simulation FMU made with pythonfmu, written to build/fmus/ by default.
"""
import argparse
import sys
from pathlib import Path

from fmu_framework.build import PROJECT_ROOT, BuildError, build_fmu

#: model identifier -> the module that defines it
MODELS = {
    "CranePlant": "fmu_plant.crane_plant",
    "CraneController": "fmu_controller.crane_controller",
    "EnergyController": "fmu_controller.energy_controller",
}
DEFAULT_OUT = PROJECT_ROOT / "build" / "fmus"


def build_all(out_dir=DEFAULT_OUT, models=tuple(MODELS), log=print):
    """Build the named FMUs into ``out_dir``; returns {model identifier: FMU path}."""
    unknown = [name for name in models if name not in MODELS]
    if unknown:
        raise BuildError(f"unknown model(s) {', '.join(unknown)}; the models are {', '.join(MODELS)}")
    paths = {}
    for number, name in enumerate(models, start=1):
        log(f"[{number}/{len(models)}] building {name}")
        paths[name] = build_fmu(MODELS[name], name, out_dir, log=log)
    return paths


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder for the FMUs (default: %(default)s)")
    parser.add_argument("models", nargs="*", default=list(MODELS), metavar="MODEL",
                        help=f"models to build (default: all of {', '.join(MODELS)})")
    args = parser.parse_args(argv)
    try:
        build_all(args.out, args.models)
    except BuildError as error:
        print(f"build_fmus: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
