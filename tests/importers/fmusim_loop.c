/* The paper's closed loop, connected by hand, over the FMI 2.0 import layer of Reference-FMUs'
 * fmusim (src/FMI.c and src/FMI2.c of the source folder, compiled in by `make fmusim`): the
 * code with which fmusim loads a binary, instantiates it and calls fmi2DoStep. fmusim itself
 * simulates one FMU at a time, so the loop between the two is this master's.
 *
 * Gauss–Seidel at h, in the order of tests/python/cosim.py: per step the allocator samples the
 * arm's q, qd and the target at t = k h, steps, and the arm then steps with the fresh tau.
 * Everything model-specific comes on the command line (tests/importers/check_importers.py reads
 * it from the model descriptions):
 *
 *   fmusim_loop ALLOC_DIR ALLOC_GUID ARM_DIR ARM_GUID VRS H K_SWITCH N_STEPS
 *               Q0_1 Q0_2 Q0_3 YREF_A1 YREF_A2 YREF_B1 YREF_B2 OUT.csv
 *
 * ALLOC_DIR and ARM_DIR are unpacked FMUs; VRS is a comma list of 25 value references:
 * allocator q[1..3], qd[1..3], y_ref[1..2], tau[1..3]; arm q0[1..3], tau[1..3], q[1..3],
 * qd[1..3], y[1..2]. Target A holds for k < K_SWITCH, then target B. OUT.csv gets one row per
 * sample k = 0..N_STEPS: t, q1..3, qd1..3, y1, y2 (the state at t = k h). Any status other than
 * fmi2OK or fmi2Warning ends the run with exit status 1; warnings are counted and printed. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "FMI2.h"

#define N_VRS 25
#define PATH_MAX_LEN 4096

static unsigned warnings;

static void log_message(FMIInstance *instance, FMIStatus status, const char *category,
                        const char *message) {
    fprintf(stderr, "[%s] %s (status %d): %s\n", instance->name, category, (int)status, message);
}

static int check(FMIInstance *inst, const char *what, FMIStatus s, double t) {
    if (s == FMIOK)
        return 0;
    if (s == FMIWarning) {
        warnings++;
        return 0;
    }
    fprintf(stderr, "%s: %s at t = %.17g returned status %d\n", inst->name, what, t, (int)s);
    return 1;
}

/* Load <dir>/binaries/<platform>/<id>.so and instantiate it as co-simulation. */
static FMIInstance *load(const char *dir, const char *id, const char *guid) {
    char lib[PATH_MAX_LEN], res[PATH_MAX_LEN], uri[PATH_MAX_LEN];
    if (FMIPlatformBinaryPath(dir, id, FMIMajorVersion2, lib, sizeof lib) != FMIOK)
        return NULL;
    FMIInstance *inst = FMICreateInstance(id, log_message, NULL);
    if (!inst)
        return NULL;
    snprintf(res, sizeof res, "%s/resources", dir);
    if (FMILoadPlatformBinary(inst, lib) != FMIOK ||
        FMIPathToURI(res, uri, sizeof uri) != FMIOK ||
        FMI2Instantiate(inst, uri, fmi2CoSimulation, guid, fmi2False, fmi2False) != FMIOK) {
        fprintf(stderr, "%s: cannot load or instantiate %s\n", id, lib);
        FMIFreeInstance(inst);
        return NULL;
    }
    return inst;
}

