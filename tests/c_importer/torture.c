/*
 * A torture host for issue 36, "An FMU never takes its host down": an FMI 2.0 / 3.0
 * co-simulation importer in C (dlopen, pthreads, no Python of its own unless built with
 * -DTORTURE_EMBED) that does what real hosts do and FMUs must survive. tests/test_host_torture.py
 * (and its matrix, tests/host_torture.py) drive it.
 *
 *   torture instantiate [options] FMU...
 *       one thread per FMU, all released at once by a barrier, each instantiating its FMU (and
 *       doing --string / --nan / --init in the same thread); all are freed once every thread is
 *       done. --sequential instead instantiates them one after another in the main thread (an
 *       order), keeping each alive until the last one. --step K I,J... then (in the main thread,
 *       all instances alive) initializes the instances I, J ... and steps each K steps of 5 ms
 *       ("stepped INDEX ROUND STEPS STATUS").
 *       Prints "fmu INDEX ROUND ok|refused ERRORS" (ERRORS: the messages at fmi2Error or worse
 *       it logged), and for a refusal "fmu INDEX ROUND refused: MESSAGE" (the last of them) on
 *       stderr; --rounds R repeats the whole round R times in the process.
 *   torture step [options] --in VR --out VR,VR,... FMU...
 *       one thread per FMU: instantiate, initialize, then --steps K steps of 5 ms with the input
 *       VR held at --force F times (1 + INDEX), all stepping at once; prints "final INDEX v..."
 *       (the outputs after the last step, %.17g) and "trace INDEX HASH" (FNV-1a of the outputs'
 *       bits after every step). --sequential runs the instances one after another in the main
 *       thread: the results must be the same.
 *   torture cycles [--threads T] [--cycles C] [--steps K] FMU...
 *       T threads at once, thread t cycling FMU t % N through C cycles of instantiate,
 *       initialize, K steps, terminate, free; prints "cycles THREAD DONE FAILED".
 *   torture late-unload FMU
 *       instantiate and free, dlclose the library, then keep calling through the function
 *       pointers taken before: instantiate again, initialize, step, free. Prints each status.
 *   torture late-embed FMU   (only in a build with -DTORTURE_EMBED, linked with libpython)
 *       Py_Initialize, instantiate the FMU (it joins this interpreter), step once, Py_FinalizeEx,
 *       then fmi2DoStep, fmi2GetReal, fmi2FreeInstance and fmi2Instantiate again.
 *
 * FMU is FMI:MODEL_ID:GUID_OR_TOKEN:EXTRACTED_DIR (FMI 2 or 3; the folder last, so that it may
 * hold ':'). Options: --log (loggingOn), --name HEX (the instance name, hex-encoded bytes: any
 * byte but NUL), --string VR HEX (fmi2SetString / fmi3SetString after instantiation), --nan VR
 * (SetReal / SetFloat64 of NaN after instantiation), --init (setup and initialize after those),
 * --deadline S (default 60: the process ends with status 124 saying which phase hung).
 *
 * The FMI 2.0 logger is a real host's: it formats the message with vsnprintf and the va_list it
 * was given (the message is a printf format), then turns the FMI 2.0 escape "##" into "#". Every
 * message is printed twice: "log STATUS NAME TEXT" as it reads on stderr, and "logx INDEX STATUS
 * CATEGORY NAME TEXT" with the three strings hex-encoded on stdout, for the test to compare bytes
 * ("-" for NULL, "=" for an empty string). The
 * FMI 3.0 logger takes the message as it is (FMI 3.0 has no format) and prints the same lines
 * with the instance name the host gave.
 *
 * Exit status: 0 when the run went to its end (whatever the FMUs answered: the outcome lines
 * say), 2 for a usage error or a library that does not load, 124 at the deadline.
 */
#define _GNU_SOURCE
#ifdef TORTURE_EMBED
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#endif
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_FMUS 16
#define MAX_OUT 8
#define TEXT_BYTES (1 << 17)
#define H 0.005

