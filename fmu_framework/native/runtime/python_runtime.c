/*
 * Bringing up, or joining, the CPython that pythonfmu's export library runs in.
 *
 * Why: pythonfmu's library calls the Python C API but is not linked to a libpython, so a host
 * that is not Python (a C++ master, Simulink, Dymola) fails to load it ("undefined symbol:
 * _Py_NoneStruct") unless the user preloads one. This file finds a Python, loads it with its
 * symbols global and starts it before the status layer loads pythonfmu's library. The host is
 * someone's unsaved work: nothing here may end its process, so every failure is a message.
 *
 * The caller holds the process-wide lock (process.c), which every FMU of this project in the
 * process shares, so one Python is started once, whatever FMUs start at the same moment.
 *
 * First, a Python already in the process (a Python host, another FMU of ours, or a libpython a
 * host loaded itself), found by the loader's global scope and by every libpython3.* mapped:
 *   - initialized and compatible (the minor this FMU needs, not free-threaded, no debug ABI): it
 *     is joined, and a self-contained FMU brings its packed modules onto that interpreter's path
 *     (its zip and extension modules, after the libraries they need), so FMUs of any order work;
 *   - initialized and incompatible: refused by name, never joined;
 *   - loaded but not initialized: that one or none, since a second libpython would take over none
 *     of its symbols.
 * No two libpythons are ever initialized in one process.
 *
 * Otherwise, the first that loads of:
 *   1. the library or installation folder named by GANTRY_CRANE_FMUS_PYTHON; if it does not
 *      start, the search ends there (a named Python is not silently replaced by another);
 *   2. the Python packed in a self-contained FMU (the record's "packed" line, packing.py): its
 *      library beside this binary, started isolated; if it is there but does not start, the
 *      search ends with that reason, as a half-started interpreter must not meet a second one;
 *   3. the Pythons this user's builds ran in (the user's pythons.txt, written by the build:
 *      no path of the build machine is inside the FMU);
 *   4. linux64: the versions the FMU has starters for, by soname on the loader's search path;
 *      win64: the folders on PATH that hold python3.dll, then the registry's
 *      PythonCore\3.X\InstallPath.
 * A candidate is refused when it is not a CPython, is a version this FMU has no starter for,
 * or has no standard library where its home would be.
 *
 * linux64 starts every interpreter with Py_InitializeFromConfig (packed_python.c, compiled per
 * Python version), never Py_InitializeEx, which calls exit() when the interpreter cannot start.
 * win64 starts an installed Python with Py_InitializeEx: no Windows CPython's headers are at
 * hand where the FMUs are built (docs/importing.md says so).
 *
 * The interpreter is never finalized by an FMU, and neither it nor pythonfmu's library is ever
 * unloaded while the process lives: a host that unloads the FMU and loads it again (Simulink
 * between runs) finds both as they were. pythonfmu takes the GIL around each of its calls, so
 * the GIL is released once the interpreter is up, and any thread of the host may call the FMU.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dladdr, dl_iterate_phdr, RTLD_DEFAULT */
#endif
#include "python_runtime.h"

#include "manifest.h"
#include "process.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#include <limits.h>
#include <link.h>
#include <sys/stat.h>
#include <unistd.h>
#endif

#define PATH_BYTES 4096
#define MAX_VERSIONS 32
#define MAX_PRELOADS 16
#define RECORD "../../resources/python-runtime.txt"

typedef void InitializeExFn(int);
typedef void *SaveThreadFn(void);
typedef const char *GetVersionFn(void);
typedef wchar_t *DecodeLocaleFn(const char *, size_t *);
typedef void SetPythonHomeFn(const wchar_t *);
typedef void *LookupFn(const char *);
typedef const char *StartFn(LookupFn *, int, const char *, const char *const *, int, char *, size_t);

/* The Python C API functions used here, from one library. */
typedef struct {
    GetVersionFn *getVersion;
    IsInitializedFn *isInitialized;
    InitializeExFn *initializeEx;   /* win64 only */
    SaveThreadFn *saveThread;
    DecodeLocaleFn *decodeLocale;
    SetPythonHomeFn *setPythonHome; /* win64 only; deprecated since 3.11 */
} PythonApi;

/* What the build recorded (resources/python-runtime.txt). */
typedef struct {
    int minor;              /* the build's Python 3.minor; -1 unknown */
    int runsOn[MAX_VERSIONS]; /* the minors the FMU runs on */
    int nRunsOn;
    int oldest;             /* the oldest of them */
    int starters[MAX_VERSIONS]; /* the minors it has starters for on Linux (python-start/3.X.so) */
    int nStarters;
    char packed[PATH_BYTES]; /* a self-contained FMU: the folder of its packed libpython, relative
                                to the binary's; "" for an FMU without one */
    int packedMinor;        /* the packed Python's 3.minor */
    char preload[MAX_PRELOADS][PATH_BYTES]; /* libraries its extension modules need, relative to
                                               that folder, loaded before it in this order */
    int nPreload;
} Record;

static Record record;
static char tried[8192];   /* the places tried, one line each */
static size_t triedUsed;
static int triedCount;
static IsInitializedFn *chosenAlive; /* Py_IsInitialized of the Python found */
static int conflicting;               /* the last refusal was of a Python already in the process */

static void note(const char *format, ...) {
    if (triedUsed + 8 >= sizeof(tried)) return;
    triedCount++;
    triedUsed += (size_t)snprintf(tried + triedUsed, sizeof(tried) - triedUsed, "\n  %d. ", triedCount);
    if (triedUsed >= sizeof(tried)) { triedUsed = sizeof(tried) - 1; return; }
    va_list args;
    va_start(args, format);
    int n = vsnprintf(tried + triedUsed, sizeof(tried) - triedUsed, format, args);
    va_end(args);
    if (n > 0) triedUsed += (size_t)n;
    if (triedUsed >= sizeof(tried)) triedUsed = sizeof(tried) - 1;
}

/* The minors of "3.11 3.12 ..." into ``minors`` (read in place, without strtok's hidden state);
   their count, and the oldest into ``*oldest`` (unless NULL). */
