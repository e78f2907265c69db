/*
 * The calls of every step made by a status layer into its model's Python object itself
 * (model_calls.c): getting and setting Reals (Float64s) and stepping, without the export
 * library of pythonfmu or pythonfmu3 in between. Every other call still goes through it.
 */
#ifndef MODEL_CALLS_H
#define MODEL_CALLS_H

#include <stddef.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

typedef struct ModelCalls ModelCalls;

/* Where a call's messages go: the layer's logger of pythonfmu's messages (status as FMI's). */
typedef void ModelLog(void *environment, int status, const char *category, const char *message);

/* The model object that pythonfmu (pythonfmu3) made on this thread during the instantiation or
   reset that just returned: handed over by fmu_framework.model.Model (``Model._made``), through
   the class ``className`` of the entry module named by resources/slavemodule.txt. ``getter``,
   ``setter`` are the names of its methods for Reals (get_real and set_real; get_float64 and
   set_float64); a step calls its ``advance`` (fmu_framework.model.Model's), and ``clock``, where not
   NULL, names the attribute in which the slave keeps its independent variable, set to the step's
   end after a completed step as the slave's do_step does (FMI 3.0's ``time``); its messages are
   drained from its ``log_queue``. NULL where it cannot be had
   (then the layer forwards every call to pythonfmu, as before). The Python is up; the GIL is
   not held; the caller holds the loading lock. */
ModelCalls *modelCallsAdopt(const char *className, const char *getter, const char *setter, const char *clock,
                            ModelLog *log, void *environment);

/* Lets go of the model object (nothing if ``calls`` is NULL); the Python is still up. */
void modelCallsRelease(ModelCalls *calls);

/* A get, a set, a step, as pythonfmu makes them (a get or a set the model has planned is carried
   out here, model_calls.c says how): the status (0 OK, 2 Discard: the step cannot be
   computed, 4 Fatal: the model raised, said in the log as pythonfmu says it).
   ``what`` names the call in pythonfmu's terms for that message ("[getReal] PyObject_CallMethod"). */
int modelGet(ModelCalls *calls, const unsigned int vr[], size_t nvr, double values[], const char *what);
int modelSet(ModelCalls *calls, const unsigned int vr[], size_t nvr, const double values[], const char *what);
int modelStep(ModelCalls *calls, double currentTime, double stepSize, const char *what);

/* The FMU state in memory (Model.captured): ``*captured`` a new reference to the model's captured
   state, 0; 3 (Error) with nothing captured where the model cannot save its state and said why;
   4 (Fatal) if it raised. ``function`` names the call for the refusal's message. The values of
   Model.native_state's names are taken from the instance's __dict__ here where each is a number,
   a text, None or a tuple of them; for anything else the model decides, and refuses by name. */
int modelCapture(ModelCalls *calls, const char *function, void **captured, const char *what);
/* The model takes back a state captured by an instance of this FMU (Model.applied, done here for
   Model.native_state's names): 0, or Fatal. */
int modelApply(ModelCalls *calls, void *captured, const char *what);
/* The text Model.snapshot gives for a captured state (for serializing it), malloc'd; NULL if it
   cannot be had. */
char *modelCapturedText(ModelCalls *calls, void *captured);
/* Lets go of a captured state; nothing once the interpreter is gone. */
void modelCapturedRelease(void *captured);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
