/* The cost of the FMI frame, measured as a C master pays it: in one process, one allocator sample
 * through the packaged EkfAllocator FMU (three fmi2SetReal: y_ref[1..2], q[1..3], qd[1..3]; one
 * fmi2DoStep; one fmi2GetReal of tau[1..3], dq[1..3]) against the same sample through the native
 * C API (eka_allocator_step with the paper's defaults), in batches alternated between the two, so
 * that the machine's drifts of speed fall on both alike.
 *
 *   bench_frame <EkfAllocator.so> <GUID> <vr of y_ref[1]> <vr of tau[1]> [step size, 1e-3]
 *               [steps per batch, 20000] [batches per side, 15]
 *
 * (make bench-frame passes the GUID, the value references and the step size of the FMU's
 * modelDescription.xml, as make bench-step does.) Both allocators start from their defaults and
 * get the same inputs at every sample, so they compute the same numbers: after every batch the
 * outputs of the two must be equal bit for bit, else the program stops with status 1 (it would
 * be timing two different computations). Prints each side's median thread CPU time per sample
 * over its batches, in ns, and their ratio, as "frame_ratio <FMU / native>". Never a test: it
 * measures, it asserts nothing about speed. */
#define _POSIX_C_SOURCE 200809L
#include "bench_alternate.h"
#include "ekf_allocator.h"

/* Both sides: the FMU's instance, value references and outputs, the native allocator and its
 * outputs, the inputs they share. */
struct sides {
    fmi2Component c;
    double h, t;
    fmi2ValueReference vr_y[2], vr_q[3], vr_qd[3], out_vr[6];
    fmi2Real out[6];
    EkaAllocator *a;
    double tau[3], dq[3];
    fmi2Real y_ref[2], q[3], qd[3];
};

static void fmu_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    for (long k = 0; k < steps; k++) {
        CHECK(F.SetReal(s->c, s->vr_y, 2, s->y_ref));
        CHECK(F.SetReal(s->c, s->vr_q, 3, s->q));
        CHECK(F.SetReal(s->c, s->vr_qd, 3, s->qd));
        CHECK(F.DoStep(s->c, s->t, s->h, fmi2True));
        CHECK(F.GetReal(s->c, s->out_vr, 6, s->out));
        s->t += s->h;
    }
}

static void native_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    for (long k = 0; k < steps; k++)
        CHECK(eka_allocator_step(s->a, s->q, s->qd, 3, s->y_ref[0], s->y_ref[1], s->tau, s->dq));
}

static int same(const void *ctx) {
    const struct sides *s = ctx;
    return !memcmp(s->out, s->tau, sizeof s->tau) && !memcmp(s->out + 3, s->dq, sizeof s->dq);
}

int main(int argc, char **argv) {
    struct bench_args args;
    /* The joints hold a configuration away from any singularity, the target 0.3 m away (the
     * inputs of bench_step.c). */
    struct sides s = {.y_ref = {0.55, 0.65},
                      .q = {0.3, 0.3 + 0.7 * 0.963558, 0.3 + 0.7 * 0.515501},
                      .qd = {0, 0, 0}};
    s.c = bench_open(argc, argv, "[steps per batch] [batches]", 20000, 15, BENCH_MAX_BATCHES, "",
                     &args);
    s.h = args.h;
    EkaConfig cfg;
    CHECK(eka_config_default(&cfg, sizeof cfg));
    CHECK(eka_allocator_new(&cfg, &s.a));
    s.vr_y[0] = args.in0;
    s.vr_y[1] = args.in0 + 1;
    for (int i = 0; i < 3; i++) {
        s.vr_q[i] = args.in0 + 2 + (fmi2ValueReference)i;
        s.vr_qd[i] = args.in0 + 5 + (fmi2ValueReference)i;
    }
    for (int i = 0; i < 6; i++) s.out_vr[i] = args.out0 + (fmi2ValueReference)i;
    bench_alternate("bench_frame", &s, fmu_batch, native_batch, same, args.steps, args.reps,
                    "EkfAllocator FMU (3 fmi2SetReal, fmi2DoStep, fmi2GetReal)",
                    "native eka_allocator_step");
    CHECK(F.Terminate(s.c));
    F.FreeInstance(s.c);
    eka_allocator_free(s.a);
    return 0;
}