static int versions(const char *value, int minors[], int *oldest) {
    int n = 0;
    for (const char *item = value; *item && n < MAX_VERSIONS;) {
        int minor, used = 0;
        if (sscanf(item, " 3.%d%n", &minor, &used) != 1 || used == 0) break;
        minors[n++] = minor;
        if (oldest && (*oldest == 0 || minor < *oldest)) *oldest = minor;
        item += used;
    }
    return n;
}

/* Reads the record; on failure the record stays empty and the reason is noted. */
static void readRecord(const char *binaryFolder) {
    char path[PATH_BYTES];
    memset(&record, 0, sizeof(record));
    record.minor = -1;
    snprintf(path, sizeof(path), "%s%s", binaryFolder, RECORD);
    FILE *file = fopen(path, "r");
    if (!file) {
        note("the build's record %s cannot be read, so the Python versions this FMU runs on are unknown", path);
        return;
    }
    char line[PATH_BYTES + 64];
    while (fgets(line, sizeof(line), file)) {
        line[strcspn(line, "\r\n")] = '\0';
        char *value = strchr(line, ' ');
        if (line[0] == '#' || !value) continue;
        *value++ = '\0';
        if (strcmp(line, "version") == 0) sscanf(value, "3.%d", &record.minor);
        else if (strcmp(line, "packed") == 0) {
            char *minor = strrchr(value, ' ');
            if (minor && sscanf(minor + 1, "3.%d", &record.packedMinor) == 1) {
                *minor = '\0';
                snprintf(record.packed, sizeof(record.packed), "%s", value);
            }
        } else if (strcmp(line, "preload") == 0 && record.nPreload < MAX_PRELOADS)
            snprintf(record.preload[record.nPreload++], PATH_BYTES, "%s", value);
        else if (strcmp(line, "runs-on") == 0)
            record.nRunsOn = versions(value, record.runsOn, &record.oldest);
        else if (strcmp(line, "starters") == 0)
            record.nStarters = versions(value, record.starters, NULL);
    }
    fclose(file);
}

/* "3.11.7" of a version string "3.11.7 (main, ...)", and its minor. */
static int versionOf(const PythonApi *api, char *text, size_t size) {
    const char *version = api->getVersion();
    size_t n = strcspn(version, " ");
    if (n >= size) n = size - 1;
    memcpy(text, version, n);
    text[n] = '\0';
    int major = 0, minor = -1;
    if (sscanf(text, "%d.%d", &major, &minor) != 2 || major != 3) return -1;
    return minor;
}

/* Starts the packed interpreter whose runtime folder python3.minor lies in ``folder`` (``separator``
   between the parts of a path, ``extensions`` the name of its extension modules' folder) with its
   ``start`` function and ``lookup``; writes ``chosen`` (naming ``shown``) and returns 1, or the
   reason in ``failure`` and -1. */
static int startPacked(StartFn *start, LookupFn *lookup, const char *folder, char separator,
                       const char *extensionFolder, const char *version, const char *shown, char *chosen, size_t size,
                       char *failure, size_t failureSize) {
    const char *what = "the Python packed in this FMU";
    char home[PATH_BYTES + 32], zip[PATH_BYTES + 64], extensions[PATH_BYTES + 64], reason[1024];
    snprintf(home, sizeof(home), "%s%cpython3.%d", folder, separator, record.packedMinor);
    snprintf(zip, sizeof(zip), "%s%cpython3%d.zip", home, separator, record.packedMinor);
    snprintf(extensions, sizeof(extensions), "%s%c%s", home, separator, extensionFolder);
    const char *paths[2] = {zip, extensions};
    const char *problem = start(lookup, 1, home, paths, 2, reason, sizeof(reason));
    if (problem) {
        snprintf(failure, failureSize, "%s (%s) did not start: %s", what, shown, problem);
        return -1;
    }
    snprintf(chosen, size, "%s: Python %s, %s, isolated", what, version, shown);
    return 1;
}

#ifndef _WIN32
/* ------------------------------------------------------------------------------------------ */
/* linux64                                                                                    */

typedef int GilEnsureFn(void);
typedef void GilReleaseFn(int);
typedef void *SysGetObjectFn(const char *);
typedef void *DecodeFsFn(const char *);
typedef int ListAppendFn(void *, void *);
typedef int ContainsFn(void *, void *);
typedef void DecRefFn(void *);
typedef const char *AsUtf8Fn(void *);
typedef void ErrClearFn(void);
typedef void *GetAttributeFn(void *, const char *);
typedef int IsTrueFn(void *);

static int exists(const char *path) {
    struct stat info;
    return stat(path, &info) == 0;
}

/* The folder whose lib/python3.minor (or lib64/) holds the standard library, into ``home``. */
static int landmark(const char *folder, int minor) {
    char path[PATH_BYTES];
    snprintf(path, sizeof(path), "%s/lib/python3.%d/os.py", folder, minor);
    if (exists(path)) return 1;
    snprintf(path, sizeof(path), "%s/lib64/python3.%d/os.py", folder, minor);
    return exists(path);
}

/* The home of a library: PYTHONHOME if set, the recorded one, else the nearest folder above the
   library that holds its standard library. Returns NULL or why there is none. */
static const char *findHome(const char *library, int minor, const char *recorded, char *home, char *reason,
                            size_t size) {
    const char *user = getenv("PYTHONHOME");
    if (user && *user) {
        snprintf(home, PATH_BYTES, "%.*s", (int)strcspn(user, ":"), user);
        if (landmark(home, minor)) return NULL;
        snprintf(reason, size, "PYTHONHOME=%s holds no lib/python3.%d/os.py", user, minor);
        return reason;
    }
    if (recorded && recorded[0] && landmark(recorded, minor)) {
        snprintf(home, PATH_BYTES, "%s", recorded);
        return NULL;
    }
    snprintf(home, PATH_BYTES, "%s", library);
    for (int level = 0; level < 4; level++) {
        char *slash = strrchr(home, '/');
        if (!slash) break;
        *slash = '\0';
        if (landmark(home[0] ? home : "/", minor)) {
            if (!home[0]) strcpy(home, "/");
            return NULL;
        }
    }
    snprintf(reason, size, "no standard library (lib/python3.%d/os.py) in the folders above %s; name its "
             "installation folder with PYTHONHOME", minor, library);
    return reason;
}

