/*
 * The calls of every step, made by the status layer into the model's Python object itself.
 *
 * Why: pythonfmu's export library costs about 2 us for each call it carries into Python, as
 * much as the model's own work in a get or a set, so being an FMU cost E1 about a quarter of
 * its time. Per call it builds a Python string of the method's name and looks the method up
 * by it, parses a format to build the arguments, builds three more strings to drain the log
 * queue, and goes through std::function and C++ exception handling. Here the bound methods are
 * looked up once per instance, the arguments are built directly, and the log queue is looked
 * at only when it holds something.
 *
 * Plans: a get or a set of Reals that the model has planned (fmu_framework.model: the checks
 * that depend on the value references alone, done once) is carried out here, without calling
 * into Python code: the model's ``native_plan`` gives the plan as data after the first such call
 * has gone through its methods, and the layer keeps it for the instance. A get computes the
 * outputs if the model says they are stale (``compute_outputs``, then ``_stale`` False, as
 * ``Model._read`` does) and reads the planned attributes with float(); a set compares each value
 * with the planned bounds (a NaN fails, as in Python) and, if every one is within, sets the
 * attributes to the values and ``_stale`` True, as ``Model._write`` does; a value out of bounds
 * goes to the model's setter, whose checked path refuses it with its message. A set's plan
 * holds for the mode it was made in (the same mode object: another mode, or an equal text made
 * anew by a restored state, goes through the setter and learns its plan).
 *
 * A step calls the model's ``advance``, which the slave's do_step is (FMI 2.0) or wraps (FMI 3.0:
 * do_step also sets the slave's ``time`` and answers an Fmi3StepResult, 1 us of the controller's
 * step through pythonfmu3's library); here the layer sets ``time`` itself after a completed step.
 *
 * What stays the same: the model's methods called (get_real, set_real, advance of
 * fmu_framework's models, with lists as pythonfmu passes them, value references as C ints), the
 * status they give (a step answered False is fmi2Discard), the messages of the log queue and
 * their order, and a Python exception, which ends the instance with Fatal and the message
 * pythonfmu gives ("Fatal py exception encountered: [doStep] PyObject_CallMethod" and the
 * exception's repr, which pythonfmu 0.7 loses: it releases the model before it reads the
 * exception, and says "unknown error"); the messages the model logged before it raised are
 * passed on first. Every other call (instantiation, modes, Integers, Booleans, Strings, the FMU
 * state) still goes through pythonfmu, and so does everything where the model object cannot
 * be had.
 *
 * The Python functions are the interpreter's own, found beside Py_IsInitialized of the Python
 * the layer runs on (pythonApi), so this file needs no Python headers: the objects are opaque
 * pointers and only functions of the stable ABI are used.
 */
#include "model_calls.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer_common.h"

typedef void Object;
typedef int GilState;

