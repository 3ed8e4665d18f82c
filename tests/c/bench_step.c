/* The cost of one allocator step through the FMI 2.0 C ABI, as a C master pays it: one
 * fmi2SetReal of the inputs (y_ref[1..2], q[1..3], qd[1..3]), one fmi2DoStep and one fmi2GetReal
 * of the outputs (tau[1..3], dq[1..3]), in a loop over the packaged FMU's shared library (dlopen).
 *
 *   bench_step <EkfAllocator.so> <GUID> <vr of y_ref[1]> <vr of tau[1]> [step size, 1e-3]
 *              [steps per run, 200000] [runs, 3]
 *
 * (make bench-step passes the GUID, the two value references and the step size of the FMU's
 * modelDescription.xml: y_ref, q, qd are consecutive from y_ref[1], and tau, dq from tau[1].)
 *
 * Prints the median over the runs of the thread's CPU time per step, in µs, as
 * "fmu_step_us <median>" on its own line (make bench reads it), and every run with its wall-clock
 * time too (which, on a loaded machine, also counts the other processes' turns). Compiled against
 * the standard's headers (FMI_HEADERS, from fmpy; see the Makefile), with bench_fmu.h. Exit
 * status 1 if any call does not return fmi2OK. Never a test: it measures, it asserts nothing about speed. */
#define _POSIX_C_SOURCE 200809L
#include "bench_fmu.h"

int main(int argc, char **argv) {
    struct bench_args args;
    parse_args(argc, argv, 0, BENCH_USAGE " [steps] [runs]", 200000, 3, 99, &args);
    fmi2Component c = open_instance(args.path, args.guid, "");
    const int runs = args.reps;

    /* y_ref[1..2], q[1..3], qd[1..3]; tau[1..3], dq[1..3] (consecutive value references).
     * The joints hold a configuration away from any singularity, the target 0.3 m away. */
    fmi2ValueReference in_vr[8], out_vr[6];
    for (int i = 0; i < 8; i++) in_vr[i] = args.in0 + (fmi2ValueReference)i;
    for (int i = 0; i < 6; i++) out_vr[i] = args.out0 + (fmi2ValueReference)i;
    fmi2Real in[8] = {0.55, 0.65, 0.3, 0.3 + 0.7 * 0.963558, 0.3 + 0.7 * 0.515501, 0, 0, 0};
    fmi2Real out[6];
    double t = 0.0, sink = 0.0;
    double per_step[99], wall[99];
    long warm = args.steps / 10;
    for (int r = -1; r < runs; r++) {
        long n = r < 0 ? warm : args.steps;
        double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID), w0 = clock_s(CLOCK_MONOTONIC);
        for (long k = 0; k < n; k++) {
            CHECK(F.SetReal(c, in_vr, 8, in));
            CHECK(F.DoStep(c, t, args.h, fmi2True));
            CHECK(F.GetReal(c, out_vr, 6, out));
            t += args.h;
            sink += out[0];
        }
        double dt = clock_s(CLOCK_THREAD_CPUTIME_ID) - t0, dw = clock_s(CLOCK_MONOTONIC) - w0;
        if (r >= 0) {
            per_step[r] = dt / (double)n * 1e6;
            wall[r] = dw / (double)n * 1e6;
        }
    }
    CHECK(F.Terminate(c));
    F.FreeInstance(c);

    for (int r = 0; r < runs; r++)
        printf("run %d: %.3f us/step CPU time (%.3f wall clock)\n", r + 1, per_step[r], wall[r]);
    qsort(per_step, (size_t)runs, sizeof per_step[0], cmp);
    printf("(checksum %g)\n", sink);
    printf("fmu_step_us %.3f\n", per_step[runs / 2]);
    return 0;
}
