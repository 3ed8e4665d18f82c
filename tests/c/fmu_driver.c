/* Drives a packaged FMU's shared library through its fmi2 exports, as a C host would, and checks
 * every status (and that every fmi2Error was explained through the logger, naming the function).
 *
 *   fmu_driver <unpacked FMU dir> <modelIdentifier>
 *
 * Generic: the GUID, the variables and the step size come from the FMU's modelDescription.xml.
 * Ends with the line "N passed, M failed"; exit status 1 if anything failed. */
#define _POSIX_C_SOURCE 200809L
#define _XOPEN_SOURCE 700 /* realpath */
#include <dirent.h>
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h" /* the standard's, from fmpy: see the Makefile */
#include "file_uri.h"

/* ---------------------------------------------------------------------------------------------
 * Loading. */

#define FMI2_FUNCTIONS(X)                                                                        \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)          \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate)         \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)        \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)                     \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                        \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives)           \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus)                    \
    X(GetBooleanStatus) X(GetStringStatus)

static struct {
#define FIELD(name) fmi2##name##TYPE *name;
    FMI2_FUNCTIONS(FIELD)
#undef FIELD
} F;

static int load(const char *path) {
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        return 0;
    }
    int ok = 1;
#define LOAD(name)                                                                               \
    {                                                                                            \
        void *p = dlsym(h, "fmi2" #name);                                                        \
        if (!p) {                                                                                \
            fprintf(stderr, "missing export fmi2" #name "\n");                                   \
            ok = 0;                                                                              \
        }                                                                                        \
        memcpy(&F.name, &p, sizeof p);                                                           \
    }
    FMI2_FUNCTIONS(LOAD)
#undef LOAD
    return ok;
}

/* ---------------------------------------------------------------------------------------------
 * modelDescription.xml, the little we need. */

typedef struct {
    char name[128];
    char causality[32];
    char type[16];
    fmi2ValueReference vr;
    double start;
    int has_start;
} Var;

static Var vars[512];
static int nvars;
static char guid[128];
/* fmuResourceLocation: the file URI of <unpacked FMU dir>/resources, as an importer passes it
 * (a generic robot library reads its robot from there; the other FMUs ignore it). */
static char resources[8192];
/* Whether the FMU carries its model in resources/ (a robot FMU of the generic libraries). */
static int needs_resources;

static double step_size = 1e-3;

static int attr(const char *from, const char *end, const char *key, char *out, size_t n) {
    char pat[64];
    snprintf(pat, sizeof pat, " %s=\"", key);
    const char *p = strstr(from, pat);
    if (!p || (end && p > end)) return 0;
    p += strlen(pat);
    const char *q = strchr(p, '"');
    if (!q) return 0;
    size_t len = (size_t)(q - p) < n - 1 ? (size_t)(q - p) : n - 1;
    memcpy(out, p, len);
    out[len] = 0;
    return 1;
}

/* dir/modelDescription.xml into buf (NUL-terminated); 0 if it cannot be read. */
static int read_xml(const char *dir, char *buf, size_t size, int quiet) {
    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    FILE *f = fopen(path, "rb");
    if (!f) {
        if (!quiet) perror(path);
        return 0;
    }
    size_t n = fread(buf, 1, size - 1, f);
    fclose(f);
    buf[n] = 0;
    return 1;
}

static int read_model_description(const char *dir) {
    static char xml[1 << 20];
    if (!read_xml(dir, xml, sizeof xml, 0)) return 0;
    if (!attr(xml, NULL, "guid", guid, sizeof guid)) return 0;
    char buf[64];
    const char *de = strstr(xml, "<DefaultExperiment");
    if (de && attr(de, strchr(de, '>'), "stepSize", buf, sizeof buf)) step_size = atof(buf);
    for (const char *p = strstr(xml, "<ScalarVariable"); p && nvars < 512;
         p = strstr(p + 1, "<ScalarVariable")) {
        Var *v = &vars[nvars++];
        const char *tag_end = strchr(p, '>');
        attr(p, tag_end, "name", v->name, sizeof v->name);
        attr(p, tag_end, "valueReference", buf, sizeof buf);
        v->vr = (fmi2ValueReference)strtoul(buf, NULL, 10);
        if (!attr(p, tag_end, "causality", v->causality, sizeof v->causality))
            strcpy(v->causality, "local");
        const char *t = tag_end + 1;
        while (*t == ' ' || *t == '\n' || *t == '\r' || *t == '\t') t++;
        if (*t != '<') return 0;
        sscanf(t + 1, "%15[A-Za-z]", v->type);
        const char *te = strchr(t, '>');
        v->has_start = attr(t, te, "start", buf, sizeof buf);
        if (v->has_start)
            v->start = !strcmp(buf, "true") ? 1 : !strcmp(buf, "false") ? 0 : atof(buf);
    }
    return nvars > 0;
}

/* ---------------------------------------------------------------------------------------------
 * Logger and checks. */

static char last_message[4096];
static int messages;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)status;
    va_list ap;
    va_start(ap, message);
    vsnprintf(last_message, sizeof last_message, message, ap);
    va_end(ap);
    messages++;
    if (getenv("FMU_DRIVER_VERBOSE"))
        fprintf(stderr, "  [%s] %s: %s\n", category ? category : "?", instance ? instance : "?",
                last_message);
}

