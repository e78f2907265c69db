/*
 * The parts of the two status layers that do not depend on the FMI version: status_layer.c
 * (FMI 2.0) and status_layer3.c (FMI 3.0) are each compiled with this file into one library, so
 * every layer has its own copy of what is kept here.
 *
 * Why here: both find the folder and the name of their own library, read an attribute of the
 * modelDescription.xml two folders up (the GUID, the instantiation token), make sure a Python is
 * in the process (python_runtime.c) and load the inner library, pythonfmu's or pythonfmu3's
 * export library, from beside themselves, check an experiment's times and a step's start alike,
 * and describe their state masks in words. Only the FMI functions, their types and their states
 * differ, and those stay in the layers.
 *
 * The inner library is binaries/<platform>/pythonfmu-export.<ext> beside the layer; it stays
 * loaded for the life of the process, as the Python does.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dladdr, RTLD_NODELETE, RTLD_NOLOAD */
#endif
#include "layer_common.h"
#include "model_calls.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../boundary/channel.h"
#include "../runtime/exit_guard.h"
#include "../runtime/process.h"
#include "../runtime/python_runtime.h"

#ifdef _WIN32
#include <windows.h>
#define INNER_NAME L"pythonfmu-export.dll"
#define DESCRIPTION L"..\\..\\modelDescription.xml" /* longer than INNER_NAME: room for one is room for both */
typedef HMODULE LibHandle;
#else
#include <dlfcn.h>
#include <pthread.h>
#define INNER_NAME "pythonfmu-export.so"
#define DESCRIPTION "../../modelDescription.xml" /* longer than INNER_NAME: room for one is room for both */
typedef void *LibHandle;
#endif

#define MAX_DESCRIPTION (64 << 20) /* bytes of modelDescription.xml read at most */

char modelIdentifier[256] = "FMU";
char python[MAX_PATH_BYTES + 256] = "";
char exitGuardProblem[1024] = "";
static LibHandle innerLib = NULL;
static PythonLiveness alive;         /* whether the Python is still up, once it is */
static volatile int unloading = 0;    /* this library's destructor has run */
static char folder[MAX_PATH_BYTES] = "";     /* this library's folder, ending in a separator (UTF-8) */
static char selfPath[MAX_PATH_BYTES] = "";   /* this library's path (UTF-8) */
#ifdef _WIN32
static wchar_t folderW[MAX_PATH] = L"";
#endif

void lockLoading(void) { processLock(); }

void unlockLoading(void) { processUnlock(); }

/* At unload or exit: no later call may reach Python through this copy. */
#ifndef _WIN32
__attribute__((destructor)) static void markUnloading(void) { unloading = 1; }
#endif

/* A host that finalizes its Python destroys what holds our instances during Py_FinalizeEx, on
   the finalizing thread, which still has its thread state (Py_IsInitialized is already 0): those
   calls are served. After Py_FinalizeEx no thread has one, and nothing may touch Python. */
int pythonGone(void) {
    if (unloading) return 1;
    if (!alive.initialized || alive.initialized()) return 0;
    return !(alive.thisThread && alive.thisThread());
}

void *pythonApi(const char *name) {
    return alive.initialized ? pythonFunction((void *)alive.initialized, name) : NULL;
}

int resourcesLine(const char *name, char *out, size_t size) {
#ifdef _WIN32
    wchar_t path[MAX_PATH + 64];
    if (!folderW[0] || _snwprintf(path, MAX_PATH + 64, L"%ls..\\..\\resources\\%hs", folderW, name) < 0) return 0;
    FILE *file = _wfopen(path, L"rb");
#else
    char path[MAX_PATH_BYTES + 64];
    if (!folder[0] || snprintf(path, sizeof(path), "%s../../resources/%s", folder, name) >= (int)sizeof(path)) return 0;
    FILE *file = fopen(path, "rb");
#endif
    if (!file) return 0;
    int read = fgets(out, (int)size, file) != NULL;
    fclose(file);
    if (!read) return 0;
    size_t length = strcspn(out, "\r\n");
    if (out[length] == '\0' && length + 1 == size) return 0; /* cut short */
    out[length] = '\0';
    return length > 0;
}

