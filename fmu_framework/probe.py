"""Runs an extracted FMU through its own binary in a bare interpreter and prints the modules it
imported: what a self-contained FMU must carry of the standard library (packing.py).

    python -I -S -X utf8 probe.py FOLDER MODEL FMI TOKEN STEP

``-I -S`` keeps the user's environment and site-packages out, ``-X utf8`` is the mode the packed
interpreter runs in (its codecs are the ones imported here). This file imports nothing but what
the FMU imports anyway (ctypes, os, sys: its entry module and pythonfmu's need them), so every
module in ``sys.modules`` at the end is one the interpreter or the FMU needed. The FMU runs as a
host runs it: instantiated, initialized, three steps of STEP seconds, terminated and freed; a
model that cannot initialize without a peer (the testbed bridge) stops after its instantiation,
and the modules it imports then are those of its import (docs/importing.md says so).

Prints one line per module, ``name<TAB>file`` (an empty file for a built-in or frozen one), after
a line ``initialized yes|no``.
"""
import ctypes
import os
import sys

FOLDER, MODEL, FMI, TOKEN, STEP = sys.argv[1:6]
STEP = float(STEP)

library = ctypes.CDLL(os.path.join(FOLDER, "binaries", "linux64" if FMI == "2" else "x86_64-linux", MODEL + ".so"))
resources = os.path.join(FOLDER, "resources")
CallLogger = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                              ctypes.c_char_p)
messages = []


def run_fmi2():
    libc = ctypes.CDLL(None)
    libc.calloc.restype = ctypes.c_void_p

    class Callbacks(ctypes.Structure):
        _fields_ = [("logger", CallLogger), ("allocateMemory", ctypes.c_void_p), ("freeMemory", ctypes.c_void_p),
                    ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]

    logger = CallLogger(lambda env, name, status, category, message: messages.append(message))
    callbacks = Callbacks(logger, ctypes.cast(libc.calloc, ctypes.c_void_p), ctypes.cast(libc.free, ctypes.c_void_p),
                          None, None)
    library.fmi2Instantiate.restype = ctypes.c_void_p
    library.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                        ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    instance = library.fmi2Instantiate(b"probe", 1, TOKEN.encode(), ("file://" + resources).encode(),
                                       ctypes.byref(callbacks), 0, 0)
    if not instance:
        raise SystemExit(f"fmi2Instantiate failed: {messages}")
    instance = ctypes.c_void_p(instance)
    library.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                            ctypes.c_int, ctypes.c_double]
    library.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    initialized = (library.fmi2SetupExperiment(instance, 0, 0.0, 0.0, 0, 0.0) == 0
                   and library.fmi2EnterInitializationMode(instance) == 0
                   and library.fmi2ExitInitializationMode(instance) == 0)
    if initialized:
        for k in range(3):
            if library.fmi2DoStep(instance, k * STEP, STEP, 1) != 0:
                raise SystemExit(f"fmi2DoStep failed: {messages}")
        library.fmi2Terminate(instance)
    library.fmi2FreeInstance(instance)
    return initialized


def run_fmi3():
    logger = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)(
        lambda env, status, category, message: messages.append(message))
    library.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
    library.fmi3InstantiateCoSimulation.argtypes = [
        ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool, ctypes.c_bool, ctypes.c_bool,
        ctypes.c_bool, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    instance = library.fmi3InstantiateCoSimulation(b"probe", TOKEN.encode(), (resources + os.sep).encode(), False,
                                                   False, False, False, None, 0, None,
                                                   ctypes.cast(logger, ctypes.c_void_p), None)
    if not instance:
        raise SystemExit(f"fmi3InstantiateCoSimulation failed: {messages}")
    instance = ctypes.c_void_p(instance)
    library.fmi3EnterInitializationMode.argtypes = [ctypes.c_void_p, ctypes.c_bool, ctypes.c_double,
                                                    ctypes.c_double, ctypes.c_bool, ctypes.c_double]
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    library.fmi3DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                                   *[ctypes.POINTER(ctypes.c_bool)] * 3, ctypes.POINTER(ctypes.c_double)]
    initialized = (library.fmi3EnterInitializationMode(instance, False, 0.0, 0.0, False, 0.0) == 0
                   and library.fmi3ExitInitializationMode(instance) == 0)
    if initialized:
        for k in range(3):
            if library.fmi3DoStep(instance, k * STEP, STEP, True, *map(ctypes.byref, flags), ctypes.byref(last)) != 0:
                raise SystemExit(f"fmi3DoStep failed: {messages}")
        library.fmi3Terminate(instance)
    library.fmi3FreeInstance(instance)
    return initialized


initialized = run_fmi2() if FMI == "2" else run_fmi3()
print("initialized", "yes" if initialized else "no")
for name, module in sorted(sys.modules.items()):
    print(f"{name}\t{getattr(module, '__file__', None) or ''}")