int main(int argc, char **argv) {
    if (argc != 17) {
        fprintf(stderr, "usage: %s ALLOC_DIR ALLOC_GUID ARM_DIR ARM_GUID VRS H K_SWITCH N_STEPS "
                        "Q0_1 Q0_2 Q0_3 YREF_A1 YREF_A2 YREF_B1 YREF_B2 OUT.csv\n", argv[0]);
        return 2;
    }
    fmi2ValueReference vr[N_VRS];
    {
        char *p = argv[5];
        for (int i = 0; i < N_VRS; i++) {
            char *end;
            vr[i] = (fmi2ValueReference)strtoul(p, &end, 10);
            if (end == p || (i < N_VRS - 1 && *end != ',') || (i == N_VRS - 1 && *end)) {
                fprintf(stderr, "VRS must be %d comma-separated value references\n", N_VRS);
                return 2;
            }
            p = end + 1;
        }
    }
    const fmi2ValueReference *a_in = vr, *a_tau = vr + 8, *m_q0 = vr + 11, *m_tau = vr + 14,
                             *m_state = vr + 17, *m_y = vr + 23;
    const double h = atof(argv[6]);
    const long k_switch = atol(argv[7]), n_steps = atol(argv[8]);
    const double q0[3] = {atof(argv[9]), atof(argv[10]), atof(argv[11])};
    const double target[2][2] = {{atof(argv[12]), atof(argv[13])}, {atof(argv[14]), atof(argv[15])}};
    const double stop = (double)n_steps * h;

    FILE *out = fopen(argv[16], "w");
    if (!out) {
        perror(argv[16]);
        return 2;
    }
    int rc = 1;
    FMIInstance *arm = load(argv[3], "PlanarArm", argv[4]);
    FMIInstance *alloc = load(argv[1], "EkfAllocator", argv[2]);
    /* in: q[1..3], qd[1..3], y_ref[1..2]; arm state: q, qd, then y */
    double in[8], tau[3], y[2];
    if (!arm || !alloc)
        goto done;
    if (check(arm, "fmi2SetupExperiment", FMI2SetupExperiment(arm, fmi2False, 0, 0, fmi2True, stop), 0) ||
        check(alloc, "fmi2SetupExperiment", FMI2SetupExperiment(alloc, fmi2False, 0, 0, fmi2True, stop), 0) ||
        check(arm, "fmi2SetReal(q0)", FMI2SetReal(arm, m_q0, 3, q0), 0) ||
        check(arm, "fmi2EnterInitializationMode", FMI2EnterInitializationMode(arm), 0) ||
        check(arm, "fmi2ExitInitializationMode", FMI2ExitInitializationMode(arm), 0) ||
        check(arm, "fmi2GetReal(q, qd)", FMI2GetReal(arm, m_state, 6, in), 0) ||
        check(arm, "fmi2GetReal(y)", FMI2GetReal(arm, m_y, 2, y), 0))
        goto done;
    in[6] = target[0][0];
    in[7] = target[0][1];
    if (check(alloc, "fmi2EnterInitializationMode", FMI2EnterInitializationMode(alloc), 0) ||
        check(alloc, "fmi2SetReal(inputs)", FMI2SetReal(alloc, a_in, 8, in), 0) ||
        check(alloc, "fmi2ExitInitializationMode", FMI2ExitInitializationMode(alloc), 0))
        goto done;
    fprintf(out, "t,q1,q2,q3,qd1,qd2,qd3,y1,y2\n");
    for (long k = 0;; k++) {
        const double t = (double)k * h;
        fprintf(out, "%.17g", t);
        for (int i = 0; i < 6; i++)
            fprintf(out, ",%.17g", in[i]);
        fprintf(out, ",%.17g,%.17g\n", y[0], y[1]);
        if (k == n_steps)
            break;
        if (k == k_switch) {
            in[6] = target[1][0];
            in[7] = target[1][1];
        }
        if (check(alloc, "fmi2SetReal(inputs)", FMI2SetReal(alloc, a_in, 8, in), t) ||
            check(alloc, "fmi2DoStep", FMI2DoStep(alloc, t, h, fmi2True), t) ||
            check(alloc, "fmi2GetReal(tau)", FMI2GetReal(alloc, a_tau, 3, tau), t) ||
            check(arm, "fmi2SetReal(tau)", FMI2SetReal(arm, m_tau, 3, tau), t) ||
            check(arm, "fmi2DoStep", FMI2DoStep(arm, t, h, fmi2True), t) ||
            check(arm, "fmi2GetReal(q, qd)", FMI2GetReal(arm, m_state, 6, in), t) ||
            check(arm, "fmi2GetReal(y)", FMI2GetReal(arm, m_y, 2, y), t))
            goto done;
    }
    rc = 0;
    printf("fmusim_loop: %ld steps of %g s, %u warning(s)\n", n_steps, h, warnings);
done:
    if (alloc) {
        if (alloc->component) {
            FMI2Terminate(alloc);
            FMI2FreeInstance(alloc);
        }
        FMIFreeInstance(alloc);
    }
    if (arm) {
        if (arm->component) {
            FMI2Terminate(arm);
            FMI2FreeInstance(arm);
        }
        FMIFreeInstance(arm);
    }
    if (fclose(out) != 0)
        rc = 1;
    return rc;
}
