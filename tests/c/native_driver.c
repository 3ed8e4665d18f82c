/* Drives the native C API of include/ekf_allocator.h (the eka_* functions) as a C host would,
 * linked to the crate's shared library: defaults and names, closed loops of the paper's arm for
 * every method, every refusal and its message through eka_last_error (out-of-range values stored
 * in the enum-typed fields of EkaConfig included), and that a refused step or a reset leaves the
 * allocator exactly where it should.
 *
 * The plant is the ideal velocity loop of the crate's scenario (Plant::Kinematic): every
 * commanded increment is applied exactly, q += dq, qd = dq / Ts.
 *
 * Also compiled as C++ (make test-c-native) to prove the header is C++-clean, so it keeps to the
 * common subset of C99 and C++17. Ends with the line "N passed, M failed"; exit status 1 if
 * anything failed. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ekf_allocator.h"
#include "eka_check.h"

static void forward(const EkaConfig *c, const double *q, double y[2]) {
    double theta = 0.0;
    unsigned i;
    y[0] = y[1] = 0.0;
    for (i = 0; i < c->n_joints; i++) {
        theta += q[i];
        y[0] += c->lengths[i] * cos(theta);
        y[1] += c->lengths[i] * sin(theta);
    }
}

static int all_finite(const double *x, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static EkaAllocator *make(const EkaConfig *c) {
    EkaAllocator *a = NULL;
    CHECK_OK(eka_allocator_new(c, &a));
    CHECK(a != NULL, "eka_allocator_new gave NULL");
    return a;
}

static void defaults_and_names(void) {
    EkaConfig c;
    int m;
    CHECK_OK(eka_config_default(&c, sizeof c));
    CHECK(c.method == EKA_METHOD_EKF2, "method %d", (int)c.method);
    CHECK(c.n_joints == 3, "n_joints %u", (unsigned)c.n_joints);
    CHECK(c.lengths[0] == 0.4 && c.lengths[1] == 0.4 && c.lengths[2] == 0.4 && c.lengths[3] == 0.0,
          "lengths %g %g %g %g", c.lengths[0], c.lengths[1], c.lengths[2], c.lengths[3]);
    CHECK(c.ts > 0.0 && c.kw > 0.0 && c.qd_sat > 0.0 && c.w_sat > 0.0, "ts %g kw %g", c.ts, c.kw);
    CHECK(strcmp(eka_method_name(EKA_METHOD_EKF2), "ekf2") == 0, "%s",
          eka_method_name(EKA_METHOD_EKF2));
    CHECK(strcmp(eka_method_name(EKA_METHOD_PSEUDO_INVERSE), "pinv") == 0, "%s",
          eka_method_name(EKA_METHOD_PSEUDO_INVERSE));
    /* The codes are an enum with a fixed 32-bit type (int32_t in C before C23): any value
     * converts to it, an unknown one is not named. */
    CHECK(sizeof(EkaMethod) == 4 && sizeof(EkaNullSpace) == 4 && sizeof(EkaWSaturation) == 4,
          "enum sizes %zu %zu %zu", sizeof(EkaMethod), sizeof(EkaNullSpace),
          sizeof(EkaWSaturation));
    for (m = EKA_METHOD_EKF2; m <= EKA_METHOD_NULL_SPACE_GRADIENT; m++)
        CHECK(eka_method_name((EkaMethod)m) != NULL, "method %d has no name", m);
    CHECK(eka_method_name((EkaMethod)(EKA_METHOD_NULL_SPACE_GRADIENT + 1)) == NULL,
          "unknown code named");
    CHECK(eka_method_name((EkaMethod)-1) == NULL, "unknown code named");
    CHECK(strcmp(eka_status_name(EKA_OK), "EKA_OK") == 0, "EKA_OK");
    CHECK(strcmp(eka_status_name(EKA_INVALID_INPUT), "EKA_INVALID_INPUT") == 0, "INVALID_INPUT");
    CHECK(strcmp(eka_status_name(EKA_PANIC), "EKA_PANIC") == 0, "PANIC");
    CHECK(eka_status_name(99) == NULL, "status 99 named");
    CHECK(EKA_OK == 0 && EKA_NULL_POINTER == 1 && EKA_INVALID_CONFIG == 2 &&
              EKA_INVALID_INPUT == 3 && EKA_PANIC == 4,
          "discriminants");
}

/* `seconds` of closed loop towards `target` from `q0`; returns the final distance to the
 * target (m), or -1 on a failed step. */
