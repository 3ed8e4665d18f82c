/* What the frame benchmarks bench_frame.c, bench_frame_robot.c (FMI 2.0) and bench_frame3.c
 * (FMI 3.0) share: batches of samples alternated between an FMU and the native C API in one
 * process, so that the machine's drifts of speed fall on both alike, timed in the thread's CPU
 * time, the two sides' outputs compared after every batch. Each program includes it once, beside
 * bench_fmu.h or bench_fmu3.h. */
#ifndef BENCH_ALTERNATE_H
#define BENCH_ALTERNATE_H

#include "bench_common.h"

/* The most batches a side runs. */
#define BENCH_MAX_BATCHES 999

/* `steps` samples of one side, its state (inputs, outputs, instance) at `ctx`. */
typedef void bench_batch(void *ctx, long steps);

/* One warm-up batch of each side first, not counted, then `batches` (at most BENCH_MAX_BATCHES)
 * of each, the FMU's first in every pair. After every batch `same(ctx)` must hold (both sides'
 * last outputs equal bit for bit), else exits with status 1 naming `prog`: it would be timing two
 * different computations. Prints each side's median thread CPU time per sample over its batches,
 * in ns, with the range of its batches, under the labels `fmu` and `native`, and their ratio, as
 * "frame_ratio <FMU / native>". */
static void bench_alternate(const char *prog, void *ctx, bench_batch *fmu_batch,
                            bench_batch *native_batch, int (*same)(const void *ctx), long steps,
                            int batches, const char *fmu, const char *native) {
    static double fmu_ns[BENCH_MAX_BATCHES], native_ns[BENCH_MAX_BATCHES];
    for (int b = -1; b < batches; b++) {
        double t0 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        fmu_batch(ctx, steps);
        double t1 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        native_batch(ctx, steps);
        double t2 = clock_s(CLOCK_THREAD_CPUTIME_ID);
        if (!same(ctx)) {
            fprintf(stderr, "%s: the FMU and the native API computed different numbers after "
                            "batch %d\n", prog, b + 1);
            exit(1);
        }
        if (b >= 0) {
            fmu_ns[b] = (t1 - t0) / (double)steps * 1e9;
            native_ns[b] = (t2 - t1) / (double)steps * 1e9;
        }
    }
    qsort(fmu_ns, (size_t)batches, sizeof fmu_ns[0], cmp);
    qsort(native_ns, (size_t)batches, sizeof native_ns[0], cmp);
    double f = fmu_ns[batches / 2], n = native_ns[batches / 2];
    int w = (int)(strlen(fmu) > strlen(native) ? strlen(fmu) : strlen(native)) + 1;
    char label[256];
    printf("%d alternated batches of %ld samples each, median thread CPU time per sample:\n",
           batches, steps);
    snprintf(label, sizeof label, "%s:", fmu);
    printf("  %-*s %.0f ns (batches %.0f-%.0f)\n", w, label, f, fmu_ns[0], fmu_ns[batches - 1]);
    snprintf(label, sizeof label, "%s:", native);
    printf("  %-*s %.0f ns (batches %.0f-%.0f)\n", w, label, n, native_ns[0],
           native_ns[batches - 1]);
    printf("frame_ratio %.3f\n", f / n);
}

#endif