static int bind(void *handle, PythonApi *api) {
    memset(api, 0, sizeof(*api));
    api->getVersion = (GetVersionFn *)dlsym(handle, "Py_GetVersion");
    api->isInitialized = (IsInitializedFn *)dlsym(handle, "Py_IsInitialized");
    return api->getVersion && api->isInitialized && dlsym(handle, "Py_InitializeFromConfig");
}

/* Whether this FMU has a starter for Python 3.minor (it was built against that version's headers). */
static int hasStarter(int minor) {
    for (int i = 0; i < record.nStarters; i++)
        if (record.starters[i] == minor) return 1;
    return 0;
}

/* The library being started, for its starter's lookups. */
static void *startedLibrary;
static void *lookupStarted(const char *name) { return dlsym(startedLibrary, name); }

/* The starter of this FMU for Python 3.minor, or NULL and why in ``reason``. */
static StartFn *loadStarter(const char *binaryFolder, int minor, char *reason, size_t size) {
    char path[PATH_BYTES + 64];
    snprintf(path, sizeof(path), "%spython-start/3.%d.so", binaryFolder, minor);
    void *starter = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    StartFn *start = starter ? (StartFn *)dlsym(starter, "gantryStartPython") : NULL;
    if (!start) snprintf(reason, size, "its starter %s does not load: %s", path, dlerror());
    return start;
}

/* The versions this FMU has starters for, as "3.11, 3.12". */
static void startersListed(char *out, size_t size) {
    size_t used = 0;
    out[0] = '\0';
    for (int i = 0; i < record.nStarters && used < size; i++)
        used += (size_t)snprintf(out + used, size - used, "%s3.%d", i ? ", " : "", record.starters[i]);
    if (!record.nStarters) snprintf(out, size, "none");
}

/* Tries one library (a path or a soname) with its home ``recordedHome`` (or NULL: found beside
   it): 1 when it is loaded, global and started; 0 when it cannot be used (noted); -1 when it was
   started and failed (the reason in ``failure``: it is half-started, nothing else may start). */
static int tryLibrary(const char *binaryFolder, const char *what, const char *name, const char *recordedHome,
                      char *chosen, size_t size, char *failure, size_t failureSize) {
    void *handle = dlopen(name, RTLD_NOW | RTLD_LOCAL); /* local until it is known to be the one */
    if (!handle) {
        note("%s: %s", what, dlerror());
        return 0;
    }
    PythonApi api;
    char version[64], reason[PATH_BYTES + 256], home[PATH_BYTES], file[PATH_BYTES], starters[256];
    if (!bind(handle, &api)) {
        note("%s: %s is not a CPython 3.8 or newer library (it lacks Py_InitializeFromConfig or Py_GetVersion)",
             what, name);
        dlclose(handle);
        return 0;
    }
    Dl_info info;
    if (!dladdr((void *)api.getVersion, &info) || !info.dli_fname) info.dli_fname = name;
    if (!realpath(info.dli_fname, file)) snprintf(file, sizeof(file), "%s", info.dli_fname);
    int minor = versionOf(&api, version, sizeof(version));
    const char *problem = NULL;
    StartFn *start = NULL;
    startersListed(starters, sizeof(starters));
    if (minor < 0) {
        problem = "not a Python 3";
    } else if (strstr(api.getVersion(), "free-threading")) {
        problem = "a free-threaded build; pythonfmu's library needs the GIL";
    } else if (!hasStarter(minor)) {
        snprintf(reason, sizeof(reason), "this FMU was built with starters for Python %s only", starters);
        problem = reason;
    } else if (!(problem = findHome(file, minor, recordedHome, home, reason, sizeof(reason)))) {
        start = loadStarter(binaryFolder, minor, reason, sizeof(reason));
        if (!start) problem = reason;
    }
    if (problem) {
        note("%s: %s (Python %s): %s", what, file, version, problem);
        dlclose(handle);
        return 0;
    }
    /* global: pythonfmu's library and the standard library's extension modules resolve their
       Python symbols in it; never unloaded, as the interpreter is never finalized */
    void *global = dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE | RTLD_NOLOAD);
    dlclose(handle);
    if (!global) {
        note("%s: %s cannot be made global: %s", what, file, dlerror());
        return 0;
    }
    char error[1024];
    startedLibrary = global;
    if (start(lookupStarted, 0, home, NULL, 0, error, sizeof(error))) {
        snprintf(failure, failureSize, "%s: %s (Python %s, home %s) did not start: %s. Check PYTHONPATH and "
                 "PYTHONHOME in the host's environment, or name another Python with %s", what, file, version, home,
                 error, PYTHON_VARIABLE);
        return -1;
    }
    chosenAlive = api.isInitialized;
    snprintf(chosen, size, "%s: Python %s, %s, home %s", what, version, file, home);
    return 1;
}

/* The folder of the packed runtime, resolved, into ``resolved``; 0 (noted) if it is missing. */
static int packedFolder(const char *binaryFolder, const char *what, char *resolved) {
    char folder[PATH_BYTES];
    snprintf(folder, sizeof(folder), "%s%s", binaryFolder, record.packed);
    if (realpath(folder, resolved)) return 1;
    note("%s: its folder %s is missing", what, folder);
    return 0;
}

/* Checks the packed runtime in ``resolved`` (binaries/<platform> of the FMU that carries it)
   against the SHA-256 its build recorded (manifest.c), before any of it is loaded; NULL, or why
   it is refused (static). */
static const char *packedModified(const char *resolved) {
    static char problem[2 * PATH_BYTES];
    char root[PATH_BYTES + 16], reason[2 * PATH_BYTES - 128];
    snprintf(root, sizeof(root), "%s/../..", resolved);
    if (!manifestCheck(root, reason, sizeof(reason))) return NULL;
    snprintf(problem, sizeof(problem), "the Python packed in this FMU is not as its build packed it, so it is not "
             "run: %s. Unpack the FMU again from its .fmu file, or build it anew", reason);
    return problem;
}