void *lookup(const char *name) {
#ifdef _WIN32
    return (void *)GetProcAddress(innerLib, name);
#else
    return dlsym(innerLib, name);
#endif
}

/* The whole of an open file as a NUL-terminated text (to be freed), NULL if it cannot be read
   or is larger than MAX_DESCRIPTION; closes the file. */
static char *readText(FILE *file) {
    if (!file) return NULL;
    size_t capacity = 1 << 16, n = 0, got;
    char *text = (char *)malloc(capacity);
    while (text && (got = fread(text + n, 1, capacity - 1 - n, file)) > 0) {
        n += got;
        if (n + 1 == capacity) {
            char *larger = capacity < MAX_DESCRIPTION ? (char *)realloc(text, 2 * capacity) : NULL;
            if (!larger) { free(text); text = NULL; break; }
            text = larger;
            capacity *= 2;
        }
    }
    fclose(file);
    if (text) text[n] = '\0';
    return text;
}

const char *identify(char **description) {
    static int identified = 0;
    static const char *problem = NULL;
    *description = NULL;
    if (identified) return problem;
    identified = 1;
#ifdef _WIN32
    wchar_t path[MAX_PATH];
    HMODULE self = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)(void *)&identify, &self))
        return problem = "cannot find the folder of the FMU's binary";
    DWORD n = GetModuleFileNameW(self, path, MAX_PATH);
    if (n == 0 || n >= MAX_PATH) return problem = "the path of the FMU's binary is too long";
    wchar_t *slash = wcsrchr(path, L'\\');
    if (!slash || (size_t)(slash - path) + 1 + wcslen(DESCRIPTION) >= MAX_PATH)
        return problem = "the path of the FMU's binary is too long";
    wchar_t *dot = wcsrchr(slash, L'.');
    if (dot) *dot = L'\0';
    WideCharToMultiByte(CP_UTF8, 0, path, -1, selfPath, sizeof(selfPath), NULL, NULL);
    WideCharToMultiByte(CP_UTF8, 0, slash + 1, -1, modelIdentifier, sizeof(modelIdentifier), NULL, NULL);
    slash[1] = L'\0';
    wcscpy(folderW, path);
    WideCharToMultiByte(CP_UTF8, 0, folderW, -1, folder, sizeof(folder), NULL, NULL);
    wcscpy(slash + 1, DESCRIPTION);
    *description = readText(_wfopen(path, L"rb"));
#else
    char path[MAX_PATH_BYTES];
    Dl_info info;
    if (!dladdr((void *)&identify, &info) || !info.dli_fname)
        return problem = "cannot find the folder of the FMU's binary";
    const char *slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + strlen(DESCRIPTION) + 1 > sizeof(path)) return problem = "the path of the FMU's binary is too long";
    snprintf(selfPath, sizeof(selfPath), "%s", info.dli_fname);
    snprintf(modelIdentifier, sizeof(modelIdentifier), "%s", info.dli_fname + dir);
    char *dot = strrchr(modelIdentifier, '.');
    if (dot) *dot = '\0';
    memcpy(folder, info.dli_fname, dir);
    folder[dir] = '\0';
    snprintf(path, sizeof(path), "%s%s", folder, DESCRIPTION);
    *description = readText(fopen(path, "rb"));
#endif
    return NULL;
}

#ifndef _WIN32
/* One copy of pythonfmu's (pythonfmu3's) library per process. An importer that extracts the FMU
   afresh for every run (fmpy's simulate_fmu does) loads a new copy of it each time from another
   folder; hundreds of copies in one process ended, now and then, in a heap corruption at exit.
   The first copy loaded is kept in the process-wide table (process.c) under a hash of the
   library's bytes (so only an identical library is shared), and later loads take it. A copy
   loaded afresh gets its exit guard (exit_guard.c); where it cannot have one,
   ``exitGuardProblem`` says why. */
