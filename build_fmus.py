"""Build the project's FMUs: ``python build_fmus.py [--out DIR]``.

CranePlant (fmu_plant/), CraneController and EnergyController (fmu_controller/), each an
FMI 2.0 co-simulation FMU made with pythonfmu, written to build/fmus/ by default.
"""
import argparse
import sys
from pathlib import Path

from fmu_framework import readme
from fmu_framework.build import PROJECT_ROOT, BuildError, build_fmu

#: model identifier -> the module that defines it
MODELS = {
    "CranePlant": "fmu_plant.crane_plant",
    "CraneController": "fmu_controller.crane_controller",
    "EnergyController": "fmu_controller.energy_controller",
}
DEFAULT_OUT = PROJECT_ROOT / "build" / "fmus"
READMES = (PROJECT_ROOT / "fmu_plant" / "README.md", PROJECT_ROOT / "fmu_controller" / "README.md",
           PROJECT_ROOT / "docs" / "importing.md")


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


def update_readmes(paths, log=print):
    """Rewrite the variable tables of the model READMEs from the built FMUs."""
    for path in READMES:
        text = path.read_text(encoding="utf-8")
        updated = readme.update(text, paths)
        if updated != text:
            path.write_text(updated, encoding="utf-8")
            log(f"updated the variable tables of {path.relative_to(PROJECT_ROOT)}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder for the FMUs (default: %(default)s)")
    parser.add_argument("models", nargs="*", default=list(MODELS), metavar="MODEL",
                        help=f"models to build (default: all of {', '.join(MODELS)})")
    parser.add_argument("--update-readmes", action="store_true",
                        help="rewrite the variable tables in the model READMEs and docs/importing.md")
    args = parser.parse_args(argv)
    if args.update_readmes and set(args.models) != set(MODELS):
        parser.error("--update-readmes needs all models built")
    try:
        paths = build_all(args.out, args.models)
        if args.update_readmes:
            update_readmes(paths)
    except BuildError as error:
        print(f"build_fmus: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
