/*
 * The status layer: a thin native FMI 2.0 co-simulation library that sits between the importer
 * and pythonfmu's export library, forwarding every call.
 *
 * Why: stock pythonfmu 0.7 has no way to answer fmi2Error. A Python exception becomes fmi2Fatal
 * (and releases the Python object), a do_step returning False becomes fmi2Discard. A user's
 * mistake (a negative mass, a NaN input) must be answered with fmi2Error and a log line, and the
 * instance must stay alive so that it can be freed or reset.
 *
 * How: the Python side refuses a value by logging a message with status fmi2Error and returning
 * normally. This layer instantiates pythonfmu with its own logger callback, so it sees every
 * message of its instance during the call; a call during which an error was logged returns
 * fmi2Error (or the inner status, if that is worse). The inner instance always logs (loggingOn),
 * and this layer filters what reaches the importer: warnings, discards, errors and fatals always
 * (as the Reference FMUs do), other messages only when the importer enabled logging for their
 * category.
 *
 * The inner library is binaries/<platform>/pythonfmu-export.<ext> beside this one.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dladdr */
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
#define INNER_NAME L"pythonfmu-export.dll"
typedef HMODULE LibHandle;
#else
#include <dlfcn.h>
#define INNER_NAME "pythonfmu-export.so"
typedef void *LibHandle;
#endif

#define MAX_CATEGORIES 16
#define MAX_MESSAGE 4096

typedef struct {
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} InnerApi;

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions importer;  /* the importer's callbacks, copied */
    fmi2CallbackFunctions own;       /* what the inner instance gets */
    char *instanceName;
    int loggingOn;
    size_t nCategories;              /* 0: every category */
    char *categories[MAX_CATEGORIES];
    int errorLogged;                 /* an fmi2Error was logged during the current call */
} Layer;

static LibHandle innerLib = NULL;
static InnerApi api;

static void *lookup(const char *name) {
#ifdef _WIN32
    return (void *)GetProcAddress(innerLib, name);
#else
    return dlsym(innerLib, name);
#endif
}

/* Loads the inner library from the folder of this one; returns an error text or NULL. */
static const char *loadInner(void) {
    if (innerLib) return NULL;
#ifdef _WIN32
    static wchar_t path[MAX_PATH];
    HMODULE self = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)(void *)&loadInner, &self))
        return "cannot find the folder of the FMU's binary";
    DWORD n = GetModuleFileNameW(self, path, MAX_PATH);
    if (n == 0 || n >= MAX_PATH) return "the path of the FMU's binary is too long";
    wchar_t *slash = wcsrchr(path, L'\\');
    if (!slash || (size_t)(slash - path) + 1 + wcslen(INNER_NAME) >= MAX_PATH)
        return "the path of the FMU's binary is too long";
    wcscpy(slash + 1, INNER_NAME);
    innerLib = LoadLibraryExW(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!innerLib) return "cannot load binaries/win64/pythonfmu-export.dll (is a 64-bit Python on the PATH?)";
#else
    static char path[4096];
    Dl_info info;
    if (!dladdr((void *)&loadInner, &info) || !info.dli_fname) return "cannot find the folder of the FMU's binary";
    const char *slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + strlen(INNER_NAME) + 1 > sizeof(path)) return "the path of the FMU's binary is too long";
    memcpy(path, info.dli_fname, dir);
    strcpy(path + dir, INNER_NAME);
    /* RTLD_LOCAL keeps the inner library's fmi2 names out of the global scope. (RTLD_DEEPBIND
       would also bind its own calls to itself, but it gives it a lookup order of its own for
       libstdc++ and malloc, a known source of heap corruption.) */
    innerLib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!innerLib) {
        /* the usual cause in a non-Python host: no libpython in the process */
        static char reason[4096 + 256];
        snprintf(reason, sizeof(reason), "%s (a host that is not Python must have libpython loaded "
                 "first, e.g. LD_PRELOAD=libpython3.11.so.1.0)", dlerror());
        return reason;
    }
#endif
#define LOOKUP(name) if (!(api.name = (fmi2##name##TYPE *)lookup("fmi2" #name))) return "pythonfmu-export lacks fmi2" #name;
    LOOKUP(GetTypesPlatform) LOOKUP(GetVersion) LOOKUP(SetDebugLogging) LOOKUP(Instantiate)
    LOOKUP(FreeInstance) LOOKUP(SetupExperiment) LOOKUP(EnterInitializationMode)
    LOOKUP(ExitInitializationMode) LOOKUP(Terminate) LOOKUP(Reset) LOOKUP(GetReal)
    LOOKUP(GetInteger) LOOKUP(GetBoolean) LOOKUP(GetString) LOOKUP(SetReal) LOOKUP(SetInteger)
    LOOKUP(SetBoolean) LOOKUP(SetString) LOOKUP(GetFMUstate) LOOKUP(SetFMUstate)
    LOOKUP(FreeFMUstate) LOOKUP(SerializedFMUstateSize) LOOKUP(SerializeFMUstate)
    LOOKUP(DeSerializeFMUstate) LOOKUP(GetDirectionalDerivative) LOOKUP(SetRealInputDerivatives)
    LOOKUP(GetRealOutputDerivatives) LOOKUP(DoStep) LOOKUP(CancelStep) LOOKUP(GetStatus)
    LOOKUP(GetRealStatus) LOOKUP(GetIntegerStatus) LOOKUP(GetBooleanStatus) LOOKUP(GetStringStatus)
#undef LOOKUP
    return NULL;
}

