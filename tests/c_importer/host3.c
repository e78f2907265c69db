/*
 * A minimal FMI 3.0 co-simulation host in C with no Python in its process and nothing
 * preloaded, as tests/c_importer/host.c is for FMI 2.0. It closes the crane loop of two FMI 3.0
 * FMUs in crane-cosim's Gauss-Seidel order and prints CSV on stdout, the FMUs' log on stderr:
 *
 *   host3 STEPS H PLANT_DIR PLANT_ID PLANT_TOKEN CONTROLLER_DIR CONTROLLER_ID CONTROLLER_TOKEN
 *         VR_PLANT_OUT(4) VR_CONTROLLER_IN(4) VR_CONTROLLER_F_A VR_PLANT_F_A VR_CONTROLLER_X_D X_D
 *
 * prints t, x, x_dot, theta, theta_dot, F_a per point. Two more arguments, save K or from K, and
 * the two files PLANT_FILE CONTROLLER_FILE: write both FMUs' serialized states at point K, or
 * start from them at point K in instances never initialized (fmi3DeserializeFMUState). Exit status 2 when a library cannot be
 * loaded or an FMU cannot be instantiated, 1 when a call fails.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef struct {
    void *library;
    fmi3Instance instance;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3EnterInitializationModeTYPE *enterInitializationMode;
    fmi3ExitInitializationModeTYPE *exitInitializationMode;
    fmi3TerminateTYPE *terminate;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3DoStepTYPE *doStep;
} Fmu;

static void logMessage(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[%s] %d %s: %s\n", (const char *)env, status, category ? category : "", message ? message : "");
}

static void *symbol(void *library, const char *name) {
    void *address = dlsym(library, name);
    if (!address) { fprintf(stderr, "missing %s\n", name); exit(2); }
    return address;
}

static void open_fmu(Fmu *f, const char *dir, const char *id, const char *token, const char *name) {
    char path[4096], resources[4096];
    snprintf(path, sizeof(path), "%s/binaries/x86_64-linux/%s.so", dir, id);
    snprintf(resources, sizeof(resources), "%s/resources/", dir);
    f->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); exit(2); }
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol(f->library, "fmi3InstantiateCoSimulation");
    f->freeInstance = symbol(f->library, "fmi3FreeInstance");
    f->enterInitializationMode = symbol(f->library, "fmi3EnterInitializationMode");
    f->exitInitializationMode = symbol(f->library, "fmi3ExitInitializationMode");
    f->terminate = symbol(f->library, "fmi3Terminate");
    f->getFloat64 = symbol(f->library, "fmi3GetFloat64");
    f->setFloat64 = symbol(f->library, "fmi3SetFloat64");
    f->doStep = symbol(f->library, "fmi3DoStep");
    f->instance = instantiate(name, token, resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                              (fmi3InstanceEnvironment)name, logMessage, NULL);
    if (!f->instance) { fprintf(stderr, "fmi3InstantiateCoSimulation of %s failed\n", id); exit(2); }
}

#define CHECK(call) if ((call) > fmi3Warning) { fprintf(stderr, "%s failed\n", #call); return 1; }

/* Writes the serialized FMU state of ``f`` into ``file``; 0 on success. */
static int save_state(Fmu *f, const char *file) {
    fmi3GetFMUStateTYPE *get = symbol(f->library, "fmi3GetFMUState");
    fmi3SerializedFMUStateSizeTYPE *size_of = symbol(f->library, "fmi3SerializedFMUStateSize");
    fmi3SerializeFMUStateTYPE *serialize = symbol(f->library, "fmi3SerializeFMUState");
    fmi3FreeFMUStateTYPE *release = symbol(f->library, "fmi3FreeFMUState");
    fmi3FMUState state = NULL;
    size_t size = 0;
    if (get(f->instance, &state) > fmi3Warning || size_of(f->instance, state, &size) > fmi3Warning) return 1;
    fmi3Byte *bytes = malloc(size);
    FILE *out = fopen(file, "wb");
    int failed = !bytes || !out || serialize(f->instance, state, bytes, size) > fmi3Warning ||
                 fwrite(bytes, 1, size, out) != size;
    if (out) fclose(out);
    free(bytes);
    return release(f->instance, &state) > fmi3Warning || failed;
}

