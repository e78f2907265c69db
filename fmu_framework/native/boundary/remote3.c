/*
 * The separate-process mode of the FMI 3.0 layer: the table of pythonfmu3's functions (inner3.h)
 * carried to a worker process (channel.c), and the worker's side that serves them. The design is
 * remote2.c's: the layer keeps its state machine and checks in the host's process, and only
 * pythonfmu3's calls cross, each call's arguments in the order both sides take them with
 * channelNext. Strings an instance returns point into the shared page, valid until the next call
 * on the instance, as FMI 3.0 asks of them.
 */
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../layers/inner3.h"
#include "remote.h"

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

enum { INSTANTIATE_ME = 1, INSTANTIATE_CS, FREE_INSTANCE, ENTER_INITIALIZATION, EXIT_INITIALIZATION, ENTER_EVENT,
       TERMINATE, RESET, GET_FLOAT64, GET_INT32, GET_INT64, GET_UINT64, GET_BOOLEAN, GET_STRING, SET_FLOAT64,
       SET_INT32, SET_INT64, SET_UINT64, SET_BOOLEAN, SET_STRING, UPDATE_DISCRETE_STATES, ENTER_CONTINUOUS_TIME,
       SET_TIME, SET_CONTINUOUS_STATES, GET_DERIVATIVES, GET_EVENT_INDICATORS, GET_CONTINUOUS_STATES, GET_NOMINALS,
       GET_NUMBER_OF_EVENT_INDICATORS, GET_NUMBER_OF_CONTINUOUS_STATES, DO_STEP };

/* --- the host's side --- */

typedef struct {
    RemoteEnd end;
    fmi3InstanceEnvironment environment;  /* the layer's logger and its environment */
    fmi3LogMessageCallback logMessage;
} Remote;

static void relay(void *context, int status, const char *category, const char *message) {
    Remote *r = (Remote *)context;
    if (r->logMessage) r->logMessage(r->environment, (fmi3Status)status, category, message);
}

static fmi3Status call(fmi3Instance instance, int function, const char *name) {
    return (fmi3Status)remoteCall((RemoteEnd *)instance, function, name);
}

static fmi3Status tooLarge(fmi3Instance instance, const char *name, size_t count) {
    return (fmi3Status)remoteTooLarge((RemoteEnd *)instance, name, count);
}

static Shared *page(fmi3Instance instance) { return channelShared(((RemoteEnd *)instance)->channel); }

/* What both instantiations do; ``function``: INSTANTIATE_ME or INSTANTIATE_CS, with its two
   flags (CS: eventModeUsed, earlyReturnAllowed). */
static Remote *open(int function, const char *name, fmi3String instanceName, fmi3String instantiationToken,
                    fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                    fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage, const uint64_t flags[2]) {
    Remote *r = (Remote *)calloc(1, sizeof(Remote));
    if (!r || !(r->end.instanceName = copyString(instanceName ? instanceName : ""))) {
        free(r);
        return NULL;
    }
    r->environment = environment;
    r->logMessage = logMessage;
    r->end.relay = relay;
    r->end.freeFunction = "fmi3FreeInstance";
    const char *texts[3] = {instanceName, instantiationToken, resourcePath};
    if (!remoteOpen(&r->end, name, texts)) {
        remoteRelease(&r->end, 1);
        return NULL;
    }
    Shared *s = page(r);
    s->integers[3] = (uint64_t)visible;
    s->integers[4] = (uint64_t)loggingOn;
    s->integers[5] = flags[0];
    s->integers[6] = flags[1];
    if (call(r, function, name) != fmi3OK) {
        remoteRelease(&r->end, 1);
        return NULL;
    }
    remoteWhereFrom(&r->end);
    return r;
}

static fmi3Instance remoteInstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                   fmi3String resourcePath, fmi3Boolean visible,
                                                   fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                                   fmi3LogMessageCallback logMessage) {
    const uint64_t flags[2] = {0, 0};
    return open(INSTANTIATE_ME, "fmi3InstantiateModelExchange", instanceName, instantiationToken, resourcePath,
                visible, loggingOn, instanceEnvironment, logMessage, flags);
}

/* The layer never asks for intermediate variables or updates (its model has none): what it would
   need a call back from the worker for is refused here. */
