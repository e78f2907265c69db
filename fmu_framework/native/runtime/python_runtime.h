/*
 * Bringing up, or joining, the CPython that pythonfmu's export library runs in (python_runtime.c).
 */
#ifndef PYTHON_RUNTIME_H
#define PYTHON_RUNTIME_H

#include <stddef.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* The environment variable that names a Python for every FMU of the project. */
#define PYTHON_VARIABLE "GANTRY_CRANE_FMUS_PYTHON"

/* Py_IsInitialized: whether the interpreter is still up (a host may finalize its own). */
typedef int IsInitializedFn(void);
/* PyGILState_GetThisThreadState: the calling thread's Python thread state, NULL if none. */
typedef void *ThisThreadStateFn(void);

/* What tells whether a call may still reach the Python found: */
typedef struct {
    IsInitializedFn *initialized;
    ThisThreadStateFn *thisThread;
} PythonLiveness;

/* Makes sure that a CPython this FMU runs on is in the process, initialized, with its symbols
   visible to libraries loaded later and with the GIL released. ``binaryFolder`` is the folder of
   this FMU's binary, ending in a separator; the build's record is read from
   ``<binaryFolder>../../resources/python-runtime.txt``.

   Returns NULL when a Python is ready, writes into ``chosen`` which one it is and how it was
   found, and into ``*alive`` the functions that tell whether it is still up; otherwise returns a message (in static
   storage) that says what failed, every place tried and how to name a Python. The caller holds
   the process-wide lock (process.h). */
const char *pythonEnsure(const char *binaryFolder, char *chosen, size_t size, PythonLiveness *alive);

/* The function ``name`` of the library that holds ``beside`` (a function of one Python), or of
   the program where that Python is linked into it; NULL if it has none. */
void *pythonFunction(void *beside, const char *name);

/* 1 if the last pythonEnsure refused because of a Python already in the process that this FMU
   cannot run on (another version, ABI or build), where a process of its own would run it. */
int pythonConflict(void);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
