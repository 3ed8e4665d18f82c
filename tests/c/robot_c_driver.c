/* Drives the robot API of include/ekf_allocator.h (the eka_robot_* functions) as a C host
 * would, against the installed library: every function with NULLs, wrong sizes and bad URDFs,
 * handles used after free (caught, as the API promises, with EKA_INVALID_HANDLE), a closed loop
 * on the robot reaching its target, and 8 threads at once, each on its own robot and allocator
 * (each thread's 0.25 s loop ends exactly where the main thread's does), with one robot shared by
 * all for its computations (its ABA equals each thread's own robot's, to the bit).
 *
 *   robot_c_driver <urdf> <tip> [seconds]
 *
 * (a pose task on the chain from the URDF's root to <tip>; the main closed loop runs `seconds`,
 * default 5, and must end within 1e-6 m of its target when it runs 5 s or more, and nearer than
 * it started otherwise: valgrind runs a shorter one.)
 *
 * Run natively, under valgrind and built with AddressSanitizer (make test-robot-c). Also
 * compiled as C++17 to prove the header is C++-clean, so it keeps to the common subset of C99
 * and C++17. Ends with "N passed, M failed"; exit status 1 if anything failed. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ekf_allocator.h"
#include "eka_check.h"

#define MAXN 16

static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    char *buf;
    long size;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = (char *)malloc((size_t)size + 1);
    if (buf && fread(buf, 1, (size_t)size, f) != (size_t)size) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    if (buf) buf[size] = 0;
    *len = (size_t)size;
    return buf;
}

/* The URDF with the first `old` replaced by `new_text` (malloc'd). */
static char *replaced(const char *xml, const char *old, const char *new_text) {
    const char *at = strstr(xml, old);
    size_t head, lo = strlen(old), ln = strlen(new_text), lx = strlen(xml);
    char *out;
    if (!at) return NULL;
    head = (size_t)(at - xml);
    out = (char *)malloc(lx - lo + ln + 1);
    memcpy(out, xml, head);
    memcpy(out + head, new_text, ln);
    memcpy(out + head + ln, at + lo, lx - head - lo + 1);
    return out;
}

static void bad_urdfs(const char *xml, size_t len, const char *tip) {
    EkaRobot *r = (EkaRobot *)&r;
    char *bad;
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(xml, 10, tip, EKA_TASK_POSE, &r), EKA_INVALID_ROBOT,
                  "malformed XML");
    CHECK(r == NULL, "out is NULL after a refusal");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(xml, len, "no_such_link", EKA_TASK_POSE, &r),
                  EKA_INVALID_ROBOT, "no_such_link");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(xml, len, tip, (EkaTask)7, &r), EKA_INVALID_ROBOT,
                  "task = 7 is not an EKA_TASK_* code");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(NULL, len, tip, EKA_TASK_POSE, &r), EKA_NULL_POINTER,
                  "eka_robot_from_urdf: xml is NULL");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(xml, len, NULL, EKA_TASK_POSE, &r), EKA_NULL_POINTER,
                  "tip is NULL");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf(xml, len, tip, EKA_TASK_POSE, NULL), EKA_NULL_POINTER,
                  "out is NULL");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf_file("/nonexistent/robot.urdf", tip, EKA_TASK_POSE, &r),
                  EKA_INVALID_ROBOT, "/nonexistent/robot.urdf: ");
    CHECK_REFUSED_NAMING(eka_robot_from_urdf_file(NULL, tip, EKA_TASK_POSE, &r), EKA_NULL_POINTER,
                  "path is NULL");
    /* A rule of the physical ranges: named with the element and the rule. */
    bad = replaced(xml, "<mass value=\"", "<mass value=\"1e9\" was=\"");
    CHECK(bad != NULL, "the URDF has a <mass>");
    if (bad) {
        CHECK_REFUSED_NAMING(eka_robot_from_urdf(bad, strlen(bad), tip, EKA_TASK_POSE, &r),
                      EKA_INVALID_ROBOT, "mass 1e9 kg is neither 0 nor within");
        free(bad);
    }
}