static fmi3Instance remoteInstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                                  fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                                  fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                                  const fmi3ValueReference requiredIntermediateVariables[],
                                                  size_t nRequiredIntermediateVariables,
                                                  fmi3InstanceEnvironment instanceEnvironment,
                                                  fmi3LogMessageCallback logMessage,
                                                  fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)requiredIntermediateVariables;
    if (nRequiredIntermediateVariables || intermediateUpdate) return NULL;
    const uint64_t flags[2] = {(uint64_t)eventModeUsed, (uint64_t)earlyReturnAllowed};
    return open(INSTANTIATE_CS, "fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath,
                visible, loggingOn, instanceEnvironment, logMessage, flags);
}

static void remoteFreeInstance(fmi3Instance instance) {
    call(instance, FREE_INSTANCE, "fmi3FreeInstance");
    remoteRelease((RemoteEnd *)instance, 0);
}

static void remoteAbandon(fmi3Instance instance) { remoteRelease((RemoteEnd *)instance, 1); }

static const char *remoteWhere(fmi3Instance instance) { return ((RemoteEnd *)instance)->where; }

static fmi3Status remoteEnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                fmi3Float64 tolerance, fmi3Float64 startTime,
                                                fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Shared *s = page(instance);
    s->integers[0] = (uint64_t)toleranceDefined;
    s->integers[1] = (uint64_t)stopTimeDefined;
    s->reals[0] = tolerance;
    s->reals[1] = startTime;
    s->reals[2] = stopTime;
    return call(instance, ENTER_INITIALIZATION, "fmi3EnterInitializationMode");
}

#define PLAIN(name, id)                                                 \
    static fmi3Status remote##name(fmi3Instance instance) {            \
        return call(instance, id, "fmi3" #name);             \
    }
PLAIN(ExitInitializationMode, EXIT_INITIALIZATION)
PLAIN(EnterEventMode, ENTER_EVENT)
PLAIN(Terminate, TERMINATE)
PLAIN(Reset, RESET)
PLAIN(EnterContinuousTimeMode, ENTER_CONTINUOUS_TIME)

static fmi3Status remoteSetTime(fmi3Instance instance, fmi3Float64 time) {
    page(instance)->reals[0] = time;
    return call(instance, SET_TIME, "fmi3SetTime");
}

