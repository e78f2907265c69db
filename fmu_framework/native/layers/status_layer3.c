/*
 * The status layer for FMI 3.0: a thin native library, for co-simulation and model exchange,
 * that sits between the importer and pythonfmu3's export library. It keeps the FMI state
 * machine of each instance and forwards the calls that are legal in it.
 *
 * Why: stock pythonfmu3 0.3.4 checks no call sequence, no argument and no array length, and has
 * no way to answer fmi3Error. A Python exception becomes fmi3Fatal and releases the Python
 * objects without forgetting them (its fmi3FreeInstance would release them again); a function it
 * lacks throws a C++ exception out of a C function, which aborts the host (fmi3GetFloat32,
 * fmi3GetClock, fmi3InstantiateScheduledExecution, ...); a wrong value reference or a wrong type
 * is a Python exception, hence fatal; fmi3DoStep leaves eventHandlingNeeded and earlyReturn
 * unwritten, and fmi3UpdateDiscreteStates two of its flags. A user's mistake (a negative mass, a
 * NaN state, fmi3DoStep before initialization) must be answered with fmi3Error and a log line,
 * and the instance must stay alive so that it can be freed or reset.
 *
 * Call sequences: each function has the mask of the states in which the FMI 3.0 standard
 * (sections 2.3 "State Machine and Semantics", 3.2 "State Machine for Model Exchange" and 4.2
 * "State Machine for Co-Simulation": the "Allowed Function Calls" of each state) allows it, as
 * the Reference FMUs' fmi3Functions.c check them; where those allow more than the standard lists
 * (fmi3Set{VariableType} in Terminated, fmi3SetTime in EventMode), the standard's lists are kept,
 * and the numbers of states and event indicators may be asked in any state, as they allow.
 * This FMU's co-simulation has no event mode, no intermediate update, no clocks and no
 * configuration mode, so a co-simulation instance goes
 * Instantiated -> InitializationMode -> StepMode -> Terminated, and a model exchange instance
 * Instantiated -> InitializationMode -> EventMode <-> ContinuousTimeMode -> Terminated. A call
 * outside its mask or of the other interface, a NULL array, an array length other than the
 * FMU's, a value reference of no variable of the function's type, a step that does not start
 * where the last one ended, an instantiation token of another build, or a function this FMU
 * declares it lacks (FMU state, derivatives, clocks, ...) is answered with fmi3Error and a log
 * line, and changes nothing. (The standard, 2.2.4, lets an importer only reset or free an
 * instance after fmi3Error; a refusal here changes nothing, so the instance also keeps working,
 * as the project's models expect.) After fmi3Fatal only fmi3FreeInstance is taken.
 *
 * Values: the Python side refuses a value by logging a message with status fmi3Error and
 * returning normally. This layer gives pythonfmu3 its own logger callback, with the instance as
 * its environment, so it sees every message of its instance during the call; a call during which
 * an error was logged returns fmi3Error (or the inner status, if that is worse). The inner
 * instance always logs (loggingOn, and fmi3SetDebugLogging is not forwarded: pythonfmu3 drops
 * every message outside its category list, errors included), and this layer filters what reaches
 * the importer: warnings, discards, errors and fatals always (as the Reference FMUs do), other
 * messages only when the importer enabled logging for their category.
 *
 * What pythonfmu3 does not pass on, the layer tells the model (fmu_framework/fmi3.py) through two
 * value references the modelDescription does not declare, so that an importer's use of them is
 * refused like any unknown one: START_TIME_REFERENCE (fmi3SetFloat64 of the start time, at
 * fmi3EnterInitializationMode) and MODE_REFERENCE (fmi3SetInt32 of the model-exchange mode the
 * instance moves to).
 *
 * The inner library is binaries/<platform>/pythonfmu-export.<ext> beside this one. Before it is
 * loaded, python_runtime.c makes sure a Python is in the process (a host that is not Python has
 * none); both stay loaded for the life of the process. What does not depend on the FMI version
 * is layer_common.c's, shared with the FMI 2.0 layer (status_layer.c): finding this library,
 * reading its modelDescription.xml and loading the inner library, the checks of the experiment's
 * times and of a step's start, and the words of a state mask.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "inner3.h"
#include "fmu_state.h"
#include "layer_common.h"
#include "model_calls.h"

#define MAX_CATEGORIES 16
/* the layer's messages to the model; the numbers of fmu_framework/fmi3.py */
#define START_TIME_REFERENCE 4294967295u
#define MODE_REFERENCE 4294967294u
enum { MODEL_EVENT_MODE = 1, MODEL_CONTINUOUS_TIME = 2 };


/* The states of an FMI 3.0 instance, one bit each so that a mask lists states. */
enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION = 1 << 1,
    EVENT_MODE = 1 << 2,      /* model exchange */
    CONTINUOUS_TIME = 1 << 3, /* model exchange */
    STEP_MODE = 1 << 4,       /* co-simulation */
    TERMINATED = 1 << 5,
    FATAL = 1 << 6,           /* pythonfmu3 released the Python instance: only fmi3FreeInstance is safe */
};
#define N_STATES 7
/* their names in the standard's state machines */
static const char *const STATE_NAMES[N_STATES] = {"Instantiated", "InitializationMode", "EventMode",
                                                  "ContinuousTimeMode", "StepMode", "Terminated", "Fatal"};
#define LIVE (INSTANTIATED | INITIALIZATION | EVENT_MODE | CONTINUOUS_TIME | STEP_MODE | TERMINATED)
#define RUNNING (INITIALIZATION | EVENT_MODE | CONTINUOUS_TIME | STEP_MODE) /* a run that endRun terminates */
#define GETTABLE LIVE
#define SETTABLE (INSTANTIATED | INITIALIZATION | EVENT_MODE | STEP_MODE)
#define SETTABLE_FLOAT64 (SETTABLE | CONTINUOUS_TIME) /* continuous inputs and states */
#define EVALUATED (INITIALIZATION | EVENT_MODE | CONTINUOUS_TIME | TERMINATED) /* states, derivatives, indicators */

/* The interfaces, one bit each: an instance has one kind, a function allows a mask of them. */
enum { CS = 1, ME = 2, ANY = CS | ME };

/* The variable types of FMI 3.0, as elements of <ModelVariables>. */
enum { T_FLOAT32, T_FLOAT64, T_INT8, T_UINT8, T_INT16, T_UINT16, T_INT32, T_UINT32, T_INT64, T_UINT64, T_BOOLEAN,
       T_STRING, T_BINARY, T_CLOCK, T_ENUMERATION, N_TYPES };
static const char *const TYPE_NAMES[N_TYPES] = {"Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                                                "UInt32", "Int64", "UInt64", "Boolean", "String", "Binary", "Clock",
                                                "Enumeration"};

typedef struct {
    fmi3ValueReference valueReference;
    int type;
} Variable;

