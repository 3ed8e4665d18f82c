/* The paper's scenario through OMSimulator's C API (libOMSimulator, built by `make omsimulator` from
 * the source folder OMSIMULATOR_SRC). Two ways to set it up:
 *
 *   oms_loop hand ALLOC.fmu ARM.fmu H T_SWITCH T_STOP Q0_1 Q0_2 Q0_3 YA1 YA2 YB1 YB2 TMP OUT.csv
 *   oms_loop ssp  SYSTEM.ssp        H T_SWITCH T_STOP YB1 YB2 TMP OUT.csv
 *
 * "hand": a new model with one weakly coupled system, the two FMUs and the nine connections
 * (arm q, qd -> allocator; allocator tau -> arm), OMSimulator's fixed-step master oms-ma at H,
 * the arm's q0 and the allocator's first target set as start values. "ssp": oms_importFile of
 * the project's SSP, as it is; only the stop time is set (the SSP's own experiment ends with the
 * first movement) and nothing else, so the SSP's master, step and parameter bindings are used,
 * or their absence shows. Either way the system steps with oms_stepUntil one master step at a
 * time (after k steps to (k + 1/2) H, so that OMSimulator's accumulated clock takes exactly one
 * step); at T_SWITCH the allocator's y_ref becomes the second target (YB). After T_STOP/H steps
 * a last call asks for T_STOP itself: OMSimulator's clock lags by its rounding, and it trims
 * that step to the stop time.
 *
 * OUT.csv: the initial state and one row per step, then one after the last call if it succeeded:
 * t (oms_getTime), the arm's q1..3, qd1..3, y1, y2. stdout: the model's fixed step size,
 * "final_step status=<oms status> time=<t>" for the last call, "steps=<n>", and every message
 * OMSimulator logged as "message <level>: <text>" (also on stderr as they come). Exit status 0
 * when every call before the last returned oms_status_ok (the last one is reported, and the
 * checking script decides), 1 otherwise, 2 for bad arguments. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "OMSimulator/OMSimulator.h"

static char cref_buf[512];
/* the full name of a variable of the root system: <model>.<system>.<component>.<var> */
static const char *cref(const char *prefix, const char *var) {
    snprintf(cref_buf, sizeof cref_buf, "%s.%s", prefix, var);
    return cref_buf;
}

static const char *arm_outputs[] = {"q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]", "y[1]", "y[2]"};

static void write_row(FILE *out, const char *model, const char *arm) {
    double t = NAN;
    oms_getTime(model, &t);
    fprintf(out, "%.17g", t);
    for (int i = 0; i < 8; i++) {
        double v = NAN;
        oms_getReal(cref(arm, arm_outputs[i]), &v);
        fprintf(out, ",%.17g", v);
    }
    fputc('\n', out);
}

static void on_message(oms_message_type_enu_t type, const char *message) {
    static const char *names[] = {"info", "warning", "error", "debug", "trace"};
    const char *n = (unsigned)type < sizeof names / sizeof *names ? names[type] : "?";
    fprintf(stderr, "oms %s: %s\n", n, message);
    printf("message %s: %s\n", n, message);
}

static int ok(oms_status_enu_t s, const char *what) {
    if (s == oms_status_ok)
        return 1;
    fprintf(stderr, "oms_loop: %s returned status %d\n", what, (int)s);
    return 0;
}