/* Loads the libraries the packed extension modules need, in the recorded order; 0 (noted) if one fails. */
static int preloadPacked(const char *resolved, const char *what) {
    char path[2 * PATH_BYTES];
    for (int i = 0; i < record.nPreload; i++) {
        snprintf(path, sizeof(path), "%s/%s", resolved, record.preload[i]);
        if (!dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE)) {
            note("%s: %s", what, dlerror());
            return 0;
        }
    }
    return 1;
}

/* Starts the Python packed in a self-contained FMU (packing.py lays it out): 1 when it is up, 0
   when it cannot be loaded (noted), -1 when it was loaded but did not start (the reason in
   ``failure``: no other Python may be tried in this process then), -2 when its files are not
   the ones the build packed (the reason in ``failure``: none is loaded). */
static int tryPacked(const char *binaryFolder, char *chosen, size_t size, char *failure, size_t failureSize) {
    const char *what = "the Python packed in this FMU";
    char resolved[PATH_BYTES], library[PATH_BYTES + 64], path[2 * PATH_BYTES], version[64];
    if (!packedFolder(binaryFolder, what, resolved)) return 0;
    const char *modified = packedModified(resolved);
    if (modified) {
        snprintf(failure, failureSize, "%s", modified);
        return -2;
    }
    if (!preloadPacked(resolved, what)) return 0;
    snprintf(library, sizeof(library), "%s/libpython3.%d.so.1.0", resolved, record.packedMinor);
    void *handle = dlopen(library, RTLD_NOW | RTLD_LOCAL); /* local until it is known to be the one */
    PythonApi api;
    if (!handle) {
        note("%s: %s", what, dlerror());
        return 0;
    }
    if (!bind(handle, &api) || versionOf(&api, version, sizeof(version)) != record.packedMinor) {
        note("%s: %s is not the CPython 3.%d the build packed", what, library, record.packedMinor);
        dlclose(handle);
        return 0;
    }
    snprintf(path, sizeof(path), "%s/python3.%d/start.so", resolved, record.packedMinor);
    void *starter = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    StartFn *start = starter ? (StartFn *)dlsym(starter, "gantryStartPython") : NULL;
    if (!start) {
        note("%s: %s", what, dlerror());
        dlclose(handle);
        return 0;
    }
    startedLibrary = dlopen(library, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE | RTLD_NOLOAD);
    dlclose(handle);
    if (!startedLibrary) {
        note("%s: %s cannot be made global: %s", what, library, dlerror());
        return 0;
    }
    chosenAlive = api.isInitialized;
    return startPacked(start, lookupStarted, resolved, '/', "lib-dynload", version, library, chosen, size, failure,
                       failureSize);
}

/* --- a Python already in the process --- */

#define MAX_MAPPED 8
typedef struct {
    char names[MAX_MAPPED][PATH_BYTES];
    int n;
} Mapped;

/* Collects the libpython3.X objects mapped in the process (not the stable-ABI forwarder). */
static int collect(struct dl_phdr_info *info, size_t size, void *data) {
    (void)size;
    Mapped *mapped = (Mapped *)data;
    const char *name = info->dlpi_name ? info->dlpi_name : "";
    const char *base = strrchr(name, '/');
    base = base ? base + 1 : name;
    if (strncmp(base, "libpython3.", 11) == 0 && strncmp(base, "libpython3.so", 13) != 0 && mapped->n < MAX_MAPPED)
        snprintf(mapped->names[mapped->n++], PATH_BYTES, "%s", name);
    return 0;
}

typedef struct {
    int state;              /* 0: no libpython; 1: one loaded, not initialized; 2: one initialized */
    void *handle;           /* where its symbols are found */
    PythonApi api;
    char where[PATH_BYTES]; /* its file */
} Present;

/* The Python in the process: the loader's global scope first (a Python host, or one an FMU made
   global), then every libpython mapped, even one a host loaded with local symbols. */
static void presentPython(Present *present) {
    memset(present, 0, sizeof(*present));
    Mapped mapped = {.n = 0};
    dl_iterate_phdr(collect, &mapped); /* names only: no dlopen under the loader's lock */
    for (int i = -1; i < mapped.n && present->state < 2; i++) {
        void *handle = i < 0 ? RTLD_DEFAULT : dlopen(mapped.names[i], RTLD_LAZY | RTLD_NOLOAD);
        PythonApi api;
        if (!handle) continue;
        if (!bind(handle, &api)) {
            if (i >= 0) dlclose(handle);
            continue;
        }
        int initialized = api.isInitialized() ? 2 : 1;
        if (initialized <= present->state) {
            if (i >= 0) dlclose(handle); /* NOLOAD: the reference is dropped, the library stays */
            continue;
        }
        Dl_info info;
        present->state = initialized;
        present->handle = handle;
        present->api = api;
        snprintf(present->where, sizeof(present->where), "%s",
                 dladdr((void *)api.getVersion, &info) && info.dli_fname ? info.dli_fname : "the host");
    }
}

static int standardLibrary(int minor, char paths[2][PATH_BYTES + 64]);

/* Joins the initialized Python ``present`` if this FMU can run on it, bringing a self-contained
   FMU's packed modules onto its path; NULL, or why not (static). */
