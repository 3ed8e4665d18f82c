/* The paper's scenario (Evain et al., ACC 2016, §IV-B) over the packaged EkfAllocator and
 * PlanarArm FMUs through their fmi2* exports, as tests/python/cosim.py runs it (Gauss–Seidel at
 * the allocator's Ts: the allocator samples the arm at t, then the arm integrates over [t, t + h]
 * with the fresh tau). Portable C: LoadLibrary on Windows, dlopen elsewhere, so that one source
 * runs natively over binaries/linux64/<id>.so and, built with mingw, under wine over
 * binaries/win64/<id>.dll.
 *
 *   scenario run <fmu dir> <platform> <out> <scenario>
 *                                            the scenario of the file <scenario>, which
 *                                            `fmu-package --scenario` writes from the Rust's
 *                                            (Scenario::paper: the folded start q = (0, pi, pi),
 *                                            the target (-(l1 + l2 + l3), 0) until 31 s, then
 *                                            (0, 0) until 62 s); writes every sample's row (ROW
 *                                            doubles, below) to <out> as raw little-endian
 *                                            doubles; prints the error at the end of each
 *                                            movement; exit 1 if either is >= 3e-4 m (the
 *                                            paper's claim) or a call fails
 *   scenario compare <a> <b> <tol>           the largest |y_a - y_b| (m) over every sample, and of
 *                                            q and tau; exit 1 if the y difference exceeds tol
 *
 * The FMI types come from the standard's own headers (fmpy ships them; see FMI_HEADERS in the
 * Makefile). */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#ifdef _WIN32
#include <windows.h>
static void *lib_open(const char *path) {
    HMODULE h = LoadLibraryA(path);
    if (!h) fprintf(stderr, "LoadLibrary %s: error %lu\n", path, (unsigned long)GetLastError());
    return (void *)h;
}
static void (*lib_sym(void *h, const char *name))(void) {
    return (void (*)(void))GetProcAddress((HMODULE)h, name);
}
#define LIB_EXT "dll"
#else
#include <dlfcn.h>
static void *lib_open(const char *path) {
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
    return h;
}
static void (*lib_sym(void *h, const char *name))(void) {
    void *p = dlsym(h, name);
    void (*f)(void);
    memcpy(&f, &p, sizeof f); /* ISO C has no void * to function pointer conversion */
    return f;
}
#define LIB_EXT "so"
#endif

/* One loaded FMU: the functions the scenario calls, its GUID and its modelDescription. */
typedef struct {
    const char *id;
    char *xml;
    char guid[128];
    fmi2Component c;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2GetRealTYPE *GetReal;
    fmi2SetRealTYPE *SetReal;
    fmi2DoStepTYPE *DoStep;
} Fmu;

static int failures;

static void fail(const char *what, const char *id) {
    fprintf(stderr, "FAILED: %s (%s)\n", what, id);
    failures++;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    if (status == fmi2OK) return;
    fprintf(stderr, "  [%s] %s: ", category ? category : "?", instance ? instance : "?");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static char *read_file(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    long n;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0 &&
        (buf = malloc((size_t)n + 1)) != NULL) {
        *size = fread(buf, 1, (size_t)n, f);
        buf[*size] = 0;
    }
    fclose(f);
    return buf;
}

/* The value of attribute `key` in the tag that starts at `tag`, or NULL. */
static const char *tag_attr(const char *tag, const char *key, char *out, size_t n) {
    const char *end = strchr(tag, '>');
    char pat[64];
    const char *p;
    size_t len;
    snprintf(pat, sizeof pat, " %s=\"", key);
    p = strstr(tag, pat);
    if (!p || !end || p > end) return NULL;
    p += strlen(pat);
    len = strcspn(p, "\"");
    if (len >= n) len = n - 1;
    memcpy(out, p, len);
    out[len] = 0;
    return out;
}

/* The value reference of the variable called `name`; exits when there is none. */
static fmi2ValueReference vr(const Fmu *m, const char *name) {
    char pat[160], buf[32];
    const char *p;
    snprintf(pat, sizeof pat, " name=\"%s\"", name);
    p = strstr(m->xml, pat);
    while (p && p > m->xml && *p != '<') p--;
    if (!p || !tag_attr(p, "valueReference", buf, sizeof buf)) {
        fprintf(stderr, "%s has no variable %s\n", m->id, name);
        exit(2);
    }
    return (fmi2ValueReference)strtoul(buf, NULL, 10);
}

