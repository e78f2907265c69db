"""The check of a self-contained FMU's packed runtime in C (fmu_framework/native/runtime/sha256.c
and manifest.c), through a small program compiled here with the system C compiler, against
digests Python's hashlib computes: FIPS 180-4's vectors and messages around the block boundaries,
fed whole and in pieces; a manifest whose files are intact, modified, truncated or missing, or
that names a path outside the FMU; and the manifest a self-contained build writes, which
sha256sum -c reads the same way."""
import hashlib
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import extract

import build_fmus
from fmu_framework import packing
from fmu_framework.build import RUNTIME

PROGRAM = r"""
#include "manifest.h"
#include "sha256.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* check sha256 FILE PIECE: the file's SHA-256, added PIECE bytes at a time.
   check manifest ROOT: "intact", or the problem (exit status 1). */
int main(int argc, char **argv) {
    if (argc == 4 && strcmp(argv[1], "sha256") == 0) {
        FILE *file = fopen(argv[2], "rb");
        if (!file) return 2;
        size_t piece = (size_t)atol(argv[3]);
        unsigned char *buffer = malloc(piece);
        Sha256 context;
        sha256Start(&context);
        size_t read;
        while ((read = fread(buffer, 1, piece, file)) > 0) sha256Add(&context, buffer, read);
        fclose(file);
        free(buffer);
        unsigned char digest[SHA256_BYTES];
        char hex[2 * SHA256_BYTES + 1];
        sha256Finish(&context, digest);
        sha256Hex(digest, hex);
        puts(hex);
        return 0;
    }
    if (argc == 3 && strcmp(argv[1], "manifest") == 0) {
        char problem[8192];
        const char *result = manifestCheck(argv[2], problem, sizeof(problem));
        puts(result ? result : "intact");
        return result ? 1 : 0;
    }
    return 2;
}
"""
#: FIPS 180-4's examples (and NIST's one million "a"), with the digests the standard gives
VECTORS = {b"": "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
           b"abc": "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad",
           b"a" * 1_000_000: "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"}


@pytest.fixture(scope="module", params=["as-built", "portable"])
def check(tmp_path_factory, request):
    """The check program with sha256.c as FMUs build it (the x86 SHA extensions where this
    processor has them) and with its portable compression only."""
    compiler = shutil.which("cc")
    if compiler is None:
        pytest.skip("the system C compiler (cc) is needed")
    folder = tmp_path_factory.mktemp("manifest-check")
    (folder / "check.c").write_text(PROGRAM)
    portable = ["-DSHA256_PORTABLE"] if request.param == "portable" else []
    subprocess.run([compiler, "-std=c99", "-pedantic", "-O2", "-Wall", "-Wextra", "-Werror", *portable, f"-I{RUNTIME}",
                    "-o", folder / "check", folder / "check.c", RUNTIME / "sha256.c", RUNTIME / "manifest.c"], check=True)
    return folder / "check"


def _run(check, *args):
    done = subprocess.run([check, *map(str, args)], capture_output=True, text=True)
    assert done.returncode in (0, 1), done.stderr
    return done.returncode, done.stdout.strip()


@pytest.mark.parametrize("message", [*VECTORS, *(bytes(range(n)) for n in (55, 56, 63, 64, 65, 119, 120, 128))],
                         ids=lambda message: f"{len(message)} bytes")
def test_the_digest_is_hashlibs_whole_and_in_pieces(check, tmp_path, message):
    path = tmp_path / "message"
    path.write_bytes(message)
    expected = hashlib.sha256(message).hexdigest()
    assert VECTORS.get(message, expected) == expected
    for piece in (1, 7, 64, 65, 1 << 16):
        assert _run(check, "sha256", path, piece) == (0, expected), piece


def _fmu(root, files, manifest=None):
    """A folder laid out as an unpacked FMU with ``files`` ({path: bytes}) and a manifest of them
    (or the text ``manifest``)."""
    for name, data in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    listing = manifest if manifest is not None else \
        "".join(f"{hashlib.sha256(data).hexdigest()}  {name}\n" for name, data in files.items())
    (root / "resources").mkdir(parents=True, exist_ok=True)
    (root / packing.DIGESTS).write_text(listing)
    return root


FILES = {"binaries/linux64/libpython3.11.so.1.0": b"\x7fELF" + bytes(100),
         "binaries/linux64/python3.11/python311.zip": b"PK" + b"z" * 5000,
         "binaries/linux64/python3.11/start.so": b"start" * 13}


def test_an_intact_runtime_passes_with_or_without_a_separator_after_the_root(check, tmp_path):
    root = _fmu(tmp_path / "fmu", FILES)
    assert _run(check, "manifest", root) == (0, "intact")
    assert _run(check, "manifest", f"{root}/") == (0, "intact")


