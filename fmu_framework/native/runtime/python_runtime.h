/*
 * Bringing up the CPython that pythonfmu's export library runs in (python_runtime.c).
 */
#ifndef PYTHON_RUNTIME_H
#define PYTHON_RUNTIME_H

#include <stddef.h>

/* The environment variable that names a Python for every FMU of the project. */
#define PYTHON_VARIABLE "GANTRY_CRANE_FMUS_PYTHON"

/* Makes sure that a CPython this FMU runs on is in the process, initialized, with its symbols
   visible to libraries loaded later and with the GIL released. ``binaryFolder`` is the folder of
   this FMU's binary, ending in a separator; the build's record is read from
   ``<binaryFolder>../../resources/python-runtime.txt``.

   Returns NULL when a Python is ready and writes into ``chosen`` which one it is and how it was
   found; otherwise returns a message (in static storage) that lists every place tried and how
   to name a Python. Not thread-safe: the caller serializes. */
const char *pythonEnsure(const char *binaryFolder, char *chosen, size_t size);

#endif
