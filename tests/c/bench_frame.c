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
#include "ekf_allocator.h"

int main(int argc, char **argv) {
    struct bench_args args;
    fmi2Component c = bench_open(argc, argv, "[steps per batch] [batches]", 20000, 15, 999, &args);
    const fmi2ValueReference in0 = args.in0;
    const long steps = args.steps;
    const int batches = args.reps;
    EkaConfig cfg;
    CHECK(eka_config_default(&cfg, sizeof cfg));
    EkaAllocator *a = NULL;
    CHECK(eka_allocator_new(&cfg, &a));

    /* The joints hold a configuration away from any singularity, the target 0.3 m away (the
     * inputs of bench_step.c). */
    const fmi2Real y_ref[2] = {0.55, 0.65};
    const fmi2Real q[3] = {0.3, 0.3 + 0.7 * 0.963558, 0.3 + 0.7 * 0.515501};
    const fmi2Real qd[3] = {0, 0, 0};
    fmi2ValueReference vr_y[2] = {in0, in0 + 1}, vr_q[3], vr_qd[3], out_vr[6];
    for (int i = 0; i < 3; i++) {
        vr_q[i] = in0 + 2 + (fmi2ValueReference)i;
        vr_qd[i] = in0 + 5 + (fmi2ValueReference)i;
    }
    for (int i = 0; i < 6; i++) out_vr[i] = args.out0 + (fmi2ValueReference)i;
    fmi2Real out[6];
    double tau[3], dq[3], t = 0.0;
    double fmu_ns[999], native_ns[999];
    for (int b = -1; b < batches; b++) {
        /* A warm-up batch of each side first, not counted. */
        double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (long k = 0; k < steps; k++) {
            CHECK(F.SetReal(c, vr_y, 2, y_ref));
            CHECK(F.SetReal(c, vr_q, 3, q));
            CHECK(F.SetReal(c, vr_qd, 3, qd));
            CHECK(F.DoStep(c, t, args.h, fmi2True));
            CHECK(F.GetReal(c, out_vr, 6, out));
            t += args.h;
        }
        double t1 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        for (long k = 0; k < steps; k++)
            CHECK(eka_allocator_step(a, q, qd, 3, y_ref[0], y_ref[1], tau, dq));
        double t2 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        if (memcmp(out, tau, sizeof tau) != 0 || memcmp(out + 3, dq, sizeof dq) != 0) {
            fprintf(stderr, "bench_frame: the FMU and the native API computed different "
                            "numbers after batch %d\n", b + 1);
            return 1;
        }
        if (b >= 0) {
            fmu_ns[b] = (t1 - t0) / (double)steps * 1e9;
            native_ns[b] = (t2 - t1) / (double)steps * 1e9;
        }
    }
    CHECK(F.Terminate(c));
    F.FreeInstance(c);
    eka_allocator_free(a);

    qsort(fmu_ns, (size_t)batches, sizeof fmu_ns[0], cmp);
    qsort(native_ns, (size_t)batches, sizeof native_ns[0], cmp);
    double f = fmu_ns[batches / 2], n = native_ns[batches / 2];
    printf("%d alternated batches of %ld samples each, median thread CPU time per sample:\n",
           batches, steps);
    printf("  EkfAllocator FMU (3 fmi2SetReal, fmi2DoStep, fmi2GetReal): %.0f ns "
           "(batches %.0f-%.0f)\n", f, fmu_ns[0], fmu_ns[batches - 1]);
    printf("  native eka_allocator_step:                                %.0f ns "
           "(batches %.0f-%.0f)\n", n, native_ns[0], native_ns[batches - 1]);
    printf("frame_ratio %.3f\n", f / n);
    return 0;
}
