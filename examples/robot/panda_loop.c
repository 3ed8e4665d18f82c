/* A closed loop on a robot of a URDF in C99: the allocator of eka_robot_* drives the chain's
 * own plant (eka_robot_integrate, the robot FMU's arm), Gauss-Seidel: each sample the allocator
 * reads (q, qd), then the arm moves Ts under the torques it gave.
 *
 *   panda_loop [urdf [tip [stop_time_s]]]   (packaging/robots/panda.urdf, panda_hand_tcp, 2 s)
 *
 * The pose task on the tip; the arm starts at rest at the midpoints of its joint limits, and the
 * target is the pose where every joint is a quarter of its half range above its midpoint (a
 * joint without finite limits counted as [-pi, pi]). Prints one line per sample after the
 * integration, "t q_1..q_n qd_1..qd_n tau_1..tau_n" (%.17g), then "final error <m> m" (the tip's
 * distance to the target's position) on stderr. panda_loop.cpp is the same loop over
 * ekf_allocator.hpp and prints the same bytes. Build: examples/robot/CMakeLists.txt, or
 *   cc -std=c99 panda_loop.c $(pkg-config --cflags --libs ekf_allocator) -lm -o panda_loop */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "ekf_allocator.h"

static int failed(const char *what, EkaStatus s) {
    char msg[1024];
    eka_last_error(msg, sizeof msg);
    fprintf(stderr, "%s: %s: %s\n", what, eka_status_name(s), msg);
    return 1;
}

static void print_row(const double *x, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) printf(" %.17g", x[i]);
}

int main(int argc, char **argv) {
    const char *urdf = argc > 1 ? argv[1] : "packaging/robots/panda.urdf";
    const char *tip = argc > 2 ? argv[2] : "panda_hand_tcp";
    const double stop = argc > 3 ? atof(argv[3]) : 2.0;
    EkaRobot *r = NULL;
    EkaRobotAllocator *a = NULL;
    EkaRobotConfig cfg;
    EkaStatus s;
    double *buf, *lower, *upper, *q, *qd, *tau, *goal, *y_ref, *y;
    double ts, err = 0.0;
    size_t n, m, i;
    long k, samples;
    int rc = 1;

    if ((s = eka_robot_from_urdf_file(urdf, tip, EKA_TASK_POSE, &r)) != EKA_OK)
        return failed("eka_robot_from_urdf_file", s);
    n = eka_robot_n_joints(r);
    m = eka_robot_task_dim(r);
    buf = (double *)malloc((6 * n + 2 * m) * sizeof *buf);
    if (!buf) {
        eka_robot_free(r);
        return 1;
    }
    lower = buf;
    upper = lower + n;
    q = upper + n;
    qd = q + n;
    tau = qd + n;
    goal = tau + n;
    y_ref = goal + n;
    y = y_ref + m;

    if ((s = eka_robot_limits(r, n, lower, upper, NULL)) != EKA_OK) {
        failed("eka_robot_limits", s);
        goto done;
    }
    for (i = 0; i < n; i++) {
        double lo = isfinite(lower[i]) ? lower[i] : -3.141592653589793;
        double hi = isfinite(upper[i]) ? upper[i] : 3.141592653589793;
        q[i] = 0.5 * (lo + hi);
        qd[i] = 0.0;
        goal[i] = q[i] + 0.25 * (hi - lo) / 2.0;
    }
    if ((s = eka_robot_pose(r, goal, n, y_ref, m)) != EKA_OK) {
        failed("eka_robot_pose", s);
        goto done;
    }
    if ((s = eka_robot_config_default(r, &cfg, sizeof cfg)) != EKA_OK) {
        failed("eka_robot_config_default", s);
        goto done;
    }
    if ((s = eka_robot_allocator_new(r, &cfg, &a)) != EKA_OK) {
        failed("eka_robot_allocator_new", s);
        goto done;
    }
    ts = cfg.ts;
    samples = (long)(stop / ts + 0.5);
    for (k = 0; k < samples; k++) {
        if ((s = eka_robot_allocator_step(a, q, qd, n, y_ref, m, tau, NULL)) != EKA_OK) {
            failed("eka_robot_allocator_step", s);
            goto done;
        }
        s = eka_robot_integrate(r, q, qd, tau, n, cfg.gravity, ts, q, qd);
        if (s != EKA_OK) {
            failed("eka_robot_integrate", s);
            goto done;
        }
        printf("%.17g", (double)(k + 1) * ts);
        print_row(q, n);
        print_row(qd, n);
        print_row(tau, n);
        printf("\n");
    }
    if ((s = eka_robot_pose(r, q, n, y, m)) != EKA_OK) {
        failed("eka_robot_pose", s);
        goto done;
    }
    for (i = 0; i < m && i < 3; i++) err += (y[i] - y_ref[i]) * (y[i] - y_ref[i]);
    fprintf(stderr, "final error %.3g m\n", sqrt(err));
    rc = fflush(stdout) == 0 ? 0 : 1;
done:
    eka_robot_allocator_free(a);
    eka_robot_free(r);
    free(buf);
    return rc;
}
