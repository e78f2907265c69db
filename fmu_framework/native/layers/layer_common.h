/*
 * The parts of the two status layers (status_layer.c for FMI 2.0, status_layer3.c for FMI 3.0)
 * that do not depend on the FMI version (layer_common.c): finding this library and its
 * modelDescription.xml, loading a Python and the inner library, the checks of an experiment's
 * times and of a step's start, and the words of a state mask.
 */
#ifndef LAYER_COMMON_H
#define LAYER_COMMON_H

#include <stdarg.h>
#include <stddef.h>

#define MAX_MESSAGE 4096 /* bytes of a message to the importer */
#define MAX_PATH_BYTES 4096 /* bytes of a path (UTF-8) */

/* None of this is exported from the layer: a host must see only the FMI functions, and two FMUs'
   layers in one process must each call their own copy. (On Windows only what is dllexport'd, the
   FMI functions, is exported.) */
#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* This library's file name without its extension, "FMU" until identify() has found it: the
   model identifier that begins every message of the layer. */
extern char modelIdentifier[256];
/* Which Python the FMU runs in, and how it was found; "" until loadInnerLibrary() has loaded it. */
extern char python[MAX_PATH_BYTES + 256];

/* Why pythonfmu's library has no exit guard (exit_guard.c), "" if it has one: a warning to give. */
extern char exitGuardProblem[1024];

/* The process-wide lock (runtime/process.c) that every FMU of this project shares: hosts may
   instantiate from several threads at once, and several FMUs at once. identify(),
   loadInnerLibrary() and the inner library's instantiation and freeing are called between
   these two. */
void lockLoading(void);
void unlockLoading(void);

/* 1 once no call may reach Python: the interpreter was finalized (by a Python host, before its
   exit handlers free what is left) or this library is being unloaded. */
int pythonGone(void);

/* Finds the folder and the name of this library, once; returns an error text (static) or NULL,
   the same on every call. The first call also reads the modelDescription.xml of the extracted FMU
   (two folders above the binary) and hands its text to the caller in ``*description`` (NUL-
   terminated, to be freed; NULL where it cannot be read: an importer that did not extract it
   there gets no checks against it); later calls set it to NULL. The caller holds the lock. */
const char *identify(char **description);

/* Makes sure a Python is in the process (python_runtime.c) and loads the inner library,
   pythonfmu-export beside this one, once identify() has succeeded; returns an error text or NULL
   once it is loaded. ``windowsFailure`` is the text for a DLL that does not load (Windows gives
   no reason worth passing on). The caller holds the lock. */
const char *loadInnerLibrary(const char *windowsFailure);

/* The separate-process mode (boundary/channel.h): the worker program beside this library and this
   library's own path, once identify() has found them; 0 and why in ``error`` if there is none. */
int workerPaths(char *worker, char *library, size_t size, char *error, size_t errorSize);
/* Where this FMU's instances are to run: 1 in worker processes of their own (the importer's
   GANTRY_CRANE_FMUS_SEPARATE_PROCESS, else the build's default in resources/separate-process.txt,
   or, with ``conflict`` saying why, a Python already in the process that this FMU cannot run
   on); 0 in this process, its Python and inner library loaded by ``loadInner`` (the layer's);
   -1 and why in ``failure`` if in neither. The caller holds the loading lock. */
int chooseProcess(const char *(*loadInner)(void), char *conflict, size_t conflictSize, char *failure, size_t size);

/* The function ``name`` of the inner library; NULL if it lacks it. */
void *lookup(const char *name);

/* The function ``name`` of the Python the inner library runs on, once loadInnerLibrary has
   succeeded; NULL before, or if that Python has none. */
void *pythonApi(const char *name);

/* The first line of resources/``name`` of this FMU (two folders above the binary), without its
   line end, into ``out``; 0 if it cannot be read or does not fit. */
int resourcesLine(const char *name, char *out, size_t size);

/* --- the XML of modelDescription.xml: enough to read attributes, without a parser --- */

/* Whether ``c`` may be part of an XML name. */
int isNameChar(char c);
/* The end ('>') of the tag that ``p`` is in, skipping quoted attribute values; NULL if none. */
const char *tagEnd(const char *p);
/* Copies the value of attribute ``name`` of the tag [tag, end) into ``out``; 0 if it has none
   (or one that does not fit). */
int attribute(const char *tag, const char *end, const char *name, char *out, size_t size);
/* The start of element ``name`` in [from, to), NULL if there is none. */
const char *element(const char *from, const char *to, const char *name);
/* Copies attribute ``name`` of the root element, <fmiModelDescription>, of ``text`` into ``out``
   (the GUID in FMI 2.0, the instantiation token in FMI 3.0); returns the end of the root's tag,
   or NULL, with ``out`` unchanged, if the root or the attribute is missing. */
const char *rootAttribute(const char *text, const char *name, char *out, size_t size);

/* --- states --- */

/* The states of a mask in words: "state A", "states A, B or C"; bit i of the mask is state
   ``names[i]``, of ``count``. */
void describe(int mask, const char *const names[], int count, char *out, size_t size);
/* The name of ``state``, a single bit; ``names[0]`` if it is none of them. */
const char *stateName(int state, const char *const names[], int count);

/* --- times, in seconds --- */

/* 1 if an experiment from ``start`` to ``stop`` (if ``stopDefined``) can be run; else 0, and the
   reason in ``reason``. */
int experimentAllowed(double start, int stopDefined, double stop, char *reason, size_t size);
/* 1 if a communication step of ``step`` from ``point`` may be taken by an instance at ``time`` (the
   start time, or the end of its last step), and then how far the start may be off in
   ``*tolerance`` (unless NULL); else 0, and the reason in ``reason``. */
int stepAllowed(double time, double point, double step, double *tolerance, char *reason, size_t size);

/* The text of a refusal, "<model> '<instance>': <function>: <reason>", the reason formatted from
   ``format`` and ``args`` (printf), into ``text``. */
void refusalText(char *text, size_t size, const char *instance, const char *function, const char *format,
                 va_list args);

/* Why an instance named ``instanceName`` with its resources at ``resources`` (a file URI where
   ``uri``, FMI 2.0's resourceLocation, else a path, FMI 3.0's resourcePath) cannot be made, or
   NULL: a name that is not UTF-8 (pythonfmu cannot make a Python string of it), a resources
   folder whose model files cannot be read (pythonfmu would crash on them). The text is written
   into ``out``. */
const char *instanceProblem(const char *instanceName, const char *resources, int uri, char *out, size_t size);

/* A copy of ``text`` (malloc'd), NULL if there is no memory. */
char *copyString(const char *text);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
