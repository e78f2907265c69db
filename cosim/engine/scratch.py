"""Folders this process extracts archives into, removed when it ends.

An FMU is extracted once per process and archive version, and every run in the process uses
that folder. Extracting afresh for each run loads another copy of the FMU's libraries each
time, because pythonfmu's library is never unloaded: about 1 MiB of resident memory per E1
run, without bound over a study of thousands of runs.

The folders are removed at exit (``atexit``); a process that ends with ``os._exit`` calls
``remove_all`` first.
"""
import atexit
import os
import shutil
import tempfile

from . import archive

_FOLDERS = []
_FMUS = {}  # version_of(path) -> folder


def version_of(path):
    """What names one version of the file at ``path`` for this process's caches: its real path,
    device, inode, size and modification and change times [ns] (a file rewritten in place, or
    another file renamed over it, is another version)."""
    stat = os.stat(path)
    return (os.path.realpath(path), stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns)


def folder(prefix):
    """A new empty folder, removed at exit [path]."""
    path = tempfile.mkdtemp(prefix=prefix)
    _FOLDERS.append(path)
    return path


def fmu_folder(path):
    """The folder the FMU archive at ``path`` is extracted to, once per version of the file
    (refused as ``archive.extract`` refuses it)."""
    key = version_of(path)
    if key not in _FMUS:
        _FMUS[key] = archive.extract(path, folder("fmu_"), "FMU")
    return str(_FMUS[key])


def remove_all():
    """Remove every folder made by ``folder``."""
    while _FOLDERS:
        shutil.rmtree(_FOLDERS.pop(), ignore_errors=True)
    _FMUS.clear()


atexit.register(remove_all)