static const char *join(const Present *present, const char *binaryFolder, char *chosen, size_t size) {
    static char reason[2 * PATH_BYTES + 512];
    char version[64];
    int minor = versionOf(&present->api, version, sizeof(version));
    if (strstr(present->api.getVersion(), "free-threading")) {
        snprintf(reason, sizeof(reason), "this FMU needs a CPython with the GIL; the process already runs the "
                 "free-threaded CPython %s from %s", version, present->where);
        conflicting = 1;
        return reason;
    }
    int wrong = record.packed[0] ? minor != record.packedMinor : minor < 0 || (record.oldest && minor < record.oldest);
    if (wrong) {
        if (record.packed[0])
            snprintf(reason, sizeof(reason), "this FMU needs CPython 3.%d (its packed modules are built for it); "
                     "the process already runs %s from %s", record.packedMinor, version, present->where);
        else
            snprintf(reason, sizeof(reason), "this FMU needs CPython 3.%d or newer; the process already runs %s "
                     "from %s", record.oldest, version, present->where);
        conflicting = 1;
        return reason;
    }
    GilEnsureFn *ensure = (GilEnsureFn *)dlsym(present->handle, "PyGILState_Ensure");
    GilReleaseFn *release = (GilReleaseFn *)dlsym(present->handle, "PyGILState_Release");
    SysGetObjectFn *getObject = (SysGetObjectFn *)dlsym(present->handle, "PySys_GetObject");
    DecodeFsFn *decode = (DecodeFsFn *)dlsym(present->handle, "PyUnicode_DecodeFSDefault");
    ListAppendFn *append = (ListAppendFn *)dlsym(present->handle, "PyList_Append");
    ContainsFn *contains = (ContainsFn *)dlsym(present->handle, "PySequence_Contains");
    DecRefFn *decRef = (DecRefFn *)dlsym(present->handle, "Py_DecRef");
    AsUtf8Fn *asUtf8 = (AsUtf8Fn *)dlsym(present->handle, "PyUnicode_AsUTF8");
    ErrClearFn *clear = (ErrClearFn *)dlsym(present->handle, "PyErr_Clear");
    GetAttributeFn *getAttribute = (GetAttributeFn *)dlsym(present->handle, "PyObject_GetAttrString");
    IsTrueFn *isTrue = (IsTrueFn *)dlsym(present->handle, "PyObject_IsTrue");
    if (!ensure || !release || !getObject || !decode || !append || !contains || !decRef || !asUtf8 || !clear ||
        !getAttribute || !isTrue) {
        snprintf(reason, sizeof(reason), "the Python in the process (%s, %s) lacks a function of the C API this "
                 "FMU needs", version, present->where);
        return reason;
    }
    char resolved[PATH_BYTES], paths[2][PATH_BYTES + 64];
    int nPaths = 0;
    if (record.packed[0]) {
        const char *what = "the Python packed in this FMU";
        if (!packedFolder(binaryFolder, what, resolved) || !preloadPacked(resolved, what)) {
            snprintf(reason, sizeof(reason), "its packed modules cannot be brought onto the running Python's path:%s",
                     tried);
            return reason;
        }
        const char *modified = packedModified(resolved);
        if (modified) return modified;
        snprintf(paths[nPaths++], sizeof(paths[0]), "%s/python3.%d/python3%d.zip", resolved, record.packedMinor,
                 record.packedMinor);
        snprintf(paths[nPaths++], sizeof(paths[0]), "%s/python3.%d/lib-dynload", resolved, record.packedMinor);
    }
    const char *problem = NULL;
    int gil = ensure();
    if (!record.packed[0]) {
        /* an isolated interpreter (a self-contained FMU's) holds only the modules its own model
           imports: a plain FMU appends a standard library of that version, from which only what
           the interpreter lacks is taken; another interpreter is left as its host made it */
        void *flags = getObject("flags"); /* borrowed */
        void *isolated = flags ? getAttribute(flags, "isolated") : NULL;
        int yes = isolated ? isTrue(isolated) : 0;
        if (isolated) decRef(isolated);
        if (!isolated) clear();
        if (yes > 0 && standardLibrary(minor, paths)) nPaths = 2;
    }
    void *abiflags = getObject("abiflags"); /* borrowed */
    const char *flags = abiflags ? asUtf8(abiflags) : "";
    if (!flags) {
        clear();
        flags = "";
    }
    if (strchr(flags, 'd') || strchr(flags, 't')) {
        snprintf(reason, sizeof(reason), "this FMU needs CPython's default ABI; the process already runs %s with ABI "
                 "flags '%s' from %s", version, flags, present->where);
        problem = reason;
        conflicting = 1;
    }
    void *path = getObject("path"); /* borrowed */
    for (int i = 0; i < nPaths && !problem; i++) {
        void *entry = path ? decode(paths[i]) : NULL;
        int known = entry ? contains(path, entry) : -1;
        if (!entry || known < 0 || (!known && append(path, entry) != 0)) {
            clear();
            snprintf(reason, sizeof(reason), "%s cannot be added to the running Python's sys.path", paths[i]);
            problem = reason;
        }
        if (entry) decRef(entry);
    }
    release(gil);
    if (problem) return problem;
    chosenAlive = present->api.isInitialized;
    snprintf(chosen, size, "the Python already in this process: Python %s, %s%s%s%s%s", version, present->where,
             record.packed[0] ? ", with this FMU's packed modules on its path" : "",
             !record.packed[0] && nPaths ? ", with the standard library " : "",
             !record.packed[0] && nPaths ? paths[0] : "", !record.packed[0] && nPaths ? " on its path" : "");
    return NULL;
}

/* The Pythons this user's builds ran in: the build writes <config>/gantry-crane-fmus/pythons.txt
   (fmu_framework/runtime_record.py), one "3.X<TAB>library<TAB>home" a line. */
#define MAX_USER_PYTHONS 16
typedef struct {
    int minor;
    char library[PATH_BYTES], home[PATH_BYTES];
} UserPython;

/* Reads the list into ``list`` (at most MAX_USER_PYTHONS) and its file's path into ``path``;
   their count, 0 where no build ran as this user. */
static int readUserPythons(UserPython list[], char *path, size_t size) {
    char line[3 * PATH_BYTES];
    const char *config = getenv("XDG_CONFIG_HOME"), *home = getenv("HOME");
    if (config && config[0] == '/') snprintf(path, size, "%s/gantry-crane-fmus/pythons.txt", config);
    else if (home && home[0] == '/') snprintf(path, size, "%s/.config/gantry-crane-fmus/pythons.txt", home);
    else return 0;
    FILE *file = fopen(path, "r");
    if (!file) return 0;
    int n = 0;
    while (n < MAX_USER_PYTHONS && fgets(line, sizeof(line), file)) {
        line[strcspn(line, "\r\n")] = '\0';
        char *library = strchr(line, '\t');
        char *prefix = library ? strchr(library + 1, '\t') : NULL;
        if (!prefix || sscanf(line, "3.%d", &list[n].minor) != 1) continue;
        *prefix++ = '\0';
        snprintf(list[n].library, PATH_BYTES, "%s", library + 1);
        snprintf(list[n].home, PATH_BYTES, "%s", prefix);
        n++;
    }
    fclose(file);
    return n;
}

