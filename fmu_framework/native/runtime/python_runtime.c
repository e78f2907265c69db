/*
 * Bringing up the CPython that pythonfmu's export library runs in.
 *
 * Why: pythonfmu's library calls the Python C API but is not linked to a libpython, so a host
 * that is not Python (a C++ master, Simulink, Dymola) fails to load it ("undefined symbol:
 * _Py_NoneStruct") unless the user preloads one. This file finds a Python, loads it with its
 * symbols global and initializes it before the status layer loads pythonfmu's library.
 *
 * Search order, the first that loads wins:
 *   1. a Python already in the process (a Python host; or a libpython a host loaded itself);
 *   2. the library or installation folder named by GANTRY_CRANE_FMUS_PYTHON;
 *   3. the Python packed in a self-contained FMU (the record's "packed" line, packing.py): its
 *      library beside this binary, started isolated by its own starter (packed_python.c); if it
 *      is there but does not start, the search ends with that reason, as a half-started
 *      interpreter must not meet a second one;
 *   4. the Python the FMU was built with (resources/python-runtime.txt, written by the build);
 *   5. linux64: the same library by its soname on the loader's search path;
 *      win64: the folders on PATH that hold python3.dll;
 *   6. the other Python versions the packed runtime runs on (the record's "runs-on"): on
 *      linux64 by soname, on win64 from the registry's PythonCore\3.X\InstallPath.
 * A candidate is refused when it is not a CPython, is older than the packed runtime needs, or
 * has no standard library where its home would be (Py_InitializeEx would abort the host).
 *
 * The interpreter is initialized without signal handlers (the host keeps its own), with its
 * home set where the library's default may be wrong (a pyenv, a venv's base, a relocated
 * install): the recorded home for the recorded library, else the folder above the library that
 * holds the standard library. PYTHONHOME, when set, wins. It is never finalized, and neither it
 * nor pythonfmu's library is ever unloaded while the process lives: a host that unloads the
 * FMU and loads it again (Simulink between runs) finds both as they were. pythonfmu takes the
 * GIL around each of its calls, so the GIL is released once the interpreter is up, and any
 * thread of the host may call the FMU.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dladdr, RTLD_DEFAULT */
#endif
#include "python_runtime.h"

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
#include <sys/stat.h>
#include <unistd.h>
#endif

#define PATH_BYTES 4096
#define MAX_VERSIONS 32
#define MAX_PRELOADS 16
#define RECORD "../../resources/python-runtime.txt"

typedef int IsInitializedFn(void);
typedef void InitializeExFn(int);
typedef void *SaveThreadFn(void);
typedef const char *GetVersionFn(void);
typedef wchar_t *DecodeLocaleFn(const char *, size_t *);
typedef void SetPythonHomeFn(const wchar_t *);
typedef void *LookupFn(const char *);
typedef const char *StartPackedFn(LookupFn *, const char *, const char *const *, int, char *, size_t);

/* The Python C API functions used here, from one library. */
typedef struct {
    GetVersionFn *getVersion;
    IsInitializedFn *isInitialized;
    InitializeExFn *initializeEx;
    SaveThreadFn *saveThread;
    DecodeLocaleFn *decodeLocale;
    SetPythonHomeFn *setPythonHome; /* deprecated since 3.11; may be absent in later versions */
} PythonApi;

