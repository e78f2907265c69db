/*
 * A minimal FMI 2.0 co-simulation host in C, the kind of non-Python tool the FMUs must run in:
 * it loads a plant and a controller FMU with dlopen, closes the loop in the Gauss-Seidel order
 * of crane-cosim (plant outputs at t_k -> controller -> F_a held over [t_k, t_k + h]) and prints
 * t, x, x_dot, theta, theta_dot, F_a per communication point as CSV.
 *
 * usage: host PLANT_DIR PLANT_ID CONTROLLER_DIR CONTROLLER_ID STEPS H
 *             VR_PLANT_OUT(4) VR_CONTROLLER_IN(4) VR_CONTROLLER_F_A VR_PLANT_F_A PLANT_GUID CONTROLLER_GUID
 * A pythonfmu FMU needs libpython in the process: run it with LD_PRELOAD=libpython3.x.so.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

typedef struct {
    void *library;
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
    (void)env; (void)category;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s status %d] ", name, status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void *symbol(void *library, const char *name) {
    void *found = dlsym(library, name);
    if (!found) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return found;
}

static void load(Fmu *f, const char *dir, const char *id, const char *guid, const char *instance) {
    char path[4096], uri[4200];
    snprintf(path, sizeof(path), "%s/binaries/linux64/%s.so", dir, id);
    f->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); exit(2); }
    f->instantiate = symbol(f->library, "fmi2Instantiate");
    f->setup = symbol(f->library, "fmi2SetupExperiment");
    f->enter = symbol(f->library, "fmi2EnterInitializationMode");
    f->exit_init = symbol(f->library, "fmi2ExitInitializationMode");
    f->get = symbol(f->library, "fmi2GetReal");
    f->set = symbol(f->library, "fmi2SetReal");
    f->step = symbol(f->library, "fmi2DoStep");
    f->terminate = symbol(f->library, "fmi2Terminate");
    f->free_instance = symbol(f->library, "fmi2FreeInstance");
    snprintf(uri, sizeof(uri), "file://%s/resources", dir);
    f->c = f->instantiate(instance, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2False);
    if (!f->c) { fprintf(stderr, "fmi2Instantiate of %s failed\n", id); exit(2); }
}

#define CHECK(call) do { if ((call) > fmi2Warning) { fprintf(stderr, "%s failed at step %d\n", #call, k); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc != 19) { fprintf(stderr, "usage: see host.c\n"); return 2; }
    Fmu plant, controller;
    load(&plant, argv[1], argv[2], argv[17], "plant");
    load(&controller, argv[3], argv[4], argv[18], "controller");
    const int steps = atoi(argv[5]);
    const double h = atof(argv[6]);
    fmi2ValueReference plant_out[4], controller_in[4], controller_force, plant_force;
    for (int i = 0; i < 4; i++) {
        plant_out[i] = (fmi2ValueReference)atoi(argv[7 + i]);
        controller_in[i] = (fmi2ValueReference)atoi(argv[11 + i]);
    }
    controller_force = (fmi2ValueReference)atoi(argv[15]);
    plant_force = (fmi2ValueReference)atoi(argv[16]);
    int k = 0;
    Fmu *both[2] = {&plant, &controller};
    for (int i = 0; i < 2; i++) {
        CHECK(both[i]->setup(both[i]->c, fmi2False, 0.0, 0.0, fmi2True, steps * h));
        CHECK(both[i]->enter(both[i]->c));
        CHECK(both[i]->exit_init(both[i]->c));
    }
    printf("time,x,x_dot,theta,theta_dot,F_a\n");
    for (k = 0; k <= steps; k++) {
        const double t = k * h;
        double y[4], force;
        CHECK(plant.get(plant.c, plant_out, 4, y));
        CHECK(controller.set(controller.c, controller_in, 4, y));
        CHECK(controller.get(controller.c, &controller_force, 1, &force));
        CHECK(plant.set(plant.c, &plant_force, 1, &force));
        printf("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, y[0], y[1], y[2], y[3], force);
        if (k == steps) break;
        CHECK(plant.step(plant.c, t, h, fmi2True));
        CHECK(controller.step(controller.c, t, h, fmi2True));
    }
    for (int i = 0; i < 2; i++) {
        both[i]->terminate(both[i]->c);
        both[i]->free_instance(both[i]->c);
    }
    return 0;
}
