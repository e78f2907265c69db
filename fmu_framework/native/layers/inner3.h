/*
 * The functions of pythonfmu3's export library that the FMI 3.0 layer (status_layer3.c)
 * forwards to, as a table: the library's own, looked up in this process, or the
 * separate-process mode's (boundary/remote3.c), which carries each call to a worker process that
 * calls the library's.
 */
#ifndef INNER3_H
#define INNER3_H

#include "fmi3Functions.h"

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

typedef struct {
    fmi3InstantiateModelExchangeTYPE *InstantiateModelExchange;
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation;
    fmi3FreeInstanceTYPE *FreeInstance;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3EnterEventModeTYPE *EnterEventMode;
    fmi3TerminateTYPE *Terminate;
    fmi3ResetTYPE *Reset;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3GetInt32TYPE *GetInt32;
    fmi3GetInt64TYPE *GetInt64;
    fmi3GetUInt64TYPE *GetUInt64;
    fmi3GetBooleanTYPE *GetBoolean;
    fmi3GetStringTYPE *GetString;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3SetInt64TYPE *SetInt64;
    fmi3SetUInt64TYPE *SetUInt64;
    fmi3SetBooleanTYPE *SetBoolean;
    fmi3SetStringTYPE *SetString;
    fmi3UpdateDiscreteStatesTYPE *UpdateDiscreteStates;
    fmi3EnterContinuousTimeModeTYPE *EnterContinuousTimeMode;
    fmi3SetTimeTYPE *SetTime;
    fmi3SetContinuousStatesTYPE *SetContinuousStates;
    fmi3GetContinuousStateDerivativesTYPE *GetContinuousStateDerivatives;
    fmi3GetEventIndicatorsTYPE *GetEventIndicators;
    fmi3GetContinuousStatesTYPE *GetContinuousStates;
    fmi3GetNominalsOfContinuousStatesTYPE *GetNominalsOfContinuousStates;
    fmi3GetNumberOfEventIndicatorsTYPE *GetNumberOfEventIndicators;
    fmi3GetNumberOfContinuousStatesTYPE *GetNumberOfContinuousStates;
    fmi3DoStepTYPE *DoStep;
    /* Releases an instance that ended in fmi3Fatal, whose FreeInstance may not be called; NULL
       where it is left allocated (pythonfmu3's own: see fmi3FreeInstance). */
    void (*Abandon)(fmi3Instance inner);
    /* Where the instance runs, for the "runs in" message; NULL: in this process's Python. */
    const char *(*Where)(fmi3Instance inner);
} InnerApi;

/* pythonfmu3's library in this process, loaded (with a Python) on the first call; NULL and why
   in ``*problem`` if it cannot be. Takes the process-wide lock. (status_layer3.c) */
const InnerApi *localApi(const char **problem);

/* The separate-process mode's table (remote3.c). */
extern const InnerApi remoteApi;

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