def test_a_modified_byte_is_named_with_both_digests(check, tmp_path):
    root = _fmu(tmp_path / "fmu", FILES)
    name = "binaries/linux64/python3.11/python311.zip"
    data = bytearray(FILES[name])
    data[2500] ^= 1
    (root / name).write_bytes(data)
    assert _run(check, "manifest", root) == (1, f"{name} was modified after the build: its SHA-256 is "
                                                f"{hashlib.sha256(data).hexdigest()}, the build recorded "
                                                f"{hashlib.sha256(FILES[name]).hexdigest()}")


def test_a_truncated_file_is_named(check, tmp_path):
    root = _fmu(tmp_path / "fmu", FILES)
    name = "binaries/linux64/libpython3.11.so.1.0"
    (root / name).write_bytes(FILES[name][:64])
    assert _run(check, "manifest", root) == (1, f"{name} was modified after the build: its SHA-256 is "
                                                f"{hashlib.sha256(FILES[name][:64]).hexdigest()}, the build recorded "
                                                f"{hashlib.sha256(FILES[name]).hexdigest()}")


def test_a_missing_file_is_named_and_the_first_problem_is_the_one_told(check, tmp_path):
    root = _fmu(tmp_path / "fmu", FILES)
    archive, starter = "binaries/linux64/python3.11/python311.zip", "binaries/linux64/python3.11/start.so"
    (root / starter).unlink()
    (root / archive).write_bytes(b"changed")
    status, text = _run(check, "manifest", root)
    assert status == 1 and text.startswith(f"{archive} was modified after the build")  # listed before the starter
    (root / archive).write_bytes(FILES[archive])
    recorded = hashlib.sha256(FILES[starter]).hexdigest()
    assert _run(check, "manifest", root) == (1, f"{starter} is missing or unreadable (No such file or directory): the "
                                                f"build recorded it with SHA-256 {recorded}")


DOTS = "it has a '..' component, which could leave the FMU"


@pytest.mark.parametrize("path, why", [("../outside.so", DOTS), ("binaries/../../outside.so", DOTS),
                                       ("binaries/linux64/..", DOTS),
                                       ("/etc/passwd", "it is absolute"),
                                       ("C:/Windows/system.ini", "it has a ':' (a Windows drive or stream)"),
                                       ("binaries\\win64\\python311.dll", "it has a backslash")])
def test_a_path_outside_the_fmu_is_refused_before_any_file_is_read(check, tmp_path, path, why):
    (tmp_path / "outside.so").write_bytes(b"x")  # where "../outside.so" would lead: it is there, and refused
    digest = hashlib.sha256(b"x").hexdigest()
    root = _fmu(tmp_path / "fmu", {}, manifest=f"{digest}  {path}\n")
    status, text = _run(check, "manifest", root)
    assert status == 1 and text.startswith(f"line 1 of {packing.DIGESTS} names {path}, which is refused: {why}"), text


@pytest.mark.parametrize("listing, told", [("", "resources/packed-python.sha256 lists no file"),
                                           ("abc  file\n", "line 1 of resources/packed-python.sha256 is not"),
                                           (f"{'0' * 64} file\n", "line 1 of resources/packed-python.sha256 is not")])
def test_a_malformed_or_empty_manifest_is_refused(check, tmp_path, listing, told):
    status, text = _run(check, "manifest", _fmu(tmp_path / "fmu", {}, manifest=listing))
    assert status == 1 and text.startswith(told), text


def test_no_manifest_is_named(check, tmp_path):
    assert _run(check, "manifest", tmp_path) == (1, f"{packing.DIGESTS} cannot be read: No such file or directory")


def test_the_manifest_of_a_self_contained_fmu_lists_every_packed_file_and_checks(check, tmp_path):
    path = build_fmus.build_all(tmp_path / "out", ("CranePlant",), log=lambda line: None,
                                self_contained=True)["CranePlant"]
    root = Path(extract(path, unzipdir=tmp_path / "fmu"))
    with zipfile.ZipFile(path) as fmu:
        record = json.loads(fmu.read(packing.RECORD))
        listing = fmu.read(packing.DIGESTS).decode()
    lines = [line.split("  ", 1) for line in listing.splitlines()]
    assert sorted(name for _, name in lines) == sorted(entry["path"] for entry in record["files"])
    for digest, name in lines:
        assert digest == hashlib.sha256((root / name).read_bytes()).hexdigest(), name
    assert _run(check, "manifest", root) == (0, "intact")
    if shutil.which("sha256sum"):
        done = subprocess.run(["sha256sum", "--quiet", "-c", packing.DIGESTS], cwd=root, capture_output=True, text=True)
        assert done.returncode == 0, done.stdout + done.stderr
    (root / record["files"][0]["path"]).write_bytes(b"")
    status, text = _run(check, "manifest", root)
    assert status == 1 and text.startswith(f"{record['files'][0]['path']} was modified after the build")