/* ---------------------------------------------------------------------------------------- */
/* the deadline                                                                             */

static const char *volatile phase = "start";

static void deadline(int signal) {
    (void)signal;
    const char *now = phase;
    static const char head[] = "deadline: hung in phase ";
    if (write(2, head, sizeof(head) - 1) < 0 || write(2, now, strlen(now)) < 0 || write(2, "\n", 1) < 0) _exit(124);
    _exit(124);
}

/* ---------------------------------------------------------------------------------------- */
/* FMUs                                                                                     */

typedef struct {
    int fmi;
    char id[256], token[256], dir[4096], path[4400];
    void *library;
    fmi2InstantiateTYPE *instantiate2;
    fmi2FreeInstanceTYPE *free2;
    fmi2SetupExperimentTYPE *setup2;
    fmi2EnterInitializationModeTYPE *enter2;
    fmi2ExitInitializationModeTYPE *exit2;
    fmi2TerminateTYPE *terminate2;
    fmi2GetRealTYPE *get2;
    fmi2SetRealTYPE *set2;
    fmi2SetStringTYPE *setString2;
    fmi2DoStepTYPE *step2;
    fmi3InstantiateCoSimulationTYPE *instantiate3;
    fmi3FreeInstanceTYPE *free3;
    fmi3EnterInitializationModeTYPE *enter3;
    fmi3ExitInitializationModeTYPE *exit3;
    fmi3TerminateTYPE *terminate3;
    fmi3GetFloat64TYPE *get3;
    fmi3SetFloat64TYPE *set3;
    fmi3SetStringTYPE *setString3;
    fmi3DoStepTYPE *step3;
} Fmu;

/* One instance: what the host knows of it. */
typedef struct {
    int index, round;
    Fmu *fmu;
    void *c;
    char *name;           /* NUL-terminated */
    int errors;           /* messages logged at fmi2Error / fmi3Error or worse */
    char *lastError;      /* the last of them (malloc'd), for the outcome line */
    double final[MAX_OUT];
    unsigned long long trace;
    int stepsDone, failed, met;  /* met: it has passed the barrier before the steps */
    int initialized;
} Slot;

/* The options of a command. */
typedef struct {
    int log, rounds, sequential, init, steps, stepCount, threads, cycles, deadline, nanVr, stringVr;
    double force;
    unsigned inVr, outVr[MAX_OUT];
    int nOut;
    int stepWhich[MAX_FMUS], nStepWhich;
    char *name, *string;
    Fmu fmus[MAX_FMUS];
    int nFmus;
} Options;

static Options options;
static pthread_mutex_t printing = PTHREAD_MUTEX_INITIALIZER;

static char *unhex(const char *hex) {
    size_t n = strlen(hex);
    if (n % 2) return NULL;
    char *bytes = malloc(n / 2 + 1);
    if (!bytes) return NULL;
    for (size_t i = 0; i < n / 2; i++) {
        unsigned value;
        if (sscanf(hex + 2 * i, "%2x", &value) != 1 || value == 0) { free(bytes); return NULL; }
        bytes[i] = (char)value;
    }
    bytes[n / 2] = '\0';
    return bytes;
}

static void printHex(FILE *out, const char *text) {
    if (!text) { fputs("-", out); return; }
    if (!*text) { fputs("=", out); return; }  /* an empty string */
    for (const unsigned char *p = (const unsigned char *)text; *p; p++) fprintf(out, "%02x", *p);
}

/* Prints a message of instance ``slot`` (both forms) and counts its errors. */
static void printLog(Slot *slot, int status, const char *category, const char *name, const char *text) {
    pthread_mutex_lock(&printing);
    if (status >= 3 && slot) {
        slot->errors++;
        free(slot->lastError);
        slot->lastError = text ? strdup(text) : NULL;
    }
    fprintf(stderr, "log %d %s %s\n", status, name ? name : "(null)", text ? text : "(null)");
    printf("logx %d %d ", slot ? slot->index : -1, status);
    printHex(stdout, category);
    putchar(' ');
    printHex(stdout, name);
    putchar(' ');
    printHex(stdout, text);
    putchar('\n');
    pthread_mutex_unlock(&printing);
}

