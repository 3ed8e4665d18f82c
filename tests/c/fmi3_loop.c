/* A closed loop of an FMI 3.0 allocator and arm pair through their fmi3* exports, as
 * tests/python/cosim3.py runs the paper's (Gauss–Seidel at the allocator's Ts: the allocator
 * samples the arm's q, qd and the target in force at t and steps over [t, t + h]; its tau drives
 * the arm over the same step). make test-aarch64 builds it for x86-64 and for aarch64 (run under
 * qemu-user) and compares the two runs.
 *
 *   fmi3_loop <alloc dir> <alloc id> <arm dir> <arm id> <seconds> <out> <q0> <target>...
 *
 * <q0> is the arm's start, comma-separated, or "-" for its default; each <target> is
 * "t:y1,y2,..." (y_ref from time t on). Every step's row (q, qd, y, tau) goes to <out> as raw
 * doubles of this machine, and its y alone to <out>.y; the tip's distance to the last target
 * (its first min(m, 3) coordinates) is printed at the end. Exit 1 if a call fails. */
#define _POSIX_C_SOURCE 200809L
#define _XOPEN_SOURCE 700 /* realpath */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"
#include "xml_attr.h"

#ifndef FMI3_PLATFORM
#define FMI3_PLATFORM "x86_64-linux"
#endif

#define MAXV 64

typedef struct {
    const char *id;
    char *xml;
    char token[128];
    char resources[4096];
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *Instantiate;
    fmi3EnterInitializationModeTYPE *EnterInit;
    fmi3ExitInitializationModeTYPE *ExitInit;
    fmi3SetFloat64TYPE *Set;
    fmi3GetFloat64TYPE *Get;
    fmi3DoStepTYPE *DoStep;
    fmi3TerminateTYPE *Terminate;
    fmi3FreeInstanceTYPE *Free;
} Fmu;

/* A variable of the model description: its value reference and number of values. */
typedef struct {
    fmi3ValueReference vr;
    size_t n;
} Var;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    (void)category;
    if (status >= fmi3Warning) fprintf(stderr, "%s\n", message);
}

/* The Float64 variable `name`; its start value into *start when asked. */
static Var var(const Fmu *f, const char *name, double *start) {
    char pat[128], buf[64];
    const char *p, *close, *dim;
    Var v = {0, 0};
    snprintf(pat, sizeof pat, "<Float64 name=\"%s\"", name);
    p = strstr(f->xml, pat);
    if (!p || !attr(p, "valueReference", buf, sizeof buf)) {
        fprintf(stderr, "%s has no Float64 %s\n", f->id, name);
        exit(1);
    }
    v.vr = (fmi3ValueReference)strtoul(buf, NULL, 10);
    close = strchr(p, '>');
    dim = strstr(p, "<Dimension start=\"");
    v.n = (close && close[-1] != '/' && dim && dim < strstr(p, "</Float64>"))
              ? (size_t)atoi(dim + strlen("<Dimension start=\""))
              : 1;
    if (start && attr(p, "start", buf, sizeof buf)) *start = strtod(buf, NULL);
    return v;
}

static void (*sym(void *lib, const char *name))(void) {
    void *p = dlsym(lib, name);
    void (*fn)(void);
    if (!p) {
        fprintf(stderr, "%s is not exported\n", name);
        exit(1);
    }
    memcpy(&fn, &p, sizeof fn); /* ISO C: no cast from object to function pointer */
    return fn;
}

static void open_fmu(Fmu *f, const char *dir, const char *id) {
    char path[4096];
    FILE *in;
    long size;
    void *lib;
    char *abs = realpath(dir, NULL);
    f->id = id;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    in = fopen(path, "rb");
    if (!in || !abs) {
        fprintf(stderr, "cannot read %s\n", path);
        exit(1);
    }
    fseek(in, 0, SEEK_END);
    size = ftell(in);
    rewind(in);
    f->xml = calloc((size_t)size + 1, 1);
    if (!f->xml || fread(f->xml, 1, (size_t)size, in) != (size_t)size) exit(1);
    fclose(in);
    if (!attr(strstr(f->xml, "<fmiModelDescription"), "instantiationToken", f->token,
              sizeof f->token))
        exit(1);
    snprintf(f->resources, sizeof f->resources, "%s/resources/", abs);
    free(abs);
    snprintf(path, sizeof path, "%s/binaries/" FMI3_PLATFORM "/%s.so", dir, id);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
#define BIND(field, name)                                                                        \
    {                                                                                            \
        void (*fn)(void) = sym(lib, "fmi3" name);                                                \
        memcpy(&f->field, &fn, sizeof fn);                                                       \
    }
    BIND(Instantiate, "InstantiateCoSimulation")
    BIND(EnterInit, "EnterInitializationMode")
    BIND(ExitInit, "ExitInitializationMode")
    BIND(Set, "SetFloat64")
    BIND(Get, "GetFloat64")
    BIND(DoStep, "DoStep")
    BIND(Terminate, "Terminate")
    BIND(Free, "FreeInstance")
#undef BIND
    f->c = f->Instantiate(id, f->token, f->resources, fmi3False, fmi3False, fmi3False, fmi3False,
                          NULL, 0, NULL, logger, NULL);
    if (!f->c) exit(1);
}