static struct {
    int bound;  /* 1: bound; -1: a function is missing (never retried) */
    GilState (*GILState_Ensure)(void);
    void (*GILState_Release)(GilState);
    unsigned long (*Thread_get_thread_ident)(void);
    Object *(*Import_ImportModule)(const char *);
    Object *(*Object_GetAttrString)(Object *, const char *);
    Object *(*Object_GetAttr)(Object *, Object *);
    int (*Object_SetAttr)(Object *, Object *, Object *);
    Object *(*Unicode_InternFromString)(const char *);
    Object *(*Unicode_FromString)(const char *);
    int (*IsInitialized)(void);
    Object *none; /* the object None: the address of _Py_NoneStruct, data of the stable ABI */
    Object *(*Number_Float)(Object *);
    Object *(*Bool_FromLong)(long);
    ptrdiff_t (*Tuple_Size)(Object *);
    Object *(*Tuple_GetItem)(Object *, ptrdiff_t);
    Object *(*Object_Call)(Object *, Object *, Object *);
    Object *(*Object_CallNoArgs)(Object *);
    Object *(*Object_Repr)(Object *);
    int (*Object_IsTrue)(Object *);
    Object *(*Dict_GetItem)(Object *, Object *);
    int (*Dict_DelItem)(Object *, Object *);
    Object *(*Tuple_New)(ptrdiff_t);
    int (*Tuple_SetItem)(Object *, ptrdiff_t, Object *);
    Object *(*List_New)(ptrdiff_t);
    int (*List_SetItem)(Object *, ptrdiff_t, Object *);
    Object *(*List_GetItem)(Object *, ptrdiff_t);
    ptrdiff_t (*List_Size)(Object *);
    int (*List_SetSlice)(Object *, ptrdiff_t, ptrdiff_t, Object *);
    Object *(*Long_FromLong)(long);
    Object *(*Object_Type)(Object *);
    int (*Dict_SetItem)(Object *, Object *, Object *);
    /* the types an FMU state keeps (data of the stable ABI) */
    Object *floatType, *longType, *unicodeType, *boolType, *tupleType;
    Object *(*Long_FromUnsignedLong)(unsigned long);
    long (*Long_AsLong)(Object *);
    Object *(*Float_FromDouble)(double);
    double (*Float_AsDouble)(Object *);
    const char *(*Unicode_AsUTF8)(Object *);
    Object *(*Err_Occurred)(void);
    void (*Err_Fetch)(Object **, Object **, Object **);
    void (*Err_Clear)(void);
    void (*IncRef)(Object *);
    void (*DecRef)(Object *);
} py;

static int bindPython(void) {
    if (py.bound) return py.bound > 0;
#define BIND(field, name)                                     \
    if (!(*(void **)&py.field = pythonApi(name))) {           \
        py.bound = -1;                                        \
        return 0;                                             \
    }
    BIND(GILState_Ensure, "PyGILState_Ensure") BIND(GILState_Release, "PyGILState_Release")
    BIND(Thread_get_thread_ident, "PyThread_get_thread_ident") BIND(Import_ImportModule, "PyImport_ImportModule")
    BIND(Object_GetAttrString, "PyObject_GetAttrString") BIND(Object_Call, "PyObject_Call")
    BIND(Object_GetAttr, "PyObject_GetAttr") BIND(Object_SetAttr, "PyObject_SetAttr")
    BIND(Unicode_InternFromString, "PyUnicode_InternFromString") BIND(Number_Float, "PyNumber_Float")
    BIND(Unicode_FromString, "PyUnicode_FromString") BIND(IsInitialized, "Py_IsInitialized")
    BIND(none, "_Py_NoneStruct")
    BIND(Bool_FromLong, "PyBool_FromLong") BIND(Tuple_Size, "PyTuple_Size") BIND(Tuple_GetItem, "PyTuple_GetItem")
    BIND(Object_CallNoArgs, "PyObject_CallNoArgs") BIND(Object_Repr, "PyObject_Repr")
    BIND(Object_IsTrue, "PyObject_IsTrue") BIND(Dict_GetItem, "PyDict_GetItem") BIND(Dict_DelItem, "PyDict_DelItem")
    BIND(Tuple_New, "PyTuple_New") BIND(Tuple_SetItem, "PyTuple_SetItem") BIND(List_New, "PyList_New")
    BIND(List_SetItem, "PyList_SetItem") BIND(List_GetItem, "PyList_GetItem") BIND(List_Size, "PyList_Size")
    BIND(List_SetSlice, "PyList_SetSlice") BIND(Long_FromLong, "PyLong_FromLong")
    BIND(Long_FromUnsignedLong, "PyLong_FromUnsignedLong") BIND(Long_AsLong, "PyLong_AsLong")
    BIND(Float_FromDouble, "PyFloat_FromDouble") BIND(Float_AsDouble, "PyFloat_AsDouble")
    BIND(Unicode_AsUTF8, "PyUnicode_AsUTF8") BIND(Err_Occurred, "PyErr_Occurred") BIND(Err_Fetch, "PyErr_Fetch")
    BIND(Err_Clear, "PyErr_Clear") BIND(IncRef, "Py_IncRef") BIND(DecRef, "Py_DecRef")
    BIND(Object_Type, "PyObject_Type") BIND(Dict_SetItem, "PyDict_SetItem") BIND(floatType, "PyFloat_Type")
    BIND(longType, "PyLong_Type") BIND(unicodeType, "PyUnicode_Type") BIND(boolType, "PyBool_Type")
    BIND(tupleType, "PyTuple_Type")
#undef BIND
    py.bound = 1;
    return 1;
}

