/*
 * The starter of a CPython (fmu_framework/native/runtime/packed_python.c), compiled by the build
 * against the headers of one Python version, so that PyConfig's layout is that interpreter's:
 * binaries/<platform>/python-start/3.X.so for an installed Python 3.X, and
 * binaries/<platform>/python3.X/start.so (start.dll) for the Python a self-contained FMU packs
 * (fmu_framework/packing.py).
 *
 * Why a library of its own: the status layer (python_runtime.c) runs on any Python 3.11 or newer
 * and knows none of their headers; PyConfig is a struct whose layout changes between versions.
 * Py_InitializeEx, which needs no layout, calls exit() when the interpreter cannot start (a
 * broken encodings package on PYTHONPATH, a wrong PYTHONHOME): the host would end with the
 * user's unsaved work. Py_InitializeFromConfig returns a PyStatus instead, which the layer turns
 * into fmi2Error and a message. It links to nothing: every Python function comes through
 * ``lookup`` from the library being started (dlsym, GetProcAddress), so the same source builds
 * on both platforms.
 *
 * A packed interpreter starts in PyConfig's isolated configuration: no environment variable
 * (PYTHONPATH, PYTHONHOME, PYTHONSTARTUP ...), no user site-packages, no site module, no .pyc
 * written (write_bytecode = 0: nothing is written into the FMU's unpacked folder), and a module
 * search path of exactly the packed standard library and its extension modules. UTF-8 mode makes
 * the file-system and standard-stream encodings UTF-8 whatever the host's locale, so the packed
 * codecs are always the ones needed. An installed Python starts in the Python configuration, as
 * its own command would (its environment variables count), with its home where the layer found
 * it, in UTF-8 mode, but without the site module: an FMU imports nothing but the standard library
 * and its own resources, so the installation's site-packages and their .pth files (code that
 * any package installed there runs at every start) can neither break nor slow it; they cost a
 * C host a third of an FMU's start here. Neither installs signal handlers nor sets the process's
 * locale: the host keeps its own.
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

/* Starts the interpreter whose library ``lookup`` reads: ``isolated`` (a packed one) or as an
   installed Python; ``home`` its prefix (sys.prefix), or NULL for the library's own default;
   ``paths`` the ``count`` folders and zip files of its module search path (UTF-8), or none to
   let it compute its own. Returns NULL with the interpreter up and the GIL released (pythonfmu
   takes it around each call), or why not in ``error``: the interpreter is then half-started and
   no other may be started in the process. */
EXPORT const char *gantryStartPython(Lookup *lookup, int isolated, const char *home, const char *const *paths,
                                     int count, char *error, size_t size) {
    BIND(PyPreConfig_InitIsolatedConfig)
    BIND(PyPreConfig_InitPythonConfig)
    BIND(Py_PreInitialize)
    BIND(PyConfig_InitIsolatedConfig)
    BIND(PyConfig_InitPythonConfig)
    BIND(PyConfig_SetBytesString)
    BIND(PyWideStringList_Append)
    BIND(Py_DecodeLocale)
    BIND(PyMem_RawFree)
    BIND(Py_InitializeFromConfig)
    BIND(PyConfig_Clear)
    BIND(PyStatus_Exception)
    BIND(PyEval_SaveThread)

    PyPreConfig preconfig;
    if (isolated) {
        PyPreConfig_InitIsolatedConfig_(&preconfig);
        preconfig.utf8_mode = 1;
    } else {
        PyPreConfig_InitPythonConfig_(&preconfig);
        preconfig.parse_argv = 0;
        /* the host's locale is the host's: Python would call setlocale(LC_CTYPE, "") and coerce
           a C locale; UTF-8 mode gives it its encodings without touching the locale */
        preconfig.configure_locale = 0;
        preconfig.coerce_c_locale = 0;
        preconfig.utf8_mode = 1;
    }
    PyStatus status = Py_PreInitialize_(&preconfig);
    if (PyStatus_Exception_(status)) return failed(status, "Py_PreInitialize", error, size);

    PyConfig config;
    if (isolated) {
        PyConfig_InitIsolatedConfig_(&config);
        config.site_import = 0;
        config.write_bytecode = 0;
        config.user_site_directory = 0;
    } else {
        PyConfig_InitPythonConfig_(&config);
        config.parse_argv = 0;
        config.site_import = 0;
    }
    config.install_signal_handlers = 0;
    if (home) {
        status = PyConfig_SetBytesString_(&config, &config.home, home);
        if (PyStatus_Exception_(status)) goto fail;
    }
    if (isolated) {
        status = PyConfig_SetBytesString_(&config, &config.program_name, "gantry-crane-fmus-packed-python");
        if (PyStatus_Exception_(status)) goto fail;
    }
    config.module_search_paths_set = count > 0;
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
    PyEval_SaveThread_(); /* the thread state is kept: the interpreter is never finalized by the FMU */
    return NULL;
fail:
    PyConfig_Clear_(&config);
    return failed(status, "configuring the interpreter", error, size);
}
