/*
 * A minimal FMI 2.0 co-simulation host in C, the kind of non-Python tool the FMUs must run in:
 * no Python in the process, nothing preloaded. It loads FMUs with dlopen and runs them in one of
 * three ways, printing CSV on stdout and the FMUs' log on stderr:
 *
 *   host loop [--log] [--threads] [--runs N] STEPS H
 *             PLANT_DIR PLANT_ID PLANT_GUID CONTROLLER_DIR CONTROLLER_ID CONTROLLER_GUID
 *             VR_PLANT_OUT(4) VR_CONTROLLER_IN(4) VR_CONTROLLER_F_A VR_PLANT_F_A
 *       closes the crane loop in the Gauss-Seidel order of crane-cosim (plant outputs at t_k ->
 *       controller -> F_a held over [t_k, t_k + h]); prints run, t, x, x_dot, theta, theta_dot,
 *       F_a per point. --threads makes every communication point's calls in a new thread (the
 *       FMUs are instantiated in the main thread); --runs N repeats the whole run N times,
 *       unloading both FMU libraries (dlclose) after each and loading them again. At the end it
 *       lists the Python libraries mapped in the process on stderr ("mapped PATH").
 *       --save-state K PLANT_FILE CONTROLLER_FILE writes both FMUs' serialized states at point K
 *       (fmi2SerializeFMUstate); --from-state K PLANT_FILE CONTROLLER_FILE starts instead from
 *       such files at point K, in instances that were never initialized (fmi2DeSerializeFMUstate,
 *       fmi2SetFMUstate).
 *   host single [--log] STEPS H DIR ID GUID VR...
 *       one FMU on its own (a closed loop packed as one FMU): prints t and the Real VRs.
 *   host cycles N STEPS DIR ID GUID
 *       N cycles of instantiate, initialize, STEPS steps of 5 ms, terminate, free; prints the
 *       cycle and the resident memory (KiB) after it.
 * Exit status 2 when a library cannot be loaded or an FMU cannot be instantiated, 1 when a call
 * fails.
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    void *library;
    char path[4096];
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2GetRealTYPE *get;
    fmi2SetRealTYPE *set;
    fmi2DoStepTYPE *step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %s status %d] ", name, category, status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static int logging = 0;

static void *symbol(void *library, const char *name) {
    void *found = dlsym(library, name);
    if (!found) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return found;
}

static void load(Fmu *f, const char *dir, const char *id) {
    snprintf(f->path, sizeof(f->path), "%s/binaries/linux64/%s.so", dir, id);
    f->library = dlopen(f->path, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) { fprintf(stderr, "dlopen %s: %s\n", f->path, dlerror()); exit(2); }
    f->instantiate = symbol(f->library, "fmi2Instantiate");
    f->setup = symbol(f->library, "fmi2SetupExperiment");
    f->enter = symbol(f->library, "fmi2EnterInitializationMode");
    f->exit_init = symbol(f->library, "fmi2ExitInitializationMode");
    f->get = symbol(f->library, "fmi2GetReal");
    f->set = symbol(f->library, "fmi2SetReal");
    f->step = symbol(f->library, "fmi2DoStep");
    f->terminate = symbol(f->library, "fmi2Terminate");
    f->free_instance = symbol(f->library, "fmi2FreeInstance");
}

static void instantiate(Fmu *f, const char *dir, const char *id, const char *guid, const char *instance) {
    char uri[4200];
    snprintf(uri, sizeof(uri), "file://%s/resources", dir);
    f->c = f->instantiate(instance, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, logging ? fmi2True : fmi2False);
    if (!f->c) { fprintf(stderr, "fmi2Instantiate of %s failed\n", id); exit(2); }
}

/* Unloads a library; says on stderr whether it is really gone from the process. */
static void unload(Fmu *f) {
    dlclose(f->library);
    void *still = dlopen(f->path, RTLD_NOW | RTLD_NOLOAD);
    fprintf(stderr, "unloaded %s: %s\n", f->path, still ? "no, still mapped" : "yes");
    if (still) dlclose(still);
}

static int initialize(Fmu *f, double stop) {
    if (f->setup(f->c, fmi2False, 0.0, 0.0, fmi2True, stop) > fmi2Warning) return 1;
    if (f->enter(f->c) > fmi2Warning) return 1;
    return f->exit_init(f->c) > fmi2Warning;
}

/* Writes the serialized FMU state of ``f`` into ``file``; 0 on success. */
static int save_state(Fmu *f, const char *file) {
    fmi2GetFMUstateTYPE *get = symbol(f->library, "fmi2GetFMUstate");
    fmi2SerializedFMUstateSizeTYPE *size_of = symbol(f->library, "fmi2SerializedFMUstateSize");
    fmi2SerializeFMUstateTYPE *serialize = symbol(f->library, "fmi2SerializeFMUstate");
    fmi2FreeFMUstateTYPE *release = symbol(f->library, "fmi2FreeFMUstate");
    fmi2FMUstate state = NULL;
    size_t size = 0;
    if (get(f->c, &state) > fmi2Warning || size_of(f->c, state, &size) > fmi2Warning) return 1;
    char *bytes = malloc(size);
    FILE *out = fopen(file, "wb");
    int failed = !bytes || !out || serialize(f->c, state, bytes, size) > fmi2Warning ||
                 fwrite(bytes, 1, size, out) != size;
    if (out) fclose(out);
    free(bytes);
    return release(f->c, &state) > fmi2Warning || failed;
}

