"""The FMUs this project builds, named by model identifier in scenarios ("CranePlant").

They are built on first use, and rebuilt when any of their sources is newer than the FMU.
"""
from pathlib import Path

import build_fmus

_SOURCES = ("crane", "fmu_framework", "fmu_plant", "fmu_controller", "fmu_testbed", "fmu_blocks", "testbed")


def _newest_source():
    root = build_fmus.PROJECT_ROOT
    files = [p for folder in _SOURCES for p in (root / folder).rglob("*") if p.suffix in (".py", ".c")]
    return max(p.stat().st_mtime for p in [*files, root / "build_fmus.py"])


def resolve(source, out_dir=build_fmus.DEFAULT_OUT, log=print):
    """The path of an FMU: a project model identifier is built if needed; a path is returned as it is."""
    if source not in build_fmus.MODELS:
        return source
    path = Path(out_dir) / f"{source}.fmu"
    if not path.exists() or path.stat().st_mtime < _newest_source():
        log(f"building {source}.fmu (missing or older than its sources)")
        build_fmus.build_all(out_dir, [source], log=lambda line: None)
    return str(path)