/* The FMI 2.0 logger of a real host: the message is a printf format with its arguments. */
static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    char *text = malloc(TEXT_BYTES);
    if (!text) return;
    va_list args;
    va_start(args, message);
    vsnprintf(text, TEXT_BYTES, message ? message : "", args);
    va_end(args);
    char *to = text;
    for (const char *from = text; *from; from++) {  /* "##" is a literal '#' (FMI 2.0, 2.1.5) */
        *to++ = *from;
        if (from[0] == '#' && from[1] == '#') from++;
    }
    *to = '\0';
    printLog((Slot *)env, (int)status, category, name, text);
    free(text);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Slot *slot = (Slot *)env;
    printLog(slot, (int)status, category, slot ? slot->name : NULL, message);
}

static void *symbol(Fmu *f, const char *name) {
    void *found = dlsym(f->library, name);
    if (!found) {
        fprintf(stderr, "%s lacks %s\n", f->path, name);
        exit(2);
    }
    return found;
}

/* Loads an FMU's library; exits with status 2 when it cannot be loaded. */
static void load(Fmu *f) {
    snprintf(f->path, sizeof(f->path), "%s/binaries/%s/%s.so", f->dir, f->fmi == 2 ? "linux64" : "x86_64-linux",
             f->id);
    f->library = dlopen(f->path, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) {
        fprintf(stderr, "dlopen %s: %s\n", f->path, dlerror());
        exit(2);
    }
    if (f->fmi == 2) {
        f->instantiate2 = symbol(f, "fmi2Instantiate");
        f->free2 = symbol(f, "fmi2FreeInstance");
        f->setup2 = symbol(f, "fmi2SetupExperiment");
        f->enter2 = symbol(f, "fmi2EnterInitializationMode");
        f->exit2 = symbol(f, "fmi2ExitInitializationMode");
        f->terminate2 = symbol(f, "fmi2Terminate");
        f->get2 = symbol(f, "fmi2GetReal");
        f->set2 = symbol(f, "fmi2SetReal");
        f->setString2 = symbol(f, "fmi2SetString");
        f->step2 = symbol(f, "fmi2DoStep");
    } else {
        f->instantiate3 = symbol(f, "fmi3InstantiateCoSimulation");
        f->free3 = symbol(f, "fmi3FreeInstance");
        f->enter3 = symbol(f, "fmi3EnterInitializationMode");
        f->exit3 = symbol(f, "fmi3ExitInitializationMode");
        f->terminate3 = symbol(f, "fmi3Terminate");
        f->get3 = symbol(f, "fmi3GetFloat64");
        f->set3 = symbol(f, "fmi3SetFloat64");
        f->setString3 = symbol(f, "fmi3SetString");
        f->step3 = symbol(f, "fmi3DoStep");
    }
}

static const fmi2CallbackFunctions *callbacks2(Slot *slot) {
    fmi2CallbackFunctions *functions = calloc(1, sizeof(*functions));  /* kept: the FMU may keep the pointer */
    if (!functions) return NULL;
    functions->logger = logger2;
    functions->allocateMemory = calloc;
    functions->freeMemory = free;
    functions->componentEnvironment = slot;
    return functions;
}

