/* bench_fmu.h's counterpart for an FMI 3.0 master (bench_frame3.c), with bench_common.h, which
 * it includes: a packaged allocator's fmi3* functions that the master calls looked up by name,
 * one Co-Simulation instance initialised. Compiled against the standard's fmi3FunctionTypes.h
 * (FMI_HEADERS, from fmpy). Each program includes it once. */
#ifndef BENCH_FMU3_H
#define BENCH_FMU3_H

#include "bench_common.h"
#include "fmi3FunctionTypes.h"

#define FUNCS3(X)                                                                                \
    X(InstantiateCoSimulation) X(FreeInstance) X(EnterInitializationMode)                        \
    X(ExitInitializationMode) X(Terminate) X(SetFloat64) X(GetFloat64) X(DoStep)

static struct {
#define FIELD(name) fmi3##name##TYPE *name;
    FUNCS3(FIELD)
#undef FIELD
} F;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    fprintf(stderr, "[bench] status %d, category %s: %s\n", (int)status, category, message);
}

/* The library at `path` opened, F filled, and a Co-Simulation instance of `token` (without event
 * mode, early return or a resourcePath: the planar FMUs read nothing) through initialisation;
 * exits with status 1 (and a message) if any of it fails. */
static fmi3Instance open_instance3(const char *path, const char *token) {
    void *lib = bench_dlopen(path);
#define LOAD(name) BENCH_LOAD("fmi3", name)
    FUNCS3(LOAD)
#undef LOAD
    fmi3Instance c = F.InstantiateCoSimulation("bench", token, NULL, fmi3False, fmi3False,
                                               fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation returned NULL\n");
        exit(1);
    }
    CHECK(F.EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    CHECK(F.ExitInitializationMode(c));
    return c;
}

#endif
