/* Drives a packaged FMI 3.0 FMU's shared library through its fmi3 exports, as a C host would:
 * every one of the 75 functions is looked up, a wrong instantiationToken and an illegal call are
 * refused (and explained through the logger, naming the function), the FMU runs its default
 * step over 200 steps with its inputs at their start values (a clocked FMU, hasEventMode="true",
 * through its clock's ticks in Event Mode), its array outputs are read whole, an FMU state is
 * serialized, deserialized and rolled back to the bit, and everything is freed. Built against the
 * standard's fmi3FunctionTypes.h from fmpy (FMI_HEADERS in the Makefile), run by `make test-c3`
 * and, under valgrind, `make memcheck-c3`.
 *
 *   fmi3_driver <unpacked FMU dir> <modelIdentifier>
 *
 * Ends with the line "N passed, M failed"; exit status 1 if anything failed. */
#define _POSIX_C_SOURCE 200809L
#define _XOPEN_SOURCE 700 /* realpath */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"
#include "xml_attr.h"

/* The platform tuple of the library to load: this build's (make test-aarch64 builds the driver
 * for aarch64-linux and runs it under qemu). */
#ifndef FMI3_PLATFORM
#define FMI3_PLATFORM "x86_64-linux"
#endif
#include "check.h"

#define FMI3_FUNCTIONS(X)                                                                        \
    X(GetVersion) X(SetDebugLogging) X(InstantiateModelExchange) X(InstantiateCoSimulation)      \
    X(InstantiateScheduledExecution) X(FreeInstance) X(EnterInitializationMode)                  \
    X(ExitInitializationMode) X(EnterEventMode) X(Terminate) X(Reset) X(GetFloat32)              \
    X(GetFloat64) X(GetInt8) X(GetUInt8) X(GetInt16) X(GetUInt16) X(GetInt32) X(GetUInt32)       \
    X(GetInt64) X(GetUInt64) X(GetBoolean) X(GetString) X(GetBinary) X(GetClock) X(SetFloat32)   \
    X(SetFloat64) X(SetInt8) X(SetUInt8) X(SetInt16) X(SetUInt16) X(SetInt32) X(SetUInt32)       \
    X(SetInt64) X(SetUInt64) X(SetBoolean) X(SetString) X(SetBinary) X(SetClock)                 \
    X(GetNumberOfVariableDependencies) X(GetVariableDependencies) X(GetFMUState)                 \
    X(SetFMUState) X(FreeFMUState) X(SerializedFMUStateSize) X(SerializeFMUState)                \
    X(DeserializeFMUState) X(GetDirectionalDerivative) X(GetAdjointDerivative)                   \
    X(EnterConfigurationMode) X(ExitConfigurationMode) X(GetIntervalDecimal)                     \
    X(GetIntervalFraction) X(GetShiftDecimal) X(GetShiftFraction) X(SetIntervalDecimal)          \
    X(SetIntervalFraction) X(SetShiftDecimal) X(SetShiftFraction) X(EvaluateDiscreteStates)      \
    X(UpdateDiscreteStates) X(EnterContinuousTimeMode) X(CompletedIntegratorStep) X(SetTime)     \
    X(SetContinuousStates) X(GetContinuousStateDerivatives) X(GetEventIndicators)                \
    X(GetContinuousStates) X(GetNominalsOfContinuousStates) X(GetNumberOfEventIndicators)        \
    X(GetNumberOfContinuousStates) X(EnterStepMode) X(GetOutputDerivatives) X(DoStep)            \
    X(ActivateModelPartition)

static struct {
#define FIELD(name) fmi3##name##TYPE *name;
    FMI3_FUNCTIONS(FIELD)
#undef FIELD
} F;

static void *lib;

static int load(const char *path) {
    int found = 0;
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("dlopen %s: %s\n", path, dlerror());
        return 0;
    }