static double closed_loop(const EkaConfig *c, const double *q0, const double target[2],
                          double seconds) {
    EkaAllocator *a = make(c);
    double q[EKA_MAX_JOINTS], qd[EKA_MAX_JOINTS], tau[EKA_MAX_JOINTS], dq[EKA_MAX_JOINTS];
    double y[2], bound = c->qd_sat * c->ts * (1.0 + 1e-12), worst = 0.0;
    size_t n = c->n_joints, i;
    long k, steps = (long)(seconds / c->ts + 0.5);
    int ok = 1;
    if (!a) return -1.0;
    CHECK(eka_allocator_n_joints(a) == n, "n_joints %zu", eka_allocator_n_joints(a));
    memcpy(q, q0, n * sizeof q[0]);
    memset(qd, 0, sizeof qd);
    for (k = 0; k < steps && ok; k++) {
        EkaStatus st = eka_allocator_step(a, q, qd, n, target[0], target[1], tau, dq);
        if (st != EKA_OK || !all_finite(tau, n) || !all_finite(dq, n)) {
            CHECK(0, "%s at sample %ld: %s", eka_method_name(c->method), k,
                  st == EKA_OK ? "non-finite output" : last_error());
            ok = 0;
        }
        for (i = 0; i < n; i++) {
            if (fabs(dq[i]) > worst) worst = fabs(dq[i]);
            q[i] += dq[i];
            qd[i] = dq[i] / c->ts;
        }
    }
    if (ok) CHECK(1, "loop");
    CHECK(worst <= bound, "%s: |dq| reached %g > %g", eka_method_name(c->method), worst, bound);
    eka_allocator_free(a);
    forward(c, q, y);
    return ok ? hypot(y[0] - target[0], y[1] - target[1]) : -1.0;
}

static void closed_loops(void) {
    EkaConfig c;
    const double q0[3] = {0.3, 0.6, 0.9}, target[2] = {0.5, 0.6};
    const double folded[3] = {0.0, 3.14159265358979323846, 3.14159265358979323846};
    const double reach[2] = {-1.2, 0.0};
    double q7[7] = {0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7};
    const double target7[2] = {1.0, 1.2};
    int m;
    double e;
    eka_config_default(&c, sizeof c);
    for (m = EKA_METHOD_EKF2; m <= EKA_METHOD_NULL_SPACE_GRADIENT; m++) {
        c.method = (EkaMethod)m;
        e = closed_loop(&c, q0, target, 2.0);
        printf("  %-18s 2 s to (0.5, 0.6): error %.3g m\n", eka_method_name(c.method), e);
        CHECK(e >= 0.0 && e < 1e-4, "%s: final error %g m", eka_method_name(c.method), e);
    }
    /* The paper's case: folded at (0, pi, pi), 1.6 m from the target at the singular full
     * reach, which is approached asymptotically (about 1.5 mm left after 8 s). */
    c.method = EKA_METHOD_EKF2;
    e = closed_loop(&c, folded, reach, 8.0);
    printf("  ekf2               8 s from folded to (-1.2, 0): error %.3g m\n", e);
    CHECK(e >= 0.0 && e < 5e-3, "ekf2 from the folded start: final error %g m", e);
    /* More joints. */
    c.n_joints = 7;
    for (m = 0; m < 7; m++) c.lengths[m] = 0.3;
    e = closed_loop(&c, q7, target7, 2.0);
    printf("  ekf2, 7 joints     2 s to (1.0, 1.2): error %.3g m\n", e);
    CHECK(e >= 0.0 && e < 1e-4, "7 joints: final error %g m", e);
}