#define LOAD(m, h, name)                                                                         \
    do {                                                                                         \
        void (*f_)(void) = lib_sym(h, "fmi2" #name);                                             \
        if (!f_) return fprintf(stderr, "%s: no export fmi2" #name "\n", (m)->id), 0;            \
        (m)->name = (fmi2##name##TYPE *)f_;                                                      \
    } while (0)

static int load(Fmu *m, const char *dir, const char *platform) {
    char path[4096];
    size_t size;
    void *h;
    const char *root;
    snprintf(path, sizeof path, "%s/%s/modelDescription.xml", dir, m->id);
    if (!(m->xml = read_file(path, &size)) || !(root = strstr(m->xml, "<fmiModelDescription")) ||
        !tag_attr(root, "guid", m->guid, sizeof m->guid)) {
        fprintf(stderr, "cannot read the GUID from %s\n", path);
        return 0;
    }
    snprintf(path, sizeof path, "%s/%s/binaries/%s/%s.%s", dir, m->id, platform, m->id, LIB_EXT);
    if (!(h = lib_open(path))) return 0;
    LOAD(m, h, Instantiate);
    LOAD(m, h, FreeInstance);
    LOAD(m, h, SetupExperiment);
    LOAD(m, h, EnterInitializationMode);
    LOAD(m, h, ExitInitializationMode);
    LOAD(m, h, Terminate);
    LOAD(m, h, GetReal);
    LOAD(m, h, SetReal);
    LOAD(m, h, DoStep);
    m->c = m->Instantiate(m->id, fmi2CoSimulation, m->guid, NULL, &callbacks, fmi2False,
                          fmi2False);
    if (!m->c) fprintf(stderr, "fmi2Instantiate(%s) failed\n", m->id);
    return m->c != NULL;
}

/* The value references of prefix[1] .. prefix[n] into out; returns n. */
static size_t vrs(const Fmu *m, const char *prefix, int n, fmi2ValueReference *out) {
    char name[64];
    int i;
    for (i = 0; i < n; i++) {
        snprintf(name, sizeof name, "%s[%d]", prefix, i + 1);
        out[i] = vr(m, name);
    }
    return (size_t)n;
}

#define CALL(m, call)                                                                            \
    do {                                                                                         \
        if ((call) > fmi2Warning) fail(#call, (m)->id);                                          \
    } while (0)

/* One row: t, q[3], qd[3], y[2], tau[3]. The state is the one sampled at t; tau is the
 * allocator's output for [t, t + h] (that of the last step in the final row). */
enum { T, Q = 1, QD = 4, Y = 7, TAU = 9, ROW = 12 };

/* The scenario as `fmu-package --scenario` writes it: "q0 a b c", then "target end x y" for each
 * of the two movements. */
typedef struct {
    double q0[3], end[2], target[2][2];
} Scenario;

static int read_scenario(const char *path, Scenario *s) {
    FILE *f = fopen(path, "r");
    int ok = f && fscanf(f, " q0 %lf %lf %lf", &s->q0[0], &s->q0[1], &s->q0[2]) == 3 &&
             fscanf(f, " target %lf %lf %lf", &s->end[0], &s->target[0][0], &s->target[0][1]) == 3 &&
             fscanf(f, " target %lf %lf %lf", &s->end[1], &s->target[1][0], &s->target[1][1]) == 3;
    if (f) fclose(f);
    if (!ok) fprintf(stderr, "%s: not a scenario of two movements (fmu-package --scenario)\n", path);
    return ok;
}

static int run(const char *dir, const char *platform, const char *out_path, const char *scenario) {
    Fmu alloc = {.id = "EkfAllocator"}, arm = {.id = "PlanarArm"};
    fmi2ValueReference alloc_in[8], alloc_tau[3], arm_tau[3], arm_out[8], ts_vr;
    fmi2ValueReference q0_vr[3];
    Scenario sc;
    double h, row[ROW], in[8], err1 = NAN, err2 = NAN;
    const double *goal1, *goal2;
    long k, n, k_switch;
    size_t i;
    FILE *out;
    if (!read_scenario(scenario, &sc)) return 2;
    goal1 = sc.target[0];
    goal2 = sc.target[1];
    if (!load(&arm, dir, platform) || !load(&alloc, dir, platform)) return 2;
    /* allocator inputs: q, qd, y_ref; arm outputs: q, qd, y */
    i = vrs(&alloc, "q", 3, alloc_in);
    i += vrs(&alloc, "qd", 3, alloc_in + i);
    vrs(&alloc, "y_ref", 2, alloc_in + i);
    i = vrs(&arm, "q", 3, arm_out);
    i += vrs(&arm, "qd", 3, arm_out + i);
    vrs(&arm, "y", 2, arm_out + i);
    vrs(&alloc, "tau", 3, alloc_tau);
    vrs(&arm, "tau", 3, arm_tau);
    vrs(&arm, "q0", 3, q0_vr);
    ts_vr = vr(&alloc, "Ts");

    CALL(&arm, arm.SetupExperiment(arm.c, fmi2False, 0, 0, fmi2True, sc.end[1]));
    CALL(&alloc, alloc.SetupExperiment(alloc.c, fmi2False, 0, 0, fmi2True, sc.end[1]));
    CALL(&arm, arm.SetReal(arm.c, q0_vr, 3, sc.q0));
    CALL(&arm, arm.EnterInitializationMode(arm.c));
    CALL(&arm, arm.ExitInitializationMode(arm.c));
    CALL(&arm, arm.GetReal(arm.c, arm_out, 6, in));
    in[6] = goal1[0];
    in[7] = goal1[1];
    CALL(&alloc, alloc.EnterInitializationMode(alloc.c));
    CALL(&alloc, alloc.GetReal(alloc.c, &ts_vr, 1, &h));
    CALL(&alloc, alloc.SetReal(alloc.c, alloc_in, 8, in));
    CALL(&alloc, alloc.ExitInitializationMode(alloc.c));
    if (failures) return 1;

    n = lround(sc.end[1] / h);
    k_switch = lround(sc.end[0] / h);
    if (!(out = fopen(out_path, "wb"))) {
        perror(out_path);
        return 2;
    }
    memset(row, 0, sizeof row);
    CALL(&arm, arm.GetReal(arm.c, arm_out, 8, row + Q));
    for (k = 0; k <= n && !failures; k++) {
        double t = (double)k * h;
        row[T] = t;
        if (k == k_switch) err1 = hypot(row[Y] - goal1[0], row[Y + 1] - goal1[1]);
        if (k == n) {
            err2 = hypot(row[Y] - goal2[0], row[Y + 1] - goal2[1]);
        } else {
            memcpy(in, row + Q, 6 * sizeof *in);
            in[6] = k < k_switch ? goal1[0] : goal2[0];
            in[7] = k < k_switch ? goal1[1] : goal2[1];
            CALL(&alloc, alloc.SetReal(alloc.c, alloc_in, 8, in));
            CALL(&alloc, alloc.DoStep(alloc.c, t, h, fmi2True));
            CALL(&alloc, alloc.GetReal(alloc.c, alloc_tau, 3, row + TAU));
            CALL(&arm, arm.SetReal(arm.c, arm_tau, 3, row + TAU));
            CALL(&arm, arm.DoStep(arm.c, t, h, fmi2True));
        }
        if (fwrite(row, sizeof row, 1, out) != 1) fail("writing the trajectory", out_path);
        if (k < n) CALL(&arm, arm.GetReal(arm.c, arm_out, 8, row + Q));
    }
    if (fclose(out) != 0) fail("closing the trajectory", out_path);
    CALL(&alloc, alloc.Terminate(alloc.c));
    CALL(&arm, arm.Terminate(arm.c));
    alloc.FreeInstance(alloc.c);
    arm.FreeInstance(arm.c);
    free(alloc.xml);
    free(arm.xml);
    printf("%s: %ld samples of %g s; error at %g s %.3g m, at %g s %.3g m (paper: < 3e-4 m)\n",
           platform, n, h, sc.end[0], err1, sc.end[1], err2);
    if (!(err1 < 3e-4 && err2 < 3e-4)) fail("the paper's accuracy", platform);
    return failures ? 1 : 0;
}

/* The largest |a - b| over columns [from, from + count) of every row. */
static double max_diff(const double *a, const double *b, size_t rows, int from, int count) {
    double m = 0;
    size_t r;
    int j;
    for (r = 0; r < rows; r++)
        for (j = from; j < from + count; j++) {
            double d = fabs(a[r * ROW + j] - b[r * ROW + j]);
            if (d > m || d != d) m = d;
        }
    return m;
}

static int compare(const char *pa, const char *pb, double tol) {
    size_t na = 0, nb = 0, rows;
    char *a = read_file(pa, &na), *b = read_file(pb, &nb);
    double dy, dq, dtau;
    int ok;
    if (!a || !b || na != nb || na == 0 || na % (ROW * sizeof(double))) {
        fprintf(stderr, "%s (%lu bytes) and %s (%lu bytes) are not trajectories of equal length\n",
                pa, (unsigned long)na, pb, (unsigned long)nb);
        return 2;
    }
    rows = na / (ROW * sizeof(double));
    /* read_file's buffers come from malloc, so they are aligned for double */
    dy = max_diff((const double *)(void *)a, (const double *)(void *)b, rows, Y, 2);
    dq = max_diff((const double *)(void *)a, (const double *)(void *)b, rows, Q, 3);
    dtau = max_diff((const double *)(void *)a, (const double *)(void *)b, rows, TAU, 3);
    ok = dy <= tol;
    printf("%s vs %s, %lu samples: max |dy| = %.3g m (tolerance %g m), max |dq| = %.3g rad, "
           "max |dtau| = %.3g N.m%s\n",
           pa, pb, (unsigned long)rows, dy, tol, dq, dtau, dy == 0 && dq == 0 && dtau == 0
                                                              ? "; bit-identical" : "");
    printf("%d passed, %d failed\n", ok, !ok);
    free(a);
    free(b);
    return ok ? 0 : 1;
}

int main(int argc, char **argv) {
    if (argc == 6 && !strcmp(argv[1], "run")) return run(argv[2], argv[3], argv[4], argv[5]);
    if (argc == 5 && !strcmp(argv[1], "compare")) return compare(argv[2], argv[3], atof(argv[4]));
    fprintf(stderr,
            "usage: %s run <fmu dir> <platform> <out> <scenario (fmu-package --scenario)>\n"
            "       %s compare <a> <b> <tolerance in m>\n",
            argv[0], argv[0]);
    return 2;
}