typedef struct {
    const InnerApi *api;                  /* pythonfmu3's functions: in this process, or in a worker's */
    fmi3Instance inner;
    fmi3InstanceEnvironment environment;  /* the importer's */
    fmi3LogMessageCallback logMessage;    /* the importer's; may be NULL */
    char *instanceName;
    int kind;                             /* the interface it was instantiated for: CS or ME */
    int loggingOn;                        /* for the categories not listed below */
    size_t nCategories;                   /* categories switched by fmi3SetDebugLogging */
    char *categories[MAX_CATEGORIES];
    int categoryOn[MAX_CATEGORIES];
    int errorLogged;                      /* an fmi3Error was logged during the current call */
    int state;
    int discarded;                        /* the last fmi3DoStep returned fmi3Discard */
    fmi3Float64 startTime, stopTime;      /* [s] from fmi3EnterInitializationMode */
    int stopTimeDefined;
    fmi3Float64 time;                     /* [s] CS: where the next step must start; ME: the last fmi3SetTime */
    fmi3Float64 earliest;                 /* [s] ME: the start or the last event, before which time cannot go */
    size_t nx, nz;                        /* ME: the inner's numbers of continuous states and event indicators */
    ModelCalls *calls;                    /* the model object, for the calls of a step; NULL: through pythonfmu3 */
} Layer;

static int ready = 0;                        /* the inner library is loaded and inProcess complete */
static InnerApi inProcess;                   /* pythonfmu3's library in this process */
static char token[256] = "";                 /* from the modelDescription.xml two folders up; "" if unread */
static int declared = ANY;                   /* the interfaces it declares (both if unread) */
static Variable *variables = NULL;           /* its variables, by value reference; NULL if unread */
static size_t nVariables = 0;

/* --- modelDescription.xml: the instantiation token, the interfaces, the variables' types --- */

static int byValueReference(const void *a, const void *b) {
    fmi3ValueReference x = ((const Variable *)a)->valueReference, y = ((const Variable *)b)->valueReference;
    return x < y ? -1 : x > y;
}

/* Reads this FMU's instantiation token, interfaces and variables from the text of its
   modelDescription.xml (identify's), and frees the text. Without a text, or without a token in
   it, there is no token, interface or value reference check. */
static void readModelDescription(char *text) {
    if (!text) return;
    const char *end = text + strlen(text);
    const char *rootEnd = rootAttribute(text, "instantiationToken", token, sizeof(token));
    if (!rootEnd) {
        free(text);
        return;
    }
    declared = (element(rootEnd, end, "CoSimulation") ? CS : 0) | (element(rootEnd, end, "ModelExchange") ? ME : 0);
    const char *list = element(rootEnd, end, "ModelVariables");
    const char *listEnd = list ? strstr(list, "</ModelVariables>") : NULL;
    size_t count = 0, room = 64;
    Variable *found = list && listEnd ? (Variable *)malloc(room * sizeof(Variable)) : NULL;
    for (const char *p = found ? strchr(list + 1, '<') : NULL; p && p < listEnd; p = strchr(p + 1, '<')) {
        if (strncmp(p, "<!--", 4) == 0) {
            p = strstr(p, "-->");
            if (!p) break;
            continue;
        }
        int type = -1;
        for (int t = 0; t < N_TYPES && type < 0; t++) {
            size_t length = strlen(TYPE_NAMES[t]);
            if (strncmp(p + 1, TYPE_NAMES[t], length) == 0 && !isNameChar(p[1 + length])) type = t;
        }
        const char *close = type >= 0 ? tagEnd(p) : NULL;
        char value[32];
        if (!close || !attribute(p, close, "valueReference", value, sizeof(value))) continue;
        if (count == room) {
            Variable *larger = (Variable *)realloc(found, 2 * room * sizeof(Variable));
            if (!larger) { free(found); found = NULL; break; }
            found = larger;
            room *= 2;
        }
        found[count].valueReference = (fmi3ValueReference)strtoul(value, NULL, 10);
        found[count].type = type;
        count++;
    }
    if (found) {
        qsort(found, count, sizeof(Variable), byValueReference);
        variables = found;
        nVariables = count;
    }
    free(text);
}

/* The type of the variable with value reference ``vr``, -1 if it has none; N_TYPES if the
   variables are unknown. */
static int typeOf(fmi3ValueReference vr) {
    if (!variables) return N_TYPES;
    Variable key = {vr, 0};
    const Variable *found = (const Variable *)bsearch(&key, variables, nVariables, sizeof(Variable), byValueReference);
    return found ? found->type : -1;
}

/* --- loading --- */

/* Finds this library and reads its modelDescription.xml, once; returns an error text or NULL.
   The caller holds the loading lock. */
static const char *identifyFmu(void) {
    char *description;
    const char *problem = identify(&description);
    readModelDescription(description);
    return problem;
}

/* Loads a Python and the inner library from the folder of this one; returns an error text or
   NULL. The caller holds the loading lock. */
