/* What the planar frame benchmarks bench_frame.c (FMI 2.0) and bench_frame3.c (FMI 3.0) share:
 * their inputs, the native side (eka_allocator_step with eka_config_default's defaults, the
 * paper's), the comparison of both sides' outputs and the run of bench_alternate.h. Each program
 * includes it once. */
#ifndef BENCH_PLANAR_H
#define BENCH_PLANAR_H

#include "bench_alternate.h"
#include "ekf_allocator.h"

/* A planar sample's numbers: the inputs both sides get, in the order y_ref[1..2], q[1..3],
 * qd[1..3]; the FMU's outputs tau[1..3], dq[1..3]; the native allocator and its outputs. The
 * first member of each program's state, the `ctx` of bench_alternate. */
struct planar {
    double in[8], out[6];
    EkaAllocator *a;
    double tau[3], dq[3];
};

/* `p`'s inputs: the joints hold a configuration away from any singularity, the target 0.3 m away
 * (the inputs of bench_step.c); and its native allocator, with eka_config_default's defaults. */
static void planar_init(struct planar *p) {
    const double in[8] = {0.55, 0.65, 0.3, 0.3 + 0.7 * 0.963558, 0.3 + 0.7 * 0.515501, 0, 0, 0};
    memcpy(p->in, in, sizeof in);
    EkaConfig cfg;
    CHECK(eka_config_default(&cfg, sizeof cfg));
    CHECK(eka_allocator_new(&cfg, &p->a));
}

static void native_batch(void *ctx, long steps) {
    struct planar *p = ctx;
    for (long k = 0; k < steps; k++)
        CHECK(eka_allocator_step(p->a, p->in + 2, p->in + 5, 3, p->in[0], p->in[1], p->tau,
                                 p->dq));
}

static int same(const void *ctx) {
    const struct planar *p = ctx;
    return !memcmp(p->out, p->tau, sizeof p->tau) && !memcmp(p->out + 3, p->dq, sizeof p->dq);
}

/* bench_alternate of `fmu_batch` (labelled `fmu`) against eka_allocator_step, with `args`'
 * batches, on the program's state whose first member is `p`; then `p`'s native allocator freed. */
static void planar_run(const char *prog, struct planar *p, bench_batch *fmu_batch,
                       const struct bench_args *args, const char *fmu) {
    bench_alternate(prog, p, fmu_batch, native_batch, same, args->steps, args->reps, fmu,
                    "native eka_allocator_step");
    eka_allocator_free(p->a);
}

#endif