/* Tries the Pythons of this user's builds, the version this FMU was built with first; 1, 0 or -1
   as tryLibrary. */
static int tryUserPythons(const char *binaryFolder, char *chosen, size_t size, char *failure, size_t failureSize) {
    static UserPython list[MAX_USER_PYTHONS];
    char path[PATH_BYTES], what[PATH_BYTES + 64];
    int n = readUserPythons(list, path, sizeof(path)), result = 0;
    snprintf(what, sizeof(what), "the Python of this user's FMU builds (%s)", path);
    for (int pass = 0; pass < 2 && result == 0; pass++)
        for (int i = 0; i < n && result == 0; i++)
            if ((list[i].minor == record.minor) == (pass == 0))
                result = tryLibrary(binaryFolder, what, list[i].library, list[i].home, chosen, size, failure,
                                    failureSize);
    return result;
}

/* A standard library of Python 3.minor on this machine, for a plain FMU that joins an interpreter
   without one (a self-contained FMU's, isolated, holds only the modules its own model imports):
   PYTHONHOME, the Pythons of this user's builds, /usr/local and /usr. Its folder and its extension
   modules' into ``paths``; 0 if none is found. */
static int standardLibrary(int minor, char paths[2][PATH_BYTES + 64]) {
    static UserPython list[MAX_USER_PYTHONS];
    char file[PATH_BYTES];
    int n = readUserPythons(list, file, sizeof(file));
    const char *user = getenv("PYTHONHOME");
    const char *homes[MAX_USER_PYTHONS + 3];
    int count = 0;
    if (user && *user) homes[count++] = user;
    for (int i = 0; i < n; i++)
        if (list[i].minor == minor) homes[count++] = list[i].home;
    homes[count++] = "/usr/local";
    homes[count++] = "/usr";
    for (int i = 0; i < count; i++) {
        if (!landmark(homes[i], minor)) continue;
        const char *lib = strcmp(homes[i], "/") == 0 ? "" : homes[i];
        snprintf(paths[0], sizeof(paths[0]), "%s/lib/python3.%d", lib, minor);
        snprintf(paths[1], sizeof(paths[1]), "%s/lib/python3.%d/lib-dynload", lib, minor);
        return 1;
    }
    return 0;
}

static const char *ensure(const char *binaryFolder, char *chosen, size_t size) {
    static char message[sizeof(tried) + 2048];
    char soname[64], what[PATH_BYTES + 64], starters[256];
    readRecord(binaryFolder);

    const char *failed = processFailure();
    if (failed) {
        snprintf(message, sizeof(message), "a Python was started in this process and failed, so no other can be "
                 "started: %s", failed);
        return message;
    }
    Present present;
    presentPython(&present);
    if (present.state == 2) return join(&present, binaryFolder, chosen, size);
    int started = 0;
    if (present.state == 1) {
        /* a second Python beside this one would take over none of its symbols: this one or none */
        started = tryLibrary(binaryFolder, "the libpython already loaded in this process", present.where, NULL, chosen,
                             size, message, sizeof(message));
        if (started == 0) {
            snprintf(message, sizeof(message), "the process has a libpython loaded that cannot be used:%s", tried);
            conflicting = 1;
        }
    } else {
        const char *named = getenv(PYTHON_VARIABLE);
        if (named && *named) {
            struct stat info;
            snprintf(what, sizeof(what), "%s=%s", PYTHON_VARIABLE, named);
            if (stat(named, &info) != 0) {
                note("%s: there is no such file or folder", what);
            } else if (S_ISDIR(info.st_mode)) {
                int found = 0;
                for (int i = record.nStarters - 1; i >= 0 && !found; i--) {
                    char library[PATH_BYTES];
                    snprintf(library, sizeof(library), "%s/lib/libpython3.%d.so.1.0", named, record.starters[i]);
                    if (exists(library)) {
                        found = 1;
                        started = tryLibrary(binaryFolder, what, library, named, chosen, size, message, sizeof(message));
                    }
                }
                startersListed(starters, sizeof(starters));
                if (!found) note("%s: the folder holds no lib/libpython3.X.so.1.0 of a version this FMU runs on (%s)",
                                 what, starters);
            } else {
                started = tryLibrary(binaryFolder, what, named, NULL, chosen, size, message, sizeof(message));
            }
            if (started == 0)
                snprintf(message, sizeof(message), "the Python named by %s cannot be used:%s\nName a Python this FMU "
                         "runs on (its libpython3.X.so.1.0, or its installation folder), or unset %s to let the FMU "
                         "search", PYTHON_VARIABLE, tried, PYTHON_VARIABLE);
        } else {
            if (record.packed[0]) started = tryPacked(binaryFolder, chosen, size, message, sizeof(message));
            if (!started) started = tryUserPythons(binaryFolder, chosen, size, message, sizeof(message));
            for (int i = -1; i < record.nStarters && !started; i++) {
                int minor = i < 0 ? record.minor : record.starters[i];
                if (minor < 0 || (i >= 0 && minor == record.minor) || !hasStarter(minor)) continue;
                snprintf(soname, sizeof(soname), "libpython3.%d.so.1.0", minor);
                snprintf(what, sizeof(what), "%s on the loader's search path", soname);
                started = tryLibrary(binaryFolder, what, soname, NULL, chosen, size, message, sizeof(message));
            }
            startersListed(starters, sizeof(starters));
            if (!started)
                snprintf(message, sizeof(message), "no Python could be loaded; tried, in this order:%s\nName a Python "
                         "%s with the environment variable %s: its libpython3.X.so.1.0, or its installation folder "
                         "(a prefix with lib/libpython3.X.so.1.0)", tried, starters, PYTHON_VARIABLE);
        }
    }
    if (started > 0) return NULL;
    if (started == -1) processFail(message); /* -2: refused before anything was loaded */
    return message;
}
#else
/* ------------------------------------------------------------------------------------------ */
/* win64: python3.dll (the stable ABI that pythonfmu's library imports) beside python3X.dll   */

