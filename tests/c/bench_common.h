/* What the benchmark masters share whichever FMI version they load (bench_fmu.h for FMI 2.0,
 * bench_fmu3.h for FMI 3.0): a library opened with dlopen and its functions looked up by name,
 * the thread's CPU clock, a comparison for qsort, the check of a status and the command line.
 * Each program includes it once, through one of those. */
#ifndef BENCH_COMMON_H
#define BENCH_COMMON_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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

/* Exits with status 1, naming the call, unless it returns 0 (fmi2OK, fmi3OK, EKA_OK). */
#define CHECK(call)                                                                              \
    do {                                                                                         \
        int s_ = (int)(call);                                                                    \
        if (s_ != 0) {                                                                           \
            fprintf(stderr, "%s returned %d\n", #call, s_);                                      \
            exit(1);                                                                             \
        }                                                                                        \
    } while (0)

/* The library at `path`, opened; exits with status 1 (and dlerror's message) if it cannot be. */
static void *bench_dlopen(const char *path) {
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
    return lib;
}

/* F.name set to the export `prefix name` of the library `lib` (a variable where it is used);
 * exits with status 1 if there is none. */
#define BENCH_LOAD(prefix, name)                                                                 \
    {                                                                                            \
        void *p = dlsym(lib, prefix #name);                                                      \
        if (!p) {                                                                                \
            fprintf(stderr, "missing export " prefix #name "\n");                                \
            exit(1);                                                                             \
        }                                                                                        \
        memcpy(&F.name, &p, sizeof p); /* ISO C: no cast from object to function pointer */      \
    }

/* The command line the programs take, after any arguments of their own: <EkfAllocator.so>
 * <GUID> <vr of y_ref[1]> <vr of tau[1]> [step size, 1e-3] [steps, `steps`] [repetitions, `reps`,
 * at most `max_reps`] (for an FMI 3.0 FMU its instantiationToken for the GUID, the arrays' value
 * references for y_ref[1]'s and tau[1]'s). */
struct bench_args {
    const char *path, *guid;
    unsigned long in0, out0;
    double h;
    long steps;
    int reps;
};

/* The usage of that command line up to its step size. */
#define BENCH_USAGE "<EkfAllocator.so> <GUID> <vr of y_ref[1]> <vr of tau[1]> [step size]"

/* Parses argv into `a` with the defaults given, after `extra` arguments of the program's own
 * (argv[1..extra], left for it to read); exits with status 2 and the usage `usage` (the whole
 * command line after the program's name) on a missing argument, with status 2 on an invalid one. */
static void parse_args(int argc, char **argv, int extra, const char *usage, long steps, int reps,
                       int max_reps, struct bench_args *a) {
    if (argc < extra + 5) {
        fprintf(stderr, "usage: %s %s\n", argv[0], usage);
        exit(2);
    }
    argv += extra;
    a->path = argv[1];
    a->guid = argv[2];
    a->in0 = strtoul(argv[3], NULL, 10);
    a->out0 = strtoul(argv[4], NULL, 10);
    argc -= extra;
    a->h = argc > 5 ? atof(argv[5]) : 1e-3;
    a->steps = argc > 6 ? atol(argv[6]) : steps;
    a->reps = argc > 7 ? atoi(argv[7]) : reps;
    if (!(a->h > 0) || a->steps <= 0 || a->reps <= 0 || a->reps > max_reps) exit(2);
}

#endif
