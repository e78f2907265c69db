/*
 * The separate-process mode of the FMI 2.0 layer: the table of pythonfmu's functions (inner2.h)
 * carried to a worker process (channel.c), and the worker's side that serves them.
 *
 * The layer keeps its state machine and its checks in the host's process and forwards the calls
 * it allows to this table exactly as it forwards them to pythonfmu's library in its own process;
 * so everything the layer does (FMU state and its serialization, the logger's filtering, the
 * refusals) is the same in both modes, and only pythonfmu's calls cross. Each call's arguments
 * go into the shared page in the order both sides take them with channelNext: scalars in
 * ``integers`` and ``reals``, arrays and strings in ``data``. Strings an instance returns point
 * into the page, valid until the next call on the instance, as FMI 2.0 asks of them.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../layers/inner2.h"
#include "remote.h"

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

enum { INSTANTIATE = 1, FREE_INSTANCE, SETUP_EXPERIMENT, ENTER_INITIALIZATION, EXIT_INITIALIZATION, TERMINATE, RESET,
       GET_REAL, GET_INTEGER, GET_BOOLEAN, GET_STRING, SET_REAL, SET_INTEGER, SET_BOOLEAN, SET_STRING, DO_STEP };

/* --- the host's side --- */

typedef struct {
    RemoteEnd end;
    fmi2CallbackFunctions own;   /* the layer's logger and its environment */
} Remote;

static void relay(void *context, int status, const char *category, const char *message) {
    Remote *r = (Remote *)context;
    if (r->own.logger) r->own.logger(r->own.componentEnvironment, r->end.instanceName, (fmi2Status)status, category,
                                     message);
}

static fmi2Status call(fmi2Component c, int function, const char *name) {
    return (fmi2Status)remoteCall((RemoteEnd *)c, function, name);
}

static Shared *page(fmi2Component c) { return channelShared(((RemoteEnd *)c)->channel); }

static fmi2Component remoteInstantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                       fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                       fmi2Boolean visible, fmi2Boolean loggingOn) {
    Remote *r = (Remote *)calloc(1, sizeof(Remote));
    if (!r || !(r->end.instanceName = copyString(instanceName ? instanceName : ""))) {
        free(r);
        return NULL;
    }
    r->own = *functions;
    r->end.relay = relay;
    r->end.freeFunction = "fmi2FreeInstance";
    const char *texts[3] = {instanceName, fmuGUID, fmuResourceLocation};
    if (!remoteOpen(&r->end, "fmi2Instantiate", texts)) {
        remoteRelease(&r->end, 1);
        return NULL;
    }
    Shared *s = page(r);
    s->integers[3] = (uint64_t)fmuType;
    s->integers[4] = (uint64_t)visible;
    s->integers[5] = (uint64_t)loggingOn;
    if (call(r, INSTANTIATE, "fmi2Instantiate") != fmi2OK) {
        remoteRelease(&r->end, 1);
        return NULL;
    }
    remoteWhereFrom(&r->end);
    return r;
}

static void remoteFreeInstance(fmi2Component c) {
    call(c, FREE_INSTANCE, "fmi2FreeInstance");
    remoteRelease((RemoteEnd *)c, 0);
}

static void remoteAbandon(fmi2Component c) { remoteRelease((RemoteEnd *)c, 1); }

static const char *remoteWhere(fmi2Component c) { return ((RemoteEnd *)c)->where; }

static fmi2Status remoteSetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                        fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Shared *s = page(c);
    s->integers[0] = (uint64_t)toleranceDefined;
    s->integers[1] = (uint64_t)stopTimeDefined;
    s->reals[0] = tolerance;
    s->reals[1] = startTime;
    s->reals[2] = stopTime;
    return call(c, SETUP_EXPERIMENT, "fmi2SetupExperiment");
}

#define PLAIN(name, id)                                      \
    static fmi2Status remote##name(fmi2Component c) {        \
        return call(c, id, "fmi2" #name);                    \
    }
PLAIN(EnterInitializationMode, ENTER_INITIALIZATION)
PLAIN(ExitInitializationMode, EXIT_INITIALIZATION)
PLAIN(Terminate, TERMINATE)
PLAIN(Reset, RESET)