static void utf8(const wchar_t *text, char *out, size_t size) {
    if (!WideCharToMultiByte(CP_UTF8, 0, text, -1, out, (int)size, NULL, NULL)) snprintf(out, size, "?");
}

/* Brings an installed interpreter up: its home (unless PYTHONHOME is set), no signal handlers,
   and the GIL released for pythonfmu, which takes it around each call. */
static void initialize(const PythonApi *api, const char *home) {
    const char *user = getenv("PYTHONHOME");
    if (!(user && *user) && home && api->setPythonHome)
        api->setPythonHome(api->decodeLocale(home, NULL)); /* kept for the life of the process */
    api->initializeEx(0);
    api->saveThread(); /* the thread state is kept: the interpreter is never finalized */
}

static int existsW(const wchar_t *path) { return GetFileAttributesW(path) != INVALID_FILE_ATTRIBUTES; }

static int bindW(HMODULE module, PythonApi *api) {
    api->getVersion = (GetVersionFn *)(void *)GetProcAddress(module, "Py_GetVersion");
    api->isInitialized = (IsInitializedFn *)(void *)GetProcAddress(module, "Py_IsInitialized");
    api->initializeEx = (InitializeExFn *)(void *)GetProcAddress(module, "Py_InitializeEx");
    api->saveThread = (SaveThreadFn *)(void *)GetProcAddress(module, "PyEval_SaveThread");
    api->decodeLocale = (DecodeLocaleFn *)(void *)GetProcAddress(module, "Py_DecodeLocale");
    api->setPythonHome = (SetPythonHomeFn *)(void *)GetProcAddress(module, "Py_SetPythonHome");
    return api->getVersion && api->isInitialized && api->initializeEx && api->saveThread && api->decodeLocale;
}

/* Loads a DLL by full path and pins it: it stays loaded for the life of the process. */
static HMODULE loadPinned(const wchar_t *path) {
    HMODULE module = LoadLibraryExW(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    HMODULE pinned;
    if (module) GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_PIN, path, &pinned);
    return module;
}

/* Tries a Python installation folder (python3X.dll, python3.dll, Lib\os.py); 1 when it is up. */
static int tryFolder(const char *what, const wchar_t *folder, char *chosen, size_t size) {
    char shown[PATH_BYTES], version[64];
    wchar_t path[MAX_PATH];
    utf8(folder, shown, sizeof(shown));
    int minor = -1;
    for (int candidate = 40; candidate >= record.oldest && minor < 0; candidate--) {
        _snwprintf(path, MAX_PATH, L"%ls\\python3%d.dll", folder, candidate);
        path[MAX_PATH - 1] = L'\0';
        if (existsW(path)) minor = candidate;
    }
    if (minor < 0) {
        note("%s: %s holds no python3X.dll of Python 3.%d or newer", what, shown, record.oldest);
        return 0;
    }
    wchar_t stable[MAX_PATH], os[MAX_PATH], zip[MAX_PATH];
    _snwprintf(stable, MAX_PATH, L"%ls\\python3.dll", folder);
    _snwprintf(os, MAX_PATH, L"%ls\\Lib\\os.py", folder);
    _snwprintf(zip, MAX_PATH, L"%ls\\python3%d.zip", folder, minor); /* the embeddable distribution */
    stable[MAX_PATH - 1] = os[MAX_PATH - 1] = zip[MAX_PATH - 1] = L'\0';
    if (!existsW(stable)) {
        note("%s: %s has no python3.dll (the stable-ABI library pythonfmu's library imports)", what, shown);
        return 0;
    }
    const char *user = getenv("PYTHONHOME");
    if (!GetModuleHandleW(path) && !(user && *user) && !existsW(os) && !existsW(zip)) {
        note("%s: %s has no standard library (Lib\\os.py or python3%d.zip); name its home with PYTHONHOME", what,
             shown, minor);
        return 0;
    }
    HMODULE versioned = loadPinned(path); /* first, so that python3.dll's forwarders find it */
    HMODULE forwarder = versioned ? loadPinned(stable) : NULL;
    PythonApi api;
    if (!versioned || !forwarder || !bindW(versioned, &api)) {
        note("%s: %s cannot be loaded (Windows error %lu)", what, shown, (unsigned long)GetLastError());
        return 0;
    }
    versionOf(&api, version, sizeof(version));
    int initialized = api.isInitialized();
    if (!initialized) initialize(&api, shown);
    chosenAlive = api.isInitialized;
    snprintf(chosen, size, "%s: Python %s, %s", what, version, shown);
    return 1;
}

/* The folder of a path to a file, or the path itself if it is a folder. */
static void folderOf(const wchar_t *path, wchar_t *folder) {
    DWORD attributes = GetFileAttributesW(path);
    wcsncpy(folder, path, MAX_PATH - 1);
    folder[MAX_PATH - 1] = L'\0';
    if (attributes != INVALID_FILE_ATTRIBUTES && !(attributes & FILE_ATTRIBUTE_DIRECTORY)) {
        wchar_t *slash = wcsrchr(folder, L'\\');
        if (slash) *slash = L'\0';
    }
}

/* The packed Python's DLL, for the starter's lookups. */
static HMODULE packedModule;
static void *packedLookup(const char *name) { return (void *)GetProcAddress(packedModule, name); }

/* Starts the Python packed in a self-contained FMU (packing.py lays it out): 1 when it is up, 0
   when it cannot be loaded (noted), -1 when it was loaded but did not start (the reason in
   ``failure``: no other Python may be tried in this process then). */