#define GET(name, id, type)                                                                                      \
    static fmi3Status remote##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],           \
                                   size_t nValueReferences, type values[], size_t nValues) {                    \
        Shared *s = page(instance);                                                                            \
        size_t at = 0;                                                                                         \
        fmi3ValueReference *references =                                                                       \
            (fmi3ValueReference *)channelNext(s, &at, nValueReferences * sizeof(fmi3ValueReference));          \
        type *answer = (type *)channelNext(s, &at, nValues * sizeof(type));                                    \
        if (!references || !answer) return tooLarge(instance, "fmi3" #name, nValues);                                 \
        if (nValueReferences) memcpy(references, valueReferences, nValueReferences * sizeof(fmi3ValueReference)); \
        s->integers[0] = nValueReferences;                                                                     \
        s->integers[1] = nValues;                                                                              \
        fmi3Status status = call(instance, id, "fmi3" #name);                                                         \
        if (status <= fmi3Warning && nValues) memcpy(values, answer, nValues * sizeof(type));                  \
        return status;                                                                                         \
    }
GET(GetFloat64, GET_FLOAT64, fmi3Float64)
GET(GetInt32, GET_INT32, fmi3Int32)
GET(GetInt64, GET_INT64, fmi3Int64)
GET(GetUInt64, GET_UINT64, fmi3UInt64)
GET(GetBoolean, GET_BOOLEAN, fmi3Boolean)

#define SET(name, id, type)                                                                                      \
    static fmi3Status remote##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],           \
                                   size_t nValueReferences, const type values[], size_t nValues) {              \
        Shared *s = page(instance);                                                                            \
        size_t at = 0;                                                                                         \
        fmi3ValueReference *references =                                                                       \
            (fmi3ValueReference *)channelNext(s, &at, nValueReferences * sizeof(fmi3ValueReference));          \
        type *given = (type *)channelNext(s, &at, nValues * sizeof(type));                                     \
        if (!references || !given) return tooLarge(instance, "fmi3" #name, nValues);                                  \
        if (nValueReferences) memcpy(references, valueReferences, nValueReferences * sizeof(fmi3ValueReference)); \
        if (nValues) memcpy(given, values, nValues * sizeof(type));                                            \
        s->integers[0] = nValueReferences;                                                                     \
        s->integers[1] = nValues;                                                                              \
        return call(instance, id, "fmi3" #name);                                                                      \
    }
SET(SetFloat64, SET_FLOAT64, fmi3Float64)
SET(SetInt32, SET_INT32, fmi3Int32)
SET(SetInt64, SET_INT64, fmi3Int64)
SET(SetUInt64, SET_UINT64, fmi3UInt64)
SET(SetBoolean, SET_BOOLEAN, fmi3Boolean)

/* Strings go and come back as pieces after the references (remote.c). */
static fmi3Status remoteGetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3String values[], size_t nValues) {
    Shared *s = page(instance);
    size_t at = 0;
    fmi3ValueReference *references =
        (fmi3ValueReference *)channelNext(s, &at, nValueReferences * sizeof(fmi3ValueReference));
    if (!references) return tooLarge(instance, "fmi3GetString", nValues);
    if (nValueReferences) memcpy(references, valueReferences, nValueReferences * sizeof(fmi3ValueReference));
    s->integers[0] = nValueReferences;
    s->integers[1] = nValues;
    fmi3Status status = call(instance, GET_STRING, "fmi3GetString");
    at = (size_t)s->integers[2];
    if (status <= fmi3Warning && !remoteTakeStrings(s, &at, values, nValues))
        return tooLarge(instance, "fmi3GetString", nValues);
    return status;
}

static fmi3Status remoteSetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3String values[], size_t nValues) {
    Shared *s = page(instance);
    size_t at = 0;
    fmi3ValueReference *references =
        (fmi3ValueReference *)channelNext(s, &at, nValueReferences * sizeof(fmi3ValueReference));
    if (!references || !remotePutStrings(s, &at, values, nValues)) return tooLarge(instance, "fmi3SetString", nValues);
    if (nValueReferences) memcpy(references, valueReferences, nValueReferences * sizeof(fmi3ValueReference));
    s->integers[0] = nValueReferences;
    s->integers[1] = nValues;
    return call(instance, SET_STRING, "fmi3SetString");
}

static fmi3Status remoteUpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                             fmi3Boolean *terminateSimulation,
                                             fmi3Boolean *nominalsOfContinuousStatesChanged,
                                             fmi3Boolean *valuesOfContinuousStatesChanged,
                                             fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    Shared *s = page(instance);
    fmi3Status status = call(instance, UPDATE_DISCRETE_STATES, "fmi3UpdateDiscreteStates");
    if (status > fmi3Warning) return status;
    *discreteStatesNeedUpdate = s->integers[0] != 0;
    *terminateSimulation = s->integers[1] != 0;
    *nominalsOfContinuousStatesChanged = s->integers[2] != 0;
    *valuesOfContinuousStatesChanged = s->integers[3] != 0;
    *nextEventTimeDefined = s->integers[4] != 0;
    *nextEventTime = s->reals[0];
    return status;
}

static fmi3Status remoteSetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                            size_t nContinuousStates) {
    Shared *s = page(instance);
    size_t at = 0;
    fmi3Float64 *given = (fmi3Float64 *)channelNext(s, &at, nContinuousStates * sizeof(fmi3Float64));
    if (!given) return tooLarge(instance, "fmi3SetContinuousStates", nContinuousStates);
    if (nContinuousStates) memcpy(given, continuousStates, nContinuousStates * sizeof(fmi3Float64));
    s->integers[0] = nContinuousStates;
    return call(instance, SET_CONTINUOUS_STATES, "fmi3SetContinuousStates");
}