static fmi2Status remoteDoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                               fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Shared *s = page(c);
    s->reals[0] = currentCommunicationPoint;
    s->reals[1] = communicationStepSize;
    s->integers[0] = (uint64_t)noSetFMUStatePriorToCurrentPoint;
    return call(c, DO_STEP, "fmi2DoStep");
}

#define GET(name, id, type)                                                                              \
    static fmi2Status remote##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[]) { \
        Shared *s = page(c);                                                                           \
        size_t at = 0;                                                                                 \
        fmi2ValueReference *references = (fmi2ValueReference *)channelNext(s, &at, nvr * sizeof(*vr)); \
        type *values = (type *)channelNext(s, &at, nvr * sizeof(type));                                \
        if (!references || !values) return (fmi2Status)remoteTooLarge(c, "fmi2" #name, nvr);          \
        if (nvr) memcpy(references, vr, nvr * sizeof(*vr));                                            \
        s->integers[0] = nvr;                                                                          \
        fmi2Status status = call(c, id, "fmi2" #name);                                                 \
        if (status <= fmi2Warning && nvr) memcpy(value, values, nvr * sizeof(type));                   \
        return status;                                                                                 \
    }
GET(GetReal, GET_REAL, fmi2Real)
GET(GetInteger, GET_INTEGER, fmi2Integer)
GET(GetBoolean, GET_BOOLEAN, fmi2Boolean)

#define SET(name, id, type)                                                                                    \
    static fmi2Status remote##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const type value[]) { \
        Shared *s = page(c);                                                                                 \
        size_t at = 0;                                                                                       \
        fmi2ValueReference *references = (fmi2ValueReference *)channelNext(s, &at, nvr * sizeof(*vr));       \
        type *values = (type *)channelNext(s, &at, nvr * sizeof(type));                                      \
        if (!references || !values) return (fmi2Status)remoteTooLarge(c, "fmi2" #name, nvr);                \
        if (nvr) {                                                                                           \
            memcpy(references, vr, nvr * sizeof(*vr));                                                       \
            memcpy(values, value, nvr * sizeof(type));                                                       \
        }                                                                                                    \
        s->integers[0] = nvr;                                                                                \
        return call(c, id, "fmi2" #name);                                                                    \
    }
SET(SetReal, SET_REAL, fmi2Real)
SET(SetInteger, SET_INTEGER, fmi2Integer)
SET(SetBoolean, SET_BOOLEAN, fmi2Boolean)

/* Strings go and come back as pieces after the references (remote.c). */
static fmi2Status remoteGetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Shared *s = page(c);
    size_t at = 0;
    fmi2ValueReference *references = (fmi2ValueReference *)channelNext(s, &at, nvr * sizeof(*vr));
    if (!references) return (fmi2Status)remoteTooLarge(c, "fmi2GetString", nvr);
    if (nvr) memcpy(references, vr, nvr * sizeof(*vr));
    s->integers[0] = nvr;
    fmi2Status status = call(c, GET_STRING, "fmi2GetString");
    at = (size_t)s->integers[1];
    if (status <= fmi2Warning && !remoteTakeStrings(s, &at, value, nvr))
        return (fmi2Status)remoteTooLarge(c, "fmi2GetString", nvr);
    return status;
}

static fmi2Status remoteSetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Shared *s = page(c);
    size_t at = 0;
    fmi2ValueReference *references = (fmi2ValueReference *)channelNext(s, &at, nvr * sizeof(*vr));
    if (!references || !remotePutStrings(s, &at, value, nvr))
        return (fmi2Status)remoteTooLarge(c, "fmi2SetString", nvr);
    if (nvr) memcpy(references, vr, nvr * sizeof(*vr));
    s->integers[0] = nvr;
    return call(c, SET_STRING, "fmi2SetString");
}

const InnerApi remoteApi = {
    remoteInstantiate, remoteFreeInstance, remoteSetupExperiment, remoteEnterInitializationMode,
    remoteExitInitializationMode, remoteTerminate, remoteReset, remoteGetReal, remoteGetInteger, remoteGetBoolean,
    remoteGetString, remoteSetReal, remoteSetInteger, remoteSetBoolean, remoteSetString, remoteDoStep, remoteAbandon,
    remoteWhere,
};

/* --- the worker's side --- */