static void refusals(EkaRobot *r) {
    size_t n = eka_robot_n_joints(r), m = eka_robot_task_dim(r);
    double q[MAXN] = {0}, qd[MAXN] = {0}, out[MAXN * MAXN], y[7] = {0.4, 0.1, 0.5, 1, 0, 0, 0};
    double g[3] = {0, 0, -9.81}, inf = HUGE_VAL;
    EkaRobotConfig cfg;
    EkaRobotAllocator *a = NULL;
    size_t i;
    CHECK(n >= 1 && n <= MAXN && m == 7, "n = %zu, m = %zu", n, m);
    CHECK(eka_robot_n_joints(NULL) == 0 && eka_robot_task_dim(NULL) == 0, "NULL counts 0");
    CHECK_REFUSED_NAMING(eka_robot_pose(NULL, q, n, out, m), EKA_NULL_POINTER, "r is NULL");
    CHECK_REFUSED_NAMING(eka_robot_pose(r, NULL, n, out, m), EKA_NULL_POINTER, "q is NULL");
    CHECK_REFUSED_NAMING(eka_robot_pose(r, q, n, NULL, m), EKA_NULL_POINTER, "y_out is NULL");
    CHECK_REFUSED_NAMING(eka_robot_pose(r, q, n + 1, out, m), EKA_INVALID_INPUT, "but the robot has");
    CHECK_REFUSED_NAMING(eka_robot_pose(r, q, n, out, 3), EKA_INVALID_INPUT, "m = 3");
    CHECK_REFUSED_NAMING(eka_robot_jacobian(r, q, n, out, 6 * n - 1), EKA_INVALID_INPUT, "len = ");
    CHECK_REFUSED_NAMING(eka_robot_jacobian(r, q, n, NULL, 6 * n), EKA_NULL_POINTER, "j_out is NULL");
    CHECK_REFUSED_NAMING(eka_robot_mass_matrix(r, q, n, out, n), EKA_INVALID_INPUT, "mass matrix");
    CHECK_REFUSED_NAMING(eka_robot_rnea(r, q, qd, NULL, n, g, out), EKA_NULL_POINTER, "qdd is NULL");
    CHECK_REFUSED_NAMING(eka_robot_gravity(r, q, n - 1, g, out), EKA_INVALID_INPUT, "n = ");
    CHECK_REFUSED_NAMING(eka_robot_aba(r, q, qd, NULL, n, g, out), EKA_NULL_POINTER, "tau is NULL");
    q[1] = inf;
    CHECK_REFUSED_NAMING(eka_robot_aba(r, q, qd, qd, n, g, out), EKA_INVALID_INPUT, "q[1] is inf");
    q[1] = 0;
    g[2] = nan("");
    CHECK_REFUSED_NAMING(eka_robot_gravity(r, q, n, g, out), EKA_INVALID_INPUT, "gravity[2] is NaN");
    g[2] = -9.81;
    CHECK_REFUSED_NAMING(eka_robot_integrate(r, q, qd, qd, n, g, 0.0, q, qd), EKA_INVALID_INPUT,
                  "h = 0 is not within");
    CHECK_REFUSED_NAMING(eka_robot_integrate(r, q, qd, qd, n, g, 1e-3, NULL, qd), EKA_NULL_POINTER,
                  "q_out is NULL");
    CHECK_REFUSED_NAMING(eka_robot_limits(r, n + 2, out, NULL, NULL), EKA_INVALID_INPUT, "n = ");
    CHECK_OK(eka_robot_limits(r, n, out, out + n, NULL));
    CHECK(out[0] < out[n], "lower < upper");
    /* Configs. */
    CHECK_REFUSED_NAMING(eka_robot_config_default(r, &cfg, sizeof cfg - 1), EKA_INVALID_CONFIG,
                  "this library's has");
    CHECK_REFUSED_NAMING(eka_robot_config_default(r, NULL, sizeof cfg), EKA_NULL_POINTER,
                  "cfg is NULL");
    CHECK_REFUSED_NAMING(eka_robot_config_default(NULL, &cfg, sizeof cfg), EKA_NULL_POINTER,
                  "r is NULL");
    CHECK_OK(eka_robot_config_default(r, &cfg, sizeof cfg));
    CHECK(cfg.struct_size == sizeof cfg && cfg.n_joints == n, "struct_size, n_joints");
    CHECK(cfg.method == EKA_METHOD_EKF2 && cfg.t_v == 0.00125 && cfg.joint_limits == 1,
          "the robot FMU's defaults");
    cfg.qd_sat[2] = -1;
    CHECK_REFUSED_NAMING(eka_robot_allocator_new(r, &cfg, &a), EKA_INVALID_CONFIG,
                  "qd_sat[3] must be finite and > 0");
    CHECK(a == NULL, "out is NULL after a refusal");
    CHECK_OK(eka_robot_config_default(r, &cfg, sizeof cfg));
    cfg.method = (EkaMethod)42;
    CHECK_REFUSED_NAMING(eka_robot_allocator_new(r, &cfg, &a), EKA_INVALID_CONFIG, "method = 42");
    CHECK_OK(eka_robot_config_default(r, &cfg, sizeof cfg));
    cfg.struct_size = 8;
    CHECK_REFUSED_NAMING(eka_robot_allocator_new(r, &cfg, &a), EKA_INVALID_CONFIG, "struct_size");
    CHECK_REFUSED_NAMING(eka_robot_allocator_new(r, NULL, &a), EKA_NULL_POINTER, "cfg is NULL");
    CHECK_REFUSED_NAMING(eka_robot_allocator_new(r, &cfg, NULL), EKA_NULL_POINTER, "out is NULL");
    CHECK_OK(eka_robot_config_default(r, &cfg, sizeof cfg));
    CHECK_OK(eka_robot_allocator_new(r, &cfg, &a));
    /* Steps: NULLs and sizes refused, outputs untouched. */
    for (i = 0; i < n; i++) out[i] = -5;
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(NULL, q, qd, n, y, m, out, NULL), EKA_NULL_POINTER,
                  "a is NULL");
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(a, q, qd, n, y, m, NULL, NULL), EKA_NULL_POINTER,
                  "tau_out is NULL");
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(a, q, NULL, n, y, m, out, NULL), EKA_NULL_POINTER,
                  "qd is NULL");
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(a, q, qd, n, y, 3, out, NULL), EKA_INVALID_INPUT,
                  "m = 3");
    y[3] = 0;
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(a, q, qd, n, y, m, out, NULL), EKA_INVALID_INPUT,
                  "quaternion");
    y[3] = 1;
    CHECK(out[0] == -5 && out[n - 1] == -5, "a refused step writes nothing");
    CHECK_OK(eka_robot_allocator_step(a, q, qd, n, y, m, out, NULL));
    CHECK_OK(eka_robot_allocator_reset(a));
    CHECK_REFUSED_NAMING(eka_robot_allocator_reset(NULL), EKA_NULL_POINTER, "a is NULL");
    /* After free: caught. */
    eka_robot_allocator_free(a);
    CHECK_REFUSED_NAMING(eka_robot_allocator_step(a, q, qd, n, y, m, out, NULL), EKA_INVALID_HANDLE,
                  "a is not a live EkaRobotAllocator");
    CHECK_REFUSED_NAMING(eka_robot_allocator_reset(a), EKA_INVALID_HANDLE, "freed already");
    eka_robot_allocator_free(a); /* twice: ignored, said */
    CHECK(strstr(last_error(), "eka_robot_allocator_free: a is not a live") != NULL, "%s",
          last_error());
    eka_robot_allocator_free(NULL);
    /* A handle of the other kind. */
    CHECK_REFUSED_NAMING(eka_robot_allocator_step((EkaRobotAllocator *)r, q, qd, n, y, m, out, NULL),
                  EKA_INVALID_HANDLE, "not a live EkaRobotAllocator");
}

