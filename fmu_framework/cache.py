"""Where the project's FMUs are built when they are asked for: the FMU cache.

- ``GANTRY_CRANE_FMUS_CACHE`` names the folder, whatever the installation;
- in the source tree (a clone, or its editable install) it is ``build/fmus/``, as it has always been
  for the developer;
- in an installed package it is the user's cache folder, by the platform's rule (platformdirs:
  ``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux, the local application data folder on Windows,
  ``~/Library/Caches`` on macOS), under ``gantry-crane-fmus/<version>/fmus``: never inside the
  installation, which may be read-only or shared, and one folder per version, so that an upgrade
  never meets the FMUs of another.

FMI 3.0 FMUs go to its ``fmi3/`` subfolder, self-contained ones to ``self-contained/`` (build_fmus).
"""
import os
from pathlib import Path

import platformdirs

from .project import PROJECT_ROOT, project_version

#: the environment variable that names the FMU cache
VARIABLE = "GANTRY_CRANE_FMUS_CACHE"
APPLICATION = "gantry-crane-fmus"


def in_source_tree():
    """Whether the packages run from the project's source tree (not from an installed copy)."""
    return (PROJECT_ROOT / "pyproject.toml").is_file() and (PROJECT_ROOT / "build_fmus.py").is_file()


def folder():
    """The FMU cache folder (see the module docstring); read each time, so that a command line
    option that sets the variable applies."""
    named = os.environ.get(VARIABLE)
    if named:
        return Path(named).expanduser().resolve()
    if in_source_tree():
        return PROJECT_ROOT / "build" / "fmus"
    return Path(platformdirs.user_cache_dir(APPLICATION, appauthor=False)) / project_version() / "fmus"


class CacheError(OSError):
    """The FMU cache cannot be written; the message says which folder and how to name another."""


def writable(path):
    """``path`` (a folder of the cache) made if needed; a ``CacheError`` if it cannot be written."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise CacheError(f"the FMU cache {path} cannot be written ({error.strerror or error}); set {VARIABLE} "
                         "(or crane-cosim --fmu-cache DIR) to a folder you can write") from None
    return path