/* Instantiates the slot's FMU: 1 when it has an instance. */
static int instantiate(Slot *s) {
    Fmu *f = s->fmu;
    char resources[4200];
    if (f->fmi == 2) {
        snprintf(resources, sizeof(resources), "file://%s/resources", f->dir);
        s->c = f->instantiate2(s->name, fmi2CoSimulation, f->token, resources, callbacks2(s), fmi2False,
                               options.log ? fmi2True : fmi2False);
    } else {
        snprintf(resources, sizeof(resources), "%s/resources/", f->dir);
        s->c = f->instantiate3(s->name, f->token, resources, fmi3False, options.log ? fmi3True : fmi3False,
                               fmi3False, fmi3False, NULL, 0, s, logger3, NULL);
    }
    return s->c != NULL;
}

static int initialize(Slot *s, double stop) {
    Fmu *f = s->fmu;
    int status;
    if (f->fmi == 2) {
        if ((status = f->setup2(s->c, fmi2False, 0.0, 0.0, fmi2True, stop)) > 1) return status;
        if ((status = f->enter2(s->c)) > 1) return status;
        return f->exit2(s->c);
    }
    if ((status = f->enter3(s->c, fmi3False, 0.0, 0.0, fmi3True, stop)) > 1) return status;
    return f->exit3(s->c);
}

static int setReal(Slot *s, unsigned vr, double value) {
    return s->fmu->fmi == 2 ? (int)s->fmu->set2(s->c, &vr, 1, &value) : (int)s->fmu->set3(s->c, &vr, 1, &value, 1);
}

static int setString(Slot *s, unsigned vr, const char *value) {
    return s->fmu->fmi == 2 ? (int)s->fmu->setString2(s->c, &vr, 1, &value)
                            : (int)s->fmu->setString3(s->c, &vr, 1, &value, 1);
}

static int getReals(Slot *s, double *values) {
    return s->fmu->fmi == 2 ? (int)s->fmu->get2(s->c, options.outVr, (size_t)options.nOut, values)
                            : (int)s->fmu->get3(s->c, options.outVr, (size_t)options.nOut, values, (size_t)options.nOut);
}

static int doStep(Slot *s, double t) {
    if (s->fmu->fmi == 2) return s->fmu->step2(s->c, t, H, fmi2True);
    fmi3Boolean event, terminate, early;
    fmi3Float64 reached;
    return s->fmu->step3(s->c, t, H, fmi3True, &event, &terminate, &early, &reached);
}

static void terminateAndFree(Slot *s, int initialized) {
    if (!s->c) return;
    if (s->fmu->fmi == 2) {
        if (initialized) s->fmu->terminate2(s->c);
        s->fmu->free2(s->c);
    } else {
        if (initialized) s->fmu->terminate3(s->c);
        s->fmu->free3(s->c);
    }
    s->c = NULL;
}

static void say(const char *format, ...) {
    va_list args;
    va_start(args, format);
    pthread_mutex_lock(&printing);
    vprintf(format, args);
    pthread_mutex_unlock(&printing);
    va_end(args);
}

static char *defaultName(int index) {
    char *name = malloc(32);
    if (name) snprintf(name, 32, "fmu%d", index);
    return name;
}

/* ---------------------------------------------------------------------------------------- */
/* instantiate                                                                              */

static pthread_barrier_t start, done;

/* What follows an instantiation in the same thread: --string, --nan, --init. */
static void afterInstantiation(Slot *s) {
    if (!s->c) return;
    if (options.string) say("call %d %d SetString %d\n", s->index, s->round, setString(s, (unsigned)options.stringVr,
                                                                                       options.string));
    if (options.nanVr >= 0) say("call %d %d SetReal-NaN %d\n", s->index, s->round, setReal(s, (unsigned)options.nanVr, NAN));
    if (options.init) {
        say("call %d %d initialize %d\n", s->index, s->round, initialize(s, 1.0));
        s->initialized = 1;
    }
}

static void *instantiateThread(void *argument) {
    Slot *s = (Slot *)argument;
    pthread_barrier_wait(&start);
    instantiate(s);
    afterInstantiation(s);
    pthread_barrier_wait(&done);  /* every instance lives until all are made */
    return NULL;
}