/* A planned get or set of Reals (see the top of the file). */
typedef struct {
    int set;            /* 0: a get; 1: a set */
    size_t n;
    unsigned int *vr;   /* the call's value references, as the host gave them */
    Object *mode;       /* a set's mode (a strong reference); NULL for a get */
    Object **names;     /* the attributes, n strong references */
    double *low, *high; /* a set's bounds */
} Plan;

/* Plans kept per instance: an importer makes a few kinds of call per step; a host that makes
   more reuses the places in turn. Longer calls are not planned here (they go to the model). */
#define PLANS 8
#define PLANNED_REFERENCES 64

struct ModelCalls {
    Object *model;             /* the model object */
    Object *get, *set, *step;  /* its bound methods */
    Object *compute, *plan;    /* compute_outputs and native_plan, bound */
    Object *capture, *apply, *textOf; /* captured, applied and text_of, bound: the FMU state in memory */
    Object *queue;             /* its log_queue, a list of pythonfmu's LogMsg */
    Object *stateNames, *dict; /* Model.native_state's names, and the instance's __dict__; NULL: none */
    ptrdiff_t stateFirst;      /* the index of the first name that is not a variable */
    Object *staleName, *modeName; /* interned */
    Object *clockName;            /* interned: the slave's attribute of the independent variable, or NULL */
    Plan plans[PLANS];
    size_t planCount, nextPlan;
    ModelLog *log;
    void *environment;
};

static Object *attributeOf(Object *object, const char *name) {
    return object ? py.Object_GetAttrString(object, name) : NULL;
}

static void drop(Object *object) {
    if (object) py.DecRef(object);
}

/* Model.native_state: the names of what the model's FMU state holds in its __dict__, which
   modelCapture and modelApply then take and give back here. Nothing where the model has none (or
   says it wrongly): then Model.captured and Model.applied do it, and say what is wrong. */
static void adoptState(ModelCalls *calls) {
    Object *method = attributeOf(calls->model, "native_state");
    Object *state = method ? py.Object_CallNoArgs(method) : NULL;
    drop(method);
    if (state && state != py.none && py.Tuple_Size(state) == 2) {
        Object *names = py.Tuple_GetItem(state, 0); /* borrowed */
        long first = py.Long_AsLong(py.Tuple_GetItem(state, 1));
        calls->dict = attributeOf(calls->model, "__dict__");
        if (calls->dict && py.Tuple_Size(names) > 0 && first >= 0 && first <= py.Tuple_Size(names)) {
            py.IncRef(names);
            calls->stateNames = names;
            calls->stateFirst = first;
        }
    }
    drop(state);
    py.Err_Clear();
}

/* The model object handed over on this thread (a new reference), or NULL with no error set. */
static Object *handedOver(const char *className) {
    static char entry[256]; /* this FMU's, read at the first instantiation (under the loading lock) */
    if (!entry[0] && !resourcesLine("slavemodule.txt", entry, sizeof(entry))) return NULL;
    Object *module = py.Import_ImportModule(entry);
    Object *cls = attributeOf(module, className);
    Object *made = attributeOf(cls, "_made");
    Object *thread = made ? py.Long_FromUnsignedLong(py.Thread_get_thread_ident()) : NULL;
    Object *reference = thread ? py.Dict_GetItem(made, thread) : NULL; /* borrowed */
    Object *model = reference ? py.Object_CallNoArgs(reference) : NULL;
    if (reference) py.Dict_DelItem(made, thread);
    drop(thread);
    drop(made);
    drop(cls);
    drop(module);
    py.Err_Clear();
    return model;
}

static void forget(Plan *plan) {
    for (size_t i = 0; plan->names && i < plan->n; i++) drop(plan->names[i]);
    drop(plan->mode);
    free(plan->names);
    free(plan->vr);
    free(plan->low);
    free(plan->high);
    memset(plan, 0, sizeof(*plan));
}