static void *loadShared(const char *path) {
    FILE *file = fopen(path, "rb");
    if (!file) return dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);  /* dlerror() then says why */
    unsigned long long hash = 14695981039346656037ULL;  /* FNV-1a, 64 bits */
    unsigned char block[65536];
    size_t n;
    while ((n = fread(block, 1, sizeof(block), file)) > 0)
        for (size_t i = 0; i < n; i++) hash = (hash ^ block[i]) * 1099511628211ULL;
    fclose(file);
    void *library = processLibrary(hash);
    if (library) return library;
    /* never unloaded: its interpreter state outlives this layer, which a host may unload */
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!library) return NULL;
    processAddLibrary(hash, library);
    char record[MAX_PATH_BYTES];
    snprintf(record, sizeof(record), "%s../../resources/python-runtime.txt", folder);
    const char *unguarded = installExitGuard(library, path, record);
    if (unguarded)
        snprintf(exitGuardProblem, sizeof(exitGuardProblem), "no exit guard for pythonfmu's library: %s; the "
                 "process may abort at its exit", unguarded);
    return library;
}
#endif

const char *loadInnerLibrary(const char *windowsFailure) {
    if (innerLib) return NULL;
    const char *problem = pythonEnsure(folder, python, sizeof(python), &alive);
    if (problem) return problem;
#ifdef _WIN32
    wchar_t path[MAX_PATH];
    wcscpy(path, folderW);
    wcscat(path, INNER_NAME);
    innerLib = LoadLibraryExW(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!innerLib) return windowsFailure;
    HMODULE pinned; /* never unloaded: its interpreter state outlives this layer, which a host may unload */
    GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_PIN, path, &pinned);
#else
    (void)windowsFailure;
    char path[MAX_PATH_BYTES];
    snprintf(path, sizeof(path), "%s%s", folder, INNER_NAME);
    /* RTLD_LOCAL keeps the inner library's fmi2 (fmi3) names out of the global scope.
       (RTLD_DEEPBIND would also bind its own calls to itself, but it gives it a lookup order of
       its own for libstdc++ and malloc, a known source of heap corruption.) */
    innerLib = loadShared(path);
    if (!innerLib) {
        static char reason[MAX_PATH_BYTES + 256];
        snprintf(reason, sizeof(reason), "%s", dlerror());
        return reason;
    }
#endif
    return NULL;
}

int workerPaths(char *worker, char *library, size_t size, char *error, size_t errorSize) {
    if (!folder[0] || !selfPath[0]) {
        snprintf(error, errorSize, "the folder of the FMU's binary is unknown");
        return 0;
    }
    snprintf(worker, size, "%s%s", folder, WORKER_NAME);
    snprintf(library, size, "%s", selfPath);
    FILE *file = fopen(worker, "rb");
    if (!file) {
        snprintf(error, errorSize, "this FMU carries no worker program (%s); build it with a newer gantry-crane-fmus",
                 worker);
        return 0;
    }
    fclose(file);
    return 1;
}

int chooseProcess(const char *(*loadInner)(void), char *conflict, size_t conflictSize, char *failure, size_t size) {
    char resources[MAX_PATH_BYTES + 64];
    snprintf(resources, sizeof(resources), "%s../../resources/", folder);
    int separate = channelWanted(resources, failure, size);
    if (separate) return separate;
    const char *problem = loadInner();
    if (!problem) return 0;
    char worker[MAX_PATH_BYTES + 64], library[MAX_PATH_BYTES + 64], missing[MAX_MESSAGE];
    if (pythonConflict() && workerPaths(worker, library, sizeof(worker), missing, sizeof(missing))) {
        snprintf(conflict, conflictSize, "%s", problem);
        return 1;
    }
    snprintf(failure, size, "cannot load the Python FMU library: %s", problem);
    return -1;
}

/* --- the XML of modelDescription.xml --- */

