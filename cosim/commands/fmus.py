"""``crane-cosim fmus``: the project's FMUs, built (or taken from the FMU cache) and copied to a
folder, so that a user who installed the package gets an FMU to hand to another tool without the
source tree; and ``crane-cosim --version``."""
import importlib.metadata
import shutil
from pathlib import Path

import build_fmus
from fmu_framework.project import project_version

from ..paper import project_fmus
from ..system import ConfigurationError


def version():
    """The line of ``--version``: the package's version, the FMI versions and their exporters."""
    exporters = ", ".join(f"{name} {importlib.metadata.version(name)}" for name in ("pythonfmu", "pythonfmu3"))
    return f"crane-cosim {project_version()} (gantry-crane-fmus): FMI 2.0 and 3.0 FMUs, made with {exporters}"


def command_fmus(args):
    """Copy the named models' FMUs (every model by default) of each FMI version to ``args.out``,
    FMI 3.0 ones into its fmi3/ subfolder as build_fmus.py lays them out."""
    from fmu_framework.build import with_separate_process  # the build machinery, only when copying
    versions = args.fmi
    for option in ("self_contained", "separate_process"):
        if getattr(args, option) and args.cross_check:
            raise ConfigurationError([f"--cross-check uses the plain FMUs; copy them without "
                                      f"--{option.replace('_', '-')}"])
    unknown = [name for name in args.models if name not in build_fmus.MODELS]
    if unknown:
        raise ConfigurationError([f"unknown model(s) {', '.join(unknown)}; the models are "
                                  f"{', '.join(build_fmus.MODELS)}"])
    models = args.models or list(build_fmus.MODELS)
    out = Path(args.out)
    copied = {}
    for fmi in versions:
        folder = build_fmus.fmi_folder(out, fmi)
        folder.mkdir(parents=True, exist_ok=True)
        for model in models:
            built = project_fmus.resolve(model, fmi=fmi, self_contained=args.self_contained)
            target = folder / Path(built).name
            copied[fmi, model] = (with_separate_process(built, target) if args.separate_process
                                  else Path(shutil.copy2(built, target)))
            kinds = "".join((", self-contained" if args.self_contained else "",
                             ", each instance in a process of its own" if args.separate_process else ""))
            print(f"  {copied[fmi, model]} (FMI {fmi}.0{kinds})")
    if args.cross_check:
        if "2" not in versions:
            raise ConfigurationError(["--cross-check writes the files of the FMI 2.0 FMUs; add --fmi 2"])
        build_fmus.write_cross_check(args.cross_check, {m: p for (fmi, m), p in copied.items() if fmi == "2"})
    print(f"{len(copied)} FMU{'s' * (len(copied) != 1)} in {out}")
    return 0