#define LOAD(name)                                                                               \
    {                                                                                            \
        void *p = dlsym(lib, "fmi3" #name);                                                      \
        CHECK(p != NULL, "fmi3" #name " is exported");                                           \
        found += p != NULL;                                                                      \
        memcpy(&F.name, &p, sizeof p); /* ISO C: no cast from object to function pointer */      \
    }
    FMI3_FUNCTIONS(LOAD)
#undef LOAD
    return found == 75;
}

/* ---------------------------------------------------------------------------------------------
 * modelDescription.xml: the token, the default step, the clock, the Float64 inputs and outputs. */

static char *xml;

typedef struct {
    fmi3ValueReference vr;
    size_t n;         /* values: the <Dimension start>, 1 for a scalar */
    double start[16]; /* inputs */
} Port;

static Port inputs[32], outputs[32];
static int n_inputs, n_outputs;
static size_t n_in_values, n_out_values;

static int read_xml(const char *dir) {
    char path[1024], buf[256];
    FILE *f;
    long size;
    const char *p;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f = fopen(path, "rb");
    if (!f) return 0;
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    rewind(f);
    xml = calloc((size_t)size + 1, 1);
    if (!xml || fread(xml, 1, (size_t)size, f) != (size_t)size) {
        fclose(f);
        return 0;
    }
    fclose(f);
    for (p = strstr(xml, "<Float64 "); p; p = strstr(p + 1, "<Float64 ")) {
        const char *close = strchr(p, '>');
        const char *dim = strstr(p, "<Dimension start=\"");
        int array = close && close[-1] != '/' && dim;
        Port port;
        memset(&port, 0, sizeof port);
        if (!attr(p, "causality", buf, sizeof buf)) continue;
        port.n = array ? (size_t)atoi(dim + strlen("<Dimension start=\"")) : 1;
        if (port.n > 16) return 0;
        attr(p, "valueReference", buf + 64, sizeof buf - 64);
        port.vr = (fmi3ValueReference)strtoul(buf + 64, NULL, 10);
        if (strcmp(buf, "input") == 0 && n_inputs < 32) {
            char starts[512];
            char *s = starts;
            size_t i;
            if (!attr(p, "start", starts, sizeof starts)) return 0;
            for (i = 0; i < port.n; i++) port.start[i] = strtod(s, &s);
            n_in_values += port.n;
            inputs[n_inputs++] = port;
        } else if (strcmp(buf, "output") == 0 && n_outputs < 32) {
            n_out_values += port.n;
            outputs[n_outputs++] = port;
        }
    }
    return n_inputs > 0 && n_outputs > 0;
}

/* ---------------------------------------------------------------------------------------------
 * The logger: the last error's text, and how many errors. */

static char last_error[2048];
static int errors;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env;
    (void)category;
    if (status >= fmi3Error) {
        errors++;
        snprintf(last_error, sizeof last_error, "%s", message);
    }
}

/* resourcePath: the absolute path of <unpacked FMU dir>/resources/, with the trailing separator
 * FMI 3.0 asks for (a generic robot library reads its robot from there; the others ignore it). */
static char resources[4096];

static fmi3Instance instantiate(const char *token, fmi3Boolean event_mode) {
    return F.InstantiateCoSimulation("driver", token, resources, fmi3False, fmi3False, event_mode,
                                     fmi3False, NULL, 0, NULL, logger, NULL);
}

/* ---------------------------------------------------------------------------------------------
 * The run. */

static double in_values[256];
static fmi3ValueReference in_vrs[32], out_vrs[32], clock_vr;
static int clocked;

static void set_inputs(fmi3Instance c) {
    CHECK(F.SetFloat64(c, in_vrs, (size_t)n_inputs, in_values, n_in_values) == fmi3OK,
          "fmi3SetFloat64 of every input: %s", last_error);
}

/* One communication step from t (a tick of the clock first, if there is one). */
static fmi3Status step(fmi3Instance c, double t, double h, int first) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last = -1.0;
    fmi3Status s;
    if (clocked) {
        fmi3Boolean flags[5];
        fmi3Float64 next;
        const fmi3Clock on = fmi3ClockActive;
        if (!first) CHECK(F.EnterEventMode(c) == fmi3OK, "fmi3EnterEventMode: %s", last_error);
        set_inputs(c);
        CHECK(F.SetClock(c, &clock_vr, 1, &on) == fmi3OK, "fmi3SetClock: %s", last_error);
        CHECK(F.UpdateDiscreteStates(c, &flags[0], &flags[1], &flags[2], &flags[3], &flags[4],
                                     &next) == fmi3OK,
              "fmi3UpdateDiscreteStates: %s", last_error);
        CHECK(!flags[0] && !flags[1] && !flags[4], "nothing more asked");
        CHECK(F.EnterStepMode(c) == fmi3OK, "fmi3EnterStepMode: %s", last_error);
    } else {
        set_inputs(c);
    }
    s = F.DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last);
    if (s == fmi3OK) {
        CHECK(!event && !terminate && !early && last == t + h,
              "fmi3DoStep's outputs at t = %g: %d %d %d %g", t, event, terminate, early, last);
    }
    return s;
}

