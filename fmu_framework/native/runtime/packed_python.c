/*
 * The starter of the Python runtime packed in a self-contained FMU (fmu_framework/packing.py):
 * binaries/<platform>/python3.X/start.so (start.dll), compiled by the build against the headers
 * of the very Python it packs, so that PyConfig's layout is that interpreter's.
 *
 * Why a library of its own: the status layer (python_runtime.c) runs on any Python 3.11 or newer
 * and knows none of their headers; PyConfig is a struct whose layout changes between versions.
 * This file is built for the one packed version, and the layer calls it once the packed
 * libpython is loaded. It links to nothing: every Python function comes through ``lookup``
 * from the packed library (dlsym, GetProcAddress), so the same source builds on both platforms.
 *
 * The interpreter starts in PyConfig's isolated configuration: no environment variable
 * (PYTHONPATH, PYTHONHOME, PYTHONSTARTUP ...), no user site-packages, no site module, no signal
 * handlers (the host keeps its own), no .pyc written (write_bytecode = 0: nothing is written
 * into the FMU's unpacked folder), and a module search path of exactly the packed standard
 * library and its extension modules. UTF-8 mode makes the file-system and standard-stream
 * encodings UTF-8 whatever the host's locale, so the packed codecs are always the ones needed.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdio.h>

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

typedef void *Lookup(const char *name);

#define BIND(name)                                                         \
    __typeof__(&name) name##_ = (__typeof__(&name))lookup(#name);          \
    if (!name##_) {                                                        \
        snprintf(error, size, "the packed Python library has no %s", #name); \
        return error;                                                      \
    }

static const char *failed(PyStatus status, const char *what, char *error, size_t size) {
    snprintf(error, size, "%s failed: %s%s%s", what, status.func ? status.func : "", status.func ? ": " : "",
             status.err_msg ? status.err_msg : "(no message)");
    return error;
}

/* Starts the packed interpreter: ``home`` its prefix (sys.prefix), ``paths`` the ``count``
   folders and zip files of its module search path (UTF-8). Returns NULL with the interpreter up
   and the GIL released (pythonfmu takes it around each call), or why not in ``error``. */
EXPORT const char *gantryStartPackedPython(Lookup *lookup, const char *home, const char *const *paths, int count,
                                           char *error, size_t size) {
    BIND(PyPreConfig_InitIsolatedConfig)
    BIND(Py_PreInitialize)
    BIND(PyConfig_InitIsolatedConfig)
    BIND(PyConfig_SetBytesString)
    BIND(PyWideStringList_Append)
    BIND(Py_DecodeLocale)
    BIND(PyMem_RawFree)
    BIND(Py_InitializeFromConfig)
    BIND(PyConfig_Clear)
    BIND(PyStatus_Exception)
    BIND(PyEval_SaveThread)

    PyPreConfig preconfig;
    PyPreConfig_InitIsolatedConfig_(&preconfig);
    preconfig.utf8_mode = 1;
    PyStatus status = Py_PreInitialize_(&preconfig);
    if (PyStatus_Exception_(status)) return failed(status, "Py_PreInitialize", error, size);

    PyConfig config;
    PyConfig_InitIsolatedConfig_(&config);
    config.site_import = 0;
    config.write_bytecode = 0;
    config.install_signal_handlers = 0;
    config.user_site_directory = 0;
    config.module_search_paths_set = 1;
    status = PyConfig_SetBytesString_(&config, &config.home, home);
    if (PyStatus_Exception_(status)) goto fail;
    status = PyConfig_SetBytesString_(&config, &config.program_name, "gantry-crane-fmus-packed-python");
    if (PyStatus_Exception_(status)) goto fail;
    for (int i = 0; i < count; i++) {
        wchar_t *path = Py_DecodeLocale_(paths[i], NULL);
        if (!path) {
            PyConfig_Clear_(&config);
            snprintf(error, size, "the path %s cannot be decoded", paths[i]);
            return error;
        }
        status = PyWideStringList_Append_(&config.module_search_paths, path);
        PyMem_RawFree_(path);
        if (PyStatus_Exception_(status)) goto fail;
    }
    status = Py_InitializeFromConfig_(&config);
    PyConfig_Clear_(&config);
    if (PyStatus_Exception_(status)) return failed(status, "Py_InitializeFromConfig", error, size);
    PyEval_SaveThread_(); /* the thread state is kept: the interpreter is never finalized */
    return NULL;
fail:
    PyConfig_Clear_(&config);
    return failed(status, "configuring the packed interpreter", error, size);
}
