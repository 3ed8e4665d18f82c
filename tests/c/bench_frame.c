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
#include "bench_fmu.h"
#include "bench_planar.h"

/* Both sides: the planar sample's numbers (first), the FMU's instance, time and value
 * references. */
struct sides {
    struct planar p;
    fmi2Component c;
    double h, t;
    fmi2ValueReference vr_y[2], vr_q[3], vr_qd[3], out_vr[6];
};

static void fmu_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    for (long k = 0; k < steps; k++) {
        CHECK(F.SetReal(s->c, s->vr_y, 2, s->p.in));
        CHECK(F.SetReal(s->c, s->vr_q, 3, s->p.in + 2));
        CHECK(F.SetReal(s->c, s->vr_qd, 3, s->p.in + 5));
        CHECK(F.DoStep(s->c, s->t, s->h, fmi2True));
        CHECK(F.GetReal(s->c, s->out_vr, 6, s->p.out));
        s->t += s->h;
    }
}

int main(int argc, char **argv) {
    struct bench_args args;
    struct sides s = {0};
    planar_init(&s.p);
    parse_args(argc, argv, 0, BENCH_USAGE " [steps per batch] [batches]", 20000, 15,
               BENCH_MAX_BATCHES, &args);
    s.c = open_instance(args.path, args.guid, "");
    s.h = args.h;
    s.vr_y[0] = args.in0;
    s.vr_y[1] = args.in0 + 1;
    for (int i = 0; i < 3; i++) {
        s.vr_q[i] = args.in0 + 2 + (fmi2ValueReference)i;
        s.vr_qd[i] = args.in0 + 5 + (fmi2ValueReference)i;
    }
    for (int i = 0; i < 6; i++) s.out_vr[i] = args.out0 + (fmi2ValueReference)i;
    planar_run("bench_frame", &s.p, fmu_batch, &args,
               "EkfAllocator FMU (3 fmi2SetReal, fmi2DoStep, fmi2GetReal)");
    CHECK(F.Terminate(s.c));
    F.FreeInstance(s.c);
    return 0;
}
