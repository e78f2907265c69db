/*
 * The functions of pythonfmu's export library that the FMI 2.0 layer (status_layer.c) forwards
 * to, as a table: the library's own, looked up in this process, or the separate-process mode's
 * (boundary/remote2.c), which carries each call to a worker process that calls the library's.
 */
#ifndef INNER2_H
#define INNER2_H

#include "fmi2Functions.h"

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

typedef struct {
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
    fmi2DoStepTYPE *DoStep;
    /* Releases an instance that ended in fmi2Fatal, whose FreeInstance may not be called; NULL
       where it is left allocated (pythonfmu's own: see fmi2FreeInstance). */
    void (*Abandon)(fmi2Component inner);
    /* Where the instance runs, for the "runs in" message; NULL: in this process's Python. */
    const char *(*Where)(fmi2Component inner);
} InnerApi;

/* pythonfmu's library in this process, loaded (with a Python) on the first call; NULL and why in
   ``*problem`` if it cannot be. Takes the process-wide lock. (status_layer.c) */
const InnerApi *localApi(const char **problem);

/* The separate-process mode's table (remote2.c). */
extern const InnerApi remoteApi;

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