/* The loop of the README: start at the limits' midpoints, target the task at a quarter of each
 * half range above them; returns the final position error (m). */
static double closed_loop(EkaRobot *r, double seconds) {
    size_t n = eka_robot_n_joints(r), m = eka_robot_task_dim(r), i;
    double lo[MAXN], hi[MAXN], q[MAXN], qd[MAXN] = {0}, goal[MAXN], tau[MAXN], y_ref[7], y[7];
    EkaRobotConfig cfg;
    EkaRobotAllocator *a = NULL;
    long k, steps;
    double err = INFINITY;
    if (eka_robot_limits(r, n, lo, hi, NULL) != EKA_OK) return err;
    for (i = 0; i < n; i++) {
        q[i] = 0.5 * (lo[i] + hi[i]);
        goal[i] = q[i] + 0.125 * (hi[i] - lo[i]);
    }
    if (eka_robot_pose(r, goal, n, y_ref, m) != EKA_OK ||
        eka_robot_config_default(r, &cfg, sizeof cfg) != EKA_OK ||
        eka_robot_allocator_new(r, &cfg, &a) != EKA_OK)
        return err;
    steps = (long)(seconds / cfg.ts + 0.5);
    for (k = 0; k < steps; k++) {
        if (eka_robot_allocator_step(a, q, qd, n, y_ref, m, tau, NULL) != EKA_OK ||
            eka_robot_integrate(r, q, qd, tau, n, cfg.gravity, cfg.ts, q, qd) != EKA_OK)
            break;
    }
    if (k == steps && eka_robot_pose(r, q, n, y, m) == EKA_OK)
        err = sqrt((y[0] - y_ref[0]) * (y[0] - y_ref[0]) + (y[1] - y_ref[1]) * (y[1] - y_ref[1]) +
                   (y[2] - y_ref[2]) * (y[2] - y_ref[2]));
    eka_robot_allocator_free(a);
    return err;
}

