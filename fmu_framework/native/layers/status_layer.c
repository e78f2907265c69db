/*
 * The status layer: a thin native FMI 2.0 co-simulation library that sits between the importer
 * and pythonfmu's export library. It keeps the FMI state machine of its instance and forwards
 * the calls that are legal in it.
 *
 * Why: stock pythonfmu 0.7 checks no call sequence and has no way to answer fmi2Error. A Python
 * exception becomes fmi2Fatal and releases the Python object, after which a further call
 * crashes the host; a do_step returning False becomes fmi2Discard. A user's mistake (a negative
 * mass, a NaN input, fmi2DoStep before initialization) must be answered with fmi2Error and a log
 * line, and the instance must stay alive so that it can be freed or reset.
 *
 * Call sequences: each function has the mask of the states (FMI 2.0.4, section 4.2.4) in which
 * it may be called, as the Reference FMUs check them. A call outside its mask, a NULL array, a
 * step that does not start where the last one ended, a GUID of another build, or a function this
 * FMU declares it lacks (derivatives, asynchronous steps) is answered with fmi2Error
 * and a log line, and changes nothing. After fmi2Fatal only fmi2FreeInstance is forwarded.
 *
 * Values: the Python side refuses a value by logging a message with status fmi2Error and
 * returning normally. This layer instantiates pythonfmu with its own logger callback, so it sees
 * every message of its instance during the call; a call during which an error was logged
 * returns fmi2Error (or the inner status, if that is worse). The inner instance always logs
 * (loggingOn), and this layer filters what reaches the importer: warnings, discards, errors and
 * fatals always (as the Reference FMUs do), other messages only when the importer enabled
 * logging for their category.
 *
 * The inner library is binaries/<platform>/pythonfmu-export.<ext> beside this one. Before it is
 * loaded, python_runtime.c makes sure a Python is in the process (a host that is not Python has
 * none); both stay loaded for the life of the process. What does not depend on the FMI version
 * is layer_common.c's, shared with the FMI 3.0 layer (status_layer3.c): finding this library,
 * its GUID and the inner library, the checks of the experiment's times and of a step's start,
 * and the words of a state mask.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "inner2.h"
#include "fmu_state.h"
#include "layer_common.h"
#include "model_calls.h"

#define MAX_CATEGORIES 16


/* The states of an FMI 2.0 co-simulation instance, one bit each so that a mask lists states. */
enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_FAILED = 1 << 3,   /* the last fmi2DoStep returned fmi2Discard */
    TERMINATED = 1 << 4,
    FATAL = 1 << 5,         /* pythonfmu released the Python instance: only fmi2FreeInstance is safe */
};
#define N_STATES 6
/* their names in the standard's state machine */
static const char *const STATE_NAMES[N_STATES] = {"instantiated", "initializationMode", "stepComplete",
                                                  "stepFailed", "terminated", "fatal"};
#define LIVE (INSTANTIATED | INITIALIZATION | STEP_COMPLETE | STEP_FAILED | TERMINATED)
#define GETTABLE (INITIALIZATION | STEP_COMPLETE | STEP_FAILED | TERMINATED)
#define SETTABLE (INSTANTIATED | INITIALIZATION | STEP_COMPLETE)

typedef struct {
    const InnerApi *api;             /* pythonfmu's functions: in this process, or in a worker's */
    fmi2Component inner;
    fmi2CallbackFunctions importer;  /* the importer's callbacks, copied */
    fmi2CallbackFunctions own;       /* what the inner instance gets */
    char *instanceName;
    int loggingOn;
    size_t nCategories;              /* 0: every category */
    char *categories[MAX_CATEGORIES];
    int errorLogged;                 /* an fmi2Error was logged during the current call */
    int state;
    fmi2Real startTime;              /* [s] from fmi2SetupExperiment */
    fmi2Real time;                   /* [s] where the next step must start: the end of the last one */
    ModelCalls *calls;               /* the model object, for the calls of a step; NULL: through pythonfmu */
} Layer;

static int ready = 0;                       /* the inner library is loaded and inProcess complete */
static InnerApi inProcess;                  /* pythonfmu's library in this process */
static char guid[128] = "";                 /* from the modelDescription.xml two folders up; "" if unread */

/* Finds this library and reads this FMU's GUID (no GUID, no check), once; returns an error text or
   NULL. The caller holds the loading lock. */
