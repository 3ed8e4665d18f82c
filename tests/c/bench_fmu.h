/* What the FMI 2.0 benchmark masters bench_step.c, bench_frame.c and bench_frame_robot.c share
 * (with bench_common.h, which it includes): a packaged allocator's fmi2* functions looked up by
 * name, one Co-Simulation instance initialised. Compiled against the standard's headers
 * (FMI_HEADERS, from fmpy). Each program includes it once. */
#ifndef BENCH_FMU_H
#define BENCH_FMU_H

#include "bench_common.h"
#include "fmi2FunctionTypes.h"

#define FUNCS(X)                                                                                 \
    X(Instantiate) X(FreeInstance) X(SetupExperiment) X(EnterInitializationMode)                 \
    X(ExitInitializationMode) X(Terminate) X(SetReal) X(GetReal) X(DoStep)

static struct {
#define FIELD(name) fmi2##name##TYPE *name;
    FUNCS(FIELD)
#undef FIELD
} F;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)message;
    fprintf(stderr, "[%s] status %d, category %s (message not formatted)\n", name, (int)status,
            category);
}

static fmi2CallbackFunctions bench_callbacks = {logger, calloc, free, NULL, NULL};

/* The library at `path` opened, F filled, and an instance of `guid` through initialisation, given
 * `resources` as its fmuResourceLocation ("" for the planar FMUs, which read nothing); exits with
 * status 1 (and a message) if any of it fails. */
static fmi2Component open_instance(const char *path, const char *guid, const char *resources) {
    void *lib = bench_dlopen(path);
#define LOAD(name) BENCH_LOAD("fmi2", name)
    FUNCS(LOAD)
#undef LOAD
    fmi2Component c =
        F.Instantiate("bench", fmi2CoSimulation, guid, resources, &bench_callbacks, fmi2False,
                      fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        exit(1);
    }
    CHECK(F.SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(F.EnterInitializationMode(c));
    CHECK(F.ExitInitializationMode(c));
    return c;
}

#endif