static const char *loadInner(void) {
    if (ready) return NULL;
    const char *problem;
    if ((problem = identifyFmu())) return problem;
    if ((problem = loadInnerLibrary("cannot load binaries/x86_64-windows/pythonfmu-export.dll beside this one")))
        return problem;
#define LOOKUP(name) \
    if (!(inProcess.name = (fmi3##name##TYPE *)lookup("fmi3" #name))) return "pythonfmu-export lacks fmi3" #name;
    LOOKUP(InstantiateModelExchange) LOOKUP(InstantiateCoSimulation) LOOKUP(FreeInstance)
    LOOKUP(EnterInitializationMode) LOOKUP(ExitInitializationMode) LOOKUP(EnterEventMode) LOOKUP(Terminate)
    LOOKUP(Reset) LOOKUP(GetFloat64) LOOKUP(GetInt32) LOOKUP(GetInt64) LOOKUP(GetUInt64) LOOKUP(GetBoolean)
    LOOKUP(GetString) LOOKUP(SetFloat64) LOOKUP(SetInt32) LOOKUP(SetInt64) LOOKUP(SetUInt64) LOOKUP(SetBoolean)
    LOOKUP(SetString) LOOKUP(UpdateDiscreteStates) LOOKUP(EnterContinuousTimeMode) LOOKUP(SetTime)
    LOOKUP(SetContinuousStates) LOOKUP(GetContinuousStateDerivatives) LOOKUP(GetEventIndicators)
    LOOKUP(GetContinuousStates) LOOKUP(GetNominalsOfContinuousStates) LOOKUP(GetNumberOfEventIndicators)
    LOOKUP(GetNumberOfContinuousStates) LOOKUP(DoStep)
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

/* Which of pythonfmu3's tables an instance is to use (chooseProcess), under the loading lock; NULL,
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

/* --- logging --- */

/* The category of a message that came without one (pythonfmu3's own messages). */
static fmi3String categoryOf(fmi3Status status, fmi3String category) {
    static const char *const BY_STATUS[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                            "logStatusFatal"};
    if (category && category[0]) return category;
    return status >= fmi3OK && status <= fmi3Fatal ? BY_STATUS[status] : "logAll";
}

static int categoryEnabled(const Layer *l, fmi3String category) {
    for (size_t i = 0; i < l->nCategories; i++)
        if (strcmp(l->categories[i], category) == 0) return l->categoryOn[i];
    return l->loggingOn;
}

static void emit(fmi3LogMessageCallback logMessage, fmi3InstanceEnvironment environment, fmi3Status status,
                 fmi3String category, const char *text) {
    if (logMessage) logMessage(environment, status, categoryOf(status, category), text);
}

static void forward(const Layer *l, fmi3Status status, fmi3String category, const char *text) {
    emit(l->logMessage, l->environment, status, category, text);
}

/* Logs "<model> '<instance>': <function>: <reason>" at fmi3Error and returns fmi3Error. */
static fmi3Status refuse(const Layer *l, const char *function, const char *format, ...) {
    char text[MAX_MESSAGE];
    va_list args;
    va_start(args, format);
    refusalText(text, sizeof(text), l->instanceName, function, format, args);
    va_end(args);
    forward(l, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

/* The logger of the inner instance; its environment is the Layer. */
static void innerLogger(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                        fmi3String message) {
    Layer *l = (Layer *)environment;
    category = categoryOf(status, category);
    if (status >= fmi3Error) l->errorLogged = 1;
    if (status >= fmi3Warning || categoryEnabled(l, category)) forward(l, status, category, message ? message : "");
}

static void modelLog(void *environment, int status, const char *category, const char *message) {
    innerLogger(environment, (fmi3Status)status, category, message);
}

/* The model object pythonfmu3 has just made on this thread, for the calls of every step
   (model_calls.c). */
static void adopt(Layer *l) {
    l->calls = modelCallsAdopt(modelIdentifier, "get_float64", "set_float64", "time", modelLog, l);
}

/* --- states --- */

/* fmi3OK if the instance may take ``function`` in its state and interface, else the refusal. */
static fmi3Status allowed(Layer *l, const char *function, int mask, int kinds) {
    l->errorLogged = 0;
    if (l->api == &inProcess && pythonGone())
        return refuse(l, function, "refused: the Python this FMU runs in has been finalized (by the host) or the FMU's "
                      "library is being unloaded; no call can reach the model now, only fmi3FreeInstance");
    if (l->state == FATAL && l->api != &inProcess) { /* its worker is gone, or holds a released model */
        char text[MAX_MESSAGE];
        snprintf(text, sizeof(text), "%s '%s': %s: refused: the instance ended with fmi3Fatal (see the log); only "
                 "fmi3FreeInstance can be called now, which ends its worker process", modelIdentifier, l->instanceName,
                 function);
        forward(l, fmi3Fatal, "logStatusFatal", text);
        return fmi3Fatal;
    }
    if (l->state == FATAL)
        return refuse(l, function, "refused: an earlier call ended with fmi3Fatal (see the log); only "
                      "fmi3FreeInstance can be called now, then instantiate the FMU anew");
    if (!(l->kind & kinds))
        return refuse(l, function, l->kind == CS
                      ? "a Model Exchange function, but this instance is for Co-Simulation "
                        "(fmi3InstantiateCoSimulation), which here has no event mode, continuous states or event "
                        "indicators"
                      : "a Co-Simulation function, but this instance is for Model Exchange "
                        "(fmi3InstantiateModelExchange)");
    if (l->state & mask) return fmi3OK;
    char states[512];
    describe(mask, STATE_NAMES, N_STATES, states, sizeof(states));
    return refuse(l, function, "illegal call sequence: the instance is in state %s%s; %s is allowed only in %s",
                  stateName(l->state, STATE_NAMES, N_STATES),
                  l->discarded && l->state == STEP_MODE ? " (the last fmi3DoStep returned fmi3Discard)" : "", function,
                  states);
}

/* The status of a forwarded call: the inner one, fmi3Error if an error was logged meanwhile;
   fmi3Fatal ends the instance. */
static fmi3Status settle(Layer *l, const char *function, fmi3Status status) {
    if (l->errorLogged && status < fmi3Error) status = fmi3Error;
    l->errorLogged = 0;
    if (status == fmi3Fatal && l->state != FATAL) {
        l->state = FATAL;
        char text[MAX_MESSAGE];
        snprintf(text, sizeof(text), "%s '%s': %s ended the instance with fmi3Fatal (the model's exception is "
                 "above); free it (fmi3FreeInstance) and instantiate the FMU anew", modelIdentifier,
                 l->instanceName, function);
        forward(l, fmi3Fatal, "logStatusFatal", text);
    }
    return status;
}

static fmi3Status worse(fmi3Status a, fmi3Status b) { return a > b ? a : b; }

static void freeCategories(Layer *l) {
    for (size_t i = 0; i < l->nCategories; i++) free(l->categories[i]);
    l->nCategories = 0;
}

/* --- instances --- */

const char *fmi3GetVersion(void) { return fmi3Version; }

/* What both instantiation functions do; ``problem`` is an argument refused by the caller. */
static Layer *instantiate(const char *function, int kind, fmi3String instanceName, fmi3String instantiationToken,
                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                          fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage, const char *problem) {
    const char *name = instanceName ? instanceName : "";
    /* one lock for every FMU of the process, held through pythonfmu3's instantiation in this
       process: its library creates its Python state on the first one, unguarded */
    lockLoading();
    char reason[2 * MAX_MESSAGE], conflict[2 * MAX_MESSAGE] = "";
    const InnerApi *api = chooseApi(conflict, sizeof(conflict), reason, sizeof(reason));
    int failed = !api, tokenProblem = 0;
    if (failed) {
        problem = reason;
    } else if (api == &inProcess && pythonGone()) {
        failed = 1;
        problem = "the Python this FMU runs in has been finalized (by the host); it cannot be instantiated again in "
                  "this process";
    }
    if (!failed && (!instanceName || !instanceName[0]))
        problem = "instanceName is NULL or empty; it must be a non-empty string";
    else if (!failed && !(declared & kind))
        problem = kind == CS ? "this FMU declares no <CoSimulation> interface"
                             : "this FMU declares no <ModelExchange> interface";
    else if (!failed && token[0] && (!instantiationToken || strcmp(instantiationToken, token) != 0)) {
        problem = "the instantiation token is not this FMU's: the importer read the modelDescription.xml of another "
                  "build of the FMU; import the FMU again";
        tokenProblem = 1;
    } else if (!failed && !problem && !resourcePath)
        problem = "resourcePath is NULL; this FMU runs its Python model from its resources folder";
    char files[MAX_MESSAGE];
    if (!problem) problem = instanceProblem(instanceName, resourcePath, 0, files, sizeof(files));
    Layer *l = problem ? NULL : (Layer *)calloc(1, sizeof(Layer));
    if (!problem && (!l || !(l->instanceName = copyString(instanceName)))) problem = "no memory for the instance";
    if (problem) {
        unlockLoading();
        free(l);
        char text[3 * MAX_MESSAGE];
        if (tokenProblem)
            snprintf(text, sizeof(text), "%s '%s': %s: %s (token given: %s, this FMU's: %s)", modelIdentifier, name,
                     function, problem, instantiationToken ? instantiationToken : "NULL", token);
        else
            snprintf(text, sizeof(text), "%s '%s': %s: %s", modelIdentifier, name, function, problem);
        emit(logMessage, environment, fmi3Error, "logStatusError", text);
        return NULL;
    }
    char text[3 * MAX_MESSAGE];
    if (conflict[0]) {
        snprintf(text, sizeof(text), "%s '%s': %s: runs in a worker process of its own, since it cannot run in this "
                 "one: %s", modelIdentifier, name, function, conflict);
        emit(logMessage, environment, fmi3Warning, "logStatusWarning", text);
    }
    if (api == &inProcess && loggingOn) {
        snprintf(text, sizeof(text), "%s '%s': %s: runs in %s", modelIdentifier, name, function, python);
        emit(logMessage, environment, fmi3OK, "logAll", text);
    }
    if (api == &inProcess && exitGuardProblem[0]) {
        snprintf(text, sizeof(text), "%s '%s': %s: %s", modelIdentifier, name, function, exitGuardProblem);
        emit(logMessage, environment, fmi3Warning, "logStatusWarning", text);
    }
    l->api = api;
    l->environment = environment;
    l->logMessage = logMessage;
    l->kind = kind;
    l->loggingOn = loggingOn ? 1 : 0;
    l->state = INSTANTIATED;
    /* a worker process brings up its own Python: other instances need not wait for it */
    if (api != &inProcess) unlockLoading();
    /* the inner instance always logs, to this layer */
    if (kind == ME)
        l->inner = api->InstantiateModelExchange(instanceName, instantiationToken, resourcePath, visible, fmi3True, l,
                                                 innerLogger);
    else
        l->inner = api->InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible, fmi3True,
                                                fmi3False, fmi3False, NULL, 0, l, innerLogger, NULL);
    if (l->inner && kind == ME) {
        /* the lengths of the state and indicator arrays, which pythonfmu3 does not check */
        fmi3Status status = settle(l, function, api->GetNumberOfContinuousStates(l->inner, &l->nx));
        if (status <= fmi3Warning) status = settle(l, function, api->GetNumberOfEventIndicators(l->inner, &l->nz));
        if (status > fmi3Warning) {
            refuse(l, function, "cannot ask the model for its numbers of continuous states and event indicators");
            if (l->state != FATAL) api->FreeInstance(l->inner); /* else left allocated: see fmi3FreeInstance */
            else if (api->Abandon) api->Abandon(l->inner);
            l->inner = NULL;
        }
    }
    if (api == &inProcess && l->inner) adopt(l);
    if (api == &inProcess) unlockLoading();
    if (!l->inner) {
        free(l->instanceName);
        free(l);
        return NULL;
    }
    if (api->Where && loggingOn) {
        snprintf(text, sizeof(text), "%s '%s': %s: runs in %s", modelIdentifier, name, function, api->Where(l->inner));
        emit(logMessage, environment, fmi3OK, "logAll", text);
    }
    l->errorLogged = 0;
    return l;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return instantiate("fmi3InstantiateModelExchange", ME, instanceName, instantiationToken, resourcePath, visible,
                       loggingOn, instanceEnvironment, logMessage, NULL);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    /* steps never return early (earlyReturnAllowed is not needed) and never call back */
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    const char *problem = NULL;
    if (eventModeUsed)
        problem = "eventModeUsed = true, but this FMU's Co-Simulation has no event mode (hasEventMode=\"false\")";
    else if (nRequiredIntermediateVariables > 0)
        problem = "requiredIntermediateVariables are given, but this FMU has no intermediate update (no variable "
                  "declares intermediateUpdate=\"true\")";
    return instantiate("fmi3InstantiateCoSimulation", CS, instanceName, instantiationToken, resourcePath, visible,
                       loggingOn, instanceEnvironment, logMessage, problem);
}

/* pythonfmu3 throws a C++ exception out of its fmi3InstantiateScheduledExecution, which aborts
   the host: this one only says no. */
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    lockLoading();
    identifyFmu();
    unlockLoading();
    char text[MAX_MESSAGE];
    snprintf(text, sizeof(text), "%s '%s': fmi3InstantiateScheduledExecution: not supported: this FMU declares "
             "Co-Simulation and Model Exchange only, no <ScheduledExecution>", modelIdentifier,
             instanceName ? instanceName : "");
    emit(logMessage, instanceEnvironment, fmi3Error, "logStatusError", text);
    return NULL;
}

/* pythonfmu3 drops its Python instance on fmi3Reset and fmi3FreeInstance without calling the
   model's terminate, and the garbage collector frees it some time later. A model that holds an
   outside resource (the testbed bridge: a drive under force) releases it in terminate, so an
   instance that initialized and was not terminated is terminated first. */
static void endRun(Layer *l) {
    if (l->state & RUNNING) {
        settle(l, "fmi3Terminate", l->api->Terminate(l->inner));
        if (l->state != FATAL) l->state = TERMINATED;
    }
}

void fmi3FreeInstance(fmi3Instance instance) {
    Layer *l = (Layer *)instance;
    if (!l) return;
    /* After a Python exception pythonfmu3 has released its Python objects (cleanPyObject) without
       forgetting them, and its fmi3FreeInstance would release them again and read the freed log
       queue (the heap is corrupted, the host crashes later). Its small C++ instance is left
       allocated instead, as it is when the interpreter is gone (its objects went with it). */
    l->errorLogged = 0;
    if (l->api != &inProcess) { /* a worker process is ended with it */
        endRun(l);
        if (l->state != FATAL) l->api->FreeInstance(l->inner);
        else l->api->Abandon(l->inner);
    } else if (!pythonGone()) {
        endRun(l);
        modelCallsRelease(l->calls);
        lockLoading();
        if (l->state != FATAL) l->api->FreeInstance(l->inner); /* flushes the model's last messages to this layer */
        unlockLoading();
    }
    freeCategories(l);
    free(l->instanceName);
    free(l);
}

/* The start of every function of an instance: a NULL instance, or one in a state or interface
   outside the masks, is refused. */
#define BEGIN(name, mask, kinds)                                                  \
    Layer *l = (Layer *)instance;                                                 \
    if (!l) return fmi3Error;                                                     \
    fmi3Status allowedStatus = allowed(l, "fmi3" #name, mask, kinds);            \
    if (allowedStatus != fmi3OK) return allowedStatus;

/* Logging is switched here, never in pythonfmu3 (see the top of this file). As the standard
   defines it: with no categories loggingOn applies to all of them, else to the listed ones. */
fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(SetDebugLogging, LIVE, ANY)
    if (nCategories == 0) {
        freeCategories(l);
        l->loggingOn = loggingOn ? 1 : 0;
        return fmi3OK;
    }
    if (!categories) return refuse(l, "fmi3SetDebugLogging", "categories is NULL with nCategories = %zu", nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        if (!categories[i]) return refuse(l, "fmi3SetDebugLogging", "categories[%zu] is NULL", i);
        size_t j = 0;
        while (j < l->nCategories && strcmp(l->categories[j], categories[i]) != 0) j++;
        if (j == l->nCategories) {
            if (j == MAX_CATEGORIES)
                return refuse(l, "fmi3SetDebugLogging", "more than %d different categories", MAX_CATEGORIES);
            if (!(l->categories[j] = copyString(categories[i]))) return fmi3Error;
            l->nCategories++;
        }
        l->categoryOn[j] = loggingOn ? 1 : 0;
    }
    return fmi3OK;
}

/* A forwarded state change: the instance moves to ``next`` if the inner call succeeded. pythonfmu3
   does not tell the model of model exchange's modes: the layer does. */
static fmi3Status move(Layer *l, const char *function, fmi3Status status, int next) {
    status = settle(l, function, status);
    if (status <= fmi3Warning && (next == EVENT_MODE || next == CONTINUOUS_TIME)) {
        const fmi3ValueReference reference = MODE_REFERENCE;
        const fmi3Int32 mode = next == EVENT_MODE ? MODEL_EVENT_MODE : MODEL_CONTINUOUS_TIME;
        status = worse(status, settle(l, function, l->api->SetInt32(l->inner, &reference, 1, &mode, 1)));
    }
    if (status <= fmi3Warning) l->state = next;
    return status;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(EnterInitializationMode, INSTANTIATED, ANY)
    char reason[MAX_MESSAGE];
    if (!experimentAllowed(startTime, stopTimeDefined, stopTime, reason, sizeof(reason)))
        return refuse(l, "fmi3EnterInitializationMode", "%s", reason);
    fmi3Status status = settle(l, "fmi3EnterInitializationMode",
                               l->api->EnterInitializationMode(l->inner, toleranceDefined, tolerance, startTime,
                                                           stopTimeDefined, stopTime));
    /* pythonfmu3 passes no start time to the model (nor calls its setup_experiment): the layer tells it */
    if (status <= fmi3Warning) {
        const fmi3ValueReference reference = START_TIME_REFERENCE;
        status = worse(status, settle(l, "fmi3EnterInitializationMode",
                                      l->api->SetFloat64(l->inner, &reference, 1, &startTime, 1)));
    }
    if (status <= fmi3Warning) {
        l->state = INITIALIZATION;
        l->startTime = l->time = l->earliest = startTime;
        l->stopTimeDefined = stopTimeDefined ? 1 : 0;
        l->stopTime = stopTime;
    }
    return status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(ExitInitializationMode, INITIALIZATION, ANY)
    /* refused (e.g. a testbed that does not answer): the instance stays in initialization mode */
    return move(l, "fmi3ExitInitializationMode", l->api->ExitInitializationMode(l->inner),
                l->kind == ME ? EVENT_MODE : STEP_MODE);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(Terminate, EVENT_MODE | CONTINUOUS_TIME | STEP_MODE, ANY)
    fmi3Status status = settle(l, "fmi3Terminate", l->api->Terminate(l->inner));
    if (status != fmi3Fatal) l->state = TERMINATED;
    return status;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(Reset, LIVE, ANY)
    endRun(l);
    if (l->state == FATAL) return fmi3Fatal;
    fmi3Status status = move(l, "fmi3Reset", l->api->Reset(l->inner), INSTANTIATED);
    if (l->state == INSTANTIATED) {
        l->discarded = 0;
        l->startTime = l->time = l->earliest = 0.0;
        l->stopTimeDefined = 0;
    }
    if (l->api == &inProcess) { /* pythonfmu3 made a new model object */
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

/* --- variables --- */

/* fmi3OK if the arrays of a getter or setter fit this FMU's scalar variables of ``type``. */
static fmi3Status checkAccess(Layer *l, const char *function, int type, const fmi3ValueReference vr[], size_t nvr,
                              int haveValues, size_t nValues) {
    if (nvr > 0 && (!vr || !haveValues))
        return refuse(l, function, "%s is NULL with nValueReferences = %zu", !vr ? "valueReferences" : "values", nvr);
    if (nValues != nvr)
        return refuse(l, function, "nValues = %zu but nValueReferences = %zu: this FMU has scalar variables only, so "
                      "the two must be equal", nValues, nvr);
    for (size_t i = 0; i < nvr; i++) {
        int actual = typeOf(vr[i]);
        if (actual == type || actual == N_TYPES || (type == T_INT64 && actual == T_ENUMERATION)) continue;
        if (actual < 0)
            return refuse(l, function, "valueReferences[%zu] = %u: this FMU has no variable with this value reference",
                          i, (unsigned)vr[i]);
        return refuse(l, function, "valueReferences[%zu] = %u is a variable of type %s, not %s", i, (unsigned)vr[i],
                      TYPE_NAMES[actual], TYPE_NAMES[type]);
    }
    return fmi3OK;
}

/* fmi3SetString: pythonfmu3 would pass a NULL string on to the model as None. */
static fmi3Status checkStrings(Layer *l, const fmi3String values[], size_t nValues) {
    for (size_t i = 0; i < nValues; i++)
        if (!values[i]) return refuse(l, "fmi3SetString", "values[%zu] is NULL; a string must be given", i);
    return fmi3OK;
}

/* Getters and setters: forwarded in their states, with the arrays and value references checked
   (pythonfmu3 reads nValues entries of a list of nValueReferences, and a wrong value reference or
   type is a Python exception, which would end the instance). Nothing to get or set: fmi3OK. */
#define VIA_PYTHONFMU(name) l->api->name(l->inner, valueReferences, nValueReferences, values, nValues)
#define ACCESS(name, mask, valueType, type, extra, forward)                                                \
    fmi3Status fmi3##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                          size_t nValueReferences, valueType values[], size_t nValues) {                   \
        BEGIN(name, mask, ANY)                                                                             \
        fmi3Status checked = checkAccess(l, "fmi3" #name, type, valueReferences, nValueReferences,          \
                                         values != NULL, nValues);                                         \
        if (checked == fmi3OK) checked = (extra);                                                          \
        if (checked != fmi3OK || nValueReferences == 0) return checked;                                    \
        return settle(l, "fmi3" #name, forward);                                                           \
    }

ACCESS(GetFloat64, GETTABLE, fmi3Float64, T_FLOAT64, fmi3OK,
       l->calls ? (fmi3Status)modelGet(l->calls, valueReferences, nValueReferences, values,
                                       "[getFloat64] PyObject_CallMethod")
                : VIA_PYTHONFMU(GetFloat64))
ACCESS(GetInt32, GETTABLE, fmi3Int32, T_INT32, fmi3OK, VIA_PYTHONFMU(GetInt32))
ACCESS(GetInt64, GETTABLE, fmi3Int64, T_INT64, fmi3OK, VIA_PYTHONFMU(GetInt64))
ACCESS(GetUInt64, GETTABLE, fmi3UInt64, T_UINT64, fmi3OK, VIA_PYTHONFMU(GetUInt64))
ACCESS(GetBoolean, GETTABLE, fmi3Boolean, T_BOOLEAN, fmi3OK, VIA_PYTHONFMU(GetBoolean))
ACCESS(GetString, GETTABLE, fmi3String, T_STRING, fmi3OK, VIA_PYTHONFMU(GetString))
ACCESS(SetFloat64, SETTABLE_FLOAT64, const fmi3Float64, T_FLOAT64, fmi3OK,
       l->calls ? (fmi3Status)modelSet(l->calls, valueReferences, nValueReferences, values,
                                       "[setFloat64] PyObject_CallMethod")
                : VIA_PYTHONFMU(SetFloat64))
ACCESS(SetInt32, SETTABLE, const fmi3Int32, T_INT32, fmi3OK, VIA_PYTHONFMU(SetInt32))
ACCESS(SetInt64, SETTABLE, const fmi3Int64, T_INT64, fmi3OK, VIA_PYTHONFMU(SetInt64))
ACCESS(SetUInt64, SETTABLE, const fmi3UInt64, T_UINT64, fmi3OK, VIA_PYTHONFMU(SetUInt64))
ACCESS(SetBoolean, SETTABLE, const fmi3Boolean, T_BOOLEAN, fmi3OK, VIA_PYTHONFMU(SetBoolean))
ACCESS(SetString, SETTABLE, const fmi3String, T_STRING, checkStrings(l, values, nValues), VIA_PYTHONFMU(SetString))

/* --- co-simulation --- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    BEGIN(DoStep, STEP_MODE, CS)
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return refuse(l, "fmi3DoStep", "%s is NULL; all four output arguments must point to variables",
                      !eventHandlingNeeded ? "eventHandlingNeeded" : !terminateSimulation ? "terminateSimulation"
                      : !earlyReturn ? "earlyReturn" : "lastSuccessfulTime");
    char reason[MAX_MESSAGE];
    double tolerance;
    if (!stepAllowed(l->time, currentCommunicationPoint, communicationStepSize, &tolerance, reason, sizeof(reason)))
        return refuse(l, "fmi3DoStep", "%s", reason);
    if (l->stopTimeDefined && currentCommunicationPoint + communicationStepSize > l->stopTime + tolerance)
        return refuse(l, "fmi3DoStep", "the step ends at t = %.16g s, after the stop time %.16g s given to "
                      "fmi3EnterInitializationMode", currentCommunicationPoint + communicationStepSize, l->stopTime);
    /* pythonfmu3 writes only terminateSimulation (if the model's result has it) and lastSuccessfulTime */
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 reached = currentCommunicationPoint;
    fmi3Status status = settle(l, "fmi3DoStep",
                               l->calls ? (fmi3Status)modelStep(l->calls, currentCommunicationPoint, communicationStepSize,
                                                                "[doStep] PyObject_CallMethod")
                                        : l->api->DoStep(l->inner, currentCommunicationPoint, communicationStepSize,
                                                         noSetFMUStatePriorToCurrentPoint, &event, &terminate, &early,
                                                         &reached));
    if (status <= fmi3Warning) {
        l->time = currentCommunicationPoint + communicationStepSize;
        l->discarded = 0;
    } else if (status == fmi3Discard) {
        /* FMI 3.0 (2.2.4, fmi3Discard): the FMU is in the same state as before the call; it stays in
           step mode, where it may be terminated, reset, freed, or step again from the same point */
        l->discarded = 1;
    }
    *eventHandlingNeeded = fmi3False; /* no event mode */
    *earlyReturn = fmi3False;         /* never returns early */
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *lastSuccessfulTime = l->time;
    return status;
}

/* --- model exchange --- */

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(EnterEventMode, CONTINUOUS_TIME, ME)
    fmi3Status status = move(l, "fmi3EnterEventMode", l->api->EnterEventMode(l->inner), EVENT_MODE);
    if (l->state == EVENT_MODE) l->earliest = l->time; /* no going back over an event */
    return status;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN(EnterContinuousTimeMode, EVENT_MODE, ME)
    return move(l, "fmi3EnterContinuousTimeMode", l->api->EnterContinuousTimeMode(l->inner), CONTINUOUS_TIME);
}

/* pythonfmu3 reads the model's result under other names than its own Fmi3UpdateDiscreteStatesResult
   uses for discreteStatesNeedUpdate and nominalsOfContinuousStatesChanged, and leaves those
   unwritten: every flag starts false here. */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN(UpdateDiscreteStates, EVENT_MODE, ME)
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return refuse(l, "fmi3UpdateDiscreteStates", "%s is NULL; all six output arguments must point to variables",
                      !discreteStatesNeedUpdate ? "discreteStatesNeedUpdate"
                      : !terminateSimulation ? "terminateSimulation"
                      : !nominalsOfContinuousStatesChanged ? "nominalsOfContinuousStatesChanged"
                      : !valuesOfContinuousStatesChanged ? "valuesOfContinuousStatesChanged"
                      : !nextEventTimeDefined ? "nextEventTimeDefined" : "nextEventTime");
    fmi3Boolean update = fmi3False, terminate = fmi3False, nominals = fmi3False, values = fmi3False;
    fmi3Boolean defined = fmi3False;
    fmi3Float64 next = 0.0;
    fmi3Status status = settle(l, "fmi3UpdateDiscreteStates",
                               l->api->UpdateDiscreteStates(l->inner, &update, &terminate, &nominals, &values, &defined,
                                                        &next));
    *discreteStatesNeedUpdate = update ? fmi3True : fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = nominals ? fmi3True : fmi3False;
    *valuesOfContinuousStatesChanged = values ? fmi3True : fmi3False;
    *nextEventTimeDefined = defined && isfinite(next) ? fmi3True : fmi3False;
    *nextEventTime = *nextEventTimeDefined ? next : 0.0;
    return status;
}

/* pythonfmu3 answers it without the model (and writes through the pointers unchecked): the
   answer is the same here. needsCompletedIntegratorStep="false": importers may not call it. */
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN(CompletedIntegratorStep, CONTINUOUS_TIME, ME)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return refuse(l, "fmi3CompletedIntegratorStep", "%s is NULL",
                      !enterEventMode ? "enterEventMode" : "terminateSimulation");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN(SetTime, CONTINUOUS_TIME, ME)
    if (!isfinite(time)) return refuse(l, "fmi3SetTime", "time = %g s; it must be a finite number", time);
    if (time < l->earliest - 1e-12 * fmax(1.0, fabs(l->earliest)))
        return refuse(l, "fmi3SetTime", "time = %.16g s is before %.16g s, the start time or the time of the last "
                      "fmi3EnterEventMode: time cannot go back over an event", time, l->earliest);
    fmi3Status status = settle(l, "fmi3SetTime", l->api->SetTime(l->inner, time));
    if (status <= fmi3Warning) l->time = time;
    return status;
}

/* fmi3OK if an array of ``n`` values fits the inner's ``expected`` ones (pythonfmu3 reads or
   writes n entries of the model's list, whatever its length). */
static fmi3Status checkLength(Layer *l, const char *function, const char *array, const void *values,
                              const char *count, size_t n, size_t expected, const char *what) {
    if (n != expected)
        return refuse(l, function, "%s = %zu, but this FMU has %zu %s", count, n, expected, what);
    if (n > 0 && !values) return refuse(l, function, "%s is NULL with %s = %zu", array, count, n);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN(SetContinuousStates, CONTINUOUS_TIME, ME)
    if (checkLength(l, "fmi3SetContinuousStates", "continuousStates", continuousStates, "nContinuousStates",
                    nContinuousStates, l->nx, "continuous states") != fmi3OK)
        return fmi3Error;
    for (size_t i = 0; i < nContinuousStates; i++)
        if (!isfinite(continuousStates[i]))
            return refuse(l, "fmi3SetContinuousStates", "continuousStates[%zu] = %g; a state must be a finite number",
                          i, continuousStates[i]);
    if (nContinuousStates == 0) return fmi3OK;
    return settle(l, "fmi3SetContinuousStates", l->api->SetContinuousStates(l->inner, continuousStates, nContinuousStates));
}

/* The model's arrays: forwarded in their states, with the length checked. */
#define ARRAY(name, array, count, expected, what)                                                          \
    fmi3Status fmi3##name(fmi3Instance instance, fmi3Float64 array[], size_t count) {                     \
        BEGIN(name, EVALUATED, ME)                                                                         \
        if (checkLength(l, "fmi3" #name, #array, array, #count, count, expected, what) != fmi3OK)          \
            return fmi3Error;                                                                              \
        if (count == 0) return fmi3OK;                                                                     \
        return settle(l, "fmi3" #name, l->api->name(l->inner, array, count));                                  \
    }

ARRAY(GetContinuousStateDerivatives, derivatives, nContinuousStates, l->nx, "continuous states")
ARRAY(GetContinuousStates, continuousStates, nContinuousStates, l->nx, "continuous states")
ARRAY(GetNominalsOfContinuousStates, nominals, nContinuousStates, l->nx, "continuous states")
ARRAY(GetEventIndicators, eventIndicators, nEventIndicators, l->nz, "event indicators")

/* The numbers: constant here (no structural parameters), asked in any state as the Reference FMUs allow. */
#define NUMBER(name, argument)                                                                             \
    fmi3Status fmi3##name(fmi3Instance instance, size_t *argument) {                                       \
        BEGIN(name, LIVE, ME)                                                                              \
        if (!argument) return refuse(l, "fmi3" #name, #argument " is NULL");                               \
        return settle(l, "fmi3" #name, l->api->name(l->inner, argument));                                      \
    }

NUMBER(GetNumberOfContinuousStates, nContinuousStates)
NUMBER(GetNumberOfEventIndicators, nEventIndicators)

/* --- what this FMU lacks --- */

/* What the modelDescription declares absent: refused, never forwarded (pythonfmu3 would abort the
   host for most of them, and misbehave for the FMU state). */
#define ABSENT(name, params, reason)                                      \
    fmi3Status fmi3##name params {                                        \
        BEGIN(name, LIVE, ANY)                                            \
        return refuse(l, "fmi3" #name, "not supported: %s", reason);      \
    }

/* the parameter lists of a getter and a setter of scalars of type T */
#define GETTER(T) (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                   T values[], size_t nValues)
#define SETTER(T) (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                   const T values[], size_t nValues)

/* --- FMU state (FMI 3.0, 2.2.6.4): the model's state, read and written as the text of
   STATE_REFERENCE (Model.snapshot), with this layer's own in a Snapshot (layer_common.c), which is
   also what is serialized. A model that cannot save its state (the testbed bridge) refuses and
   says why. --- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(GetFMUState, LIVE, ANY)
    if (!FMUState) return refuse(l, "fmi3GetFMUState", "FMUState is NULL");
    if (*FMUState && snapshotProblem(*FMUState, 3, token))
        return refuse(l, "fmi3GetFMUState", "*FMUState is neither NULL nor an FMU state of this FMU to overwrite: %s",
                      snapshotProblem(*FMUState, 3, token));
    const int integers[SNAPSHOT_NUMBERS] = {l->state, l->discarded, l->stopTimeDefined};
    const double reals[SNAPSHOT_NUMBERS] = {l->startTime, l->stopTime, l->time, l->earliest};
    Snapshot *snapshot;
    fmi3Status status;
    if (l->calls) { /* the model's state in memory: its text is written only if it is serialized */
        void *captured = NULL;
        status = settle(l, "fmi3GetFMUState", (fmi3Status)modelCapture(l->calls, "fmi3GetFMUState", &captured,
                                                                        "[getString] PyObject_CallMethod"));
        if (status > fmi3Warning) return status;
        snapshot = snapshotCaptured(3, token, integers, reals, captured, modelCapturedRelease);
    } else {
        fmi3ValueReference vr = STATE_REFERENCE;
        fmi3String text = NULL;
        status = settle(l, "fmi3GetFMUState", l->api->GetString(l->inner, &vr, 1, &text, 1));
        if (status > fmi3Warning) return status;
        snapshot = snapshotNew(3, token, integers, reals, text ? text : "");
    }
    if (!snapshot) return refuse(l, "fmi3GetFMUState", "no memory for the FMU state");
    snapshotFree((Snapshot *)*FMUState);
    *FMUState = snapshot;
    return status;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(SetFMUState, LIVE, ANY)
    const char *problem = snapshotProblem(FMUState, 3, token);
    if (problem) return refuse(l, "fmi3SetFMUState", "%s", problem);
    Snapshot *snapshot = (Snapshot *)FMUState;
    fmi3Status status;
    if (l->calls && snapshot->captured) {
        status = settle(l, "fmi3SetFMUState", (fmi3Status)modelApply(l->calls, snapshot->captured,
                                                                      "[setString] PyObject_CallMethod"));
    } else {
        if ((problem = snapshotWritten(snapshot, l->calls))) return refuse(l, "fmi3SetFMUState", "%s", problem);
        fmi3ValueReference vr = STATE_REFERENCE;
        fmi3String text = snapshot->text;
        status = settle(l, "fmi3SetFMUState", l->api->SetString(l->inner, &vr, 1, &text, 1));
    }
    if (status <= fmi3Warning) {
        l->state = snapshot->integers[0];
        l->discarded = snapshot->integers[1];
        l->stopTimeDefined = snapshot->integers[2];
        l->startTime = snapshot->reals[0];
        l->stopTime = snapshot->reals[1];
        l->time = snapshot->reals[2];
        l->earliest = snapshot->reals[3];
    }
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(FreeFMUState, LIVE, ANY)
    if (!FMUState) return refuse(l, "fmi3FreeFMUState", "FMUState is NULL");
    if (!*FMUState) return fmi3OK;
    const char *problem = snapshotProblem(*FMUState, 3, token);
    if (problem) return refuse(l, "fmi3FreeFMUState", "%s", problem);
    snapshotFree((Snapshot *)*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN(SerializedFMUStateSize, LIVE, ANY)
    const char *problem = snapshotProblem(FMUState, 3, token);
    if (problem) return refuse(l, "fmi3SerializedFMUStateSize", "%s", problem);
    if (!size) return refuse(l, "fmi3SerializedFMUStateSize", "size is NULL");
    if ((problem = snapshotWritten((Snapshot *)FMUState, l->calls)))
        return refuse(l, "fmi3SerializedFMUStateSize", "%s", problem);
    *size = snapshotSerializedSize((const Snapshot *)FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN(SerializeFMUState, LIVE, ANY)
    const char *problem = snapshotProblem(FMUState, 3, token);
    if (problem || (problem = snapshotWritten((Snapshot *)FMUState, l->calls)))
        return refuse(l, "fmi3SerializeFMUState", "%s", problem);
    size_t needed = snapshotSerializedSize((const Snapshot *)FMUState);
    if (!serializedState || size < needed)
        return refuse(l, "fmi3SerializeFMUState", "serializedState %s %zu bytes; the state needs %zu "
                      "(fmi3SerializedFMUStateSize)", serializedState ? "has" : "is NULL with", size, needed);
    snapshotSerialize((const Snapshot *)FMUState, (unsigned char *)serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN(DeserializeFMUState, LIVE, ANY)
    if (!serializedState || !FMUState)
        return refuse(l, "fmi3DeserializeFMUState", "%s is NULL", serializedState ? "FMUState" : "serializedState");
    if (*FMUState && snapshotProblem(*FMUState, 3, token))
        return refuse(l, "fmi3DeserializeFMUState", "*FMUState is neither NULL nor an FMU state of this FMU to "
                      "overwrite: %s", snapshotProblem(*FMUState, 3, token));
    Snapshot *snapshot = NULL;
    const char *problem = snapshotDeserialize((const unsigned char *)serializedState, size, 3, token, &snapshot);
    if (problem) return refuse(l, "fmi3DeserializeFMUState", "%s", problem);
    snapshotFree((Snapshot *)*FMUState);
    *FMUState = snapshot;
    return fmi3OK;
}

/* their arguments are not read */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
ABSENT(GetFloat32, GETTER(fmi3Float32), "this FMU has no variables of type Float32")
ABSENT(SetFloat32, SETTER(fmi3Float32), "this FMU has no variables of type Float32")
ABSENT(GetInt8, GETTER(fmi3Int8), "this FMU has no variables of type Int8")
ABSENT(SetInt8, SETTER(fmi3Int8), "this FMU has no variables of type Int8")
ABSENT(GetUInt8, GETTER(fmi3UInt8), "this FMU has no variables of type UInt8")
ABSENT(SetUInt8, SETTER(fmi3UInt8), "this FMU has no variables of type UInt8")
ABSENT(GetInt16, GETTER(fmi3Int16), "this FMU has no variables of type Int16")
ABSENT(SetInt16, SETTER(fmi3Int16), "this FMU has no variables of type Int16")
ABSENT(GetUInt16, GETTER(fmi3UInt16), "this FMU has no variables of type UInt16")
ABSENT(SetUInt16, SETTER(fmi3UInt16), "this FMU has no variables of type UInt16")
ABSENT(GetUInt32, GETTER(fmi3UInt32), "this FMU has no variables of type UInt32")
ABSENT(SetUInt32, SETTER(fmi3UInt32), "this FMU has no variables of type UInt32")
ABSENT(GetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                   size_t valueSizes[], fmi3Binary values[], size_t nValues),
       "this FMU has no variables of type Binary")
ABSENT(SetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                   const size_t valueSizes[], const fmi3Binary values[], size_t nValues),
       "this FMU has no variables of type Binary")
#define NO_CLOCKS "this FMU has no clocks"
ABSENT(GetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                  fmi3Clock values[]), NO_CLOCKS)
ABSENT(SetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                  const fmi3Clock values[]), NO_CLOCKS)
ABSENT(GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                            fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]), NO_CLOCKS)
ABSENT(GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                             fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]),
       NO_CLOCKS)