static fmi2CallbackFunctions callbacks = {logger, NULL, NULL, NULL, NULL};
static fmi2CallbackFunctions no_logger = {NULL, NULL, NULL, NULL, NULL};
static int passed, failed;

static void check(int ok, const char *what, int line) {
    if (ok) {
        passed++;
    } else {
        failed++;
        fprintf(stderr, "FAILED (line %d): %s; last message: %s\n", line, what, last_message);
    }
}
#define CHECK(cond) check((cond), #cond, __LINE__)
#define CHECK_OK(call) check((call) <= fmi2Warning, #call " is OK or Warning", __LINE__)
/* An fmi2Error whose log message names the function. */
#define CHECK_ERROR(fname, call)                                                                 \
    do {                                                                                         \
        last_message[0] = 0;                                                                     \
        fmi2Status s_ = (call);                                                                  \
        check(s_ == fmi2Error && strstr(last_message, "fmi2" #fname) != NULL,                    \
              #call " is fmi2Error, logged by fmi2" #fname, __LINE__);                           \
    } while (0)

/* ---------------------------------------------------------------------------------------------
 * Helpers over the model's variables. */

static fmi2ValueReference max_vr(void) {
    fmi2ValueReference m = 0;
    for (int i = 0; i < nvars; i++)
        if (vars[i].vr > m) m = vars[i].vr;
    return m;
}

static const Var *find(const char *causality, const char *type) {
    for (int i = 0; i < nvars; i++)
        if (!strcmp(vars[i].causality, causality) && !strcmp(vars[i].type, type)) return &vars[i];
    return NULL;
}

static fmi2Component instantiate(const char *name) {
    return F.Instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
}

/* SetupExperiment(0, stop), initialization with the inputs at their start values. */
static void initialize(fmi2Component c, double stop) {
    CHECK_OK(F.SetupExperiment(c, fmi2False, 0, 0, stop > 0, stop));
    CHECK_OK(F.EnterInitializationMode(c));
    CHECK_OK(F.ExitInitializationMode(c));
}

/* n steps from t0 with the inputs at their start values; the Real outputs after each go to out. */
static int run(fmi2Component c, double t0, int n, double *out, int cap) {
    int k = 0;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < nvars; j++) {
            if (!strcmp(vars[j].causality, "input") && !strcmp(vars[j].type, "Real")) {
                if (F.SetReal(c, &vars[j].vr, 1, &vars[j].start) != fmi2OK) return -1;
            }
        }
        if (F.DoStep(c, t0 + i * step_size, step_size, fmi2True) > fmi2Warning) return -1;
        for (int j = 0; j < nvars; j++) {
            if (!strcmp(vars[j].causality, "output") && !strcmp(vars[j].type, "Real") && k < cap) {
                if (F.GetReal(c, &vars[j].vr, 1, &out[k]) != fmi2OK) return -1;
                if (!isfinite(out[k])) return -1;
                k++;
            }
        }
    }
    return k;
}

/* ---------------------------------------------------------------------------------------------
 * The tests. */

/* The GUID of every other FMU unpacked beside this one (the sibling directories of fmu_dir that
 * hold a modelDescription.xml): each binary holds only its own model, so each is refused with a
 * logged error. Returns how many there were. */