static int categoryEnabled(const Layer *l, fmi2String category) {
    if (!l->loggingOn) return 0;
    if (l->nCategories == 0) return 1;
    for (size_t i = 0; i < l->nCategories; i++)
        if (category && strcmp(l->categories[i], category) == 0) return 1;
    return 0;
}

/* Hands a finished text to the importer's logger, which takes a printf format: '%' is doubled. */
static void forward(const Layer *l, fmi2Status status, fmi2String category, const char *text) {
    if (!l->importer.logger) return;
    char escaped[2 * MAX_MESSAGE];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof(escaped); i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    l->importer.logger(l->importer.componentEnvironment, l->instanceName, status,
                       category ? category : "", escaped);
}

static void innerLogger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Layer *l = (Layer *)env;
    (void)instanceName;
    char text[MAX_MESSAGE];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof(text), message ? message : "", args);
    va_end(args);
    if (status == fmi2Error) l->errorLogged = 1;
    if (status >= fmi2Warning || categoryEnabled(l, category)) forward(l, status, category, text);
}

static fmi2Status settle(Layer *l, fmi2Status status) {
    if (l->errorLogged && status < fmi2Error) status = fmi2Error;
    l->errorLogged = 0;
    return status;
}

static void freeCategories(Layer *l) {
    for (size_t i = 0; i < l->nCategories; i++) free(l->categories[i]);
    l->nCategories = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !instanceName) return NULL;
    const char *problem = loadInner();
    if (problem) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                              "cannot load the Python FMU library: %s", problem);
        return NULL;
    }
    Layer *l = (Layer *)calloc(1, sizeof(Layer));
    if (!l) return NULL;
    l->importer = *functions;
    l->own = *functions;
    l->own.logger = innerLogger;
    l->own.componentEnvironment = l;
    l->instanceName = (char *)malloc(strlen(instanceName) + 1);
    if (!l->instanceName) { free(l); return NULL; }
    strcpy(l->instanceName, instanceName);
    l->loggingOn = loggingOn ? 1 : 0;
    l->inner = api.Instantiate(instanceName, fmuType, guid, resourceLocation, &l->own, visible, fmi2True);
    if (!l->inner) {
        free(l->instanceName);
        free(l);
        return NULL;
    }
    l->errorLogged = 0;
    return l;
}

void fmi2FreeInstance(fmi2Component c) {
    Layer *l = (Layer *)c;
    if (!l) return;
    api.FreeInstance(l->inner);
    freeCategories(l);
    free(l->instanceName);
    free(l);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Layer *l = (Layer *)c;
    if (!l) return fmi2Error;
    if (nCategories > MAX_CATEGORIES || (nCategories > 0 && !categories)) {
        forward(l, fmi2Error, "logStatusError", "fmi2SetDebugLogging: too many categories, or none given");
        return fmi2Error;
    }
    freeCategories(l);
    for (size_t i = 0; i < nCategories; i++) {
        const char *name = categories[i] ? categories[i] : "";
        l->categories[i] = (char *)malloc(strlen(name) + 1);
        if (!l->categories[i]) return fmi2Error;
        strcpy(l->categories[i], name);
        l->nCategories = i + 1;
    }
    l->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* Every other call is forwarded as it is, and its status settled against what was logged. */
#define FORWARD(name, params, args)                                      \
    fmi2Status fmi2##name params {                                       \
        Layer *l = (Layer *)c;                                           \
        if (!l) return fmi2Error;                                        \
        l->errorLogged = 0;                                              \
        return settle(l, api.name args);                                 \
    }

FORWARD(SetupExperiment, (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime), (l->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
FORWARD(EnterInitializationMode, (fmi2Component c), (l->inner))
FORWARD(ExitInitializationMode, (fmi2Component c), (l->inner))
FORWARD(Terminate, (fmi2Component c), (l->inner))
FORWARD(Reset, (fmi2Component c), (l->inner))
FORWARD(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]), (l->inner, vr, nvr, value))
FORWARD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]), (l->inner, vr, nvr, value))
FORWARD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]), (l->inner, vr, nvr, value))
FORWARD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]), (l->inner, vr, nvr, value))
FORWARD(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]), (l->inner, vr, nvr, value))
FORWARD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]), (l->inner, vr, nvr, value))
FORWARD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]), (l->inner, vr, nvr, value))
FORWARD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]), (l->inner, vr, nvr, value))
FORWARD(GetFMUstate, (fmi2Component c, fmi2FMUstate *state), (l->inner, state))
FORWARD(SetFMUstate, (fmi2Component c, fmi2FMUstate state), (l->inner, state))
FORWARD(FreeFMUstate, (fmi2Component c, fmi2FMUstate *state), (l->inner, state))
FORWARD(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate state, size_t *size), (l->inner, state, size))
FORWARD(SerializeFMUstate, (fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size), (l->inner, state, bytes, size))
FORWARD(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state), (l->inner, bytes, size, state))
FORWARD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown, const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]), (l->inner, vUnknown, nUnknown, vKnown, nKnown, dvKnown, dvUnknown))
FORWARD(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], const fmi2Real value[]), (l->inner, vr, nvr, order, value))
FORWARD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], fmi2Real value[]), (l->inner, vr, nvr, order, value))
FORWARD(DoStep, (fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint), (l->inner, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint))
FORWARD(CancelStep, (fmi2Component c), (l->inner))
FORWARD(GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *value), (l->inner, s, value))
FORWARD(GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *value), (l->inner, s, value))
FORWARD(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *value), (l->inner, s, value))
FORWARD(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value), (l->inner, s, value))
FORWARD(GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *value), (l->inner, s, value))
