// The loop of panda_loop.c in C++17 over ekf_allocator.hpp: the same robot, start, target,
// allocator and plant, the same calls in the same order, so it prints the same bytes on stdout.
//
//   panda_loop_cpp [urdf [tip [stop_time_s]]]   (packaging/robots/panda.urdf, panda_hand_tcp, 2 s)
//
// A failed call throws eka::Error (its status and eka_last_error's message): printed, exit 1.
// Build: examples/robot/CMakeLists.txt, or
//   c++ -std=c++17 panda_loop.cpp $(pkg-config --cflags --libs ekf_allocator) -o panda_loop_cpp
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "ekf_allocator.hpp"

static void print_row(const std::vector<double> &x) {
    for (double v : x) std::printf(" %.17g", v);
}

int main(int argc, char **argv) try {
    const char *urdf = argc > 1 ? argv[1] : "packaging/robots/panda.urdf";
    const char *tip = argc > 2 ? argv[2] : "panda_hand_tcp";
    const double stop = argc > 3 ? std::atof(argv[3]) : 2.0;

    const eka::Robot robot = eka::Robot::from_urdf_file(urdf, tip, eka::Task::pose);
    const std::size_t n = robot.n_joints();
    const eka::Robot::Limits lim = robot.limits();
    std::vector<double> q(n), qd(n, 0.0), tau(n), goal(n);
    for (std::size_t i = 0; i < n; i++) {
        const double lo = std::isfinite(lim.lower[i]) ? lim.lower[i] : -3.141592653589793;
        const double hi = std::isfinite(lim.upper[i]) ? lim.upper[i] : 3.141592653589793;
        q[i] = 0.5 * (lo + hi);
        goal[i] = q[i] + 0.25 * (hi - lo) / 2.0;
    }
    const std::vector<double> y_ref = robot.pose(goal);
    const EkaRobotConfig cfg = robot.default_config();
    eka::RobotAllocator alloc(robot, cfg);

    const double ts = cfg.ts;
    const long samples = static_cast<long>(stop / ts + 0.5);
    for (long k = 0; k < samples; k++) {
        alloc.step(q, qd, y_ref, tau);
        robot.integrate(q, qd, tau, cfg.gravity, ts, q, qd);
        std::printf("%.17g", static_cast<double>(k + 1) * ts);
        print_row(q);
        print_row(qd);
        print_row(tau);
        std::printf("\n");
    }
    const std::vector<double> y = robot.pose(q);
    double err = 0.0;
    for (std::size_t i = 0; i < y.size() && i < 3; i++)
        err += (y[i] - y_ref[i]) * (y[i] - y_ref[i]);
    std::fprintf(stderr, "final error %.3g m\n", std::sqrt(err));
    return std::fflush(stdout) == 0 ? 0 : 1;
} catch (const eka::Error &e) {
    std::fprintf(stderr, "%s: %s\n", e.status_name(), e.what());
    return 1;
}