static int test_foreign_guids(const char *fmu_dir) {
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", fmu_dir);
    size_t len = strlen(buf);
    while (len > 1 && buf[len - 1] == '/') buf[--len] = 0;
    const char *parent = ".", *self = buf;
    char *slash = strrchr(buf, '/');
    if (slash && slash != buf) {
        *slash = 0;
        parent = buf;
        self = slash + 1;
    }
    DIR *d = opendir(parent);
    if (!d) return 0;
    int n = 0;
    struct dirent *e;
    static char xml[1 << 20];
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.' || !strcmp(e->d_name, self)) continue;
        char dir[8192], other[128];
        int k = snprintf(dir, sizeof dir, "%s/%s", parent, e->d_name);
        if (k < 0 || (size_t)k >= sizeof dir) continue;
        if (!read_xml(dir, xml, sizeof xml, 1) || !attr(xml, NULL, "guid", other, sizeof other))
            continue;
        n++;
        last_message[0] = 0;
        fmi2Component c =
            F.Instantiate("i", fmi2CoSimulation, other, resources, &callbacks, fmi2False, fmi2False);
        printf("the GUID of %s: %s\n", e->d_name, c ? "instantiated" : "refused");
        CHECK(c == NULL);
        if (c) F.FreeInstance(c);
        CHECK(strstr(last_message, "fmi2Instantiate") && strstr(last_message, "matches no model"));
    }
    closedir(d);
    return n;
}

static void test_platform_and_instantiation(void) {
    CHECK(!strcmp(F.GetVersion(), "2.0"));
    CHECK(!strcmp(F.GetTypesPlatform(), "default"));
    last_message[0] = 0;
    CHECK(F.Instantiate("i", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", resources,
                        &callbacks, fmi2False, fmi2True) == NULL);
    CHECK(strstr(last_message, "fmi2Instantiate") && strstr(last_message, "GUID"));
    CHECK(F.Instantiate("i", fmi2CoSimulation, NULL, resources, &callbacks, 0, 0) == NULL);
    CHECK(F.Instantiate("i", fmi2ModelExchange, guid, resources, &callbacks, 0, 0) == NULL);
    CHECK(F.Instantiate(NULL, fmi2CoSimulation, guid, resources, &callbacks, 0, 0) == NULL);
    CHECK(F.Instantiate("i", fmi2CoSimulation, guid, resources, NULL, 0, 0) == NULL);
    /* A resource location that is not a directory of the FMU: a model read from its resources
     * is refused with the reason (a model that needs none ignores it). */
    if (needs_resources) {
        last_message[0] = 0;
        CHECK(F.Instantiate("i", fmi2CoSimulation, guid, NULL, &callbacks, 0, 0) == NULL);
        CHECK(strstr(last_message, "fmuResourceLocation") != NULL);
        last_message[0] = 0;
        CHECK(F.Instantiate("i", fmi2CoSimulation, guid, "file:///nonexistent/resources", &callbacks,
                            0, 0) == NULL);
        CHECK(strstr(last_message, "/nonexistent/resources") != NULL);
        last_message[0] = 0;
        CHECK(F.Instantiate("i", fmi2CoSimulation, guid, "http://host/r", &callbacks, 0, 0) == NULL);
        CHECK(strstr(last_message, "not a file URI") != NULL);
    }
    /* A NULL logger: no logging, no crash. */
    fmi2Component c = F.Instantiate("quiet", fmi2CoSimulation, guid, resources, &no_logger, 0, 1);
    CHECK(c != NULL);
    CHECK(F.DoStep(c, 0, step_size, fmi2True) == fmi2Error);
    CHECK(F.Reset(c) == fmi2OK);
    F.FreeInstance(c);
    F.FreeInstance(NULL);
    CHECK(F.DoStep(NULL, 0, 1, 0) == fmi2Error);
}

