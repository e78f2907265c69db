"""The licence texts of everything an FMU carries, in its ``documentation/licenses/``.

FMI 3.0 names ``documentation/licenses/license.txt`` (or ``license.html``) as the entry point of
an FMU's licences; FMI 2.0 names none, and its FMUs get the same folder. ``license.txt`` is the
project's own MIT licence, then the list of the other components, each with what of it the FMU
holds and the file of its licence beside ``license.txt``:

* pythonfmu's (pythonfmu3's) export library and runtime modules: the licence file of its
  installed distribution;
* Zig's parts of the compiled status layer (compiler-rt; glibc's static parts on Linux,
  mingw-w64's start-up code on Windows): the licence files the ``ziglang`` distribution ships;
* in a self-contained FMU (packing.py) CPython, from the packed installation's LICENSE.txt, and
  each shared library packed beside the extension modules, from the Debian copyright file of
  the package that installed it (``dpkg-query -S``).

A text that cannot be found stops the build with the component's name: an FMU never goes out
without the licence of something it carries.
"""
import dataclasses
import importlib.metadata
import os
import re
import shutil
import subprocess
from pathlib import Path

FOLDER = "documentation/licenses"
ENTRY = f"{FOLDER}/license.txt"
#: the parts of Zig's C compiler that end up in the status layer, by the platform's system:
#: (file in documentation/licenses, its path in the ziglang distribution's licence files, what it covers)
ZIG_PARTS = {
    "all": ("zig.txt", "ziglang/LICENSE", "Zig's compiler-rt, which its C compiler links into the status layer"),
    ".so": ("zig-glibc.txt", "ziglang/lib/libc/glibc/LICENSES",
            "glibc's static parts (libc_nonshared) that Zig links into the Linux status layer"),
    ".dll": ("zig-mingw-w64.txt", "ziglang/lib/libc/mingw/COPYING",
             "mingw-w64's C run-time start-up code that Zig links into the Windows status layer"),
}


#: where a Debian copyright file refers to a licence text it does not hold: a name, or {A,B,C}
COMMON = re.compile(r"/usr/share/common-licenses/(\{[^}]+\}|[A-Za-z0-9.+-]*[A-Za-z0-9+])")


class LicenseError(RuntimeError):
    """A component's licence text cannot be found; the message names the component."""


@dataclasses.dataclass(frozen=True)
class License:
    """One component's licence in an FMU.

    Attributes
    ----------
    component : str
        The component and its version, e.g. "pythonfmu 0.7.0".
    covers : str
        What of it the FMU carries.
    name : str
        The licence file's name in documentation/licenses/.
    text : bytes
        The licence text.
    also : tuple of (str, bytes)
        The texts it refers to, with their file names beside it (a Debian copyright file's
        /usr/share/common-licenses/GPL-2 ...).
    """

    component: str
    covers: str
    name: str
    text: bytes
    also: tuple = ()

    @property
    def path(self):
        """The licence file's path in the FMU."""
        return f"{FOLDER}/{self.name}"


def _distribution_file(distribution, name):
    """The licence file ``name`` (as its License-File metadata names it) of an installed
    distribution: in .dist-info/licenses/ (setuptools 72 and later, PEP 639) or .dist-info/."""
    try:
        found = importlib.metadata.distribution(distribution)
    except importlib.metadata.PackageNotFoundError:
        raise LicenseError(f"{distribution} is not installed, and its licence text is taken from its "
                           "installed metadata") from None
    text = found.read_text(f"licenses/{name}") or found.read_text(name)
    if text is None:
        raise LicenseError(f"the installed {distribution} {found.version} has no licence file {name} in its "
                           f"metadata (.dist-info/licenses/{name} or .dist-info/{name})")
    return text.encode()


def project_text(root):
    """The project's LICENSE: the source tree's (``root``, the folder of pyproject.toml), else the
    installed distribution's copy (``root`` is then site-packages)."""
    tree = root / "LICENSE"
    if (root / "pyproject.toml").is_file():
        if not tree.is_file():
            raise LicenseError(f"{tree} is missing: every FMU carries the project's licence")
        return tree.read_bytes()
    return _distribution_file("gantry-crane-fmus", "LICENSE")


def carried(runtime, library, suffixes):
    """The licences of what an FMU carries beside the project's own code: the ``runtime``
    distribution's export library (named ``library`` in the FMU) and modules ("pythonfmu",
    "pythonfmu3"), and Zig's parts of the status layer for binaries of the ``suffixes`` (".so",
    ".dll")."""
    found = [License(f"{runtime} {importlib.metadata.version(runtime)}",
                     f"its export library (binaries/<platform>/{library}.*) and runtime modules "
                     f"(resources/<model>/{runtime}/)", f"{runtime}.txt", _distribution_file(runtime, "LICENSE"))]
    zig = importlib.metadata.version("ziglang")
    for key in ("all", *sorted(set(suffixes))):
        name, source, covers = ZIG_PARTS[key]
        found.append(License(f"Zig {zig}", covers, name, _distribution_file("ziglang", source)))
    return found