struct job {
    const char *xml;
    size_t len;
    const char *tip;
    EkaRobot *shared;
    double err;
    int aba_mismatches;
};

/* One thread: its own robot and allocator in a closed loop, and the shared robot's ABA compared
 * with its own robot's. */
static void *worker(void *arg) {
    struct job *j = (struct job *)arg;
    EkaRobot *own = NULL;
    size_t n, i;
    int k;
    double q[MAXN], qd[MAXN], tau[MAXN], a1[MAXN], a2[MAXN], g[3] = {0, 0, -9.81};
    j->err = INFINITY;
    if (eka_robot_from_urdf(j->xml, j->len, j->tip, EKA_TASK_POSE, &own) != EKA_OK) return NULL;
    n = eka_robot_n_joints(own);
    for (k = 0; k < 200; k++) {
        for (i = 0; i < n; i++) {
            q[i] = 0.01 * (double)(k + (int)i);
            qd[i] = 0.02 * (double)i;
            tau[i] = 0.5 - 0.1 * (double)i;
        }
        if (eka_robot_aba(j->shared, q, qd, tau, n, g, a1) != EKA_OK ||
            eka_robot_aba(own, q, qd, tau, n, g, a2) != EKA_OK ||
            memcmp(a1, a2, n * sizeof a1[0]) != 0)
            j->aba_mismatches++;
    }
    j->err = closed_loop(own, 0.25);
    eka_robot_free(own);
    return NULL;
}

int main(int argc, char **argv) {
    size_t len;
    char *xml;
    EkaRobot *r = NULL;
    struct job jobs[8];
    pthread_t threads[8];
    int t;
    double q[MAXN] = {0}, y[7];
    double seconds = argc == 4 ? atof(argv[3]) : 5.0;
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: %s <urdf> <tip> [seconds]\n", argv[0]);
        return 2;
    }
    xml = read_file(argv[1], &len);
    if (!xml) {
        fprintf(stderr, "%s: cannot read\n", argv[1]);
        return 2;
    }
    bad_urdfs(xml, len, argv[2]);
    CHECK_OK(eka_robot_from_urdf_file(argv[1], argv[2], EKA_TASK_POSE, &r));
    if (r) {
        refusals(r);
        double err = closed_loop(r, seconds), err0 = closed_loop(r, 0.0);
        double err1 = closed_loop(r, 0.25);
        if (seconds >= 5.0)
            CHECK(err < 1e-6, "the closed loop ends %g m from its target after %g s", err, seconds);
        else
            CHECK(err < 0.5 * err0, "the closed loop ends %g m from its target after %g s, from %g",
                  err, seconds, err0);
        for (t = 0; t < 8; t++) {
            jobs[t].xml = xml;
            jobs[t].len = len;
            jobs[t].tip = argv[2];
            jobs[t].shared = r;
            jobs[t].aba_mismatches = 0;
            CHECK(pthread_create(&threads[t], NULL, worker, &jobs[t]) == 0, "thread %d", t);
        }
        for (t = 0; t < 8; t++) {
            pthread_join(threads[t], NULL);
            CHECK(jobs[t].err == err1, "thread %d: its loop ends at %.17g m, the main one's at %.17g",
                  t, jobs[t].err, err1);
            CHECK(jobs[t].aba_mismatches == 0, "thread %d: %d ABA mismatches", t,
                  jobs[t].aba_mismatches);
        }
        eka_robot_free(r);
        /* After free: caught. */
        CHECK_REFUSED_NAMING(eka_robot_pose(r, q, 7, y, 7), EKA_INVALID_HANDLE,
                      "r is not a live EkaRobot");
        CHECK(eka_robot_n_joints(r) == 0, "a freed robot counts 0 joints");
        eka_robot_free(r);
        CHECK(strstr(last_error(), "eka_robot_free: r is not a live EkaRobot") != NULL, "%s",
              last_error());
    }
    free(xml);
    printf("%d passed, %d failed\n", passed, failed);
    return failed != 0;
}
