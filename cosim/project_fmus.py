"""The FMUs this project builds, named by model identifier in scenarios ("CranePlant").

They are built on first use, and rebuilt when any of their sources is newer than the FMU, in
FMI 2.0 or, asked for, FMI 3.0 (build_fmus.py --fmi).
"""
import build_fmus

_SOURCES = ("crane", "fmu_framework", "fmu_plant", "fmu_controller", "fmu_testbed", "fmu_blocks", "testbed")


def _newest_source():
    root = build_fmus.PROJECT_ROOT
    files = [p for folder in _SOURCES for p in (root / folder).rglob("*") if p.suffix in (".py", ".c")]
    return max(p.stat().st_mtime for p in [*files, root / "build_fmus.py"])


def resolve(source, out_dir=build_fmus.DEFAULT_OUT, log=print, fmi="2"):
    """The path of an FMU: a project model identifier is built if needed, as an FMU of FMI
    version ``fmi`` ("2" or "3"); a path is returned as it is."""
    if source not in build_fmus.MODELS:
        return source
    path = build_fmus.fmi_folder(out_dir, fmi) / f"{source}.fmu"
    if not path.exists() or path.stat().st_mtime < _newest_source():
        log(f"building {source}.fmu, FMI {fmi}.0 (missing or older than its sources)")
        build_fmus.build_all(out_dir, [source], log=lambda line: None, fmi=fmi)
    return str(path)


def resolver(fmi="2", log=print):
    """``resolve`` for one FMI version, as scenario.load takes it."""
    return lambda source: resolve(source, log=log, fmi=fmi)
