/* What the benchmark masters bench_step.c, bench_frame.c and bench_frame_robot.c share: a
 * packaged allocator's library opened with dlopen, its fmi2* functions looked up by name, one
 * Co-Simulation instance initialised, the thread's CPU clock and a comparison for qsort.
 * Compiled against the standard's headers (FMI_HEADERS, from fmpy). Each program includes it
 * once. */
#ifndef BENCH_FMU_H
#define BENCH_FMU_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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

/* The thread's CPU time, and the wall clock: on a shared machine the wall clock also counts
 * the time other processes had the core, the CPU time does not. */
static double clock_s(clockid_t which) {
    struct timespec ts;
    clock_gettime(which, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Exits with status 1, naming the call, unless it returns fmi2OK (0). */
#define CHECK(call)                                                                              \
    do {                                                                                         \
        int s_ = (int)(call);                                                                    \
        if (s_ != 0) {                                                                           \
            fprintf(stderr, "%s returned %d\n", #call, s_);                                      \
            exit(1);                                                                             \
        }                                                                                        \
    } while (0)

/* The command line both programs take: <EkfAllocator.so> <GUID> <vr of y_ref[1]> <vr of
 * tau[1]> [step size, 1e-3] [steps, `steps`] [repetitions, `reps`, at most `max_reps`]. */
struct bench_args {
    const char *path, *guid;
    fmi2ValueReference in0, out0;
    double h;
    long steps;
    int reps;
};

/* Parses argv into `a` with the defaults given; exits with status 2 (and the usage, naming the
 * last two arguments `what`) on a missing or invalid argument. */
static void parse_args(int argc, char **argv, const char *what, long steps, int reps,
                       int max_reps, struct bench_args *a) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s <EkfAllocator.so> <GUID> <vr of y_ref[1]> <vr of tau[1]> "
                        "[step size] %s\n", argv[0], what);
        exit(2);
    }
    a->path = argv[1];
    a->guid = argv[2];
    a->in0 = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
    a->out0 = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    a->h = argc > 5 ? atof(argv[5]) : 1e-3;
    a->steps = argc > 6 ? atol(argv[6]) : steps;
    a->reps = argc > 7 ? atoi(argv[7]) : reps;
    if (!(a->h > 0) || a->steps <= 0 || a->reps <= 0 || a->reps > max_reps) exit(2);
}

/* The library at `path` opened, F filled, and an instance of `guid` through initialisation, given
 * `resources` as its fmuResourceLocation ("" for the planar FMUs, which read nothing); exits with
 * status 1 (and a message) if any of it fails. */
static fmi2Component open_instance(const char *path, const char *guid, const char *resources) {
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
#define LOAD(name)                                                                               \
    {                                                                                            \
        void *p = dlsym(lib, "fmi2" #name);                                                      \
        if (!p) {                                                                                \
            fprintf(stderr, "missing export fmi2" #name "\n");                                   \
            exit(1);                                                                             \
        }                                                                                        \
        memcpy(&F.name, &p, sizeof p);                                                           \
    }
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

/* What the programs start with: argv parsed into `a` (parse_args), and the instance of
 * open_instance given `resources`. */
static fmi2Component bench_open(int argc, char **argv, const char *what, long steps, int reps,
                                int max_reps, const char *resources, struct bench_args *a) {
    parse_args(argc, argv, what, steps, reps, max_reps, a);
    return open_instance(a->path, a->guid, resources);
}

#endif