int main(int argc, char **argv) {
    const int hand = argc == 16 && !strcmp(argv[1], "hand");
    const int ssp = argc == 10 && !strcmp(argv[1], "ssp");
    if (!hand && !ssp) {
        fprintf(stderr, "usage: %s hand ALLOC.fmu ARM.fmu H T_SWITCH T_STOP Q0_1 Q0_2 Q0_3 YA1 YA2 "
                        "YB1 YB2 TMP OUT.csv\n       %s ssp SYSTEM.ssp H T_SWITCH T_STOP YB1 YB2 "
                        "TMP OUT.csv\n", argv[0], argv[0]);
        return 2;
    }
    int a = hand ? 4 : 3;
    const double h = atof(argv[a]), t_switch = atof(argv[a + 1]), t_stop = atof(argv[a + 2]);
    a += 3;
    double q0[3] = {0}, ya[2] = {0};
    if (hand) {
        for (int i = 0; i < 3; i++)
            q0[i] = atof(argv[a++]);
        ya[0] = atof(argv[a++]);
        ya[1] = atof(argv[a++]);
    }
    const double yb[2] = {atof(argv[a]), atof(argv[a + 1])};
    const char *tmp = argv[a + 2], *out_path = argv[a + 3];

    oms_setLoggingCallback(on_message);
    if (!ok(oms_setTempDirectory(tmp), "oms_setTempDirectory"))
        return 1;

    /* model and root system names: the SSP's own, or ours */
    char model[256] = "PaperHand", sys[512] = "";
    if (hand) {
        snprintf(sys, sizeof sys, "%s.root", model);
        if (!ok(oms_newModel(model), "oms_newModel") ||
            !ok(oms_addSystem(sys, oms_system_wc), "oms_addSystem") ||
            !ok(oms_addSubModel(cref(sys, "EkfAllocator"), argv[2]), "oms_addSubModel(EkfAllocator)") ||
            !ok(oms_addSubModel(cref(sys, "PlanarArm"), argv[3]), "oms_addSubModel(PlanarArm)"))
            return 1;
        static const char *fb[] = {"q[1]", "q[2]", "q[3]", "qd[1]", "qd[2]", "qd[3]"};
        static const char *cmd[] = {"tau[1]", "tau[2]", "tau[3]"};
        char from[600], to[600];
        for (int i = 0; i < 6; i++) {
            snprintf(from, sizeof from, "%s.PlanarArm.%s", sys, fb[i]);
            snprintf(to, sizeof to, "%s.EkfAllocator.%s", sys, fb[i]);
            if (!ok(oms_addConnection(from, to, false), "oms_addConnection"))
                return 1;
        }
        for (int i = 0; i < 3; i++) {
            snprintf(from, sizeof from, "%s.EkfAllocator.%s", sys, cmd[i]);
            snprintf(to, sizeof to, "%s.PlanarArm.%s", sys, cmd[i]);
            if (!ok(oms_addConnection(from, to, false), "oms_addConnection"))
                return 1;
        }
        if (!ok(oms_setSolver(sys, oms_solver_wc_ma), "oms_setSolver(oms-ma)") ||
            !ok(oms_setFixedStepSize(sys, h), "oms_setFixedStepSize"))
            return 1;
    } else {
        char *name = NULL;
        if (!ok(oms_importFile(argv[2], &name), "oms_importFile")) {
            printf("import failed\n");
            return 1;
        }
        snprintf(model, sizeof model, "%s", name);
        char *listing = NULL;
        /* the root system is the model's only system; its name is the SSD's */
        if (ok(oms_list(model, &listing), "oms_list") && listing) {
            const char *p = strstr(listing, "<ssd:System name=\"");
            if (p) {
                p += strlen("<ssd:System name=\"");
                const char *e = strchr(p, '"');
                snprintf(sys, sizeof sys, "%s.%.*s", model, (int)(e - p), p);
            }
            oms_freeMemory(listing);
        }
        if (!sys[0]) {
            fprintf(stderr, "oms_loop: no system in the imported model %s\n", model);
            return 1;
        }
        printf("imported model %s, system %s\n", model, sys);
    }
    char alloc[600], arm[600];
    snprintf(alloc, sizeof alloc, "%s.EkfAllocator", sys);
    snprintf(arm, sizeof arm, "%s.PlanarArm", sys);
    double step = NAN;
    oms_getFixedStepSize(sys, &step);
    printf("fixed step size %.17g\n", step);
    if (!ok(oms_setResultFile(model, "", 0), "oms_setResultFile") ||
        !ok(oms_setStopTime(model, t_stop), "oms_setStopTime") ||
        !ok(oms_instantiate(model), "oms_instantiate"))
        return 1;
    if (hand) {
        static const char *q0n[] = {"q0[1]", "q0[2]", "q0[3]"};
        for (int i = 0; i < 3; i++)
            if (!ok(oms_setReal(cref(arm, q0n[i]), q0[i]), "oms_setReal(q0)"))
                return 1;
        if (!ok(oms_setReal(cref(alloc, "y_ref[1]"), ya[0]), "oms_setReal(y_ref[1])") ||
            !ok(oms_setReal(cref(alloc, "y_ref[2]"), ya[1]), "oms_setReal(y_ref[2])"))
            return 1;
    }
    if (!ok(oms_initialize(model), "oms_initialize"))
        return 1;

    FILE *out = fopen(out_path, "w");
    if (!out) {
        perror(out_path);
        return 2;
    }
    fprintf(out, "t,q1,q2,q3,qd1,qd2,qd3,y1,y2\n");
    int rc = 0;
    const long n = lround(t_stop / h), k_switch = lround(t_switch / h);
    long steps = 0;
    for (long k = 0; k <= n; k++) {
        write_row(out, model, arm);
        if (k == n)
            break;
        if (k == k_switch &&
            (!ok(oms_setReal(cref(alloc, "y_ref[1]"), yb[0]), "oms_setReal(y_ref[1])") ||
             !ok(oms_setReal(cref(alloc, "y_ref[2]"), yb[1]), "oms_setReal(y_ref[2])"))) {
            rc = 1;
            break;
        }
        /* OMSimulator's clock after k steps is k H up to rounding: asking for (k + 1/2) H makes
         * it take exactly one step */
        const double until = ((double)k + 0.5) * h;
        if (!ok(oms_stepUntil(model, until), "oms_stepUntil")) {
            fprintf(stderr, "oms_loop: at step %ld, oms_stepUntil(%.17g)\n", k, until);
            rc = 1;
            break;
        }
        steps++;
    }
    if (rc == 0) {
        /* the rest up to the stop time (a fraction of H, as OMSimulator's clock lags): its last
         * step is trimmed to the stop time */
        double t = NAN;
        const oms_status_enu_t s = oms_stepUntil(model, t_stop);
        oms_getTime(model, &t);
        printf("final_step status=%d time=%.17g\n", (int)s, t);
        if (s == oms_status_ok)
            write_row(out, model, arm);
    }
    printf("steps=%ld\n", steps);
    fclose(out);
    oms_terminate(model);
    oms_delete(model);
    return rc;
}