#define GET_VECTOR(name, id)                                                                      \
    static fmi3Status remote##name(fmi3Instance instance, fmi3Float64 values[], size_t count) {  \
        Shared *s = page(instance);                                                             \
        size_t at = 0;                                                                          \
        fmi3Float64 *answer = (fmi3Float64 *)channelNext(s, &at, count * sizeof(fmi3Float64));  \
        if (!answer) return tooLarge(instance, "fmi3" #name, count);                                   \
        s->integers[0] = count;                                                                 \
        fmi3Status status = call(instance, id, "fmi3" #name);                                          \
        if (status <= fmi3Warning && count) memcpy(values, answer, count * sizeof(fmi3Float64)); \
        return status;                                                                          \
    }
GET_VECTOR(GetContinuousStateDerivatives, GET_DERIVATIVES)
GET_VECTOR(GetEventIndicators, GET_EVENT_INDICATORS)
GET_VECTOR(GetContinuousStates, GET_CONTINUOUS_STATES)
GET_VECTOR(GetNominalsOfContinuousStates, GET_NOMINALS)

#define GET_NUMBER(name, id)                                                       \
    static fmi3Status remote##name(fmi3Instance instance, size_t *number) {       \
        fmi3Status status = call(instance, id, "fmi3" #name);           \
        if (status <= fmi3Warning) *number = (size_t)page(instance)->integers[0]; \
        return status;                                                            \
    }
GET_NUMBER(GetNumberOfEventIndicators, GET_NUMBER_OF_EVENT_INDICATORS)
GET_NUMBER(GetNumberOfContinuousStates, GET_NUMBER_OF_CONTINUOUS_STATES)

static fmi3Status remoteDoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                               fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                               fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                               fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Shared *s = page(instance);
    s->reals[0] = currentCommunicationPoint;
    s->reals[1] = communicationStepSize;
    s->integers[0] = (uint64_t)noSetFMUStatePriorToCurrentPoint;
    fmi3Status status = call(instance, DO_STEP, "fmi3DoStep");
    *eventHandlingNeeded = s->integers[1] != 0;
    *terminateSimulation = s->integers[2] != 0;
    *earlyReturn = s->integers[3] != 0;
    *lastSuccessfulTime = s->reals[2];
    return status;
}

const InnerApi remoteApi = {
    remoteInstantiateModelExchange, remoteInstantiateCoSimulation, remoteFreeInstance, remoteEnterInitializationMode,
    remoteExitInitializationMode, remoteEnterEventMode, remoteTerminate, remoteReset, remoteGetFloat64,
    remoteGetInt32, remoteGetInt64, remoteGetUInt64, remoteGetBoolean, remoteGetString, remoteSetFloat64,
    remoteSetInt32, remoteSetInt64, remoteSetUInt64, remoteSetBoolean, remoteSetString, remoteUpdateDiscreteStates,
    remoteEnterContinuousTimeMode, remoteSetTime, remoteSetContinuousStates, remoteGetContinuousStateDerivatives,
    remoteGetEventIndicators, remoteGetContinuousStates, remoteGetNominalsOfContinuousStates,
    remoteGetNumberOfEventIndicators, remoteGetNumberOfContinuousStates, remoteDoStep, remoteAbandon, remoteWhere,
};

/* --- the worker's side --- */

typedef struct {
    const InnerApi *api;
    fmi3Instance inner;
} Served;

static void workerLogger(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                         fmi3String message) {
    channelLog((Shared *)environment, (int)status, category, message);
}

static int instantiate(Served *w, Shared *s) {
    size_t at = 0;
    const char *name = channelTakeText(s, &at, s->integers[0]);
    const char *token = channelTakeText(s, &at, s->integers[1]);
    const char *resources = channelTakeText(s, &at, s->integers[2]);
    const char *problem = NULL;
    w->api = localApi(&problem);
    if (!w->api)
        return remoteUnloadable(s, name, s->function == INSTANTIATE_ME ? "fmi3InstantiateModelExchange"
                                                                       : "fmi3InstantiateCoSimulation", problem);
    fmi3Boolean visible = s->integers[3] != 0, loggingOn = s->integers[4] != 0;
    if (s->function == INSTANTIATE_ME)
        w->inner = w->api->InstantiateModelExchange(name, token, resources, visible, loggingOn, s, workerLogger);
    else
        w->inner = w->api->InstantiateCoSimulation(name, token, resources, visible, loggingOn, s->integers[5] != 0,
                                                   s->integers[6] != 0, NULL, 0, s, workerLogger, NULL);
    remoteTellWhere(s);
    return w->inner ? fmi3OK : fmi3Error;
}