/* Sets ``f`` to the serialized FMU state in ``file``; 0 on success. */
static int load_state(Fmu *f, const char *file) {
    fmi2DeSerializeFMUstateTYPE *deserialize = symbol(f->library, "fmi2DeSerializeFMUstate");
    fmi2SetFMUstateTYPE *set = symbol(f->library, "fmi2SetFMUstate");
    fmi2FreeFMUstateTYPE *release = symbol(f->library, "fmi2FreeFMUstate");
    FILE *in = fopen(file, "rb");
    if (!in) return 1;
    char bytes[1 << 16];
    size_t size = fread(bytes, 1, sizeof(bytes), in);
    fclose(in);
    fmi2FMUstate state = NULL;
    if (deserialize(f->c, bytes, size, &state) > fmi2Warning) return 1;
    int failed = set(f->c, state) > fmi2Warning;
    return release(f->c, &state) > fmi2Warning || failed;
}

/* One communication point of the loop, possibly in a thread of its own. */
typedef struct {
    Fmu *plant, *controller;
    fmi2ValueReference plant_out[4], controller_in[4], controller_force, plant_force;
    int k, last, failed;
    double h, y[4], force;
} Point;

#define CHECK(call) do { if ((call) > fmi2Warning) { fprintf(stderr, "%s failed at step %d\n", #call, p->k); p->failed = 1; return NULL; } } while (0)

static void *point(void *argument) {
    Point *p = (Point *)argument;
    const double t = p->k * p->h;
    CHECK(p->plant->get(p->plant->c, p->plant_out, 4, p->y));
    CHECK(p->controller->set(p->controller->c, p->controller_in, 4, p->y));
    CHECK(p->controller->get(p->controller->c, &p->controller_force, 1, &p->force));
    CHECK(p->plant->set(p->plant->c, &p->plant_force, 1, &p->force));
    if (p->last) return NULL;
    CHECK(p->plant->step(p->plant->c, t, p->h, fmi2True));
    CHECK(p->controller->step(p->controller->c, t, p->h, fmi2True));
    return NULL;
}

/* Says on stderr which Python libraries the process has mapped, each file once. */
static void report_pythons(void) {
    char line[4608], seen[16][4096];
    int n = 0;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (!maps) return;
    while (fgets(line, sizeof(line), maps)) {
        char *path = strchr(line, '/');
        if (!path || !strstr(path, "libpython")) continue;
        path[strcspn(path, "\n")] = '\0';
        int known = 0;
        for (int i = 0; i < n; i++) known |= strcmp(seen[i], path) == 0;
        if (known || n == 16) continue;
        snprintf(seen[n++], sizeof(seen[0]), "%s", path);
        fprintf(stderr, "mapped %s\n", path);
    }
    fclose(maps);
}