static void releaseHeld(ModelCalls *calls) {
    for (size_t i = 0; i < calls->planCount; i++) forget(&calls->plans[i]);
    drop(calls->model);
    drop(calls->get);
    drop(calls->set);
    drop(calls->step);
    drop(calls->compute);
    drop(calls->plan);
    drop(calls->capture);
    drop(calls->apply);
    drop(calls->textOf);
    drop(calls->queue);
    drop(calls->staleName);
    drop(calls->modeName);
    drop(calls->clockName);
    drop(calls->stateNames);
    drop(calls->dict);
    free(calls);
}

ModelCalls *modelCallsAdopt(const char *className, const char *getter, const char *setter, const char *clock,
                            ModelLog *log, void *environment) {
    if (!bindPython()) return NULL;
    GilState gil = py.GILState_Ensure();
    ModelCalls *calls = (ModelCalls *)calloc(1, sizeof(ModelCalls));
    Object *model = calls ? handedOver(className) : NULL;
    if (model) {
        calls->model = model;
        calls->get = attributeOf(model, getter);
        calls->set = attributeOf(model, setter);
        calls->step = attributeOf(model, "advance");
        calls->compute = attributeOf(model, "compute_outputs");
        calls->plan = attributeOf(model, "native_plan");
        calls->capture = attributeOf(model, "captured");
        calls->apply = attributeOf(model, "applied");
        calls->textOf = attributeOf(model, "text_of");
        calls->queue = attributeOf(model, "log_queue");
        calls->staleName = py.Unicode_InternFromString("_stale");
        calls->modeName = py.Unicode_InternFromString("mode");
        calls->clockName = clock ? py.Unicode_InternFromString(clock) : NULL;
        adoptState(calls);
    }
    ModelCalls *adopted = NULL;
    if (calls && calls->get && calls->set && calls->step && calls->compute && calls->plan && calls->capture &&
        calls->apply && calls->textOf && calls->queue &&
        calls->staleName && calls->modeName && (calls->clockName || !clock) &&
        py.List_Size(calls->queue) >= 0) {
        adopted = calls;
        adopted->log = log;
        adopted->environment = environment;
    } else if (calls) {
        releaseHeld(calls);
    }
    py.Err_Clear();
    py.GILState_Release(gil);
    return adopted;
}

void modelCallsRelease(ModelCalls *calls) {
    if (!calls) return;
    GilState gil = py.GILState_Ensure();
    releaseHeld(calls);
    py.GILState_Release(gil);
}

/* The text of ``object`` (borrowed UTF-8, valid while it lives), "" if it has none. */
static const char *textOf(Object *object) {
    const char *text = object ? py.Unicode_AsUTF8(object) : NULL;
    if (!text) py.Err_Clear();
    return text ? text : "";
}

/* Passes the model's queued messages on, in order, as pythonfmu's library does after a call. */
static void drain(ModelCalls *calls) {
    ptrdiff_t count = py.List_Size(calls->queue);
    if (count <= 0) return;
    for (ptrdiff_t i = 0; i < count; i++) {
        Object *message = py.List_GetItem(calls->queue, i); /* borrowed */
        Object *text = attributeOf(message, "msg");
        Object *category = attributeOf(message, "category");
        Object *status = attributeOf(message, "status");
        long level = status ? py.Long_AsLong(status) : 0;
        py.Err_Clear();
        calls->log(calls->environment, (int)level, textOf(category), textOf(text));
        drop(text);
        drop(category);
        drop(status);
    }
    py.List_SetSlice(calls->queue, 0, count, NULL);
    py.Err_Clear();
}

/* Fatal, after the model raised (or answered what no model of ours answers): its queued
   messages, then pythonfmu's message of an exception. */
static int raised(ModelCalls *calls, const char *what) {
    Object *type = NULL, *value = NULL, *traceback = NULL;
    py.Err_Fetch(&type, &value, &traceback);
    Object *repr = value ? py.Object_Repr(value) : NULL;
    py.Err_Clear();
    drain(calls);
    char text[MAX_MESSAGE];
    snprintf(text, sizeof(text), "Fatal py exception encountered: %s\n%s", what,
             repr ? textOf(repr) : value ? "(an exception whose repr fails)" : "unknown error");
    calls->log(calls->environment, 4, "", text);
    drop(repr);
    drop(type);
    drop(value);
    drop(traceback);
    return 4;
}