ABSENT(GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3Float64 shifts[]), NO_CLOCKS)
ABSENT(GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3UInt64 counters[], fmi3UInt64 resolutions[]), NO_CLOCKS)
ABSENT(SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                            const fmi3Float64 intervals[]), NO_CLOCKS)
ABSENT(SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                             const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), NO_CLOCKS)
ABSENT(SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3Float64 shifts[]), NO_CLOCKS)
ABSENT(SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), NO_CLOCKS)
ABSENT(EvaluateDiscreteStates, (fmi3Instance instance), "this FMU has no clocks and declares "
       "providesEvaluateDiscreteStates=\"false\"")
ABSENT(ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime),
       "this FMU has no Scheduled Execution")
ABSENT(GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                  const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                  size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),
       "this FMU declares providesDirectionalDerivatives=\"false\"")
ABSENT(GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                              const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                              size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),
       "this FMU declares providesAdjointDerivatives=\"false\"")
ABSENT(GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                              size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues),
       "this FMU declares maxOutputDerivativeOrder=\"0\"")
#define NO_CONFIGURATION "this FMU has no structural parameters, hence no configuration mode"
ABSENT(EnterConfigurationMode, (fmi3Instance instance), NO_CONFIGURATION)
ABSENT(ExitConfigurationMode, (fmi3Instance instance), NO_CONFIGURATION)
ABSENT(EnterStepMode, (fmi3Instance instance), "this FMU's Co-Simulation has no event mode (hasEventMode=\"false\"), "
       "so an instance enters step mode by fmi3ExitInitializationMode and never leaves it")
#define NO_DEPENDENCIES "the dependencies are those of the modelDescription.xml (<ModelStructure>); this FMU does " \
                        "not report them at run time"
ABSENT(GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference valueReference,
                                         size_t *nDependencies), NO_DEPENDENCIES)
ABSENT(GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent,
                                 size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                 size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                 size_t nDependencies), NO_DEPENDENCIES)
#pragma GCC diagnostic pop