static int tryPacked(const char *binaryFolder, char *chosen, size_t size, char *failure, size_t failureSize) {
    const char *what = "the Python packed in this FMU";
    char folder[PATH_BYTES], version[64];
    wchar_t folderW[MAX_PATH], path[MAX_PATH];
    snprintf(folder, sizeof(folder), "%s%s", binaryFolder, record.packed);
    MultiByteToWideChar(CP_UTF8, 0, folder, -1, folderW, MAX_PATH);
    _snwprintf(path, MAX_PATH, L"%ls\\python3%d.dll", folderW, record.packedMinor);
    HMODULE versioned = loadPinned(path); /* first, so that python3.dll's forwarders find it */
    _snwprintf(path, MAX_PATH, L"%ls\\python3.dll", folderW);
    HMODULE forwarder = versioned ? loadPinned(path) : NULL;
    PythonApi api;
    if (!versioned || !forwarder || !bindW(versioned, &api) ||
        versionOf(&api, version, sizeof(version)) != record.packedMinor) {
        note("%s: %s\\python3%d.dll is not a CPython 3.%d that loads (Windows error %lu)", what, folder,
             record.packedMinor, record.packedMinor, (unsigned long)GetLastError());
        return 0;
    }
    _snwprintf(path, MAX_PATH, L"%ls\\python3.%d\\start.dll", folderW, record.packedMinor);
    HMODULE starter = loadPinned(path);
    StartFn *start = starter ? (StartFn *)(void *)GetProcAddress(starter, "gantryStartPython") : NULL;
    if (!start) {
        note("%s: %s\\python3.%d\\start.dll cannot be loaded (Windows error %lu)", what, folder, record.packedMinor,
             (unsigned long)GetLastError());
        return 0;
    }
    packedModule = versioned;
    chosenAlive = api.isInitialized;
    return startPacked(start, packedLookup, folder, '\\', "DLLs", version, folder, chosen, size, failure, failureSize);
}

static const char *ensure(const char *binaryFolder, char *chosen, size_t size) {
    static char message[sizeof(tried) + 512];
    char what[PATH_BYTES + 64];
    wchar_t folder[MAX_PATH], path[MAX_PATH];
    readRecord(binaryFolder);

    for (int minor = 40; minor >= record.oldest; minor--) { /* a Python already in the process */
        _snwprintf(path, MAX_PATH, L"python3%d.dll", minor);
        HMODULE loaded = GetModuleHandleW(path);
        if (!loaded) continue;
        GetModuleFileNameW(loaded, path, MAX_PATH);
        folderOf(path, folder);
        if (tryFolder("the Python already in this process", folder, chosen, size)) return NULL;
    }
    const char *named = getenv(PYTHON_VARIABLE);
    if (named && *named) {
        snprintf(what, sizeof(what), "%s=%s", PYTHON_VARIABLE, named);
        MultiByteToWideChar(CP_UTF8, 0, named, -1, path, MAX_PATH);
        folderOf(path, folder);
        if (tryFolder(what, folder, chosen, size)) return NULL;
    }
    if (record.packed[0]) {
        int started = tryPacked(binaryFolder, chosen, size, message, sizeof(message));
        if (started > 0) return NULL;
        if (started < 0) return message;
    }
    static wchar_t search[32767];
    DWORD length = GetEnvironmentVariableW(L"PATH", search, 32767);
    if (length > 0 && length < 32767) {
        for (wchar_t *context = NULL, *entry = wcstok(search, L";", &context); entry; entry = wcstok(NULL, L";", &context)) {
            _snwprintf(path, MAX_PATH, L"%ls\\python3.dll", entry);
            path[MAX_PATH - 1] = L'\0';
            if (!existsW(path)) continue;
            char shown[PATH_BYTES];
            utf8(entry, shown, sizeof(shown));
            snprintf(what, sizeof(what), "PATH entry %s", shown);
            folderOf(path, folder);
            if (tryFolder(what, folder, chosen, size)) return NULL;
        }
    }
    HKEY roots[2] = {HKEY_CURRENT_USER, HKEY_LOCAL_MACHINE};
    const char *rootNames[2] = {"HKEY_CURRENT_USER", "HKEY_LOCAL_MACHINE"};
    for (int i = record.nRunsOn - 1; i >= 0; i--) {
        for (int r = 0; r < 2; r++) {
            wchar_t key[128];
            DWORD bytes = sizeof(folder);
            _snwprintf(key, 128, L"Software\\Python\\PythonCore\\3.%d\\InstallPath", record.runsOn[i]);
            if (RegGetValueW(roots[r], key, NULL, RRF_RT_REG_SZ, NULL, folder, &bytes) != ERROR_SUCCESS) continue;
            size_t n = wcslen(folder);
            if (n > 0 && folder[n - 1] == L'\\') folder[n - 1] = L'\0';
            snprintf(what, sizeof(what), "%s\\Software\\Python\\PythonCore\\3.%d\\InstallPath", rootNames[r],
                     record.runsOn[i]);
            if (tryFolder(what, folder, chosen, size)) return NULL;
        }
    }
    if (triedCount == 0) note("no python3.dll on PATH and no PythonCore entry in the registry");
    snprintf(message, sizeof(message), "no Python could be loaded; tried, in this order:%s\nName a 64-bit Python "
             "3.%d or newer with the environment variable %s: its installation folder (with python3.dll)",
             tried, record.oldest ? record.oldest : 11, PYTHON_VARIABLE);
    return message;
}
#endif

/* The function ``name`` of the library that holds ``function``. */
static void *symbolBeside(void *function, const char *name) {
#ifdef _WIN32
    HMODULE module = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)function, &module))
        return NULL;
    return (void *)GetProcAddress(module, name);
#else
    Dl_info info;
    void *library = dladdr(function, &info) && info.dli_fname ? dlopen(info.dli_fname, RTLD_LAZY | RTLD_NOLOAD) : NULL;
    void *found = library ? dlsym(library, name) : NULL;
    if (library) dlclose(library); /* NOLOAD: only the reference is dropped */
    return found ? found : dlsym(RTLD_DEFAULT, name); /* a Python linked into the host's program */
#endif
}

const char *pythonEnsure(const char *binaryFolder, char *chosen, size_t size, PythonLiveness *alive) {
    triedUsed = 0;
    triedCount = 0;
    tried[0] = '\0';
    chosenAlive = NULL;
    conflicting = 0;
    const char *problem = ensure(binaryFolder, chosen, size);
    alive->initialized = problem ? NULL : chosenAlive;
    alive->thisThread = problem ? NULL : (ThisThreadStateFn *)symbolBeside((void *)chosenAlive,
                                                                           "PyGILState_GetThisThreadState");
    return problem;
}

int pythonConflict(void) { return conflicting; }

void *pythonFunction(void *beside, const char *name) { return symbolBeside(beside, name); }