/* [vr[0], ...] as pythonfmu passes them (C ints), NULL with an error set if out of memory. */
static Object *references(const unsigned int vr[], size_t nvr) {
    Object *list = py.List_New((ptrdiff_t)nvr);
    for (size_t i = 0; list && i < nvr; i++) {
        Object *item = py.Long_FromLong((long)(int)vr[i]);
        if (!item || py.List_SetItem(list, (ptrdiff_t)i, item) < 0) {
            drop(list);
            return NULL;
        }
    }
    return list;
}

/* ``method``(*arguments), the two arguments' references stolen; a new reference or NULL. */
static Object *call(Object *method, Object *first, Object *second) {
    Object *arguments = first && second ? py.Tuple_New(2) : NULL;
    if (!arguments) {
        drop(first);
        drop(second);
        return NULL;
    }
    py.Tuple_SetItem(arguments, 0, first);
    py.Tuple_SetItem(arguments, 1, second);
    Object *result = py.Object_Call(method, arguments, NULL);
    py.DecRef(arguments);
    return result;
}

/* The plan kept for this call, or NULL. */
static Plan *planned(ModelCalls *calls, int set, const unsigned int vr[], size_t nvr, Object *mode) {
    for (size_t i = 0; i < calls->planCount; i++) {
        Plan *plan = &calls->plans[i];
        if (plan->set == set && plan->n == nvr && plan->mode == mode && !memcmp(plan->vr, vr, nvr * sizeof(*vr)))
            return plan;
    }
    return NULL;
}

/* The names of ``names``, a tuple of n texts, into ``plan`` (strong references); 0 if it is not one. */
static int takeNames(Plan *plan, Object *names) {
    if (!names || py.Tuple_Size(names) != (ptrdiff_t)plan->n) return 0;
    plan->names = (Object **)calloc(plan->n, sizeof(Object *));
    for (size_t i = 0; plan->names && i < plan->n; i++) {
        plan->names[i] = py.Tuple_GetItem(names, (ptrdiff_t)i);
        if (!plan->names[i] || !py.Unicode_AsUTF8(plan->names[i])) {
            plan->names[i] = NULL;
            return 0;
        }
        py.IncRef(plan->names[i]);
    }
    return plan->names != NULL;
}

/* ``bounds``, a tuple of n floats, into a new array; NULL if it is not one. */
static double *takeBounds(Object *bounds, size_t n) {
    if (!bounds || py.Tuple_Size(bounds) != (ptrdiff_t)n) return NULL;
    double *taken = (double *)malloc(n * sizeof(double));
    for (size_t i = 0; taken && i < n; i++) {
        taken[i] = py.Float_AsDouble(py.Tuple_GetItem(bounds, (ptrdiff_t)i));
        if (taken[i] == -1.0 && py.Err_Occurred()) {
            free(taken);
            return NULL;
        }
    }
    return taken;
}

/* After a get or set that went through the model's methods: keep its plan, if it has one now. */
static void learn(ModelCalls *calls, int set, const unsigned int vr[], size_t nvr) {
    if (nvr == 0 || nvr > PLANNED_REFERENCES) return;
    Object *access = py.Unicode_InternFromString(set ? "set" : "get");
    Object *answer = access ? call(calls->plan, access, references(vr, nvr)) : NULL;
    Plan plan = {set, nvr, NULL, NULL, NULL, NULL, NULL};
    int taken = 0;
    if (answer && (plan.vr = (unsigned int *)malloc(nvr * sizeof(*vr)))) {
        memcpy(plan.vr, vr, nvr * sizeof(*vr));
        if (!set) {
            taken = takeNames(&plan, answer);
        } else if (py.Tuple_Size(answer) == 4) {
            plan.mode = py.Tuple_GetItem(answer, 0);
            if (plan.mode) py.IncRef(plan.mode);
            taken = plan.mode && takeNames(&plan, py.Tuple_GetItem(answer, 1)) &&
                    (plan.low = takeBounds(py.Tuple_GetItem(answer, 2), nvr)) &&
                    (plan.high = takeBounds(py.Tuple_GetItem(answer, 3), nvr));
        }
    }
    drop(answer);
    py.Err_Clear(); /* None, or no plan: the call keeps going to the model */
    if (!taken) {
        forget(&plan);
        return;
    }
    size_t place = calls->planCount < PLANS ? calls->planCount++ : calls->nextPlan++ % PLANS;
    forget(&calls->plans[place]);
    calls->plans[place] = plan;
}