static int dispatch(Shared *s, void *context) {
    Served *w = (Served *)context;
    uint64_t *n = s->integers;
    double *x = s->reals;
    size_t at = 0;
    if (s->function == INSTANTIATE_ME || s->function == INSTANTIATE_CS) return instantiate(w, s);
    if (!w->inner) return fmi3Error;
    switch (s->function) {
    case FREE_INSTANCE:
        w->api->FreeInstance(w->inner);
        w->inner = NULL;
        return fmi3OK;
    case ENTER_INITIALIZATION:
        return w->api->EnterInitializationMode(w->inner, n[0] != 0, x[0], x[1], n[1] != 0, x[2]);
    case EXIT_INITIALIZATION: return w->api->ExitInitializationMode(w->inner);
    case ENTER_EVENT: return w->api->EnterEventMode(w->inner);
    case TERMINATE: return w->api->Terminate(w->inner);
    case RESET: return w->api->Reset(w->inner);
    case ENTER_CONTINUOUS_TIME: return w->api->EnterContinuousTimeMode(w->inner);
    case SET_TIME: return w->api->SetTime(w->inner, x[0]);
    case UPDATE_DISCRETE_STATES: {
        fmi3Boolean flags[5] = {false, false, false, false, false};
        fmi3Float64 next = 0.0;
        fmi3Status status = w->api->UpdateDiscreteStates(w->inner, &flags[0], &flags[1], &flags[2], &flags[3],
                                                         &flags[4], &next);
        for (int i = 0; i < 5; i++) n[i] = flags[i];
        x[0] = next;
        return status;
    }
    case DO_STEP: {
        fmi3Boolean event = false, terminate = false, early = false;
        fmi3Float64 last = 0.0;
        fmi3Status status = w->api->DoStep(w->inner, x[0], x[1], n[0] != 0, &event, &terminate, &early, &last);
        n[1] = event;
        n[2] = terminate;
        n[3] = early;
        x[2] = last;
        return status;
    }
    case GET_NUMBER_OF_EVENT_INDICATORS:
    case GET_NUMBER_OF_CONTINUOUS_STATES: {
        size_t number = 0;
        fmi3Status status = s->function == GET_NUMBER_OF_EVENT_INDICATORS
                                ? w->api->GetNumberOfEventIndicators(w->inner, &number)
                                : w->api->GetNumberOfContinuousStates(w->inner, &number);
        n[0] = number;
        return status;
    }
    case SET_CONTINUOUS_STATES:
        return w->api->SetContinuousStates(w->inner, (const fmi3Float64 *)channelNext(s, &at, n[0] * sizeof(double)),
                                           (size_t)n[0]);
#define VECTOR(id, name) \
    case id: return w->api->name(w->inner, (fmi3Float64 *)channelNext(s, &at, n[0] * sizeof(double)), (size_t)n[0]);
    VECTOR(GET_DERIVATIVES, GetContinuousStateDerivatives)
    VECTOR(GET_EVENT_INDICATORS, GetEventIndicators)
    VECTOR(GET_CONTINUOUS_STATES, GetContinuousStates)
    VECTOR(GET_NOMINALS, GetNominalsOfContinuousStates)
#undef VECTOR
    default: break;
    }
    size_t nvr = (size_t)n[0], count = (size_t)n[1];
    const fmi3ValueReference *vr = (const fmi3ValueReference *)channelNext(s, &at, nvr * sizeof(*vr));
#define ARRAY(id, name, type) \
    case id: return w->api->name(w->inner, vr, nvr, (type *)channelNext(s, &at, count * sizeof(type)), count);
    switch (s->function) {
    ARRAY(GET_FLOAT64, GetFloat64, fmi3Float64)
    ARRAY(GET_INT32, GetInt32, fmi3Int32)
    ARRAY(GET_INT64, GetInt64, fmi3Int64)
    ARRAY(GET_UINT64, GetUInt64, fmi3UInt64)
    ARRAY(GET_BOOLEAN, GetBoolean, fmi3Boolean)
    ARRAY(SET_FLOAT64, SetFloat64, const fmi3Float64)
    ARRAY(SET_INT32, SetInt32, const fmi3Int32)
    ARRAY(SET_INT64, SetInt64, const fmi3Int64)
    ARRAY(SET_UINT64, SetUInt64, const fmi3UInt64)
    ARRAY(SET_BOOLEAN, SetBoolean, const fmi3Boolean)
#undef ARRAY
    case GET_STRING: {
        fmi3String *values = (fmi3String *)calloc(count ? count : 1, sizeof(fmi3String));
        if (!values) return fmi3Error;
        int status = remoteAnswerStrings(s, at, values, count, &n[2], w->api->GetString(w->inner, vr, nvr, values, count));
        free(values);
        return status;
    }
    case SET_STRING: {
        fmi3String *values = (fmi3String *)calloc(count ? count : 1, sizeof(fmi3String));
        if (!values) return fmi3Error;
        fmi3Status status = remoteTakeStrings(s, &at, values, count)
                                ? w->api->SetString(w->inner, vr, nvr, values, count) : fmi3Error;
        free(values);
        return status;
    }
    default:
        return fmi3Error;
    }
}

EXPORT int gantryCraneFmusServe(Shared *shared, const Handles *handles) {
    static Served served;
    return channelServe(shared, handles, dispatch, &served);
}