static void outcome(Slot *s) {
    say("fmu %d %d %s %d\n", s->index, s->round, s->c ? "ok" : "refused", s->errors);
    if (!s->c) fprintf(stderr, "fmu %d %d refused: %s\n", s->index, s->round, s->lastError ? s->lastError : "(no message)");
}

static int commandInstantiate(void) {
    int n = options.nFmus;
    for (int i = 0; i < n; i++) load(&options.fmus[i]);
    for (int round = 1; round <= options.rounds; round++) {
        Slot slots[MAX_FMUS];
        memset(slots, 0, sizeof(slots));
        for (int i = 0; i < n; i++) {
            slots[i].index = i;
            slots[i].round = round;
            slots[i].fmu = &options.fmus[i];
            slots[i].name = options.name ? options.name : defaultName(i);
        }
        if (options.sequential) {
            phase = "instantiate (one after another)";
            for (int i = 0; i < n; i++) {
                instantiate(&slots[i]);
                afterInstantiation(&slots[i]);
                outcome(&slots[i]);
            }
        } else {
            pthread_t threads[MAX_FMUS];
            pthread_barrier_init(&start, NULL, (unsigned)n);
            pthread_barrier_init(&done, NULL, (unsigned)n);
            phase = "instantiate (threads)";
            for (int i = 0; i < n; i++)
                if (pthread_create(&threads[i], NULL, instantiateThread, &slots[i]) != 0) {
                    fprintf(stderr, "pthread_create failed\n");
                    return 2;
                }
            for (int i = 0; i < n; i++) pthread_join(threads[i], NULL);
            pthread_barrier_destroy(&start);
            pthread_barrier_destroy(&done);
            for (int i = 0; i < n; i++) outcome(&slots[i]);
        }
        phase = "stepping after all are made";
        for (int w = 0; w < options.nStepWhich; w++) {
            Slot *s = &slots[options.stepWhich[w]];
            if (options.stepWhich[w] < 0 || options.stepWhich[w] >= n || !s->c) continue;
            int status = initialize(s, options.stepCount * H), k = 0;
            for (; k < options.stepCount && status <= 1; k++) status = doStep(s, k * H);
            s->initialized = 1;
            say("stepped %d %d %d %d\n", s->index, round, k, status);
        }
        phase = "free";
        for (int i = 0; i < n; i++) terminateAndFree(&slots[i], slots[i].initialized);
    }
    say("end\n");
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* step                                                                                     */

static void fold(unsigned long long *hash, const double *values, int n) {
    for (int j = 0; j < n; j++) {
        unsigned long long bits;
        memcpy(&bits, &values[j], sizeof(bits));
        for (int b = 0; b < 8; b++) *hash = (*hash ^ ((bits >> (8 * b)) & 0xffu)) * 1099511628211ULL;
    }
}

#define FAIL(what, status) do { say("failed %d %s %d %d\n", s->index, what, k, status); s->failed = 1; return; } while (0)

static void run(Slot *s, int concurrent) {
    int k = -1, status;
    if (!instantiate(s)) FAIL("instantiate", -1);
    const double force = options.force * (1 + s->index);
    if ((status = setReal(s, options.inVr, force)) > 1) FAIL("set", status);
    if ((status = initialize(s, options.steps * H)) > 1) FAIL("initialize", status);
    if (concurrent) pthread_barrier_wait(&start);  /* all initialized: now they step at once */
    s->met = 1;
    s->trace = 14695981039346656037ULL;
    double values[MAX_OUT] = {0};
    for (k = 0; k < options.steps; k++) {
        if ((status = setReal(s, options.inVr, force)) > 1) FAIL("set", status);
        if ((status = doStep(s, k * H)) > 1) FAIL("step", status);
        if ((status = getReals(s, values)) > 1) FAIL("get", status);
        fold(&s->trace, values, options.nOut);
        s->stepsDone = k + 1;
    }
    memcpy(s->final, values, sizeof(values));
    terminateAndFree(s, 1);
}

static void *runThread(void *argument) {
    Slot *s = (Slot *)argument;
    pthread_barrier_wait(&done);  /* all instantiate at once */
    run(s, 1);
    if (!s->met) pthread_barrier_wait(&start);  /* failed before it: still meet the others */
    return NULL;
}

static int commandStep(void) {
    int n = options.nFmus;
    if (options.nOut == 0) { fprintf(stderr, "step needs --out\n"); return 2; }
    for (int i = 0; i < n; i++) load(&options.fmus[i]);
    Slot slots[MAX_FMUS];
    memset(slots, 0, sizeof(slots));
    for (int i = 0; i < n; i++) {
        slots[i].index = i;
        slots[i].fmu = &options.fmus[i];
        slots[i].name = options.name ? options.name : defaultName(i);
    }
    if (options.sequential) {
        phase = "stepping (one after another)";
        for (int i = 0; i < n; i++) run(&slots[i], 0);
    } else {
        pthread_t threads[MAX_FMUS];
        pthread_barrier_init(&start, NULL, (unsigned)n);
        pthread_barrier_init(&done, NULL, (unsigned)n);
        phase = "stepping (threads)";
        for (int i = 0; i < n; i++)
            if (pthread_create(&threads[i], NULL, runThread, &slots[i]) != 0) return 2;
        for (int i = 0; i < n; i++) pthread_join(threads[i], NULL);
    }
    for (int i = 0; i < n; i++) {
        Slot *s = &slots[i];
        say("steps %d %d\n", i, s->stepsDone);
        if (s->failed) continue;
        say("final %d", i);
        for (int j = 0; j < options.nOut; j++) say(" %.17g", s->final[j]);
        say("\ntrace %d %016llx\n", i, s->trace);
    }
    say("end\n");
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* cycles                                                                                   */

typedef struct {
    int thread, done, failed;
} Cycler;

static void *cycleThread(void *argument) {
    Cycler *cycler = (Cycler *)argument;
    pthread_barrier_wait(&start);
    for (int cycle = 0; cycle < options.cycles; cycle++) {
        Slot slot;
        memset(&slot, 0, sizeof(slot));
        slot.index = cycler->thread;
        slot.fmu = &options.fmus[cycler->thread % options.nFmus];
        char name[64];
        snprintf(name, sizeof(name), "thread%d-cycle%d", cycler->thread, cycle);
        slot.name = name;
        if (!instantiate(&slot)) { cycler->failed++; continue; }
        int status = initialize(&slot, options.steps * H), k = 0;
        for (; k < options.steps && status <= 1; k++) status = doStep(&slot, k * H);
        if (status > 1) {
            say("failed %d cycle %d status %d\n", cycler->thread, cycle, status);
            cycler->failed++;
        } else {
            cycler->done++;
        }
        terminateAndFree(&slot, 1);
    }
    return NULL;
}

static int commandCycles(void) {
    for (int i = 0; i < options.nFmus; i++) load(&options.fmus[i]);
    int t = options.threads;
    pthread_t threads[64];
    Cycler cyclers[64];
    if (t < 1 || t > 64) { fprintf(stderr, "1 to 64 threads\n"); return 2; }
    pthread_barrier_init(&start, NULL, (unsigned)t);
    phase = "cycles (threads)";
    for (int i = 0; i < t; i++) {
        cyclers[i] = (Cycler){i, 0, 0};
        if (pthread_create(&threads[i], NULL, cycleThread, &cyclers[i]) != 0) return 2;
    }
    for (int i = 0; i < t; i++) pthread_join(threads[i], NULL);
    for (int i = 0; i < t; i++) say("cycles %d %d %d\n", i, cyclers[i].done, cyclers[i].failed);
    say("end\n");
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* late calls                                                                               */

static int commandLateUnload(void) {
    if (options.nFmus != 1) { fprintf(stderr, "late-unload takes one FMU\n"); return 2; }
    Fmu *f = &options.fmus[0];
    Slot s;
    memset(&s, 0, sizeof(s));
    s.fmu = f;
    s.name = options.name ? options.name : defaultName(0);
    phase = "late-unload: the first instance";
    load(f);
    say("instantiated %s\n", instantiate(&s) ? "ok" : "refused");
    terminateAndFree(&s, 0);
    phase = "late-unload: dlclose";
    dlclose(f->library);
    void *still = dlopen(f->path, RTLD_NOW | RTLD_NOLOAD);
    say("unloaded %s\n", still ? "no" : "yes");
    if (still) dlclose(still);
    phase = "late-unload: calls through the old pointers";
    int ok = instantiate(&s);
    say("late instantiate %s\n", ok ? "ok" : "refused");
    if (ok) {
        int status = initialize(&s, 1.0);
        say("late initialize %d\n", status);
        if (status <= 1) say("late step %d\n", doStep(&s, 0.0));
        terminateAndFree(&s, status <= 1);
        say("late free done\n");
    }
    say("end\n");
    return 0;
}

#ifdef TORTURE_EMBED
static int commandLateEmbed(void) {
    if (options.nFmus != 1 || options.fmus[0].fmi != 2) { fprintf(stderr, "late-embed takes one FMI 2.0 FMU\n"); return 2; }
    Fmu *f = &options.fmus[0];
    Slot s;
    memset(&s, 0, sizeof(s));
    s.fmu = f;
    s.name = options.name ? options.name : defaultName(0);
    phase = "late-embed: Py_Initialize";
    Py_Initialize();
    say("host python %s\n", Py_GetVersion());
    phase = "late-embed: instantiate";
    load(f);
    int ok = instantiate(&s);
    say("instantiated %s\n", ok ? "ok" : "refused");
    if (!ok) { say("end\n"); return 0; }
    int status = initialize(&s, 1.0);
    say("initialize %d\n", status);
    if (status <= 1) say("step %d\n", doStep(&s, 0.0));
    phase = "late-embed: Py_FinalizeEx";
    say("finalized %d\n", Py_FinalizeEx());
    phase = "late-embed: calls after Py_FinalizeEx";
    say("late step %d\n", doStep(&s, H));
    double values[MAX_OUT];
    if (options.nOut == 0) {
        options.nOut = 1;
        options.outVr[0] = options.inVr;
    }
    say("late get %d\n", getReals(&s, values));
    f->free2(s.c);
    say("late free done\n");
    s.c = NULL;
    ok = instantiate(&s);
    say("late instantiate %s\n", ok ? "ok" : "refused");
    if (ok) {
        f->free2(s.c);
        say("late free done\n");
    }
    say("end\n");
    return 0;
}
#endif

/* ---------------------------------------------------------------------------------------- */
/* the command line                                                                         */

static int parseFmu(const char *text, Fmu *f) {
    memset(f, 0, sizeof(*f));
    const char *a = strchr(text, ':'), *b = a ? strchr(a + 1, ':') : NULL, *c = b ? strchr(b + 1, ':') : NULL;
    if (!c || (text[0] != '2' && text[0] != '3') || a != text + 1) return 0;
    f->fmi = text[0] - '0';
    snprintf(f->id, sizeof(f->id), "%.*s", (int)(b - a - 1), a + 1);
    snprintf(f->token, sizeof(f->token), "%.*s", (int)(c - b - 1), b + 1);
    snprintf(f->dir, sizeof(f->dir), "%s", c + 1);
    return 1;
}

static int parse(int argc, char **argv) {
    memset(&options, 0, sizeof(options));
    options.rounds = 1;
    options.steps = 2;
    options.threads = 2;
    options.cycles = 10;
    options.deadline = 60;
    options.nanVr = -1;
    options.stringVr = -1;
    options.force = 1.0;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        int more = i + 1 < argc;
        if (strcmp(a, "--log") == 0) options.log = 1;
        else if (strcmp(a, "--sequential") == 0) options.sequential = 1;
        else if (strcmp(a, "--init") == 0) options.init = 1;
        else if (strcmp(a, "--rounds") == 0 && more) options.rounds = atoi(argv[++i]);
        else if (strcmp(a, "--steps") == 0 && more) options.steps = atoi(argv[++i]);
        else if (strcmp(a, "--step") == 0 && i + 2 < argc) {
            options.stepCount = atoi(argv[++i]);
            char *list = argv[++i];
            for (char *item = strtok(list, ","); item && options.nStepWhich < MAX_FMUS; item = strtok(NULL, ","))
                options.stepWhich[options.nStepWhich++] = atoi(item);
        }
        else if (strcmp(a, "--threads") == 0 && more) options.threads = atoi(argv[++i]);
        else if (strcmp(a, "--cycles") == 0 && more) options.cycles = atoi(argv[++i]);
        else if (strcmp(a, "--deadline") == 0 && more) options.deadline = atoi(argv[++i]);
        else if (strcmp(a, "--force") == 0 && more) options.force = atof(argv[++i]);
        else if (strcmp(a, "--nan") == 0 && more) options.nanVr = atoi(argv[++i]);
        else if (strcmp(a, "--in") == 0 && more) options.inVr = (unsigned)atoi(argv[++i]);
        else if (strcmp(a, "--out") == 0 && more) {
            char *list = argv[++i];
            for (char *item = strtok(list, ","); item && options.nOut < MAX_OUT; item = strtok(NULL, ","))
                options.outVr[options.nOut++] = (unsigned)atoi(item);
        } else if (strcmp(a, "--name") == 0 && more) {
            if (!(options.name = unhex(argv[++i]))) { fprintf(stderr, "--name takes hex bytes (no 00)\n"); return 0; }
        } else if (strcmp(a, "--string") == 0 && i + 2 < argc) {
            options.stringVr = atoi(argv[++i]);
            if (!(options.string = unhex(argv[++i]))) { fprintf(stderr, "--string takes VR and hex bytes\n"); return 0; }
        } else if (strncmp(a, "--", 2) == 0) {
            fprintf(stderr, "unknown option %s\n", a);
            return 0;
        } else if (options.nFmus < MAX_FMUS && parseFmu(a, &options.fmus[options.nFmus])) {
            options.nFmus++;
        } else {
            fprintf(stderr, "not an FMU (FMI:MODEL_ID:TOKEN:DIR): %s\n", a);
            return 0;
        }
    }
    if (options.nFmus == 0) { fprintf(stderr, "no FMU given\n"); return 0; }
    return 1;
}

int main(int argc, char **argv) {
    setvbuf(stdout, NULL, _IOLBF, 0);  /* what was said before a crash is kept */
    if (argc < 2 || !parse(argc - 2, argv + 2)) {
        fprintf(stderr, "usage: torture instantiate|step|cycles|late-unload|late-embed [options] FMU... "
                        "(see torture.c)\n");
        return 2;
    }
    signal(SIGALRM, deadline);
    alarm((unsigned)options.deadline);
    const char *command = argv[1];
    if (strcmp(command, "instantiate") == 0) return commandInstantiate();
    if (strcmp(command, "step") == 0) return commandStep();
    if (strcmp(command, "cycles") == 0) return commandCycles();
    if (strcmp(command, "late-unload") == 0) return commandLateUnload();
#ifdef TORTURE_EMBED
    if (strcmp(command, "late-embed") == 0) return commandLateEmbed();
#else
    if (strcmp(command, "late-embed") == 0) {
        fprintf(stderr, "late-embed needs the build with -DTORTURE_EMBED, linked with libpython\n");
        return 2;
    }
#endif
    fprintf(stderr, "unknown command %s\n", command);
    return 2;
}