typedef struct {
    const InnerApi *api;
    fmi2Component inner;
    fmi2CallbackFunctions callbacks;
    Shared *shared;
} Served;

/* pythonfmu's logger in the worker: its messages cross to the layer's logger in the host. */
static void workerLogger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)instanceName;
    channelLog((Shared *)environment, (int)status, category, message);
}

static void *allocate(size_t count, size_t size) { return calloc(count, size); }

static int instantiate(Served *w, Shared *s) {
    size_t at = 0;
    const char *name = channelTakeText(s, &at, s->integers[0]);
    const char *guid = channelTakeText(s, &at, s->integers[1]);
    const char *location = channelTakeText(s, &at, s->integers[2]);
    const char *problem = NULL;
    w->api = localApi(&problem);
    if (!w->api) return remoteUnloadable(s, name, "fmi2Instantiate", problem);
    fmi2CallbackFunctions callbacks = {workerLogger, allocate, free, NULL, s};
    w->callbacks = callbacks;
    w->inner = w->api->Instantiate(name, (fmi2Type)s->integers[3], guid, location, &w->callbacks,
                                   (fmi2Boolean)s->integers[4], (fmi2Boolean)s->integers[5]);
    remoteTellWhere(s);
    return w->inner ? fmi2OK : fmi2Error;
}

static int dispatch(Shared *s, void *context) {
    Served *w = (Served *)context;
    const uint64_t *n = s->integers;
    const double *x = s->reals;
    size_t at = 0;
    if (s->function == INSTANTIATE) return instantiate(w, s);
    if (!w->inner) return fmi2Error;
    switch (s->function) {
    case FREE_INSTANCE:
        w->api->FreeInstance(w->inner);
        w->inner = NULL;
        return fmi2OK;
    case SETUP_EXPERIMENT:
        return w->api->SetupExperiment(w->inner, (fmi2Boolean)n[0], x[0], x[1], (fmi2Boolean)n[1], x[2]);
    case ENTER_INITIALIZATION: return w->api->EnterInitializationMode(w->inner);
    case EXIT_INITIALIZATION: return w->api->ExitInitializationMode(w->inner);
    case TERMINATE: return w->api->Terminate(w->inner);
    case RESET: return w->api->Reset(w->inner);
    case DO_STEP: return w->api->DoStep(w->inner, x[0], x[1], (fmi2Boolean)n[0]);
    default: break;
    }
    size_t nvr = (size_t)n[0];
    const fmi2ValueReference *vr = (const fmi2ValueReference *)channelNext(s, &at, nvr * sizeof(*vr));
#define ARRAY(id, name, type) \
    case id: return w->api->name(w->inner, vr, nvr, (type *)channelNext(s, &at, nvr * sizeof(type)));
    switch (s->function) {
    ARRAY(GET_REAL, GetReal, fmi2Real)
    ARRAY(GET_INTEGER, GetInteger, fmi2Integer)
    ARRAY(GET_BOOLEAN, GetBoolean, fmi2Boolean)
    ARRAY(SET_REAL, SetReal, const fmi2Real)
    ARRAY(SET_INTEGER, SetInteger, const fmi2Integer)
    ARRAY(SET_BOOLEAN, SetBoolean, const fmi2Boolean)
    case GET_STRING: {
        fmi2String *values = (fmi2String *)calloc(nvr ? nvr : 1, sizeof(fmi2String));
        if (!values) return fmi2Error;
        int status = remoteAnswerStrings(s, at, values, nvr, &s->integers[1], w->api->GetString(w->inner, vr, nvr, values));
        free(values);
        return status;
    }
    case SET_STRING: {
        fmi2String *values = (fmi2String *)calloc(nvr ? nvr : 1, sizeof(fmi2String));
        if (!values) return fmi2Error;
        fmi2Status status = remoteTakeStrings(s, &at, values, nvr) ? w->api->SetString(w->inner, vr, nvr, values)
                                                                    : fmi2Error;
        free(values);
        return status;
    }
    default:
        return fmi2Error;
    }
#undef ARRAY
}

EXPORT int gantryCraneFmusServe(Shared *shared, const Handles *handles) {
    static Served served;
    served.shared = shared;
    return channelServe(shared, handles, dispatch, &served);
}