static void get_outputs(fmi3Instance c, double *out) {
    size_t i;
    int finite = 1;
    CHECK(F.GetFloat64(c, out_vrs, (size_t)n_outputs, out, n_out_values) == fmi3OK,
          "fmi3GetFloat64 of every output: %s", last_error);
    for (i = 0; i < n_out_values; i++) finite &= isfinite(out[i]) != 0;
    CHECK(finite, "finite outputs");
}

int main(int argc, char **argv) {
    char path[1024], token[128], step_size[64] = "0.001", interval[64];
    const char *clock;
    fmi3Instance c;
    fmi3FMUState state = NULL, copy = NULL;
    size_t size = 0, i, k;
    unsigned char *bytes;
    double h, t, *run1, *run2;
    int j, v;
    const int steps = 200, from = 100;
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: %s <unpacked FMU dir> <modelIdentifier> [<outputs file>]\n",
                argv[0]);
        return 2;
    }
    snprintf(path, sizeof path, "%s/binaries/" FMI3_PLATFORM "/%s.so", argv[1], argv[2]);
    {
        char *abs = realpath(argv[1], NULL);
        CHECK(abs != NULL, "realpath %s", argv[1]);
        if (!abs) goto done;
        snprintf(resources, sizeof resources, "%s/resources/", abs);
        free(abs);
    }
    CHECK(read_xml(argv[1]), "read %s/modelDescription.xml", argv[1]);
    if (!xml || !load(path)) goto done;
    CHECK(attr(strstr(xml, "<fmiModelDescription"), "instantiationToken", token, sizeof token),
          "instantiationToken");
    attr(strstr(xml, "<DefaultExperiment"), "stepSize", step_size, sizeof step_size);
    h = strtod(step_size, NULL);
    clock = strstr(xml, "<Clock ");
    clocked = clock != NULL;
    if (clocked) {
        char vr[32];
        CHECK(attr(clock, "intervalDecimal", interval, sizeof interval) &&
                  attr(clock, "valueReference", vr, sizeof vr),
              "the clock's interval and value reference");
        h = strtod(interval, NULL);
        clock_vr = (fmi3ValueReference)strtoul(vr, NULL, 10);
    }
    for (j = 0, k = 0; j < n_inputs; j++) {
        in_vrs[j] = inputs[j].vr;
        for (i = 0; i < inputs[j].n; i++) in_values[k++] = inputs[j].start[i];
    }
    for (j = 0; j < n_outputs; j++) out_vrs[j] = outputs[j].vr;
    CHECK(strcmp(F.GetVersion(), "3.0") == 0, "fmi3GetVersion");

    /* Refusals: another token, no event mode for a clocked FMU; an illegal call. */
    CHECK(instantiate("{00000000-0000-0000-0000-000000000000}", clocked) == NULL, "wrong token");
    CHECK(strstr(last_error, "matches no model") != NULL, "explained: %s", last_error);
    if (clocked) CHECK(instantiate(token, fmi3False) == NULL, "a clocked FMU needs event mode");
    {
        /* A model read from its resources: refused without them, with the reason. */
        char txt[4200];
        FILE *f;
        snprintf(txt, sizeof txt, "%srobot.txt", resources);
        if ((f = fopen(txt, "r")) != NULL) {
            fclose(f);
            CHECK(F.InstantiateCoSimulation("driver", token, NULL, fmi3False, fmi3False, fmi3False,
                                            fmi3False, NULL, 0, NULL, logger, NULL) == NULL &&
                      strstr(last_error, "resourcePath") != NULL,
                  "no resourcePath refused: %s", last_error);
            CHECK(F.InstantiateCoSimulation("driver", token, "/nonexistent/", fmi3False, fmi3False,
                                            fmi3False, fmi3False, NULL, 0, NULL, logger,
                                            NULL) == NULL &&
                      strstr(last_error, "/nonexistent/") != NULL,
                  "a wrong resourcePath refused: %s", last_error);
        }
    }
    c = instantiate(token, clocked);
    CHECK(c != NULL, "fmi3InstantiateCoSimulation: %s", last_error);
    if (!c) goto done;
    v = errors;
    {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        CHECK(F.DoStep(c, 0.0, h, fmi3True, &event, &terminate, &early, &last) == fmi3Error &&
                  errors > v,
              "fmi3DoStep in Instantiated refused");
    }
    CHECK(strstr(last_error, "illegal call sequence") != NULL, "explained: %s", last_error);
    CHECK(F.Reset(c) == fmi3OK, "fmi3Reset from the error state");

    /* The run, an FMU state half way, the rest twice. */
    run1 = calloc((size_t)steps * n_out_values, sizeof(double));
    run2 = calloc((size_t)steps * n_out_values, sizeof(double));
    CHECK(F.EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3True, 1.0) == fmi3OK,
          "fmi3EnterInitializationMode: %s", last_error);
    set_inputs(c);
    CHECK(F.ExitInitializationMode(c) == fmi3OK, "fmi3ExitInitializationMode: %s", last_error);
    for (j = 0; j < steps && run1 && run2; j++) {
        t = j * h;
        if (j == from) {
            if (clocked) CHECK(F.EnterEventMode(c) == fmi3OK, "Event Mode for the state");
            CHECK(F.GetFMUState(c, &state) == fmi3OK, "fmi3GetFMUState: %s", last_error);
        }
        CHECK(step(c, t, h, j == 0 || (clocked && j == from)) == fmi3OK, "fmi3DoStep(%g): %s",
              t, last_error);
        get_outputs(c, run1 + (size_t)j * n_out_values);
    }
    CHECK(F.SerializedFMUStateSize(c, state, &size) == fmi3OK && size > 0, "state size");
    bytes = malloc(size);
    CHECK(bytes && F.SerializeFMUState(c, state, bytes, size) == fmi3OK, "serialize");
    CHECK(bytes && F.DeserializeFMUState(c, bytes, size, &copy) == fmi3OK, "deserialize: %s",
          last_error);
    CHECK(F.SetFMUState(c, copy) == fmi3OK, "fmi3SetFMUState: %s", last_error);
    for (j = from; j < steps && run1 && run2; j++) {
        t = j * h;
        CHECK(step(c, t, h, clocked && j == from) == fmi3OK, "again fmi3DoStep(%g): %s", t,
              last_error);
        get_outputs(c, run2 + (size_t)j * n_out_values);
    }
    CHECK(run1 && run2 &&
              memcmp(run1 + (size_t)from * n_out_values, run2 + (size_t)from * n_out_values,
                     (size_t)(steps - from) * n_out_values * sizeof(double)) == 0,
          "the rollback repeats the run to the bit");
    if (argc == 4 && run1) {
        /* The run's outputs, steps x n_out_values doubles in this machine's byte order, for a
         * comparison across platforms. */
        FILE *out = fopen(argv[3], "wb");
        CHECK(out && fwrite(run1, sizeof(double), (size_t)steps * n_out_values, out) ==
                         (size_t)steps * n_out_values,
              "write %s", argv[3]);
        if (out) fclose(out);
    }
    CHECK(F.FreeFMUState(c, &state) == fmi3OK && state == NULL, "fmi3FreeFMUState");
    CHECK(F.FreeFMUState(c, &copy) == fmi3OK && copy == NULL, "fmi3FreeFMUState (copy)");
    CHECK(F.Terminate(c) == fmi3OK, "fmi3Terminate: %s", last_error);
    F.FreeInstance(c);
    free(bytes);
    free(run1);
    free(run2);
done:
    free(xml);
    /* No dlclose: the library keeps what it builds once per process (the model's table, its
     * FMI 3.0 form, the registry of FMU states) behind its statics; unmapped, valgrind would
     * count those as lost. */
    printf("%s: %d passed, %d failed\n", argv[2], passed, failed);
    return failed != 0;
}