static int loop(int argc, char **argv) {
    int threads = 0, runs = 1, i = 0, save_at = -1, from = -1;
    const char *state_files[2] = {NULL, NULL};
    for (; i < argc && strncmp(argv[i], "--", 2) == 0; i++) {
        if (strcmp(argv[i], "--log") == 0) logging = 1;
        else if (strcmp(argv[i], "--threads") == 0) threads = 1;
        else if (strcmp(argv[i], "--runs") == 0 && i + 1 < argc) runs = atoi(argv[++i]);
        else if ((strcmp(argv[i], "--save-state") == 0 || strcmp(argv[i], "--from-state") == 0) && i + 3 < argc) {
            *(strcmp(argv[i], "--save-state") == 0 ? &save_at : &from) = atoi(argv[i + 1]);
            state_files[0] = argv[i + 2];
            state_files[1] = argv[i + 3];
            i += 3;
        }
        else { fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
    }
    argv += i;
    if (argc - i != 18) { fprintf(stderr, "usage: see host.c\n"); return 2; }
    const int steps = atoi(argv[0]);
    Point p = {0};
    p.h = atof(argv[1]);
    for (int j = 0; j < 4; j++) {
        p.plant_out[j] = (fmi2ValueReference)atoi(argv[8 + j]);
        p.controller_in[j] = (fmi2ValueReference)atoi(argv[12 + j]);
    }
    p.controller_force = (fmi2ValueReference)atoi(argv[16]);
    p.plant_force = (fmi2ValueReference)atoi(argv[17]);
    printf("run,time,x,x_dot,theta,theta_dot,F_a\n");
    for (int run = 1; run <= runs; run++) {
        Fmu plant, controller;
        load(&plant, argv[2], argv[3]);
        load(&controller, argv[5], argv[6]);
        instantiate(&plant, argv[2], argv[3], argv[4], "plant");
        instantiate(&controller, argv[5], argv[6], argv[7], "controller");
        if (from >= 0 ? load_state(&plant, state_files[0]) || load_state(&controller, state_files[1])
                      : initialize(&plant, steps * p.h) || initialize(&controller, steps * p.h)) {
            fprintf(stderr, "%s failed\n", from >= 0 ? "restoring the FMU states" : "initialization");
            return 1;
        }
        p.plant = &plant;
        p.controller = &controller;
        for (p.k = from >= 0 ? from : 0; p.k <= steps; p.k++) {
            p.last = p.k == steps;
            if (p.k == save_at && (save_state(&plant, state_files[0]) || save_state(&controller, state_files[1]))) {
                fprintf(stderr, "saving the FMU states failed\n");
                return 1;
            }
            if (threads) {
                pthread_t thread;
                if (pthread_create(&thread, NULL, point, &p) != 0) { fprintf(stderr, "pthread_create failed\n"); return 1; }
                pthread_join(thread, NULL);
            } else {
                point(&p);
            }
            if (p.failed) return 1;
            printf("%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", run, p.k * p.h, p.y[0], p.y[1], p.y[2], p.y[3], p.force);
        }
        Fmu *both[2] = {&plant, &controller};
        for (int j = 0; j < 2; j++) {
            both[j]->terminate(both[j]->c);
            both[j]->free_instance(both[j]->c);
        }
        if (runs > 1)
            for (int j = 0; j < 2; j++) unload(both[j]);
    }
    report_pythons();
    return 0;
}

static int single(int argc, char **argv) {
    int i = 0;
    if (i < argc && strcmp(argv[i], "--log") == 0) { logging = 1; i++; }
    argv += i;
    argc -= i;
    if (argc < 6) { fprintf(stderr, "usage: see host.c\n"); return 2; }
    const int steps = atoi(argv[0]);
    const double h = atof(argv[1]);
    const int n = argc - 5;
    fmi2ValueReference vr[256];
    double values[256];
    if (n > 256) { fprintf(stderr, "at most 256 VRs\n"); return 2; }
    for (int j = 0; j < n; j++) vr[j] = (fmi2ValueReference)atoi(argv[5 + j]);
    Fmu fmu;
    load(&fmu, argv[2], argv[3]);
    instantiate(&fmu, argv[2], argv[3], argv[4], "system");
    if (initialize(&fmu, steps * h)) { fprintf(stderr, "initialization failed\n"); return 1; }
    for (int k = 0; k <= steps; k++) {
        if (fmu.get(fmu.c, vr, (size_t)n, values) > fmi2Warning) { fprintf(stderr, "fmi2GetReal failed at %d\n", k); return 1; }
        printf("%.17g", k * h);
        for (int j = 0; j < n; j++) printf(",%.17g", values[j]);
        printf("\n");
        if (k < steps && fmu.step(fmu.c, k * h, h, fmi2True) > fmi2Warning) {
            fprintf(stderr, "fmi2DoStep failed at step %d\n", k);
            return 1;
        }
    }
    fmu.terminate(fmu.c);
    fmu.free_instance(fmu.c);
    return 0;
}

static long resident_kib(void) {
    long pages = 0, resident = 0;
    FILE *statm = fopen("/proc/self/statm", "r");
    if (!statm) return -1;
    if (fscanf(statm, "%ld %ld", &pages, &resident) != 2) resident = -1;
    fclose(statm);
    return resident * 4;
}

static int cycles(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: see host.c\n"); return 2; }
    const int n = atoi(argv[0]), steps = atoi(argv[1]);
    Fmu fmu;
    load(&fmu, argv[2], argv[3]);
    printf("cycle,rss_kib\n");
    for (int cycle = 1; cycle <= n; cycle++) {
        instantiate(&fmu, argv[2], argv[3], argv[4], "cycled");
        if (initialize(&fmu, steps * 0.005)) { fprintf(stderr, "initialization failed\n"); return 1; }
        for (int k = 0; k < steps; k++)
            if (fmu.step(fmu.c, k * 0.005, 0.005, fmi2True) > fmi2Warning) { fprintf(stderr, "step failed\n"); return 1; }
        fmu.terminate(fmu.c);
        fmu.free_instance(fmu.c);
        printf("%d,%ld\n", cycle, resident_kib());
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc >= 2 && strcmp(argv[1], "loop") == 0) return loop(argc - 2, argv + 2);
    if (argc >= 2 && strcmp(argv[1], "single") == 0) return single(argc - 2, argv + 2);
    if (argc >= 2 && strcmp(argv[1], "cycles") == 0) return cycles(argc - 2, argv + 2);
    fprintf(stderr, "usage: host loop|single|cycles ... (see host.c)\n");
    return 2;
}