/* A planned get: 0, or Fatal if the model raised. */
static int getPlanned(ModelCalls *calls, const Plan *plan, double values[], const char *what) {
    Object *stale = py.Object_GetAttr(calls->model, calls->staleName);
    int outdated = stale ? py.Object_IsTrue(stale) : -1;
    drop(stale);
    if (outdated < 0) return raised(calls, what);
    if (outdated) {
        Object *done = py.Object_CallNoArgs(calls->compute);
        if (!done) return raised(calls, what);
        py.DecRef(done);
        Object *no = py.Bool_FromLong(0);
        int failed = py.Object_SetAttr(calls->model, calls->staleName, no) < 0;
        drop(no);
        if (failed) return raised(calls, what);
    }
    for (size_t i = 0; i < plan->n; i++) {
        Object *value = py.Object_GetAttr(calls->model, plan->names[i]);
        Object *number = value ? py.Number_Float(value) : NULL; /* float(value), as Model._read converts */
        drop(value);
        if (!number) return raised(calls, what);
        values[i] = py.Float_AsDouble(number);
        py.DecRef(number);
    }
    drain(calls);
    return 0;
}

/* A planned set: 0; Fatal if the model raised; -1 (nothing done) if a value is out of bounds. */
static int setPlanned(ModelCalls *calls, const Plan *plan, const double values[], const char *what) {
    for (size_t i = 0; i < plan->n; i++)
        if (!(plan->low[i] <= values[i] && values[i] <= plan->high[i])) return -1;
    for (size_t i = 0; i < plan->n; i++) {
        Object *value = py.Float_FromDouble(values[i]);
        int failed = !value || py.Object_SetAttr(calls->model, plan->names[i], value) < 0;
        drop(value);
        if (failed) return raised(calls, what);
    }
    Object *yes = py.Bool_FromLong(1);
    int failed = py.Object_SetAttr(calls->model, calls->staleName, yes) < 0;
    drop(yes);
    if (failed) return raised(calls, what);
    drain(calls);
    return 0;
}

int modelGet(ModelCalls *calls, const unsigned int vr[], size_t nvr, double values[], const char *what) {
    GilState gil = py.GILState_Ensure();
    const Plan *plan = planned(calls, 0, vr, nvr, NULL);
    if (plan) {
        int status = getPlanned(calls, plan, values, what);
        py.GILState_Release(gil);
        return status;
    }
    Object *arguments = py.Tuple_New(1);
    Object *list = arguments ? references(vr, nvr) : NULL;
    Object *result = NULL;
    if (list) {
        py.Tuple_SetItem(arguments, 0, list);
        result = py.Object_Call(calls->get, arguments, NULL);
    }
    drop(arguments);
    int status = result ? 0 : raised(calls, what);
    if (result) {
        if (py.List_Size(result) != (ptrdiff_t)nvr) {
            py.Err_Clear();
            status = 4;
            drain(calls);
            char text[MAX_MESSAGE];
            snprintf(text, sizeof(text), "Fatal py exception encountered: %s\nthe model answered %zu values with "
                     "something that is not a list of %zu numbers", what, nvr, nvr);
            calls->log(calls->environment, 4, "", text);
        }
        for (size_t i = 0; status == 0 && i < nvr; i++) {
            values[i] = py.Float_AsDouble(py.List_GetItem(result, (ptrdiff_t)i));
            if (values[i] == -1.0 && py.Err_Occurred()) status = raised(calls, what);
        }
        py.DecRef(result);
        if (status == 0) {
            drain(calls);
            learn(calls, 0, vr, nvr);
        }
    }
    py.GILState_Release(gil);
    return status;
}