int isNameChar(char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == ':' ||
           c == '-' || c == '.';
}

const char *tagEnd(const char *p) {
    char quote = 0;
    for (; *p; p++) {
        if (quote) {
            if (*p == quote) quote = 0;
        } else if (*p == '"' || *p == '\'') {
            quote = *p;
        } else if (*p == '>') {
            return p;
        }
    }
    return NULL;
}

int attribute(const char *tag, const char *end, const char *name, char *out, size_t size) {
    const char *p = tag + 1;
    while (p < end && isNameChar(*p)) p++; /* the element's name */
    while (p < end) {
        while (p < end && !isNameChar(*p)) p++;
        const char *key = p;
        while (p < end && isNameChar(*p)) p++;
        size_t length = (size_t)(p - key);
        while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) p++;
        if (p >= end || *p != '=') continue;
        p++;
        while (p < end && (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')) p++;
        if (p >= end || (*p != '"' && *p != '\'')) return 0;
        char quote = *p++;
        const char *value = p;
        while (p < end && *p != quote) p++;
        if (length == strlen(name) && strncmp(key, name, length) == 0) {
            size_t n = (size_t)(p - value);
            if (n >= size) return 0;
            memcpy(out, value, n);
            out[n] = '\0';
            return 1;
        }
        p++;
    }
    return 0;
}

const char *element(const char *from, const char *to, const char *name) {
    size_t n = strlen(name);
    for (const char *p = strchr(from, '<'); p && p < to; p = strchr(p + 1, '<'))
        if (strncmp(p + 1, name, n) == 0 && !isNameChar(p[1 + n])) return p;
    return NULL;
}

const char *rootAttribute(const char *text, const char *name, char *out, size_t size) {
    const char *root = element(text, text + strlen(text), "fmiModelDescription");
    const char *rootEnd = root ? tagEnd(root) : NULL;
    return rootEnd && attribute(root, rootEnd, name, out, size) ? rootEnd : NULL;
}

/* --- states --- */

void describe(int mask, const char *const names[], int count, char *out, size_t size) {
    size_t listed = 0, total = 0, used;
    for (int bit = 0; bit < count; bit++) total += (mask >> bit) & 1;
    used = (size_t)snprintf(out, size, total == 1 ? "state " : "states ");
    for (int bit = 0; bit < count && used < size; bit++) {
        if (!((mask >> bit) & 1)) continue;
        const char *joint = listed == 0 ? "" : (listed + 1 == total ? " or " : ", ");
        used += (size_t)snprintf(out + used, size - used, "%s%s", joint, names[bit]);
        listed++;
    }
}

const char *stateName(int state, const char *const names[], int count) {
    const char *name = names[0];
    for (int bit = 0; bit < count; bit++)
        if (state == 1 << bit) name = names[bit];
    return name;
}

/* --- times --- */

int experimentAllowed(double start, int stopDefined, double stop, char *reason, size_t size) {
    if (isfinite(start) && !(stopDefined && !(stop >= start))) return 1;
    snprintf(reason, size, "startTime = %g s, stopTime = %g s: the start must be finite and the stop, if defined, "
             "not before it", start, stop);
    return 0;
}

int stepAllowed(double time, double point, double step, double *tolerance, char *reason, size_t size) {
    if (!(isfinite(step) && step > 0.0)) {
        snprintf(reason, size, "the communication step size is %g s; it must be a finite number > 0 s", step);
        return 0;
    }
    /* a step starts where the last one ended; the importer's own sum of the two may differ by rounding */
    double within = 1e-6 * step + 1e-12 * fabs(time);
    if (!(fabs(point - time) <= within)) {
        snprintf(reason, size, "the step starts at t = %.16g s, but the instance is at t = %.16g s (the start "
                 "time, or the end of the last step): a step must start where the last one ended", point, time);
        return 0;
    }
    if (tolerance) *tolerance = within;
    return 1;
}

void refusalText(char *text, size_t size, const char *instance, const char *function, const char *format,
                 va_list args) {
    char reason[MAX_MESSAGE];
    vsnprintf(reason, sizeof(reason), format, args);
    snprintf(text, size, "%s '%s': %s: %s", modelIdentifier, instance, function, reason);
}

/* Whether ``text`` is well-formed UTF-8 (RFC 3629: no overlong forms, surrogates or values
   beyond U+10FFFF). */
static int validUtf8(const unsigned char *text) {
    while (*text) {
        unsigned char c = *text;
        int length = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
        if (!length || (length == 2 && c < 0xC2)) return 0;
        unsigned long value = length == 1 ? c : c & (0x7F >> length);
        for (int i = 1; i < length; i++) {
            if ((text[i] & 0xC0) != 0x80) return 0;
            value = (value << 6) | (text[i] & 0x3F);
        }
        if ((length == 3 && value < 0x800) || (length == 4 && value < 0x10000) || value > 0x10FFFF ||
            (value >= 0xD800 && value <= 0xDFFF))
            return 0;
        text += length;
    }
    return 1;
}

/* The local path of a file URI (file:///p, file:/p, file://localhost/p), percent-decoded; 0 if
   ``uri`` is none. */
static int uriPath(const char *uri, char *path, size_t size) {
    const char *p;
    if (strncmp(uri, "file://localhost/", 17) == 0) p = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) p = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0 && uri[6] != '/') p = uri + 5;
    else return 0;
    size_t n = 0;
    for (; *p && n + 1 < size; p++) {
        unsigned hex;
        if (*p == '%' && sscanf(p + 1, "%2x", &hex) == 1 && isxdigit((unsigned char)p[1]) &&
            isxdigit((unsigned char)p[2])) {
            path[n++] = (char)hex;
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    path[n] = '\0';
#ifdef _WIN32
    if (path[0] == '/' && path[1] && path[2] == ':') memmove(path, path + 1, n); /* file:///C:/... */
#endif
    return 1;
}

/* The model file ``folder``/``name`` opened for reading, or NULL and why into ``out``. */
static FILE *openModelFile(const char *folder, const char *name, char *out, size_t size) {
    char path[MAX_PATH_BYTES];
    snprintf(path, sizeof(path), "%s%s%s", folder, folder[0] && folder[strlen(folder) - 1] == '/' ? "" : "/", name);
    FILE *file = fopen(path, "rb");
    if (!file) snprintf(out, size, "the model file %s cannot be read: %s", path, strerror(errno));
    return file;
}

const char *instanceProblem(const char *instanceName, const char *resources, int uri, char *out, size_t size) {
    if (instanceName && !validUtf8((const unsigned char *)instanceName)) {
        snprintf(out, size, "instanceName is not UTF-8 text; the FMU names its Python instance with it");
        return out;
    }
    if (!resources) return NULL; /* the layer's own checks say so where it matters */
    char folder[MAX_PATH_BYTES], module[256] = "";
    if (uri && !uriPath(resources, folder, sizeof(folder))) {
        snprintf(out, size, "resourceLocation %.512s is not a file URI (file:///...); this FMU runs its Python model "
                 "from its resources folder", resources);
        return out;
    }
    if (!uri) snprintf(folder, sizeof(folder), "%s", resources);
    FILE *file = openModelFile(folder, "slavemodule.txt", out, size);
    if (!file) return out;
    if (!fgets(module, sizeof(module), file)) module[0] = '\0';
    fclose(file);
    module[strcspn(module, "\r\n")] = '\0';
    if (!module[0]) {
        snprintf(out, size, "slavemodule.txt in %s names no module", folder);
        return out;
    }
    char name[sizeof(module) + 4];
    snprintf(name, sizeof(name), "%s.py", module);
    if (!(file = openModelFile(folder, name, out, size))) return out;
    fclose(file);
    return NULL;
}

char *copyString(const char *text) {
    char *copy = (char *)malloc(strlen(text) + 1);
    if (copy) strcpy(copy, text);
    return copy;
}
