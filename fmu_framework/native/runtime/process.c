/*
 * The state all copies of this project's layer share in one process.
 *
 * Why: each FMU's binary is a library of its own, loaded by the host with its symbols local, so
 * a static variable of the layer exists once per FMU. A lock of one library does not keep two
 * FMUs from bringing up a Python at the same moment from two threads (two Py_Initialize calls
 * on one libpython, or two libpythons initialized side by side, ended in SIGSEGV or a fatal
 * Python error). What they share must exist once per process, whichever FMU was loaded first.
 *
 * Linux: one object of STB_GNU_UNIQUE binding. The dynamic loader binds every reference to a
 * unique symbol, in any library loaded with any flags, to the first definition it loaded, so all
 * copies of this file (of any build that keeps the name and the layout rule below) use one
 * object. The loader never unloads the library whose definition won: its code stays mapped
 * while the process lives, which the other copies rely on only through this object. Its layout
 * only grows: a field once added keeps its place, a newer build appends, and the object's size
 * is fixed (PROCESS_BYTES) so an older owner's object has room for what a newer build reads
 * (zero, as all of it starts).
 *
 * Windows: a named mutex of this process (Local\GantryCraneFmus-<pid>), which every copy opens;
 * the library table is not needed there (LoadLibrary shares a DLL loaded from one path, and
 * python_runtime.c pins what it loads).
 */
#include "process.h"

#include <stddef.h>
#include <stdio.h>

#define FAILURE_BYTES 4096

#ifdef _WIN32
#include <windows.h>

static HANDLE mutex;
static char failure[FAILURE_BYTES]; /* one copy per FMU's DLL on Windows */
static INIT_ONCE opened = INIT_ONCE_STATIC_INIT;

static BOOL CALLBACK openMutex(PINIT_ONCE once, PVOID parameter, PVOID *context) {
    (void)once, (void)parameter, (void)context;
    wchar_t name[64];
    _snwprintf(name, 64, L"Local\\GantryCraneFmus-%lu", (unsigned long)GetCurrentProcessId());
    name[63] = L'\0';
    mutex = CreateMutexW(NULL, FALSE, name); /* opens it if another copy created it */
    return mutex != NULL;
}

void processLock(void) {
    if (InitOnceExecuteOnce(&opened, openMutex, NULL, NULL)) WaitForSingleObject(mutex, INFINITE);
}

void processUnlock(void) {
    if (mutex) ReleaseMutex(mutex);
}

void *processLibrary(unsigned long long identity) {
    (void)identity;
    return NULL;
}

void processAddLibrary(unsigned long long identity, void *library) { (void)identity, (void)library; }

const char *processFailure(void) { return failure[0] ? failure : NULL; }

void processFail(const char *reason) { snprintf(failure, sizeof(failure), "%s", reason ? reason : "?"); }

#else
#include <pthread.h>

#define PROCESS_BYTES 65536
#define TEXT_(x) #x
#define TEXT(x) TEXT_(x)
#define MAX_LIBRARIES 64

/* The layout, version 1. Append only. */
typedef struct {
    pthread_mutex_t lock; /* all-zero is PTHREAD_MUTEX_INITIALIZER in glibc and musl */
    unsigned layout;      /* the highest layout a build that ran in this process knows */
    unsigned nLibraries;
    struct {
        unsigned long long identity;
        void *library;
    } libraries[MAX_LIBRARIES];
    char failure[FAILURE_BYTES]; /* "" while no Python failed to start */
} ProcessState;

_Static_assert(sizeof(ProcessState) <= PROCESS_BYTES, "the process state outgrew its object");

/* The object itself, zero-filled, defined in assembly: C has no way to ask for the binding. */
__asm__(".pushsection .bss.gantryCraneFmusProcess,\"aw\",@nobits\n"
        ".balign 64\n"
        ".type gantryCraneFmusProcess, @gnu_unique_object\n"
        ".size gantryCraneFmusProcess, " TEXT(PROCESS_BYTES) "\n"
        "gantryCraneFmusProcess:\n"
        ".zero " TEXT(PROCESS_BYTES) "\n"
        ".popsection\n");
/* default visibility: the reference goes through the GOT, which the loader binds to the winner */
extern __attribute__((visibility("default"))) ProcessState gantryCraneFmusProcess;

void processLock(void) { pthread_mutex_lock(&gantryCraneFmusProcess.lock); }

void processUnlock(void) { pthread_mutex_unlock(&gantryCraneFmusProcess.lock); }

void *processLibrary(unsigned long long identity) {
    ProcessState *state = &gantryCraneFmusProcess;
    for (unsigned i = 0; i < state->nLibraries && i < MAX_LIBRARIES; i++)
        if (state->libraries[i].identity == identity) return state->libraries[i].library;
    return NULL;
}

const char *processFailure(void) { return gantryCraneFmusProcess.failure[0] ? gantryCraneFmusProcess.failure : NULL; }

void processFail(const char *reason) {
    snprintf(gantryCraneFmusProcess.failure, FAILURE_BYTES, "%s", reason ? reason : "?");
}

void processAddLibrary(unsigned long long identity, void *library) {
    ProcessState *state = &gantryCraneFmusProcess;
    if (state->layout < 1) state->layout = 1;
    if (state->nLibraries >= MAX_LIBRARIES) return;
    state->libraries[state->nLibraries].identity = identity;
    state->libraries[state->nLibraries].library = library;
    state->nLibraries++;
}
#endif