static const char *identifyFmu(void) {
    char *description;
    const char *problem = identify(&description);
    if (description) rootAttribute(description, "guid", guid, sizeof(guid));
    free(description);
    return problem;
}

/* Loads a Python and the inner library from the folder of this one; returns an error text or
   NULL. The caller holds the loading lock. */
static const char *loadInner(void) {
    if (ready) return NULL;
    const char *problem = identifyFmu();
    if (problem || (problem = loadInnerLibrary("cannot load binaries/win64/pythonfmu-export.dll beside this one")))
        return problem;
#define LOOKUP(name) if (!(inProcess.name = (fmi2##name##TYPE *)lookup("fmi2" #name))) return "pythonfmu-export lacks fmi2" #name;
    LOOKUP(Instantiate) LOOKUP(FreeInstance) LOOKUP(SetupExperiment) LOOKUP(EnterInitializationMode)
    LOOKUP(ExitInitializationMode) LOOKUP(Terminate) LOOKUP(Reset) LOOKUP(GetReal)
    LOOKUP(GetInteger) LOOKUP(GetBoolean) LOOKUP(GetString) LOOKUP(SetReal) LOOKUP(SetInteger)
    LOOKUP(SetBoolean) LOOKUP(SetString) LOOKUP(DoStep)
#undef LOOKUP
    ready = 1;
    return NULL;
}

const InnerApi *localApi(const char **problem) {
    lockLoading();
    *problem = loadInner();
    unlockLoading();
    return *problem ? NULL : &inProcess;
}

static int categoryEnabled(const Layer *l, fmi2String category) {
    if (!l->loggingOn) return 0;
    if (l->nCategories == 0) return 1;
    for (size_t i = 0; i < l->nCategories; i++)
        if (category && strcmp(l->categories[i], category) == 0) return 1;
    return 0;
}

/* Hands a finished text to an importer's logger, which FMI 2.0 lets treat the message as a
   printf format with its own "#<type><value reference>#" references: '%' and '#' are doubled,
   so that such a logger prints the text as it is, whatever it holds (an instance name, a model's
   message). */
static void emit(const fmi2CallbackFunctions *functions, fmi2String instanceName, fmi2Status status,
                 fmi2String category, const char *text) {
    if (!functions->logger) return;
    char escaped[2 * MAX_MESSAGE];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof(escaped); i++) {
        if (text[i] == '%' || text[i] == '#') escaped[j++] = text[i];
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    functions->logger(functions->componentEnvironment, instanceName, status, category ? category : "", escaped);
}

static void forward(const Layer *l, fmi2Status status, fmi2String category, const char *text) {
    emit(&l->importer, l->instanceName, status, category, text);
}

