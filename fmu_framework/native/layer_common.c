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

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "exit_guard.h"
#include "python_runtime.h"

#ifdef _WIN32
#include <windows.h>
#define INNER_NAME L"pythonfmu-export.dll"
#define DESCRIPTION L"..\\..\\modelDescription.xml" /* longer than INNER_NAME: room for one is room for both */
typedef HMODULE LibHandle;
static SRWLOCK loading = SRWLOCK_INIT;
#else
#include <dlfcn.h>
#include <pthread.h>
#define INNER_NAME "pythonfmu-export.so"
#define DESCRIPTION "../../modelDescription.xml" /* longer than INNER_NAME: room for one is room for both */
typedef void *LibHandle;
static pthread_mutex_t loading = PTHREAD_MUTEX_INITIALIZER;
#endif

#define MAX_DESCRIPTION (64 << 20) /* bytes of modelDescription.xml read at most */

char modelIdentifier[256] = "FMU";
char python[MAX_PATH_BYTES + 256] = "";
static LibHandle innerLib = NULL;
static char folder[MAX_PATH_BYTES] = "";     /* this library's folder, ending in a separator (UTF-8) */
#ifdef _WIN32
static wchar_t folderW[MAX_PATH] = L"";
#endif

void lockLoading(void) {
#ifdef _WIN32
    AcquireSRWLockExclusive(&loading);
#else
    pthread_mutex_lock(&loading);
#endif
}

void unlockLoading(void) {
#ifdef _WIN32
    ReleaseSRWLockExclusive(&loading);
#else
    pthread_mutex_unlock(&loading);
#endif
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
   The first copy's path is kept in an environment variable named by a hash of the library's
   bytes (so only an identical library is shared), and later loads take that copy if this
   process has it loaded (RTLD_NOLOAD: the file itself may be gone). A copy loaded afresh gets
   its exit guard (exit_guard.c); where it cannot have one, ``python`` says why. */
static void *loadShared(const char *path) {
    FILE *file = fopen(path, "rb");
    if (!file) return dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);  /* dlerror() then says why */
    unsigned long long hash = 14695981039346656037ULL;  /* FNV-1a, 64 bits */
    unsigned char block[65536];
    size_t n;
    while ((n = fread(block, 1, sizeof(block), file)) > 0)
        for (size_t i = 0; i < n; i++) hash = (hash ^ block[i]) * 1099511628211ULL;
    fclose(file);
    char name[64];
    snprintf(name, sizeof(name), "GANTRY_CRANE_FMUS_PYTHONFMU_%016llx", hash);
    const char *first = getenv(name);
    void *library = first ? dlopen(first, RTLD_NOW | RTLD_LOCAL | RTLD_NOLOAD) : NULL;
    if (library) return library;
    /* never unloaded: its interpreter state outlives this layer, which a host may unload */
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!library) return NULL;
    setenv(name, path, 1);
    const char *unguarded = installExitGuard(library, path);
    if (unguarded) {
        size_t used = strlen(python);
        snprintf(python + used, sizeof(python) - used, " (no exit guard for pythonfmu's library: %s; the process "
                 "may abort at exit)", unguarded);
    }
    return library;
}
#endif

const char *loadInnerLibrary(const char *windowsFailure) {
    if (innerLib) return NULL;
    const char *problem = pythonEnsure(folder, python, sizeof(python));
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

char *copyString(const char *text) {
    char *copy = (char *)malloc(strlen(text) + 1);
    if (copy) strcpy(copy, text);
    return copy;
}