#define OK(call)                                                                                 \
    do {                                                                                         \
        if ((call) > fmi3Warning) {                                                              \
            fprintf(stderr, "failed: %s\n", #call);                                              \
            return 1;                                                                            \
        }                                                                                        \
    } while (0)

static size_t parse(const char *s, double *out, size_t cap) {
    size_t n = 0;
    char *end;
    while (*s && n < cap) {
        out[n++] = strtod(s, &end);
        if (end == s) break;
        s = *end == ',' ? end + 1 : end;
    }
    return n;
}

int main(int argc, char **argv) {
    Fmu a, r;
    Var aq, aqd, aref, atau, rq0, rq, rqd, ry, rtau;
    double ts = 0, seconds, q0[MAXV], tgt_t[16], tgt_y[16][8], state[2 * MAXV], y[8], tau[MAXV];
    size_t n_tgt = 0, n, m, k, steps, i;
    FILE *out, *out_y;
    char y_path[4096];
    int j;
    if (argc < 9) {
        fprintf(stderr, "usage: %s <alloc dir> <alloc id> <arm dir> <arm id> <seconds> <out> "
                        "<q0|-> <t:y,...>...\n", argv[0]);
        return 2;
    }
    open_fmu(&a, argv[1], argv[2]);
    open_fmu(&r, argv[3], argv[4]);
    seconds = strtod(argv[5], NULL);
    aq = var(&a, "q", NULL);
    aqd = var(&a, "qd", NULL);
    aref = var(&a, "y_ref", NULL);
    atau = var(&a, "tau", NULL);
    var(&a, "Ts", &ts);
    rq0 = var(&r, "q0", NULL);
    rq = var(&r, "q", NULL);
    rqd = var(&r, "qd", NULL);
    ry = var(&r, "y", NULL);
    rtau = var(&r, "tau", NULL);
    n = rq.n;
    m = ry.n;
    if (n > MAXV || m > 8 || aq.n != n || atau.n != n || aref.n != m || !(ts > 0)) return 2;
    for (j = 8; j < argc && n_tgt < 16; j++, n_tgt++) {
        char *colon = strchr(argv[j], ':');
        if (!colon || parse(colon + 1, tgt_y[n_tgt], 8) != m) return 2;
        tgt_t[n_tgt] = strtod(argv[j], NULL);
    }
    OK(a.EnterInit(a.c, fmi3False, 0.0, 0.0, fmi3True, seconds + 1.0));
    OK(r.EnterInit(r.c, fmi3False, 0.0, 0.0, fmi3True, seconds + 1.0));
    if (strcmp(argv[7], "-") != 0) {
        if (parse(argv[7], q0, MAXV) != n) return 2;
        OK(r.Set(r.c, &rq0.vr, 1, q0, n));
    }
    OK(r.ExitInit(r.c));
    OK(r.Get(r.c, &rq.vr, 1, state, n));
    OK(r.Get(r.c, &rqd.vr, 1, state + n, n));
    OK(a.Set(a.c, &aq.vr, 1, state, n));
    OK(a.Set(a.c, &aqd.vr, 1, state + n, n));
    OK(a.Set(a.c, &aref.vr, 1, tgt_y[0], m));
    OK(a.ExitInit(a.c));
    snprintf(y_path, sizeof y_path, "%s.y", argv[6]);
    out = fopen(argv[6], "wb");
    out_y = fopen(y_path, "wb");
    if (!out || !out_y) return 1;
    steps = (size_t)floor(seconds / ts + 0.5);
    for (k = 0; k < steps; k++) {
        double t = (double)k * ts, last;
        size_t g = 0;
        fmi3Boolean event, terminate, early;
        for (i = 0; i < n_tgt; i++)
            if (tgt_t[i] <= t + 1e-9 * ts) g = i;
        OK(a.Set(a.c, &aq.vr, 1, state, n));
        OK(a.Set(a.c, &aqd.vr, 1, state + n, n));
        OK(a.Set(a.c, &aref.vr, 1, tgt_y[g], m));
        OK(a.DoStep(a.c, t, ts, fmi3True, &event, &terminate, &early, &last));
        OK(a.Get(a.c, &atau.vr, 1, tau, n));
        OK(r.Set(r.c, &rtau.vr, 1, tau, n));
        OK(r.DoStep(r.c, t, ts, fmi3True, &event, &terminate, &early, &last));
        OK(r.Get(r.c, &rq.vr, 1, state, n));
        OK(r.Get(r.c, &rqd.vr, 1, state + n, n));
        OK(r.Get(r.c, &ry.vr, 1, y, m));
        if (fwrite(state, sizeof(double), 2 * n, out) != 2 * n ||
            fwrite(y, sizeof(double), m, out) != m || fwrite(tau, sizeof(double), n, out) != n ||
            fwrite(y, sizeof(double), m, out_y) != m)
            return 1;
    }
    fclose(out);
    fclose(out_y);
    {
        double e = 0;
        for (i = 0; i < (m < 3 ? m : 3); i++) e += pow(y[i] - tgt_y[n_tgt - 1][i], 2);
        printf("%s + %s: %zu steps of %g s, the tip %.3e m from the last target\n", argv[2],
               argv[4], steps, ts, sqrt(e));
    }
    OK(a.Terminate(a.c));
    OK(r.Terminate(r.c));
    a.Free(a.c);
    r.Free(r.c);
    free(a.xml);
    free(r.xml);
    return 0;
}