/* Logs "<model> '<instance>': <function>: <reason>" at fmi2Error and returns fmi2Error. */
static fmi2Status refuse(const Layer *l, const char *function, const char *format, ...) {
    char text[MAX_MESSAGE];
    va_list args;
    va_start(args, format);
    refusalText(text, sizeof(text), l->instanceName, function, format, args);
    va_end(args);
    forward(l, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

/* pythonfmu passes each message whole, with no arguments: it is text, never a format (a model's
   message may hold any '%' of an instance name or a value). */
static void innerLogger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Layer *l = (Layer *)env;
    (void)instanceName;
    if (status == fmi2Error) l->errorLogged = 1;
    if (status >= fmi2Warning || categoryEnabled(l, category)) forward(l, status, category, message ? message : "");
}

static void modelLog(void *environment, int status, const char *category, const char *message) {
    innerLogger(environment, NULL, (fmi2Status)status, category, message);
}

/* The model object pythonfmu has just made on this thread, for the calls of every step
   (model_calls.c). */
static void adopt(Layer *l) {
    l->calls = modelCallsAdopt(modelIdentifier, "get_real", "set_real", NULL, modelLog, l);
}

/* fmi2OK if the instance may take ``function`` in its state, else the refusal (fmi2Error). */
static fmi2Status allowed(Layer *l, const char *function, int mask) {
    l->errorLogged = 0;
    if (l->api == &inProcess && pythonGone())
        return refuse(l, function, "refused: the Python this FMU runs in has been finalized (by the host) or the FMU's "
                      "library is being unloaded; no call can reach the model now, only fmi2FreeInstance");
    if (l->state & mask) return fmi2OK;
    if (l->state == FATAL && l->api != &inProcess) { /* its worker is gone, or holds a released model */
        char text[MAX_MESSAGE];
        snprintf(text, sizeof(text), "%s '%s': %s: refused: the instance ended with fmi2Fatal (see the log); only "
                 "fmi2FreeInstance can be called now, which ends its worker process", modelIdentifier, l->instanceName,
                 function);
        forward(l, fmi2Fatal, "logStatusFatal", text);
        return fmi2Fatal;
    }
    if (l->state == FATAL)
        return refuse(l, function, "refused: an earlier call ended with fmi2Fatal (see the log); only "
                      "fmi2FreeInstance can be called now, then instantiate the FMU anew");
    char states[512];
    describe(mask, STATE_NAMES, N_STATES, states, sizeof(states));
    return refuse(l, function, "illegal call sequence: the instance is in state %s%s; %s is allowed only in %s",
                  stateName(l->state, STATE_NAMES, N_STATES),
                  l->state == STEP_FAILED ? " (the last fmi2DoStep returned fmi2Discard)" : "", function, states);
}

/* The status of a forwarded call: the inner one, fmi2Error if an error was logged meanwhile;
   fmi2Fatal ends the instance. */
static fmi2Status settle(Layer *l, const char *function, fmi2Status status) {
    if (l->errorLogged && status < fmi2Error) status = fmi2Error;
    l->errorLogged = 0;
    if (status == fmi2Fatal && l->state != FATAL) {
        l->state = FATAL;
        char text[MAX_MESSAGE];
        snprintf(text, sizeof(text), "%s '%s': %s ended the instance with fmi2Fatal (the model's exception is "
                 "above); free it (fmi2FreeInstance) and instantiate the FMU anew", modelIdentifier,
                 l->instanceName, function);
        forward(l, fmi2Fatal, "logStatusFatal", text);
    }
    return status;
}

static void freeCategories(Layer *l) {
    for (size_t i = 0; i < l->nCategories; i++) free(l->categories[i]);
    l->nCategories = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* Which of pythonfmu's tables an instance is to use (chooseProcess), under the loading lock; NULL,
   and why in ``failure``, if there is none. */
static const InnerApi *chooseApi(char *conflict, size_t conflictSize, char *failure, size_t size) {
    const char *problem = identifyFmu();
    if (problem) {
        snprintf(failure, size, "cannot load the Python FMU library: %s", problem);
        return NULL;
    }
    int separate = chooseProcess(loadInner, conflict, conflictSize, failure, size);
    return separate < 0 ? NULL : separate ? &remoteApi : &inProcess;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String resourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions) return NULL;
    const char *name = instanceName ? instanceName : "";
    /* one lock for every FMU of the process, held through pythonfmu's instantiation in this
       process: its library creates its Python state on the first one, unguarded */
    lockLoading();
    char failure[2 * MAX_MESSAGE], conflict[2 * MAX_MESSAGE] = "";
    const InnerApi *api = chooseApi(conflict, sizeof(conflict), failure, sizeof(failure));
    const char *problem = api ? NULL : failure;
    if (!problem && api == &inProcess && pythonGone())
        problem = "the Python this FMU runs in has been finalized (by the host); it cannot be instantiated again "
                  "in this process";
    if (!problem && !instanceName) problem = "instanceName is NULL; it must be a string";
    if (!problem && fmuType != fmi2CoSimulation)
        problem = "this FMU supports co-simulation only; fmuType must be fmi2CoSimulation (1)";
    if (!problem && guid[0] && (!fmuGUID || strcmp(fmuGUID, guid) != 0))
        problem = "the GUID is not this FMU's: the importer read the modelDescription.xml of another build "
                  "of the FMU; import the FMU again";
    char reason[MAX_MESSAGE];
    if (!problem) problem = instanceProblem(instanceName, resourceLocation, 1, reason, sizeof(reason));
    Layer *l = problem ? NULL : (Layer *)calloc(1, sizeof(Layer));
    if (!problem && (!l || !(l->instanceName = copyString(instanceName)))) problem = "no memory for the instance";
    if (problem) {
        unlockLoading();
        char text[2 * MAX_MESSAGE + 512];
        snprintf(text, sizeof(text), "%s '%s': fmi2Instantiate: %s (GUID given: %s, this FMU's: %s)", modelIdentifier,
                 name, problem, fmuGUID ? fmuGUID : "NULL", guid[0] ? guid : "unknown");
        emit(functions, name, fmi2Error, "logStatusError", text);
        free(l);
        return NULL;
    }
    char text[3 * MAX_MESSAGE];
    if (conflict[0]) {
        snprintf(text, sizeof(text), "%s '%s': fmi2Instantiate: runs in a worker process of its own, since it cannot "
                 "run in this one: %s", modelIdentifier, name, conflict);
        emit(functions, name, fmi2Warning, "logStatusWarning", text);
    }
    if (api == &inProcess && loggingOn) {
        snprintf(text, sizeof(text), "%s '%s': fmi2Instantiate: runs in %s", modelIdentifier, name, python);
        emit(functions, name, fmi2OK, "logAll", text);
    }
    if (api == &inProcess && exitGuardProblem[0]) {
        snprintf(text, sizeof(text), "%s '%s': fmi2Instantiate: %s", modelIdentifier, name, exitGuardProblem);
        emit(functions, name, fmi2Warning, "logStatusWarning", text);
    }
    l->api = api;
    l->importer = *functions;
    l->own = *functions;
    l->own.logger = innerLogger;
    l->own.componentEnvironment = l;
    l->loggingOn = loggingOn ? 1 : 0;
    if (api == &inProcess) {
        l->inner = api->Instantiate(instanceName, fmuType, fmuGUID, resourceLocation, &l->own, visible, fmi2True);
        if (l->inner) adopt(l);
        unlockLoading();
    } else { /* a worker process brings up its own Python: other instances need not wait for it */
        unlockLoading();
        l->inner = api->Instantiate(instanceName, fmuType, fmuGUID, resourceLocation, &l->own, visible, fmi2True);
    }
    if (!l->inner) {
        free(l->instanceName);
        free(l);
        return NULL;
    }
    if (api->Where && loggingOn) {
        snprintf(text, sizeof(text), "%s '%s': fmi2Instantiate: runs in %s", modelIdentifier, name, api->Where(l->inner));
        emit(functions, name, fmi2OK, "logAll", text);
    }
    l->errorLogged = 0;
    l->state = INSTANTIATED;
    return l;
}

/* pythonfmu drops its Python instance on fmi2Reset and fmi2FreeInstance without calling the
   model's terminate, and the garbage collector frees it some time later. A model that holds an
   outside resource (the testbed bridge: a drive under force) releases it in terminate, so an
   instance that initialized and was not terminated is terminated first. */
static void endRun(Layer *l) {
    if (l->state & (INITIALIZATION | STEP_COMPLETE | STEP_FAILED)) {
        settle(l, "fmi2Terminate", l->api->Terminate(l->inner));
        if (l->state != FATAL) l->state = TERMINATED;
    }
}

void fmi2FreeInstance(fmi2Component c) {
    Layer *l = (Layer *)c;
    if (!l) return;
    /* After an exception pythonfmu 0.7 has released its Python objects without forgetting them,
       and its fmi2FreeInstance would release them again (the heap is corrupted, the host crashes
       later). Its small C++ instance is left allocated instead, as it is when the interpreter
       is gone (its objects went with it); a worker process is ended with it. */
    if (l->api != &inProcess) {
        endRun(l);
        if (l->state != FATAL) l->api->FreeInstance(l->inner);
        else l->api->Abandon(l->inner);
    } else if (!pythonGone()) {
        endRun(l);
        modelCallsRelease(l->calls);
        lockLoading();
        if (l->state != FATAL) l->api->FreeInstance(l->inner);
        unlockLoading();
    }
    freeCategories(l);
    free(l->instanceName);
    free(l);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Layer *l = (Layer *)c;
    if (!l) return fmi2Error;
    fmi2Status allowedStatus = allowed(l, "fmi2SetDebugLogging", LIVE);
    if (allowedStatus != fmi2OK) return allowedStatus;
    if (nCategories > MAX_CATEGORIES || (nCategories > 0 && !categories))
        return refuse(l, "fmi2SetDebugLogging", "%zu categories given%s; at most %d are taken", nCategories,
                      nCategories > 0 && !categories ? " as NULL" : "", MAX_CATEGORIES);
    freeCategories(l);
    for (size_t i = 0; i < nCategories; i++) {
        if (!(l->categories[i] = copyString(categories[i] ? categories[i] : ""))) return fmi2Error;
        l->nCategories = i + 1;
    }
    l->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* The start of every function of an instance: a NULL instance, or one in a state outside the mask, is refused. */
#define BEGIN(name, mask)                                                \
    Layer *l = (Layer *)c;                                               \
    if (!l) return fmi2Error;                                            \
    fmi2Status allowedStatus = allowed(l, "fmi2" #name, mask);            \
    if (allowedStatus != fmi2OK) return allowedStatus;

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(SetupExperiment, INSTANTIATED)
    char reason[MAX_MESSAGE];
    if (!experimentAllowed(startTime, stopTimeDefined, stopTime, reason, sizeof(reason)))
        return refuse(l, "fmi2SetupExperiment", "%s", reason);
    fmi2Status status = settle(l, "fmi2SetupExperiment",
                               l->api->SetupExperiment(l->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
    if (status <= fmi2Warning) l->startTime = startTime;
    return status;
}

/* A forwarded state change: the instance moves to ``next`` if the inner call succeeded. */
static fmi2Status move(Layer *l, const char *function, fmi2Status status, int next) {
    status = settle(l, function, status);
    if (status <= fmi2Warning) l->state = next;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(EnterInitializationMode, INSTANTIATED)
    return move(l, "fmi2EnterInitializationMode", l->api->EnterInitializationMode(l->inner), INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(ExitInitializationMode, INITIALIZATION)
    /* refused (e.g. a testbed that does not answer): the instance stays in initialization mode */
    l->time = l->startTime;
    return move(l, "fmi2ExitInitializationMode", l->api->ExitInitializationMode(l->inner), STEP_COMPLETE);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(Terminate, STEP_COMPLETE | STEP_FAILED)
    fmi2Status status = settle(l, "fmi2Terminate", l->api->Terminate(l->inner));
    if (status != fmi2Fatal) l->state = TERMINATED;
    return status;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(Reset, LIVE)
    endRun(l);
    if (l->state == FATAL) return fmi2Fatal;
    fmi2Status status = move(l, "fmi2Reset", l->api->Reset(l->inner), INSTANTIATED);
    if (l->state == INSTANTIATED) l->startTime = 0.0;
    if (l->api == &inProcess) { /* pythonfmu made a new model object */
        modelCallsRelease(l->calls);
        l->calls = NULL;
        if (l->state == INSTANTIATED) {
            lockLoading(); /* as at the instantiation: adopt reads what every instance shares */
            adopt(l);
            unlockLoading();
        }
    }
    return status;
}

/* Getters and setters: forwarded in their states, with the arrays checked; Reals to the model
   object itself where the layer has it. */
#define VIA_PYTHONFMU(name) l->api->name(l->inner, vr, nvr, value)
#define ACCESS(name, mask, valueType, forward)                                                             \
    fmi2Status fmi2##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, valueType value[]) { \
        BEGIN(name, mask)                                                                                  \
        if (nvr > 0 && (!vr || !value))                                                                    \
            return refuse(l, "fmi2" #name, "%s is NULL with nvr = %zu", !vr ? "vr" : "value", nvr);        \
        for (size_t i = 0; i < nvr; i++)                                                                   \
            if (vr[i] == STATE_REFERENCE)                                                                  \
                return refuse(l, "fmi2" #name, "vr[%zu] = %u is no variable of this FMU", i, vr[i]);       \
        return settle(l, "fmi2" #name, forward);                                                           \
    }

ACCESS(GetReal, GETTABLE, fmi2Real,
       l->calls ? (fmi2Status)modelGet(l->calls, vr, nvr, value, "[getReal] PyObject_CallMethod") : VIA_PYTHONFMU(GetReal))
ACCESS(GetInteger, GETTABLE, fmi2Integer, VIA_PYTHONFMU(GetInteger))
ACCESS(GetBoolean, GETTABLE, fmi2Boolean, VIA_PYTHONFMU(GetBoolean))
ACCESS(GetString, GETTABLE, fmi2String, VIA_PYTHONFMU(GetString))
ACCESS(SetReal, SETTABLE, const fmi2Real,
       l->calls ? (fmi2Status)modelSet(l->calls, vr, nvr, value, "[setReal] PyObject_CallMethod") : VIA_PYTHONFMU(SetReal))
ACCESS(SetInteger, SETTABLE, const fmi2Integer, VIA_PYTHONFMU(SetInteger))
ACCESS(SetBoolean, SETTABLE, const fmi2Boolean, VIA_PYTHONFMU(SetBoolean))
ACCESS(SetString, SETTABLE, const fmi2String, VIA_PYTHONFMU(SetString))

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(DoStep, STEP_COMPLETE)
    char reason[MAX_MESSAGE];
    if (!stepAllowed(l->time, currentCommunicationPoint, communicationStepSize, NULL, reason, sizeof(reason)))
        return refuse(l, "fmi2DoStep", "%s", reason);
    fmi2Status status = settle(l, "fmi2DoStep", l->calls ? (fmi2Status)modelStep(l->calls, currentCommunicationPoint,
                                                                                 communicationStepSize,
                                                                                 "[doStep] PyObject_CallMethod")
                                             : l->api->DoStep(l->inner, currentCommunicationPoint, communicationStepSize,
                                                              noSetFMUStatePriorToCurrentPoint));
    if (status <= fmi2Warning)
        l->time = currentCommunicationPoint + communicationStepSize;
    else if (status == fmi2Discard)
        l->state = STEP_FAILED;  /* the model kept its state at the start of the step */
    return status;
}

/* What a co-simulation step can tell: the time of the last completed step, and that the FMU
   never asks to end the simulation. Other kinds concern pending steps, which never occur here:
   fmi2Discard, the standard's answer for a status that is not available. */
#define STATUS(name, valueType, kind, answer)                                          \
    fmi2Status fmi2##name(fmi2Component c, const fmi2StatusKind s, valueType *value) { \
        BEGIN(name, STEP_COMPLETE | STEP_FAILED | TERMINATED)                          \
        if (s != (kind)) return fmi2Discard;                                           \
        if (!value) return refuse(l, "fmi2" #name, "value is NULL");                   \
        *value = (answer);                                                             \
        return fmi2OK;                                                                 \
    }

#define NONE ((fmi2StatusKind)-1) /* no status kind of this type */
STATUS(GetStatus, fmi2Status, NONE, fmi2OK)
STATUS(GetRealStatus, fmi2Real, fmi2LastSuccessfulTime, l->time)
STATUS(GetIntegerStatus, fmi2Integer, NONE, 0)
STATUS(GetBooleanStatus, fmi2Boolean, fmi2Terminated, fmi2False)
STATUS(GetStringStatus, fmi2String, NONE, "")

/* The FMU state (FMI 2.0.4, 2.1.8): the model's state, read and written as the text of
   STATE_REFERENCE (Model.snapshot), with this layer's own state, start time and time in a
   Snapshot (layer_common.c), which is also what is serialized. A model that cannot save its state
   (the testbed bridge) refuses and says why. */
#define STATE_CALLS (INSTANTIATED | INITIALIZATION | STEP_COMPLETE | STEP_FAILED | TERMINATED)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(GetFMUstate, STATE_CALLS)
    if (!FMUstate) return refuse(l, "fmi2GetFMUstate", "FMUstate is NULL");
    if (*FMUstate && snapshotProblem(*FMUstate, 2, guid))
        return refuse(l, "fmi2GetFMUstate", "*FMUstate is neither NULL nor an FMU state of this FMU to overwrite: %s",
                      snapshotProblem(*FMUstate, 2, guid));
    const int integers[SNAPSHOT_NUMBERS] = {l->state};
    const double reals[SNAPSHOT_NUMBERS] = {l->startTime, l->time};
    Snapshot *snapshot;
    fmi2Status status;
    if (l->calls) { /* the model's state in memory: its text is written only if it is serialized */
        void *captured = NULL;
        status = settle(l, "fmi2GetFMUstate", (fmi2Status)modelCapture(l->calls, "fmi2GetFMUstate", &captured,
                                                                        "[getString] PyObject_CallMethod"));
        if (status > fmi2Warning) return status;
        snapshot = snapshotCaptured(2, guid, integers, reals, captured, modelCapturedRelease);
    } else {
        fmi2ValueReference vr = STATE_REFERENCE;
        fmi2String text = NULL;
        status = settle(l, "fmi2GetFMUstate", l->api->GetString(l->inner, &vr, 1, &text));
        if (status > fmi2Warning) return status;
        snapshot = snapshotNew(2, guid, integers, reals, text ? text : "");
    }
    if (!snapshot) return refuse(l, "fmi2GetFMUstate", "no memory for the FMU state");
    snapshotFree((Snapshot *)*FMUstate);
    *FMUstate = snapshot;
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(SetFMUstate, STATE_CALLS)
    const char *problem = snapshotProblem(FMUstate, 2, guid);
    if (problem) return refuse(l, "fmi2SetFMUstate", "%s", problem);
    Snapshot *snapshot = (Snapshot *)FMUstate;
    fmi2Status status;
    if (l->calls && snapshot->captured) {
        status = settle(l, "fmi2SetFMUstate", (fmi2Status)modelApply(l->calls, snapshot->captured,
                                                                      "[setString] PyObject_CallMethod"));
    } else {
        if ((problem = snapshotWritten(snapshot, l->calls))) return refuse(l, "fmi2SetFMUstate", "%s", problem);
        fmi2ValueReference vr = STATE_REFERENCE;
        fmi2String text = snapshot->text;
        status = settle(l, "fmi2SetFMUstate", l->api->SetString(l->inner, &vr, 1, &text));
    }
    if (status <= fmi2Warning) {
        l->state = snapshot->integers[0];
        l->startTime = snapshot->reals[0];
        l->time = snapshot->reals[1];
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(FreeFMUstate, STATE_CALLS)
    if (!FMUstate) return refuse(l, "fmi2FreeFMUstate", "FMUstate is NULL");
    if (!*FMUstate) return fmi2OK;
    const char *problem = snapshotProblem(*FMUstate, 2, guid);
    if (problem) return refuse(l, "fmi2FreeFMUstate", "%s", problem);
    snapshotFree((Snapshot *)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN(SerializedFMUstateSize, STATE_CALLS)
    const char *problem = snapshotProblem(FMUstate, 2, guid);
    if (problem) return refuse(l, "fmi2SerializedFMUstateSize", "%s", problem);
    if (!size) return refuse(l, "fmi2SerializedFMUstateSize", "size is NULL");
    if ((problem = snapshotWritten((Snapshot *)FMUstate, l->calls)))
        return refuse(l, "fmi2SerializedFMUstateSize", "%s", problem);
    *size = snapshotSerializedSize((const Snapshot *)FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN(SerializeFMUstate, STATE_CALLS)
    const char *problem = snapshotProblem(FMUstate, 2, guid);
    if (problem || (problem = snapshotWritten((Snapshot *)FMUstate, l->calls)))
        return refuse(l, "fmi2SerializeFMUstate", "%s", problem);
    size_t needed = snapshotSerializedSize((const Snapshot *)FMUstate);
    if (!serializedState || size < needed)
        return refuse(l, "fmi2SerializeFMUstate", "serializedState %s %zu bytes; the state needs %zu "
                      "(fmi2SerializedFMUstateSize)", serializedState ? "has" : "is NULL with", size, needed);
    snapshotSerialize((const Snapshot *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN(DeSerializeFMUstate, STATE_CALLS)
    if (!serializedState || !FMUstate)
        return refuse(l, "fmi2DeSerializeFMUstate", "%s is NULL", serializedState ? "FMUstate" : "serializedState");
    if (*FMUstate && snapshotProblem(*FMUstate, 2, guid))
        return refuse(l, "fmi2DeSerializeFMUstate", "*FMUstate is neither NULL nor an FMU state of this FMU to "
                      "overwrite: %s", snapshotProblem(*FMUstate, 2, guid));
    Snapshot *snapshot = NULL;
    const char *problem = snapshotDeserialize((const unsigned char *)serializedState, size, 2, guid, &snapshot);
    if (problem) return refuse(l, "fmi2DeSerializeFMUstate", "%s", problem);
    snapshotFree((Snapshot *)*FMUstate);
    *FMUstate = snapshot;
    return fmi2OK;
}

/* What the modelDescription declares absent: refused, whatever pythonfmu would have done. */
#define ABSENT(name, params, declared)                                    \
    fmi2Status fmi2##name params {                                        \
        BEGIN(name, LIVE)                                                 \
        return refuse(l, "fmi2" #name, "not supported: %s", declared);    \
    }

/* their arguments are not read */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
ABSENT(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
                                  const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[],
                                  fmi2Real dvUnknown[]),
       "this FMU declares providesDirectionalDerivative=\"false\"")
ABSENT(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                 const fmi2Real value[]),
       "this FMU declares canInterpolateInputs=\"false\"")
ABSENT(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
                                  fmi2Real value[]),
       "this FMU declares maxOutputDerivativeOrder=\"0\"")
ABSENT(CancelStep, (fmi2Component c), "fmi2DoStep never returns fmi2Pending (canRunAsynchronuously=\"false\")")
#pragma GCC diagnostic pop
