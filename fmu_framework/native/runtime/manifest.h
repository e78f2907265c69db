/*
 * The check of a self-contained FMU's packed runtime against what its build packed (manifest.c):
 * the file resources/packed-python.sha256 (fmu_framework/packing.py writes it) lists each packed
 * file with its SHA-256 in sha256sum's format, one a line,
 *
 *     <64 lower-case hexadecimal digits><two spaces><path relative to the FMU's root, '/' between folders>
 *
 * so that ``sha256sum -c resources/packed-python.sha256`` in the unpacked FMU checks the same.
 */
#ifndef MANIFEST_H
#define MANIFEST_H

#include <stddef.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* The manifest's path relative to the FMU's root. */
#define MANIFEST_PATH "resources/packed-python.sha256"

/* Checks every file the manifest of the FMU unpacked at ``fmuRoot`` (a folder, UTF-8, with or
   without a separator at its end) lists against the SHA-256 recorded for it. Returns NULL when
   each is there with its recorded digest; otherwise writes into ``problem`` (``size`` bytes) what
   is wrong with the first file that is missing, truncated or modified, or with the manifest (not
   readable, a malformed line, an absolute path or one with a '..' component, no file listed),
   and returns ``problem``. Reads the files whole; thread-safe. */
const char *manifestCheck(const char *fmuRoot, char *problem, size_t size);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
