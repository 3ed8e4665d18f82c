/* The cost of the FMI 3.0 frame, measured as bench_frame.c measures FMI 2.0's: in one process,
 * one allocator sample through the packaged FMI 3.0 EkfAllocator FMU (one fmi3SetFloat64 of its
 * three input arrays y_ref[2], q[3], qd[3]; one fmi3DoStep; one fmi3GetFloat64 of its output
 * arrays tau[3], dq[3]) against the same sample through the native C API (eka_allocator_step
 * with eka_config_default's defaults, the paper's), in batches alternated between the two, so
 * that the machine's drifts of speed fall on both alike.
 *
 *   bench_frame3 <vr of q> <vr of qd> <vr of dq> <EkfAllocator.so> <instantiationToken>
 *                <vr of y_ref> <vr of tau> [step size, 1e-3] [steps per batch, 20000]
 *                [batches per side, 15]
 *
 * (make bench-step passes the value references, the token and the step size of the FMU's
 * modelDescription.xml; in FMI 3.0 an array has one value reference. Like bench_frame.c it reads
 * tau and dq, not w, which eka_allocator_step does not return.) Both allocators start from their
 * defaults and get bench_frame.c's inputs (bench_planar.h) at every sample, so they compute the
 * same numbers: after every batch the outputs of the two must be equal bit for bit, else the
 * program stops with status 1 (it would be timing two different computations); so does a
 * fmi3DoStep that asks for event handling or termination, or returns early. Prints each side's
 * median thread CPU time per sample over its batches, in ns, and their ratio, as
 * "frame_ratio <FMU / native>". Never a test: it measures, it asserts nothing about speed. */
#define _POSIX_C_SOURCE 200809L
#include "bench_fmu3.h"
#include "bench_planar.h"

#define FRAME3_ARGS 3 /* the arguments before bench_frame.c's: the value references of q, qd, dq */
#define USAGE                                                                                    \
    "<vr of q> <vr of qd> <vr of dq> <EkfAllocator.so> <instantiationToken> <vr of y_ref> "      \
    "<vr of tau> [step size] [steps per batch] [batches]"

/* Both sides: the planar sample's numbers (first; its inputs in fmi3SetFloat64's order), the
 * FMU's instance, time and value references. */
struct sides {
    struct planar p;
    fmi3Instance c;
    double h, t;
    fmi3ValueReference in_vr[3], out_vr[2];
};

static void fmu_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    for (long k = 0; k < steps; k++) {
        CHECK(F.SetFloat64(s->c, s->in_vr, 3, s->p.in, 8));
        CHECK(F.DoStep(s->c, s->t, s->h, fmi3True, &event, &terminate, &early, &last));
        if (event || terminate || early) {
            fprintf(stderr, "fmi3DoStep at t = %g: event %d, terminate %d, early %d\n", s->t,
                    event, terminate, early);
            exit(1);
        }
        CHECK(F.GetFloat64(s->c, s->out_vr, 2, s->p.out, 6));
        s->t += s->h;
    }
}

int main(int argc, char **argv) {
    struct bench_args args;
    parse_args(argc, argv, FRAME3_ARGS, USAGE, 20000, 15, BENCH_MAX_BATCHES, &args);
    fmi3ValueReference vr[FRAME3_ARGS];
    for (int i = 0; i < FRAME3_ARGS; i++)
        vr[i] = (fmi3ValueReference)strtoul(argv[1 + i], NULL, 10);
    struct sides s = {.h = args.h,
                      .in_vr = {(fmi3ValueReference)args.in0, vr[0], vr[1]},
                      .out_vr = {(fmi3ValueReference)args.out0, vr[2]}};
    planar_init(&s.p);
    s.c = open_instance3(args.path, args.guid);
    planar_run("bench_frame3", &s.p, fmu_batch, &args,
               "EkfAllocator FMI 3.0 FMU (fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64)");
    CHECK(F.Terminate(s.c));
    F.FreeInstance(s.c);
    return 0;
}