static void test_state_machine(void) {
    fmi2Component c = instantiate("sm");
    double x = 0;
    fmi2ValueReference vr0 = vars[0].vr;
    CHECK_ERROR(DoStep, F.DoStep(c, 0, step_size, fmi2True));
    /* After fmi2Error: the getters (for debugging), Reset, the FMU-state functions,
     * SetDebugLogging and FreeInstance; nothing that moves the instance on. */
    CHECK_ERROR(EnterInitializationMode, F.EnterInitializationMode(c));
    CHECK_OK(F.GetReal(c, &vr0, 1, &x));
    CHECK_ERROR(DoStep, F.DoStep(c, 0, step_size, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    CHECK_ERROR(ExitInitializationMode, F.ExitInitializationMode(c));
    CHECK(F.Reset(c) == fmi2OK);
    CHECK_ERROR(Terminate, F.Terminate(c));
    CHECK(F.Reset(c) == fmi2OK);
    CHECK_ERROR(CancelStep, F.CancelStep(c));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 0);
    CHECK_ERROR(SetupExperiment, F.SetupExperiment(c, 0, 0, 0, 0, 0));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 0);
    CHECK_ERROR(GetDirectionalDerivative, F.GetDirectionalDerivative(c, NULL, 0, NULL, 0, NULL, NULL));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 0);
    CHECK_OK(F.Terminate(c));
    CHECK_ERROR(DoStep, F.DoStep(c, 0, step_size, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    /* Logging categories. */
    const char *cats[] = {"logCalls", "logStatusWarning"};
    CHECK_OK(F.SetDebugLogging(c, fmi2True, 2, cats));
    int before = messages;
    CHECK_OK(F.SetupExperiment(c, 0, 0, 0, 0, 0));
    CHECK(messages > before);
    const char *bad[] = {"noSuchCategory"};
    CHECK_ERROR(SetDebugLogging, F.SetDebugLogging(c, fmi2True, 1, bad));
    F.FreeInstance(c);
}

static void test_arguments(void) {
    fmi2Component c = instantiate("args");
    initialize(c, 1.0);
    double x[2] = {0, 0};
    fmi2ValueReference bad = max_vr() + 1000;
    CHECK_ERROR(GetReal, F.GetReal(c, &bad, 1, x));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK_ERROR(GetReal, F.GetReal(c, NULL, 1, x));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK(F.GetReal(c, NULL, 0, NULL) == fmi2OK);
    CHECK(F.SetReal(c, NULL, 0, NULL) == fmi2OK);
    const Var *out = find("output", "Real");
    if (out) {
        double v = 1;
        CHECK_ERROR(SetReal, F.SetReal(c, &out->vr, 1, &v));
        CHECK(F.Reset(c) == fmi2OK);
        initialize(c, 1.0);
    }
    const Var *in = find("input", "Real");
    if (in) {
        double v = NAN;
        CHECK_ERROR(SetReal, F.SetReal(c, &in->vr, 1, &v));
        CHECK(F.Reset(c) == fmi2OK);
        v = INFINITY;
        CHECK_ERROR(SetReal, F.SetReal(c, &in->vr, 1, &v));
        CHECK(F.Reset(c) == fmi2OK);
        initialize(c, 1.0);
    }
    CHECK_ERROR(DoStep, F.DoStep(c, 0, 0, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK_ERROR(DoStep, F.DoStep(c, 0, -step_size, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK_ERROR(DoStep, F.DoStep(c, 0.5, step_size, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK_ERROR(DoStep, F.DoStep(c, 0, 2.0, fmi2True));
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 1.0);
    CHECK_OK(F.DoStep(c, 0, step_size, fmi2True));
    double t = -1;
    CHECK(F.GetRealStatus(c, fmi2LastSuccessfulTime, &t) == fmi2OK && t == step_size);
    fmi2Boolean term = 1;
    CHECK(F.GetBooleanStatus(c, fmi2Terminated, &term) == fmi2OK && term == fmi2False);
    fmi2Status st;
    CHECK(F.GetStatus(c, fmi2DoStepStatus, &st) == fmi2Discard);
    /* An enormous step (no stop time): the model's documented behaviour, never a crash. */
    CHECK(F.Reset(c) == fmi2OK);
    initialize(c, 0);
    st = F.DoStep(c, 0, 1e6, fmi2True);
    CHECK(st <= fmi2Error);
    F.FreeInstance(c);
}

#define N_STEPS 20
#define CAP (N_STEPS * 64)

static void test_fmu_states(void) {
    static double a[CAP], b[CAP], d[CAP];
    fmi2Component c = instantiate("states");
    initialize(c, 0);
    CHECK(run(c, 0, 5, a, CAP) >= 0);
    fmi2FMUstate s = NULL;
    CHECK(F.GetFMUstate(c, &s) == fmi2OK && s != NULL);
    double t0 = 5 * step_size;
    int na = run(c, t0, N_STEPS, a, CAP);
    CHECK(F.SetFMUstate(c, s) == fmi2OK);
    int nb = run(c, t0, N_STEPS, b, CAP);
    CHECK(na >= 0 && na == nb && memcmp(a, b, (size_t)na * sizeof *a) == 0);

    size_t size = 0;
    CHECK(F.SerializedFMUstateSize(c, s, &size) == fmi2OK && size > 0);
    char *bytes = malloc(size);
    CHECK(F.SerializeFMUstate(c, s, bytes, size) == fmi2OK);

    fmi2Component e = instantiate("fresh");
    fmi2FMUstate s2 = NULL;
    CHECK(F.DeSerializeFMUstate(e, bytes, size, &s2) == fmi2OK && s2 != NULL);
    CHECK(F.SetFMUstate(e, s2) == fmi2OK);
    int nd = run(e, t0, N_STEPS, d, CAP);
    CHECK(nd == na && memcmp(a, d, (size_t)na * sizeof *a) == 0);

    /* Garbage, truncated and corrupted bytes. */
    fmi2FMUstate s3 = NULL;
    char garbage[256];
    memset(garbage, 0x5A, sizeof garbage);
    CHECK_ERROR(DeSerializeFMUstate, F.DeSerializeFMUstate(e, garbage, sizeof garbage, &s3));
    CHECK(s3 == NULL);
    CHECK(F.SetFMUstate(e, s2) == fmi2OK); /* recovers from the error state */
    CHECK_ERROR(DeSerializeFMUstate, F.DeSerializeFMUstate(e, bytes, size - 1, &s3));
    CHECK(F.SetFMUstate(e, s2) == fmi2OK);
    bytes[size / 2] ^= 0x01;
    CHECK_ERROR(DeSerializeFMUstate, F.DeSerializeFMUstate(e, bytes, size, &s3));
    CHECK(F.SetFMUstate(e, s2) == fmi2OK);
    CHECK_ERROR(SetFMUstate, F.SetFMUstate(e, NULL));
    CHECK(F.Reset(e) == fmi2OK);

    CHECK(F.FreeFMUstate(c, &s) == fmi2OK && s == NULL);
    CHECK(F.FreeFMUstate(e, &s2) == fmi2OK && s2 == NULL);
    CHECK(F.FreeFMUstate(e, NULL) == fmi2OK);
    free(bytes);
    F.FreeInstance(e);
    F.FreeInstance(c);

    /* States the master still holds when it frees the instance are freed with it (make
     * memcheck-c: no byte lost), one of them deserialized and one taken in the error state. */
    fmi2Component h = instantiate("holder");
    initialize(h, 0);
    fmi2FMUstate held[3] = {NULL, NULL, NULL};
    CHECK(F.GetFMUstate(h, &held[0]) == fmi2OK);
    CHECK(F.SerializedFMUstateSize(h, held[0], &size) == fmi2OK);
    bytes = malloc(size);
    CHECK(F.SerializeFMUstate(h, held[0], bytes, size) == fmi2OK);
    CHECK(F.DeSerializeFMUstate(h, bytes, size, &held[1]) == fmi2OK);
    CHECK_ERROR(DoStep, F.DoStep(h, 0.0, -1.0, fmi2True));
    CHECK(F.GetFMUstate(h, &held[2]) == fmi2OK && held[2] != NULL);
    free(bytes);
    F.FreeInstance(h);
}

static void test_many_cycles(void) {
    static double out[CAP];
    int ok = 1;
    for (int i = 0; i < 200 && ok; i++) {
        fmi2Component c = instantiate("cycle");
        ok = c != NULL;
        if (ok) {
            ok = F.SetupExperiment(c, 0, 0, 0, 0, 0) == fmi2OK &&
                 F.EnterInitializationMode(c) == fmi2OK &&
                 F.ExitInitializationMode(c) <= fmi2Warning && run(c, 0, 3, out, CAP) >= 0 &&
                 F.Terminate(c) == fmi2OK;
            F.FreeInstance(c);
        }
    }
    CHECK(ok);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s <unpacked FMU dir> <modelIdentifier>\n", argv[0]);
        return 2;
    }
    char so[4096];
    snprintf(so, sizeof so, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    if (!read_model_description(argv[1]) || !load(so) ||
        !file_uri(argv[1], resources, sizeof resources)) {
        fprintf(stderr, "cannot load the FMU in %s\n", argv[1]);
        return 2;
    }
    char robot_txt[8192];
    snprintf(robot_txt, sizeof robot_txt, "%s/resources/robot.txt", argv[1]);
    FILE *desc = fopen(robot_txt, "r");
    needs_resources = desc != NULL;
    if (desc) fclose(desc);
    test_platform_and_instantiation();
    /* Every FMU is packaged beside the others (make fmus): there is always another GUID. */
    CHECK(test_foreign_guids(argv[1]) > 0);
    test_state_machine();
    test_arguments();
    test_fmu_states();
    test_many_cycles();
    printf("%s: %d variables, GUID %s, step %g\n", argv[2], nvars, guid, step_size);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
