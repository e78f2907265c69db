"""Zig's C compiler (the ``ziglang`` package), as every compile of the project calls it.

Why a module: Zig caches what it compiles (the C libraries of each target: glibc's stubs,
mingw-w64's start-up code and libraries, compiler-rt) under a key that includes the path of its
own ``lib`` folder. A new virtual environment puts that folder at a new path, so each one
compiled mingw-w64 for the Windows target anew: 2 min 40 s of one core, measured here, before
the first FMU of a fresh clone could be built. The compiler is run with ``ZIG_LIB_DIR`` at a copy
of that folder kept beside Zig's own cache once per Zig version, so every environment of the same
Zig finds the same cache entries.
"""
import importlib.metadata
import os
import shutil
import sys
import tempfile
from pathlib import Path

import filelock
import ziglang

#: the command that runs Zig's C compiler
COMMAND = (sys.executable, "-m", "ziglang", "cc")


def global_cache():
    """Zig's global cache folder, as Zig finds it: ZIG_GLOBAL_CACHE_DIR, else its per-user default."""
    named = os.environ.get("ZIG_GLOBAL_CACHE_DIR")
    if named:
        return Path(named)
    if os.name == "nt":
        return Path(os.environ.get("LOCALAPPDATA") or Path.home()) / "zig"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "zig"


def stable_lib_folder():
    """The copy of this Zig's lib folder beside its global cache (whose entries it keys), made on
    first use: one copy per Zig version, written whole under a lock, then renamed into place; the
    package's own folder where it cannot be written."""
    own = Path(ziglang.__file__).resolve().parent / "lib"
    folder = global_cache() / "gantry-crane-fmus-lib" / importlib.metadata.version("ziglang") / "lib"
    if folder.is_dir():
        return folder
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        with filelock.FileLock(str(folder.parent / ".copying.lock")):
            if not folder.is_dir():
                scratch = Path(tempfile.mkdtemp(prefix=".lib-", dir=folder.parent))
                shutil.copytree(own, scratch / "lib", symlinks=True)
                (scratch / "lib").rename(folder)
                scratch.rmdir()
    except OSError:
        return own
    return folder


def environment():
    """The environment to run the compiler in: this process's, with ZIG_LIB_DIR set."""
    return {**os.environ, "ZIG_LIB_DIR": str(stable_lib_folder())}