static void config_refusals(void) {
    EkaConfig c;
    EkaAllocator *a = (EkaAllocator *)&c; /* any non-NULL: must come back NULL */
    eka_config_default(&c, sizeof c);
    CHECK_REFUSED(eka_config_default(NULL, sizeof c), EKA_NULL_POINTER, "eka_config_default: out is NULL");
    /* A size other than this header's sizeof is refused, and nothing is written. */
    c.method = EKA_METHOD_DLS_ADAPTIVE;
    CHECK_REFUSED_NAMING(eka_config_default(&c, sizeof c - 8), EKA_INVALID_CONFIG,
                         "the caller's EkaConfig has");
    CHECK(c.method == EKA_METHOD_DLS_ADAPTIVE && c.struct_size == sizeof c,
          "a refused eka_config_default wrote");
    eka_config_default(&c, sizeof c);
    CHECK_REFUSED(eka_allocator_new(NULL, &a), EKA_NULL_POINTER, "eka_allocator_new: cfg is NULL");
    CHECK(a == NULL, "*out not NULLed on failure");
    CHECK_REFUSED(eka_allocator_new(&c, NULL), EKA_NULL_POINTER, "eka_allocator_new: out is NULL");

    c.r_sat = -1.0;
    CHECK_REFUSED_NAMING(eka_allocator_new(&c, &a), EKA_INVALID_CONFIG, "R_sat");
    CHECK(a == NULL, "*out not NULL on failure");
    eka_config_default(&c, sizeof c);
    c.n_joints = EKA_MAX_JOINTS + 1;
    CHECK_REFUSED_NAMING(eka_allocator_new(&c, &a), EKA_INVALID_CONFIG, "n_joints = 65");
    eka_config_default(&c, sizeof c);
    c.ts = NAN;
    CHECK_REFUSED_NAMING(eka_allocator_new(&c, &a), EKA_INVALID_CONFIG, "Ts");
    eka_config_default(&c, sizeof c);
    c.lengths[1] = 0.0;
    CHECK_REFUSED_NAMING(eka_allocator_new(&c, &a), EKA_INVALID_CONFIG, "lengths");
    CHECK(strncmp(last_error(), "eka_allocator_new: ", 19) == 0, "%s", last_error());
}

/* The enum-typed fields hold whatever int a C program stores in them: every value outside the
 * enum is refused with a message naming the field and the value, and no allocator is made. */
static void out_of_range_codes(void) {
    static const struct {
        int field; /* 0 method, 1 null_space, 2 w_saturation */
        int32_t value;
        const char *message;
    } cases[] = {
        {0, 7, "cfg: method = 7 is not an EKA_METHOD_* code (0 to 6)"},
        {0, 42, "cfg: method = 42 is not an EKA_METHOD_* code"},
        {0, -1, "cfg: method = -1 is not an EKA_METHOD_* code"},
        {0, INT32_MIN, "cfg: method = -2147483648 is not an EKA_METHOD_* code"},
        {0, INT32_MAX, "cfg: method = 2147483647 is not an EKA_METHOD_* code"},
        {1, 3, "cfg: null_space = 3 is not an EKA_NULL_SPACE_* code"},
        {1, -1, "cfg: null_space = -1 is not an EKA_NULL_SPACE_* code"},
        {1, INT32_MAX, "cfg: null_space = 2147483647 is not an EKA_NULL_SPACE_* code"},
        {2, 2, "cfg: w_saturation = 2 is not an EKA_W_SATURATION_* code"},
        {2, 9, "cfg: w_saturation = 9 is not an EKA_W_SATURATION_* code"},
        {2, INT32_MIN, "cfg: w_saturation = -2147483648 is not an EKA_W_SATURATION_* code"},
    };
    size_t i;
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        EkaConfig c;
        EkaAllocator *a = (EkaAllocator *)&c; /* any non-NULL: must come back NULL */
        eka_config_default(&c, sizeof c);
        switch (cases[i].field) {
        case 0: c.method = (EkaMethod)cases[i].value; break;
        case 1: c.null_space = (EkaNullSpace)cases[i].value; break;
        default: c.w_saturation = (EkaWSaturation)cases[i].value; break;
        }
        CHECK_REFUSED_NAMING(eka_allocator_new(&c, &a), EKA_INVALID_CONFIG, cases[i].message);
        CHECK(a == NULL, "*out not NULL after refusing %s", cases[i].message);
    }
    /* Every value inside the enums is accepted. */
    {
        EkaConfig c;
        EkaAllocator *a = NULL;
        eka_config_default(&c, sizeof c);
        c.null_space = EKA_NULL_SPACE_LITERAL_M;
        c.w_saturation = EKA_W_SATURATION_NORM;
        a = make(&c);
        eka_allocator_free(a);
        c.null_space = EKA_NULL_SPACE_ZERO;
        c.w_saturation = EKA_W_SATURATION_COMPONENTWISE;
        a = make(&c);
        eka_allocator_free(a);
    }
}