/* Sets ``f`` to the serialized FMU state in ``file``; 0 on success. */
static int load_state(Fmu *f, const char *file) {
    fmi3DeserializeFMUStateTYPE *deserialize = symbol(f->library, "fmi3DeserializeFMUState");
    fmi3SetFMUStateTYPE *set = symbol(f->library, "fmi3SetFMUState");
    fmi3FreeFMUStateTYPE *release = symbol(f->library, "fmi3FreeFMUState");
    FILE *in = fopen(file, "rb");
    if (!in) return 1;
    static fmi3Byte bytes[1 << 16];
    size_t size = fread(bytes, 1, sizeof(bytes), in);
    fclose(in);
    fmi3FMUState state = NULL;
    if (deserialize(f->instance, bytes, size, &state) > fmi3Warning) return 1;
    int failed = set(f->instance, state) > fmi3Warning;
    return release(f->instance, &state) > fmi3Warning || failed;
}

int main(int argc, char **argv) {
    if (argc != 21 && argc != 25) { fprintf(stderr, "usage: see the comment at the top of host3.c\n"); return 2; }
    int save_at = argc == 25 && strcmp(argv[21], "save") == 0 ? atoi(argv[22]) : -1;
    int from = argc == 25 && strcmp(argv[21], "from") == 0 ? atoi(argv[22]) : -1;
    const char *files[2] = {argc == 25 ? argv[23] : NULL, argc == 25 ? argv[24] : NULL};
    int steps = atoi(argv[1]);
    double h = atof(argv[2]);
    Fmu plant, controller;
    open_fmu(&plant, argv[3], argv[4], argv[5], "plant");
    open_fmu(&controller, argv[6], argv[7], argv[8], "controller");
    fmi3ValueReference out[4], in[4], F_a_controller = (fmi3ValueReference)atol(argv[17]),
                       F_a_plant = (fmi3ValueReference)atol(argv[18]), x_d = (fmi3ValueReference)atol(argv[19]);
    for (int i = 0; i < 4; i++) {
        out[i] = (fmi3ValueReference)atol(argv[9 + i]);
        in[i] = (fmi3ValueReference)atol(argv[13 + i]);
    }
    double target = atof(argv[20]), stop = steps * h;
    Fmu *both[2] = {&plant, &controller};
    if (from >= 0) {
        if (load_state(&plant, files[0]) || load_state(&controller, files[1])) {
            fprintf(stderr, "restoring the FMU states failed\n");
            return 1;
        }
    } else {
        CHECK(controller.setFloat64(controller.instance, &x_d, 1, &target, 1))
        for (int i = 0; i < 2; i++) {
            CHECK(both[i]->enterInitializationMode(both[i]->instance, fmi3False, 0.0, 0.0, fmi3True, stop))
            CHECK(both[i]->exitInitializationMode(both[i]->instance))
        }
    }
    printf("t,x,x_dot,theta,theta_dot,F_a\n");
    double y[4], F_a;
    fmi3Boolean event, terminate, early;
    fmi3Float64 reached;
    for (int k = from >= 0 ? from : 0; k <= steps; k++) {
        double t = k * h;
        if (k == save_at && (save_state(&plant, files[0]) || save_state(&controller, files[1]))) {
            fprintf(stderr, "saving the FMU states failed\n");
            return 1;
        }
        CHECK(plant.getFloat64(plant.instance, out, 4, y, 4))
        CHECK(controller.setFloat64(controller.instance, in, 4, y, 4))
        CHECK(controller.getFloat64(controller.instance, &F_a_controller, 1, &F_a, 1))
        printf("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, y[0], y[1], y[2], y[3], F_a);
        if (k == steps) break;
        CHECK(plant.setFloat64(plant.instance, &F_a_plant, 1, &F_a, 1))
        CHECK(controller.doStep(controller.instance, t, h, fmi3True, &event, &terminate, &early, &reached))
        CHECK(plant.doStep(plant.instance, t, h, fmi3True, &event, &terminate, &early, &reached))
    }
    for (int i = 0; i < 2; i++) {
        CHECK(both[i]->terminate(both[i]->instance))
        both[i]->freeInstance(both[i]->instance);
    }
    return 0;
}