int modelSet(ModelCalls *calls, const unsigned int vr[], size_t nvr, const double values[], const char *what) {
    GilState gil = py.GILState_Ensure();
    Object *mode = py.Object_GetAttr(calls->model, calls->modeName);
    py.Err_Clear();
    const Plan *plan = mode ? planned(calls, 1, vr, nvr, mode) : NULL;
    drop(mode); /* a plan holds its mode: the pointer compared stays that object's */
    int status = plan ? setPlanned(calls, plan, values, what) : -1;
    if (status >= 0) {
        py.GILState_Release(gil);
        return status;
    }
    Object *list = py.List_New((ptrdiff_t)nvr);
    for (size_t i = 0; list && i < nvr; i++) {
        Object *item = py.Float_FromDouble(values[i]);
        if (!item || py.List_SetItem(list, (ptrdiff_t)i, item) < 0) {
            drop(list);
            list = NULL;
        }
    }
    Object *result = list ? call(calls->set, references(vr, nvr), list) : NULL;
    status = result ? 0 : raised(calls, what);
    if (result) {
        py.DecRef(result);
        drain(calls);
        if (!plan) learn(calls, 1, vr, nvr); /* a value out of a plan's bounds was refused: nothing to learn */
    }
    py.GILState_Release(gil);
    return status;
}

int modelStep(ModelCalls *calls, double currentTime, double stepSize, const char *what) {
    GilState gil = py.GILState_Ensure();
    Object *result = call(calls->step, py.Float_FromDouble(currentTime), py.Float_FromDouble(stepSize));
    int status = -1;
    if (result) {
        int ok = py.Object_IsTrue(result);
        py.DecRef(result);
        status = ok < 0 ? -1 : ok ? 0 : 2;
    }
    if (status == 0 && calls->clockName) { /* the slave's own do_step does the same after its advance */
        Object *reached = py.Float_FromDouble(currentTime + stepSize);
        if (!reached || py.Object_SetAttr(calls->model, calls->clockName, reached) < 0) status = -1;
        drop(reached);
    }
    if (status < 0) {
        status = raised(calls, what);
    } else {
        drain(calls);
    }
    py.GILState_Release(gil);
    return status;
}

/* ``method``(the one argument, its reference stolen): a new reference or NULL. */
static Object *callWith(Object *method, Object *argument) {
    Object *arguments = argument ? py.Tuple_New(1) : NULL;
    if (!arguments) {
        drop(argument);
        return NULL;
    }
    py.Tuple_SetItem(arguments, 0, argument);
    Object *result = py.Object_Call(method, arguments, NULL);
    py.DecRef(arguments);
    return result;
}

/* Whether an FMU state keeps ``value`` as it is, here: a number, a text, None, or (``depth`` 1) a
   tuple of them. For anything else Model.captured decides (deeper tuples) or refuses by name. */
static int keptHere(Object *value, int depth) {
    if (value == py.none) return 1;
    Object *type = py.Object_Type(value);
    drop(type); /* a type outlives its instance: only its address is compared */
    if (type == py.floatType || type == py.longType || type == py.unicodeType || type == py.boolType) return 1;
    if (type != py.tupleType || depth == 0) return 0;
    for (ptrdiff_t i = 0, n = py.Tuple_Size(value); i < n; i++)
        if (!keptHere(py.Tuple_GetItem(value, i), depth - 1)) return 0;
    return 1;
}

/* What Model.captured gives, (mode, stale, values), made here; NULL with no error set where the
   model is to take it itself. */