static void step_refusals(void) {
    EkaConfig c;
    EkaAllocator *a, *b;
    double q[3] = {0.3, 0.6, 0.9}, qd[3] = {0.1, -0.2, 0.05};
    double tau[3], dq[3], tau_b[3], dq_b[3], keep[3] = {-7.0, -7.0, -7.0};
    char small[8];
    size_t len;
    int k;
    eka_config_default(&c, sizeof c);
    a = make(&c);
    b = make(&c);
    if (!a || !b) return;
    for (k = 0; k < 10; k++) {
        CHECK_OK(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, dq));
        CHECK_OK(eka_allocator_step(b, q, qd, 3, 0.5, 0.6, tau_b, dq_b));
    }

    CHECK_REFUSED(eka_allocator_step(NULL, q, qd, 3, 0.5, 0.6, tau, dq), EKA_NULL_POINTER,
                  "eka_allocator_step: a is NULL");
    CHECK_REFUSED(eka_allocator_step(a, NULL, qd, 3, 0.5, 0.6, tau, dq), EKA_NULL_POINTER,
                  "eka_allocator_step: q is NULL");
    CHECK_REFUSED(eka_allocator_step(a, q, NULL, 3, 0.5, 0.6, tau, dq), EKA_NULL_POINTER,
                  "eka_allocator_step: qd is NULL");
    CHECK_REFUSED(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, NULL, dq), EKA_NULL_POINTER,
                  "eka_allocator_step: tau_out is NULL");
    memcpy(tau, keep, sizeof tau);
    memcpy(dq, keep, sizeof dq);
    CHECK_REFUSED(eka_allocator_step(a, q, qd, 2, 0.5, 0.6, tau, dq), EKA_INVALID_INPUT,
                  "eka_allocator_step: n = 2, but the allocator has 3 joints");
    q[2] = NAN;
    CHECK_REFUSED(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, dq), EKA_INVALID_INPUT,
                  "eka_allocator_step: q[2] is NaN (inputs must be finite)");
    q[2] = 0.9;
    qd[0] = -INFINITY;
    CHECK_REFUSED(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, dq), EKA_INVALID_INPUT,
                  "eka_allocator_step: qd[0] is -inf (inputs must be finite)");
    qd[0] = 0.1;
    CHECK_REFUSED(eka_allocator_step(a, q, qd, 3, 0.5, INFINITY, tau, dq), EKA_INVALID_INPUT,
                  "eka_allocator_step: y_ref_y is inf (inputs must be finite)");
    CHECK(memcmp(tau, keep, sizeof tau) == 0 && memcmp(dq, keep, sizeof dq) == 0,
          "a refused step wrote its outputs");
    CHECK_REFUSED(eka_allocator_reset(NULL), EKA_NULL_POINTER, "eka_allocator_reset: a is NULL");

    /* The full length comes back however small the buffer; the copy is truncated. */
    len = eka_last_error(NULL, 0);
    CHECK(len == strlen("eka_allocator_reset: a is NULL"), "length %zu", len);
    CHECK(eka_last_error(small, sizeof small) == len, "truncated copy's length");
    CHECK(strcmp(small, "eka_all") == 0, "truncated to \"%s\"", small);

    /* After the refusals `a` goes on exactly as `b`, which saw none. */
    for (k = 0; k < 100; k++) {
        q[0] += 1e-3;
        CHECK_OK(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, dq));
        CHECK_OK(eka_allocator_step(b, q, qd, 3, 0.5, 0.6, tau_b, dq_b));
    }
    CHECK(memcmp(tau, tau_b, sizeof tau) == 0 && memcmp(dq, dq_b, sizeof dq) == 0,
          "refusals changed the state: tau %.17g vs %.17g", tau[0], tau_b[0]);

    /* dq_out may be NULL. Reset: `a` then repeats a fresh handle's first step, to the bit. */
    CHECK_OK(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, NULL));
    CHECK_OK(eka_allocator_reset(a));
    eka_allocator_free(b);
    b = make(&c);
    if (!b) return;
    CHECK_OK(eka_allocator_step(a, q, qd, 3, 0.5, 0.6, tau, dq));
    CHECK_OK(eka_allocator_step(b, q, qd, 3, 0.5, 0.6, tau_b, dq_b));
    CHECK(memcmp(tau, tau_b, sizeof tau) == 0 && memcmp(dq, dq_b, sizeof dq) == 0,
          "reset is not a fresh start");
    eka_allocator_free(a);
    eka_allocator_free(b);
    eka_allocator_free(NULL);
}

int main(void) {
    defaults_and_names();
    closed_loops();
    config_refusals();
    out_of_range_codes();
    step_refusals();
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