def cpython(installation, version_text, changes):
    """CPython's licence from the packed installation (packing.Installation): LICENSE.txt beside
    its standard library (linux: lib/python3.X/) or in its folder (windows); ``changes`` is the
    summary of what the build changed in the packed files, which the PSF licence (clause 3)
    asks a derived work to include."""
    candidates = (installation.stdlib / "LICENSE.txt", installation.stdlib.parent / "LICENSE.txt")
    path = next((candidate for candidate in candidates if candidate.is_file()), None)
    if path is None:
        raise LicenseError(f"CPython {version_text}: its licence is in none of {', '.join(map(str, candidates))}")
    return License(f"CPython {version_text}", f"its library, standard-library modules and extension modules "
                   f"(binaries/<platform>/), {changes}", "cpython.txt", path.read_bytes())


def _usr_merged(path):
    """``path`` and its twins of a /usr-merged system (/lib is /usr/lib), and their targets."""
    text = str(path)
    twins = [text, "/usr" + text if text.startswith("/lib") else text.removeprefix("/usr")]
    return list(dict.fromkeys([*twins, *(os.path.realpath(twin) for twin in twins)]))


def _common_licenses(library, copyright_file):
    """(file name, text) of each licence in /usr/share/common-licenses that a Debian copyright
    file refers to, instead of holding its text."""
    names = []
    for found in COMMON.findall(copyright_file.read_text(errors="replace")):
        names += found.strip("{}").split(",")
    texts = []
    for name in dict.fromkeys(name.strip() for name in names):
        path = Path("/usr/share/common-licenses") / name
        if not path.is_file():
            raise LicenseError(f"{library}: its copyright file {copyright_file} refers to {path}, which is missing")
        texts.append((f"common-{name}.txt", path.read_bytes()))
    return tuple(texts)


def debian_library(path, packed):
    """The licence of the shared library ``path`` (a file of this machine, packed as ``packed``
    in the FMU) from the Debian copyright file of the package that installed it, and the
    common licence texts that file refers to."""
    query = shutil.which("dpkg-query")
    if query is None:
        raise LicenseError(f"{path.name} ({path}): its licence is taken from the Debian copyright file of its "
                           "package, and dpkg-query is not on PATH; a self-contained FMU is built on Debian or a "
                           "derivative (Ubuntu)")
    for candidate in _usr_merged(path):
        done = subprocess.run([query, "-S", candidate], capture_output=True, text=True)
        for line in done.stdout.splitlines() if done.returncode == 0 else ():
            packages, _, listed = line.rpartition(": ")
            if listed == candidate and not line.startswith("diversion"):
                package = packages.split(", ")[0].split(":")[0]
                copyright_file = Path("/usr/share/doc") / package / "copyright"
                if not copyright_file.is_file():
                    raise LicenseError(f"{path.name} ({path}): its package {package} has no copyright file "
                                       f"{copyright_file}")
                shown = subprocess.run([query, "-W", "-f", "${Version}", package], capture_output=True, text=True)
                return License(f"{path.name} (Debian package {package} {shown.stdout.strip()})",
                               f"{packed}, a library the packed extension modules load", f"debian-{package}.txt",
                               copyright_file.read_bytes(), _common_licenses(path.name, copyright_file))
    raise LicenseError(f"{path.name} ({path}): no Debian package installed it (dpkg-query -S finds none of "
                       f"{', '.join(_usr_merged(path))}), so its licence text cannot be found")


def entry_text(project, licenses):
    """The text of documentation/licenses/license.txt: the ``project``'s licence text, then the
    ``licenses`` of the other components."""
    lines = ["This FMU was made by gantry-crane-fmus, under this licence:", "", project.decode().strip(), "",
             "", "The other components in this FMU, and their licences (the files beside this one)", "=" * 80, ""]
    for entry in licenses:
        also = f" (and the texts it refers to: {', '.join(name for name, _ in entry.also)})" if entry.also else ""
        lines += [f"{entry.component}", f"    in this FMU: {entry.covers}", f"    licence: {entry.name}{also}", ""]
    return "\n".join(lines).encode()


def write(fmu, project, licenses):
    """Write ``licenses`` and the entry point with the ``project``'s licence text into the open
    ``fmu`` (a ZipFile); each text once."""
    written = set()
    for entry in licenses:
        for name, text in ((entry.name, entry.text), *entry.also):
            if name not in written:
                fmu.writestr(f"{FOLDER}/{name}", text)
                written.add(name)
    fmu.writestr(ENTRY, entry_text(project, licenses))