/* What the build recorded (resources/python-runtime.txt). */
typedef struct {
    char platform[32];      /* where the build ran: "linux64", "win64" */
    char library[PATH_BYTES]; /* the build's libpython (linux64) */
    char home[PATH_BYTES];  /* the build's sys.base_prefix */
    int minor;              /* the build's Python 3.minor; -1 unknown */
    int runsOn[MAX_VERSIONS]; /* the minors the packed runtime runs on, as recorded */
    int nRunsOn;
    int oldest;             /* the oldest of them */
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

/* Reads the record; on failure the record stays empty and the reason is noted. */
static void readRecord(const char *binaryFolder) {
    char path[PATH_BYTES];
    memset(&record, 0, sizeof(record));
    record.minor = -1;
    record.oldest = 0;
    snprintf(path, sizeof(path), "%s%s", binaryFolder, RECORD);
    FILE *file = fopen(path, "r");
    if (!file) {
        note("the build's record %s cannot be read, so neither the build's Python nor other versions are known", path);
        return;
    }
    char line[PATH_BYTES + 64];
    while (fgets(line, sizeof(line), file)) {
        line[strcspn(line, "\r\n")] = '\0';
        char *value = strchr(line, ' ');
        if (line[0] == '#' || !value) continue;
        *value++ = '\0';
        if (strcmp(line, "platform") == 0) snprintf(record.platform, sizeof(record.platform), "%s", value);
        else if (strcmp(line, "library") == 0) snprintf(record.library, sizeof(record.library), "%s", value);
        else if (strcmp(line, "home") == 0) snprintf(record.home, sizeof(record.home), "%s", value);
        else if (strcmp(line, "version") == 0) sscanf(value, "3.%d", &record.minor);
        else if (strcmp(line, "packed") == 0) {
            char *minor = strrchr(value, ' ');
            if (minor && sscanf(minor + 1, "3.%d", &record.packedMinor) == 1) {
                *minor = '\0';
                snprintf(record.packed, sizeof(record.packed), "%s", value);
            }
        } else if (strcmp(line, "preload") == 0 && record.nPreload < MAX_PRELOADS)
            snprintf(record.preload[record.nPreload++], PATH_BYTES, "%s", value);
        else if (strcmp(line, "runs-on") == 0) {
            for (char *item = strtok(value, " "); item && record.nRunsOn < MAX_VERSIONS; item = strtok(NULL, " ")) {
                int minor;
                if (sscanf(item, "3.%d", &minor) == 1) {
                    record.runsOn[record.nRunsOn++] = minor;
                    if (record.oldest == 0 || minor < record.oldest) record.oldest = minor;
                }
            }
        }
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

/* Brings the interpreter up: its home (unless PYTHONHOME is set), no signal handlers, and the
   GIL released for pythonfmu, which takes it around each call. */
static void initialize(const PythonApi *api, const char *home) {
    const char *user = getenv("PYTHONHOME");
    if (!(user && *user) && home) {
        if (api->setPythonHome) {
            api->setPythonHome(api->decodeLocale(home, NULL)); /* kept for the life of the process */
            api->initializeEx(0);
        } else {
#ifdef _WIN32
            _putenv_s("PYTHONHOME", home);
            api->initializeEx(0);
            _putenv_s("PYTHONHOME", "");
#else
            setenv("PYTHONHOME", home, 1);
            api->initializeEx(0);
            unsetenv("PYTHONHOME");
#endif
        }
    } else {
        api->initializeEx(0);
    }
    api->saveThread(); /* the thread state is kept: the interpreter is never finalized */
}

/* Starts the packed interpreter whose runtime folder python3.minor lies in ``folder`` (``separator``
   between the parts of a path, ``extensions`` the name of its extension modules' folder) with its
   ``start`` function and ``lookup``; writes ``chosen`` (naming ``shown``) and returns 1, or the
   reason in ``failure`` and -1. */
static int startPacked(StartPackedFn *start, LookupFn *lookup, const char *folder, char separator,
                       const char *extensionFolder, const char *version, const char *shown, char *chosen, size_t size,
                       char *failure, size_t failureSize) {
    const char *what = "the Python packed in this FMU";
    char home[PATH_BYTES + 32], zip[PATH_BYTES + 64], extensions[PATH_BYTES + 64], reason[1024];
    snprintf(home, sizeof(home), "%s%cpython3.%d", folder, separator, record.packedMinor);
    snprintf(zip, sizeof(zip), "%s%cpython3%d.zip", home, separator, record.packedMinor);
    snprintf(extensions, sizeof(extensions), "%s%c%s", home, separator, extensionFolder);
    const char *paths[2] = {zip, extensions};
    const char *problem = start(lookup, home, paths, 2, reason, sizeof(reason));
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

/* Why a Python 3.minor cannot run the packed runtime, or NULL. */
static const char *tooOld(int minor, char *reason, size_t size) {
    if (minor >= record.oldest) return NULL;
    snprintf(reason, size, "this FMU runs on Python 3.%d or newer", record.oldest);
    return reason;
}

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
    api->getVersion = (GetVersionFn *)dlsym(handle, "Py_GetVersion");
    api->isInitialized = (IsInitializedFn *)dlsym(handle, "Py_IsInitialized");
    api->initializeEx = (InitializeExFn *)dlsym(handle, "Py_InitializeEx");
    api->saveThread = (SaveThreadFn *)dlsym(handle, "PyEval_SaveThread");
    api->decodeLocale = (DecodeLocaleFn *)dlsym(handle, "Py_DecodeLocale");
    api->setPythonHome = (SetPythonHomeFn *)dlsym(handle, "Py_SetPythonHome");
    return api->getVersion && api->isInitialized && api->initializeEx && api->saveThread && api->decodeLocale;
}

/* Tries one library (a path or a soname); 1 when it is loaded, global and initialized. */
static int tryLibrary(const char *what, const char *name, const char *recordedHome, char *chosen, size_t size) {
    void *handle = dlopen(name, RTLD_NOW | RTLD_LOCAL); /* local until it is known to be the one */
    if (!handle) {
        note("%s: %s", what, dlerror());
        return 0;
    }
    PythonApi api;
    char version[64], reason[PATH_BYTES + 128], home[PATH_BYTES], file[PATH_BYTES];
    if (!bind(handle, &api)) {
        note("%s: %s is not a CPython library (it lacks Py_InitializeEx or Py_GetVersion)", what, name);
        dlclose(handle);
        return 0;
    }
    Dl_info info;
    if (!dladdr((void *)api.getVersion, &info) || !info.dli_fname) info.dli_fname = name;
    if (!realpath(info.dli_fname, file)) snprintf(file, sizeof(file), "%s", info.dli_fname);
    int minor = versionOf(&api, version, sizeof(version));
    const char *problem = minor < 0 ? "not a Python 3" : tooOld(minor, reason, sizeof(reason));
    int initialized = api.isInitialized();
    if (!problem && !initialized) problem = findHome(file, minor, recordedHome, home, reason, sizeof(reason));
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
    if (!initialized) initialize(&api, home);
    snprintf(chosen, size, "%s: Python %s, %s%s%s", what, version, file, initialized ? "" : ", home ",
             initialized ? "" : home);
    return 1;
}

/* The library of the packed Python, for the starter's lookups. */
static void *packedLibrary;
static void *packedLookup(const char *name) { return dlsym(packedLibrary, name); }

/* Starts the Python packed in a self-contained FMU (packing.py lays it out): 1 when it is up, 0
   when it cannot be loaded (noted), -1 when it was loaded but did not start (the reason in
   ``failure``: no other Python may be tried in this process then). */
static int tryPacked(const char *binaryFolder, char *chosen, size_t size, char *failure, size_t failureSize) {
    const char *what = "the Python packed in this FMU";
    char folder[PATH_BYTES], resolved[PATH_BYTES], library[PATH_BYTES + 64], path[2 * PATH_BYTES], version[64];
    snprintf(folder, sizeof(folder), "%s%s", binaryFolder, record.packed);
    if (!realpath(folder, resolved)) {
        note("%s: its folder %s is missing", what, folder);
        return 0;
    }
    for (int i = 0; i < record.nPreload; i++) {
        snprintf(path, sizeof(path), "%s/%s", resolved, record.preload[i]);
        if (!dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE)) {
            note("%s: %s", what, dlerror());
            return 0;
        }
    }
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
    packedLibrary = dlopen(library, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE | RTLD_NOLOAD);
    dlclose(handle);
    snprintf(path, sizeof(path), "%s/python3.%d/start.so", resolved, record.packedMinor);
    void *starter = packedLibrary ? dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE) : NULL;
    StartPackedFn *start = starter ? (StartPackedFn *)dlsym(starter, "gantryStartPackedPython") : NULL;
    if (!start) {
        note("%s: %s", what, dlerror());
        return 0;
    }
    return startPacked(start, packedLookup, resolved, '/', "lib-dynload", version, library, chosen, size, failure,
                       failureSize);
}

const char *pythonEnsure(const char *binaryFolder, char *chosen, size_t size) {
    static char message[sizeof(tried) + 512];
    char soname[64], what[PATH_BYTES + 64];
    triedUsed = 0;
    triedCount = 0;
    tried[0] = '\0';

    IsInitializedFn *present = (IsInitializedFn *)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (present) {
        Dl_info info;
        const char *where = dladdr((void *)present, &info) && info.dli_fname ? info.dli_fname : "the host";
        if (present()) {
            GetVersionFn *getVersion = (GetVersionFn *)dlsym(RTLD_DEFAULT, "Py_GetVersion");
            snprintf(chosen, size, "the Python already in this process: Python %.*s, %s",
                     getVersion ? (int)strcspn(getVersion(), " ") : 1, getVersion ? getVersion() : "?", where);
            return NULL;
        }
        /* a second Python beside this one would take over none of its symbols: this one or none */
        readRecord(binaryFolder);
        if (tryLibrary("the libpython already loaded in this process", where, NULL, chosen, size)) return NULL;
        snprintf(message, sizeof(message), "the process has a libpython loaded that cannot be used:%s", tried);
        return message;
    } else {
        readRecord(binaryFolder);
    }

    const char *named = getenv(PYTHON_VARIABLE);
    if (named && *named) {
        struct stat info;
        snprintf(what, sizeof(what), "%s=%s", PYTHON_VARIABLE, named);
        if (stat(named, &info) == 0 && S_ISDIR(info.st_mode)) {
            int found = 0;
            for (int i = record.nRunsOn - 1; i >= 0 && !found; i--) {
                char library[PATH_BYTES];
                snprintf(library, sizeof(library), "%s/lib/libpython3.%d.so.1.0", named, record.runsOn[i]);
                if (exists(library)) {
                    found = 1;
                    if (tryLibrary(what, library, named, chosen, size)) return NULL;
                }
            }
            if (!found) note("%s: the folder holds no lib/libpython3.X.so.1.0 of a version this FMU runs on", what);
        } else if (tryLibrary(what, named, NULL, chosen, size)) {
            return NULL;
        }
    }
    if (record.packed[0]) {
        int started = tryPacked(binaryFolder, chosen, size, message, sizeof(message));
        if (started > 0) return NULL;
        if (started < 0) return message;
    }
    if (strcmp(record.platform, "linux64") == 0 && record.library[0] &&
        tryLibrary("the Python this FMU was built with", record.library, record.home, chosen, size))
        return NULL;
    if (record.minor >= 0) {
        snprintf(soname, sizeof(soname), "libpython3.%d.so.1.0", record.minor);
        snprintf(what, sizeof(what), "%s on the loader's search path", soname);
        if (tryLibrary(what, soname, NULL, chosen, size)) return NULL;
    }
    for (int i = record.nRunsOn - 1; i >= 0; i--) {
        if (record.runsOn[i] == record.minor) continue;
        snprintf(soname, sizeof(soname), "libpython3.%d.so.1.0", record.runsOn[i]);
        snprintf(what, sizeof(what), "%s on the loader's search path", soname);
        if (tryLibrary(what, soname, NULL, chosen, size)) return NULL;
    }
    snprintf(message, sizeof(message), "no Python could be loaded; tried, in this order:%s\nName a Python 3.%d or "
             "newer with the environment variable %s: its libpython3.X.so.1.0, or its installation folder (a "
             "prefix with lib/libpython3.X.so.1.0)", tried, record.oldest ? record.oldest : 11, PYTHON_VARIABLE);
    return message;
}

#else
/* ------------------------------------------------------------------------------------------ */
/* win64: python3.dll (the stable ABI that pythonfmu's library imports) beside python3X.dll   */

static void utf8(const wchar_t *text, char *out, size_t size) {
    if (!WideCharToMultiByte(CP_UTF8, 0, text, -1, out, (int)size, NULL, NULL)) snprintf(out, size, "?");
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
    StartPackedFn *start = starter ? (StartPackedFn *)(void *)GetProcAddress(starter, "gantryStartPackedPython") : NULL;
    if (!start) {
        note("%s: %s\\python3.%d\\start.dll cannot be loaded (Windows error %lu)", what, folder, record.packedMinor,
             (unsigned long)GetLastError());
        return 0;
    }
    packedModule = versioned;
    return startPacked(start, packedLookup, folder, '\\', "DLLs", version, folder, chosen, size, failure, failureSize);
}

const char *pythonEnsure(const char *binaryFolder, char *chosen, size_t size) {
    static char message[sizeof(tried) + 512];
    char what[PATH_BYTES + 64];
    wchar_t folder[MAX_PATH], path[MAX_PATH];
    triedUsed = 0;
    triedCount = 0;
    tried[0] = '\0';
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
    if (strcmp(record.platform, "win64") == 0 && record.home[0]) {
        MultiByteToWideChar(CP_UTF8, 0, record.home, -1, folder, MAX_PATH);
        if (tryFolder("the Python this FMU was built with", folder, chosen, size)) return NULL;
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