static Object *capturedHere(ModelCalls *calls) {
    if (!calls->stateNames) return NULL;
    ptrdiff_t n = py.Tuple_Size(calls->stateNames);
    Object *values = py.Tuple_New(n);
    for (ptrdiff_t i = 0; values && i < n; i++) {
        Object *value = py.Dict_GetItem(calls->dict, py.Tuple_GetItem(calls->stateNames, i)); /* borrowed */
        if (!value || (i >= calls->stateFirst && !keptHere(value, 1))) {
            py.DecRef(values);
            values = NULL;
            break;
        }
        py.IncRef(value);
        py.Tuple_SetItem(values, i, value); /* stolen */
    }
    Object *mode = values ? py.Object_GetAttr(calls->model, calls->modeName) : NULL;
    Object *stale = mode ? py.Object_GetAttr(calls->model, calls->staleName) : NULL;
    Object *captured = stale ? py.Tuple_New(3) : NULL;
    if (!captured) {
        drop(values);
        drop(mode);
        drop(stale);
        py.Err_Clear();
        return NULL;
    }
    py.Tuple_SetItem(captured, 0, mode);
    py.Tuple_SetItem(captured, 1, stale);
    py.Tuple_SetItem(captured, 2, values);
    return captured;
}

int modelCapture(ModelCalls *calls, const char *function, void **captured, const char *what) {
    GilState gil = py.GILState_Ensure();
    *captured = capturedHere(calls);
    if (*captured) {
        py.GILState_Release(gil);
        return 0;
    }
    Object *result = callWith(calls->capture, py.Unicode_FromString(function));
    int status = result ? 0 : raised(calls, what);
    *captured = NULL;
    if (result) {
        drain(calls);
        if (result == py.none) {
            py.DecRef(result);
            status = 3; /* refused, and said so */
        } else {
            *captured = result;
        }
    }
    py.GILState_Release(gil);
    return status;
}

/* What Model.applied does, done here: 1; 0 (no error set) where the model is to do it, -1 if
   Python failed (memory). */
static int appliedHere(ModelCalls *calls, Object *captured) {
    if (!calls->stateNames) return 0;
    ptrdiff_t n = py.Tuple_Size(calls->stateNames);
    Object *values = py.Tuple_Size(captured) == 3 ? py.Tuple_GetItem(captured, 2) : NULL;
    if (!values || py.Tuple_Size(values) != n) {
        py.Err_Clear();
        return 0;
    }
    for (ptrdiff_t i = 0; i < n; i++)
        if (py.Dict_SetItem(calls->dict, py.Tuple_GetItem(calls->stateNames, i), py.Tuple_GetItem(values, i)) < 0)
            return -1;
    if (py.Object_SetAttr(calls->model, calls->modeName, py.Tuple_GetItem(captured, 0)) < 0 ||
        py.Object_SetAttr(calls->model, calls->staleName, py.Tuple_GetItem(captured, 1)) < 0)
        return -1;
    return 1;
}

int modelApply(ModelCalls *calls, void *captured, const char *what) {
    GilState gil = py.GILState_Ensure();
    int here = appliedHere(calls, captured);
    if (here != 0) {
        int status = here > 0 ? 0 : raised(calls, what);
        py.GILState_Release(gil);
        return status;
    }
    py.IncRef(captured);
    Object *result = callWith(calls->apply, captured);
    int status = result ? 0 : raised(calls, what);
    if (result) {
        py.DecRef(result);
        drain(calls);
    }
    py.GILState_Release(gil);
    return status;
}

char *modelCapturedText(ModelCalls *calls, void *captured) {
    GilState gil = py.GILState_Ensure();
    py.IncRef(captured);
    Object *text = callWith(calls->textOf, captured);
    const char *utf8 = text ? py.Unicode_AsUTF8(text) : NULL;
    char *copy = utf8 ? (char *)malloc(strlen(utf8) + 1) : NULL;
    if (copy) memcpy(copy, utf8, strlen(utf8) + 1);
    drop(text);
    py.Err_Clear();
    py.GILState_Release(gil);
    return copy;
}

void modelCapturedRelease(void *captured) {
    /* after the interpreter is gone (or this library is being unloaded) the object is left: touching
       Python then would crash the host */
    if (!captured || !bindPython() || pythonGone() || !py.IsInitialized()) return;
    GilState gil = py.GILState_Ensure();
    py.DecRef(captured);
    py.GILState_Release(gil);
}
