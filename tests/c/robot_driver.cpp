/* Drives include/ekf_allocator.hpp, the C++17 wrapper of the robot API, as a C++ user would,
 * linked to the installed library (make test-robot-examples builds it against its private
 * prefix and runs it natively, under valgrind and with ASan + UBSan):
 *
 *   - every wrapper with wrong sizes, NaN, bad values and bad URDFs throws eka::Error with the
 *     right EkaStatus and a message naming the rule, and a refused call writes nothing;
 *   - every result is the C API's, called directly, to the bit (and a loop of steps too);
 *   - RAII: a destroyed or assigned-over handle is freed (the library no longer knows it), an
 *     allocator outlives its robot, a moved-from handle holds NULL and is refused;
 *   - a successful step allocates nothing (global operator new counted);
 *   - 8 threads, each with its own Robot and RobotAllocator, step at once, and 8 threads compute
 *     aba on one shared Robot: the same numbers as one thread; each thread reads its own error.
 *
 *   robot_driver <panda.urdf>
 *
 * Ends with "N passed, M failed"; exit status 1 if anything failed. */
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <new>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "check.h"
#include "ekf_allocator.hpp"

/* Every global allocation, to show that a successful step makes none. Not inlined, so that the
 * compiler does not pair a free() it sees with the operator new of another call site. */
static std::atomic<long> allocations{0};

__attribute__((noinline)) void *operator new(std::size_t size) {
    allocations.fetch_add(1, std::memory_order_relaxed);
    if (void *p = std::malloc(size ? size : 1)) return p;
    throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void *p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void *p, std::size_t) noexcept { std::free(p); }

namespace {

using Vec = std::vector<double>;

const char TIP[] = "panda_hand_tcp";
const std::size_t N = 7, M = 7; /* the Panda's joints and the pose task's values */

/* Runs `body`, which must throw eka::Error with `status` and a message containing `part`. */
void expect_error(const char *what, EkaStatus status, const std::string &part,
                  const std::function<void()> &body) {
    try {
        body();
        CHECK(false, "%s: no exception (wanted %s)", what, eka_status_name(status));
    } catch (const eka::Error &e) {
        CHECK(e.status() == status, "%s: got %s (%s), wanted %s", what, e.status_name(), e.what(),
              eka_status_name(status));
        CHECK(std::strstr(e.what(), part.c_str()) != nullptr, "%s: message \"%s\" lacks \"%s\"",
              what, e.what(), part.c_str());
    }
}

/* Runs `body`, which must not throw. */
void expect_ok(const char *what, const std::function<void()> &body) {
    try {
        body();
        CHECK(true, "%s", what);
    } catch (const std::exception &e) {
        CHECK(false, "%s: %s", what, e.what());
    }
}

std::string read_file(const char *path) {
    std::ifstream f(path, std::ios::binary);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

std::string replace_once(std::string s, const std::string &from, const std::string &to) {
    const std::size_t at = s.find(from);
    if (at != std::string::npos) s.replace(at, from.size(), to);
    return s;
}

/* A reproducible vector in [-1, 1] (a small LCG: the values only need to be varied). */
Vec state(std::size_t n, unsigned seed) {
    unsigned long long x = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    Vec v(n);
    for (double &e : v) {
        x = x * 6364136223846793005ULL + 1442695040888963407ULL;
        e = static_cast<double>(x >> 11) / 9007199254740992.0 * 2.0 - 1.0;
    }
    return v;
}

bool same(const Vec &a, const Vec &b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof a[0]) == 0;
}

/* The C API's robot, owned here (the reference the wrapper is compared with). */
struct CRobot {
    EkaRobot *r = nullptr;
    explicit CRobot(const std::string &xml) {
        const EkaStatus s = eka_robot_from_urdf(xml.data(), xml.size(), TIP, EKA_TASK_POSE, &r);
        CHECK(s == EKA_OK, "eka_robot_from_urdf: %s", eka::detail::last_error().c_str());
    }
    CRobot(const CRobot &) = delete;
    CRobot &operator=(const CRobot &) = delete;
    ~CRobot() { eka_robot_free(r); }
};

const double GRAVITY[3] = {0.1, -0.2, -9.81};

/* The start and target of a loop: joint midpoints, and a quarter of the half range (scaled by
 * `reach`) above them. */
void start_and_target(const eka::Robot &robot, double reach, Vec &q, Vec &y_ref) {
    const eka::Robot::Limits l = robot.limits();
    Vec goal(N);
    q.assign(N, 0.0);
    for (std::size_t i = 0; i < N; i++) {
        q[i] = 0.5 * (l.lower[i] + l.upper[i]);
        goal[i] = q[i] + reach * 0.25 * (l.upper[i] - l.lower[i]) / 2.0;
    }
    y_ref = robot.pose(goal);
}

/* `samples` of the closed loop through the wrapper; every tau appended to `trace`. */
void wrapper_loop(const eka::Robot &robot, eka::RobotAllocator &alloc, const EkaRobotConfig &cfg,
                  Vec q, const Vec &y_ref, int samples, Vec &trace) {
    Vec qd(N, 0.0), tau(N), dq(N);
    for (int k = 0; k < samples; k++) {
        alloc.step(q, qd, y_ref, tau, dq);
        robot.integrate(q, qd, tau, cfg.gravity, cfg.ts, q, qd);
        trace.insert(trace.end(), tau.begin(), tau.end());
        trace.insert(trace.end(), dq.begin(), dq.end());
    }
    trace.insert(trace.end(), q.begin(), q.end());
}

/* The same loop through the C API directly. */
bool c_loop(EkaRobot *r, const EkaRobotConfig &cfg, Vec q, const Vec &y_ref, int samples,
            Vec &trace) {
    EkaRobotAllocator *a = nullptr;
    if (eka_robot_allocator_new(r, &cfg, &a) != EKA_OK) return false;
    Vec qd(N, 0.0), tau(N), dq(N);
    bool ok = true;
    for (int k = 0; k < samples && ok; k++) {
        ok = eka_robot_allocator_step(a, q.data(), qd.data(), N, y_ref.data(), M, tau.data(),
                                      dq.data()) == EKA_OK &&
             eka_robot_integrate(r, q.data(), qd.data(), tau.data(), N, cfg.gravity, cfg.ts,
                                 q.data(), qd.data()) == EKA_OK;
        trace.insert(trace.end(), tau.begin(), tau.end());
        trace.insert(trace.end(), dq.begin(), dq.end());
    }
    trace.insert(trace.end(), q.begin(), q.end());
    eka_robot_allocator_free(a);
    return ok;
}

void bad_urdfs(const char *path, const std::string &xml) {
    const eka::Task pose = eka::Task::pose;
    const char *from_text = "eka_robot_from_urdf: ";
    expect_error("malformed", EKA_INVALID_ROBOT, "malformed XML",
                 [&] { eka::Robot::from_urdf("<robot", TIP, pose); });
    expect_error("no tip", EKA_INVALID_ROBOT, "nowhere",
                 [&] { eka::Robot::from_urdf(xml, "nowhere", pose); });
    expect_error("task 3", EKA_INVALID_ROBOT, "task = 3 is not an EKA_TASK_* code",
                 [&] { eka::Robot::from_urdf(xml, TIP, static_cast<eka::Task>(3)); });
    expect_error("velocity", EKA_INVALID_ROBOT, "velocity 1e-300 is outside", [&] {
        eka::Robot::from_urdf(replace_once(xml, "velocity=\"2.175\"", "velocity=\"1e-300\""), TIP,
                              pose);
    });
    expect_error("mass", EKA_INVALID_ROBOT, "mass 1e9 kg", [&] {
        eka::Robot::from_urdf(replace_once(xml, "<mass value=", "<mass value=\"1e9\" old="), TIP,
                              pose);
    });
    expect_error("not UTF-8", EKA_INVALID_ROBOT, "not UTF-8",
                 [&] { eka::Robot::from_urdf(std::string_view("<\xff>", 3), TIP, pose); });
    expect_error("text prefix", EKA_INVALID_ROBOT, from_text,
                 [&] { eka::Robot::from_urdf("", TIP, pose); });
    expect_error("missing file", EKA_INVALID_ROBOT, "missing.urdf: ",
                 [&] { eka::Robot::from_urdf_file("/nonexistent/missing.urdf", TIP, pose); });
    /* A bad file: its path leads the message, then the element and the rule. */
    char bad[] = "/tmp/eka-robot-driver-XXXXXX";
    const int fd = mkstemp(bad);
    CHECK(fd >= 0, "mkstemp");
    if (fd >= 0) {
        const std::string text = replace_once(xml, "velocity=\"2.175\"", "velocity=\"0\"");
        std::FILE *f = fdopen(fd, "w");
        std::fwrite(text.data(), 1, text.size(), f);
        std::fclose(f);
        expect_error("bad file", EKA_INVALID_ROBOT,
                     std::string(bad) + ": joint `panda_joint1` <limit>: velocity 0",
                     [&] { eka::Robot::from_urdf_file(bad, TIP, pose); });
        std::remove(bad);
    }
    expect_ok("good file", [&] {
        const eka::Robot r = eka::Robot::from_urdf_file(path, TIP, pose);
        CHECK(r.n_joints() == N && r.task_dim() == M, "n %zu m %zu", r.n_joints(), r.task_dim());
    });
    const eka::Robot planar = eka::Robot::from_urdf(xml, TIP, eka::Task::planar);
    const eka::Robot position = eka::Robot::from_urdf(xml, TIP, eka::Task::position);
    CHECK(planar.task_dim() == 2 && position.task_dim() == 3, "m %zu %zu", planar.task_dim(),
          position.task_dim());
}

/* Every wrapper with wrong sizes and bad values: the status, the rule, and nothing written. */
void wrong_sizes(const eka::Robot &r) {
    const Vec q = state(N, 1), qd(N, 0.0), q6(6, 0.1), nan_q = [] {
        Vec v = state(N, 1);
        v[2] = std::nan("");
        return v;
    }();
    Vec out(64, 42.0), out6(6, 42.0), out8(8, 42.0);
    const Vec untouched(64, 42.0);
    const std::array<double, 2> g2{0.0, -9.81};
    const EkaStatus bad_in = EKA_INVALID_INPUT;
    const std::string mismatch = " (they share one count n in C)";

    expect_error("limits n", bad_in, "eka_robot_limits: n = 6, but the robot has 7 joints",
                 [&] { r.limits(out6, out6, {}); });
    expect_error("limits mismatch", bad_in,
                 "eka::Robot::limits: velocity has 7 entries, but upper has 6" + mismatch,
                 [&] { r.limits({}, out6, eka::MutView(out.data(), N)); });
    expect_error("limits none", bad_in, "n = 0", [&] { r.limits({}, {}, {}); });
    expect_error("pose n", bad_in, "eka_robot_pose: n = 6, but the robot has 7",
                 [&] { r.pose(q6, eka::MutView(out.data(), M)); });
    expect_error("pose m", bad_in, "m = 3, but the pose task has 7",
                 [&] { r.pose(q, eka::MutView(out.data(), 3)); });
    expect_error("pose NaN", bad_in, "q[2] is NaN (inputs must be finite)",
                 [&] { r.pose(nan_q, eka::MutView(out.data(), M)); });
    expect_error("pose empty q", bad_in, "n = 0", [&] { r.pose(eka::ConstView(), out6); });
    expect_error("jacobian len", bad_in, "len = 41, but the 6 x 7 Jacobian has 42 entries",
                 [&] { r.jacobian(q, eka::MutView(out.data(), 41)); });
    expect_error("mass len", bad_in, "len = 48, but the 7 x 7 mass matrix has 49 entries",
                 [&] { r.mass_matrix(q, eka::MutView(out.data(), 48)); });
    expect_error("rnea qd", bad_in, "eka::Robot::rnea: qd has 6 entries, but q has 7" + mismatch,
                 [&] { r.rnea(q, q6, q, GRAVITY, out8); });
    expect_error("rnea qdd", bad_in, "qdd has 8 entries, but q has 7",
                 [&] { r.rnea(q, q, out8, GRAVITY, eka::MutView(out.data(), N)); });
    expect_error("rnea tau", bad_in, "tau_out has 8 entries, but q has 7",
                 [&] { r.rnea(q, q, q, GRAVITY, out8); });
    expect_error("rnea n", bad_in, "eka_robot_rnea: n = 6, but the robot has 7",
                 [&] { r.rnea(q6, q6, q6, GRAVITY, out6); });
    expect_error("rnea gravity", bad_in,
                 "eka::Robot::rnea: gravity has 2 entries, but it takes 3 (x y z) or none",
                 [&] { r.rnea(q, q, q, g2, eka::MutView(out.data(), N)); });
    expect_error("gravity tau", bad_in, "eka::Robot::gravity: tau_out has 6 entries, but q has 7",
                 [&] { r.gravity(q, GRAVITY, out6); });
    expect_error("gravity g", bad_in, "eka::Robot::gravity: gravity has 2 entries",
                 [&] { r.gravity(q, g2, eka::MutView(out.data(), N)); });
    expect_error("aba qdd", bad_in, "eka::Robot::aba: qdd_out has 8 entries, but q has 7",
                 [&] { r.aba(q, qd, q, GRAVITY, out8); });
    expect_error("aba tau", bad_in, "tau has 6 entries",
                 [&] { r.aba(q, qd, q6, GRAVITY, eka::MutView(out.data(), N)); });
    expect_error("aba NaN", bad_in, "eka_robot_aba: qd[2] is NaN",
                 [&] { r.aba(q, nan_q, q, GRAVITY, eka::MutView(out.data(), N)); });
    Vec qo(q), qdo(qd);
    expect_error("integrate q_out", bad_in, "eka::Robot::integrate: q_out has 6 entries",
                 [&] { r.integrate(q, qd, q, GRAVITY, 1e-3, out6, qdo); });
    expect_error("integrate qd_out", bad_in, "qd_out has 8 entries",
                 [&] { r.integrate(q, qd, q, GRAVITY, 1e-3, qo, out8); });
    expect_error("integrate h", bad_in, "eka_robot_integrate: h = 0 is not within (0, 100] s",
                 [&] { r.integrate(q, qd, q, GRAVITY, 0.0, qo, qdo); });
    expect_error("integrate gravity", bad_in, "gravity has 2 entries",
                 [&] { r.integrate(q, qd, q, g2, 1e-3, qo, qdo); });
    CHECK(same(out, untouched) && same(qo, q) && same(qdo, qd) && out6 == Vec(6, 42.0) &&
              out8 == Vec(8, 42.0),
          "a refused call wrote into its outputs");

    /* The allocator: config refusals name the field, step refusals the rule. */
    const EkaRobotConfig cfg = r.default_config();
    EkaRobotConfig bad = cfg;
    bad.ts = -1.0;
    expect_error("cfg ts", EKA_INVALID_CONFIG,
                 "eka_robot_allocator_new: cfg: Ts must be finite and > 0, got -1",
                 [&] { eka::RobotAllocator x(r, bad); });
    bad = cfg;
    bad.n_joints = 6;
    expect_error("cfg n", EKA_INVALID_CONFIG, "n_joints = 6, but the robot has 7 joints",
                 [&] { eka::RobotAllocator x(r, bad); });
    bad = cfg;
    bad.struct_size = 8;
    expect_error("cfg size", EKA_INVALID_CONFIG, "cfg: struct_size: the caller's EkaRobotConfig",
                 [&] { eka::RobotAllocator x(r, bad); });
    bad = cfg;
    bad.joint_limits = 2;
    expect_error("cfg flag", EKA_INVALID_CONFIG, "joint_limits = 2 is not 0 or 1",
                 [&] { eka::RobotAllocator x(r, bad); });

    eka::RobotAllocator a(r, cfg);
    const Vec y = r.pose(q);
    Vec tau(N, 42.0), dq(N, 42.0);
    const Vec y3(3, 0.0);
    Vec nan_y(y);
    nan_y[0] = std::nan("");
    expect_error("step m", bad_in,
                 "eka_robot_allocator_step: m = 3, but the allocator's task has 7",
                 [&] { a.step(q, qd, y3, tau, dq); });
    expect_error("step n", bad_in, "n = 6, but the allocator has 7 joints",
                 [&] { a.step(q6, q6, y, out6); });
    expect_error("step qd", bad_in, "eka::RobotAllocator::step: qd has 6 entries, but q has 7",
                 [&] { a.step(q, q6, y, tau); });
    expect_error("step tau", bad_in, "tau_out has 6 entries", [&] { a.step(q, qd, y, out6); });
    expect_error("step dq", bad_in, "dq_out has 8 entries", [&] { a.step(q, qd, y, tau, out8); });
    expect_error("step NaN", bad_in, "y_ref[0] is NaN", [&] { a.step(q, qd, nan_y, tau, dq); });
    Vec zero_quat(y);
    zero_quat[3] = zero_quat[4] = zero_quat[5] = zero_quat[6] = 0.0;
    expect_error("step quaternion", bad_in, "eka_robot_allocator_step: ",
                 [&] { a.step(q, qd, zero_quat, tau, dq); });
    CHECK(tau == Vec(N, 42.0) && dq == Vec(N, 42.0), "a refused step wrote its outputs");
    /* Refusals changed nothing: the next step is a fresh allocator's first. */
    eka::RobotAllocator fresh(r, cfg);
    Vec tau1(N), dq1(N);
    expect_ok("step after refusals", [&] {
        a.step(q, qd, y, tau, dq);
        fresh.step(q, qd, y, tau1, dq1);
    });
    CHECK(same(tau, tau1) && same(dq, dq1), "refused steps changed the allocator");
    /* Catchable as the standard exception too. */
    bool caught = false;
    try {
        a.step(q, qd, y3, tau);
    } catch (const std::runtime_error &e) {
        caught = std::strstr(e.what(), "m = 3") != nullptr;
    }
    CHECK(caught, "eka::Error is not a std::runtime_error with the message");
}

/* Every computation and a loop of steps, against the C API called directly: equal to the bit. */
void same_as_c(const eka::Robot &r, const std::string &xml) {
    CRobot c(xml);
    CHECK(r.n_joints() == eka_robot_n_joints(c.r) && r.task_dim() == eka_robot_task_dim(c.r),
          "counts");
    Vec lo(N), hi(N), vel(N), clo(N), chi(N), cvel(N);
    r.limits(lo, hi, vel);
    eka_robot_limits(c.r, N, clo.data(), chi.data(), cvel.data());
    const eka::Robot::Limits l = r.limits();
    CHECK(same(lo, clo) && same(hi, chi) && same(vel, cvel) && same(l.lower, clo) &&
              same(l.upper, chi) && same(l.velocity, cvel),
          "limits");
    Vec only_upper(N);
    r.limits({}, only_upper, {});
    CHECK(same(only_upper, chi), "limits, upper only");

    for (unsigned seed = 0; seed < 10; seed++) {
        const Vec q = state(N, seed), qd = state(N, seed + 100), x = state(N, seed + 200);
        Vec a(49), b(49);
        r.pose(q, eka::MutView(a.data(), M));
        eka_robot_pose(c.r, q.data(), N, b.data(), M);
        CHECK(same(a, b) && same(r.pose(q), Vec(b.begin(), b.begin() + M)), "pose %u", seed);
        std::array<double, 6 * N> j{}, cj{};
        r.jacobian(q, j);
        eka_robot_jacobian(c.r, q.data(), N, cj.data(), cj.size());
        CHECK(j == cj, "jacobian %u", seed);
        double m[N * N], cm[N * N];
        r.mass_matrix(q, m);
        eka_robot_mass_matrix(c.r, q.data(), N, cm, N * N);
        CHECK(std::memcmp(m, cm, sizeof m) == 0, "mass matrix %u", seed);
        Vec t(N), ct(N);
        r.rnea(q, qd, x, GRAVITY, t);
        eka_robot_rnea(c.r, q.data(), qd.data(), x.data(), N, GRAVITY, ct.data());
        CHECK(same(t, ct), "rnea %u", seed);
        r.rnea(q, qd, x, {}, t);
        eka_robot_rnea(c.r, q.data(), qd.data(), x.data(), N, nullptr, ct.data());
        CHECK(same(t, ct), "rnea without gravity %u", seed);
        r.gravity(q, GRAVITY, t);
        eka_robot_gravity(c.r, q.data(), N, GRAVITY, ct.data());
        CHECK(same(t, ct), "gravity %u", seed);
        r.aba(eka::ConstView(q.data(), N), qd, x, GRAVITY, t);
        eka_robot_aba(c.r, q.data(), qd.data(), x.data(), N, GRAVITY, ct.data());
        CHECK(same(t, ct), "aba %u", seed);
        Vec q1(q), qd1(qd), cq(q), cqd(qd);
        r.integrate(q1, qd1, x, GRAVITY, 1e-3, q1, qd1); /* in place, as the C API allows */
        eka_robot_integrate(c.r, cq.data(), cqd.data(), x.data(), N, GRAVITY, 1e-3, cq.data(),
                            cqd.data());
        CHECK(same(q1, cq) && same(qd1, cqd), "integrate %u", seed);
    }

    const EkaRobotConfig cfg = r.default_config();
    EkaRobotConfig ccfg;
    eka_robot_config_default(c.r, &ccfg, sizeof ccfg);
    CHECK(cfg.struct_size == sizeof(EkaRobotConfig) && cfg.n_joints == N && cfg.ts == ccfg.ts &&
              cfg.kw == ccfg.kw && cfg.method == ccfg.method && cfg.t_v == ccfg.t_v &&
              std::memcmp(cfg.qd_sat, ccfg.qd_sat, sizeof cfg.qd_sat) == 0 &&
              std::memcmp(cfg.gravity, ccfg.gravity, sizeof cfg.gravity) == 0 &&
              cfg.joint_limits == ccfg.joint_limits,
          "default_config");

    Vec q0, y_ref;
    start_and_target(r, 1.0, q0, y_ref);
    Vec traced, ctraced;
    eka::RobotAllocator alloc(r, cfg);
    expect_ok("wrapper loop", [&] { wrapper_loop(r, alloc, cfg, q0, y_ref, 300, traced); });
    CHECK(c_loop(c.r, cfg, q0, y_ref, 300, ctraced), "C loop: %s",
          eka::detail::last_error().c_str());
    CHECK(same(traced, ctraced), "the loop's taus, dqs and final q differ from the C API's");
    /* reset: the loop again from the start gives the same numbers. */
    Vec again;
    expect_ok("loop after reset", [&] {
        alloc.reset();
        wrapper_loop(r, alloc, cfg, q0, y_ref, 300, again);
    });
    CHECK(same(again, traced), "reset");

    /* The planar allocator, against eka_allocator_* directly. */
    const EkaConfig pc = eka::Allocator::default_config();
    eka::Allocator pa(pc);
    EkaAllocator *cpa = nullptr;
    CHECK(eka_allocator_new(&pc, &cpa) == EKA_OK && pa.n_joints() == 3, "planar");
    Vec pq{0.0, 3.141592653589793, 3.141592653589793}, pqd(3, 0.0), pt(3), pd(3), cpt(3), cpd(3);
    bool planar_same = true;
    for (int k = 0; k < 50; k++) {
        pa.step(pq, pqd, -1.2, 0.0, pt, pd);
        eka_allocator_step(cpa, pq.data(), pqd.data(), 3, -1.2, 0.0, cpt.data(), cpd.data());
        planar_same = planar_same && same(pt, cpt) && same(pd, cpd);
        for (int i = 0; i < 3; i++) {
            pqd[i] = pd[i] / pc.ts;
            pq[i] += pd[i];
        }
    }
    CHECK(planar_same, "planar steps differ from the C API's");
    expect_error("planar n", EKA_INVALID_INPUT, "eka_allocator_step: ",
                 [&] { pa.step(q0, q0, -1.2, 0.0, q0); });
    expect_error("planar tau", EKA_INVALID_INPUT, "eka::Allocator::step: tau_out has 7 entries",
                 [&] { pa.step(pq, pqd, -1.2, 0.0, q0); });
    EkaConfig pbad = pc;
    pbad.ts = 0.0;
    expect_error("planar cfg", EKA_INVALID_CONFIG, "Ts must be finite and > 0, got 0",
                 [&] { eka::Allocator x(pbad); });
    expect_ok("planar reset", [&] { pa.reset(); });
    eka_allocator_free(cpa);
}

/* A successful step (and a computation into caller arrays) allocates nothing. */
void no_allocation(const eka::Robot &r) {
    const EkaRobotConfig cfg = r.default_config();
    eka::RobotAllocator a(r, cfg);
    Vec q, y_ref;
    start_and_target(r, 1.0, q, y_ref);
    Vec qd(N, 0.0), tau(N), dq(N);
    std::array<double, N> qdd{};
    const long before = allocations.load();
    for (int k = 0; k < 100; k++) {
        a.step(q, qd, y_ref, tau, dq);
        a.step(q, qd, y_ref, tau);
        r.aba(q, qd, tau, cfg.gravity, qdd);
        r.integrate(q, qd, tau, cfg.gravity, cfg.ts, q, qd);
    }
    CHECK(allocations.load() == before, "%ld allocations in 100 samples",
          allocations.load() - before);
}

/* Handles: freed when destroyed or assigned over; moved-from ones hold NULL and are refused. */
void raii_and_moves(const std::string &xml) {
    EkaRobot *raw = nullptr;
    EkaRobotAllocator *raw_a = nullptr;
    {
        const eka::Robot r = eka::Robot::from_urdf(xml, TIP, eka::Task::pose);
        raw = r.get();
        CHECK(eka_robot_n_joints(raw) == N, "live robot");
        eka::RobotAllocator a(r, r.default_config());
        raw_a = a.get();
        CHECK(eka_robot_allocator_reset(raw_a) == EKA_OK, "live allocator");
    }
    CHECK(eka_robot_n_joints(raw) == 0, "the destroyed Robot was not freed");
    CHECK(eka_robot_allocator_reset(raw_a) == EKA_INVALID_HANDLE,
          "the destroyed RobotAllocator was not freed");

    eka::Robot a = eka::Robot::from_urdf(xml, TIP, eka::Task::pose);
    const EkaRobotConfig cfg = a.default_config();
    EkaRobot *ra = a.get();
    eka::Robot b(std::move(a));
    CHECK(!a && a.get() == nullptr && a.n_joints() == 0 && a.task_dim() == 0, "moved-from robot");
    CHECK(b && b.get() == ra && b.n_joints() == N, "moved-to robot");
    const Vec q = state(N, 3);
    Vec y(M), t(N);
    expect_error("moved-from pose", EKA_NULL_POINTER, "eka_robot_pose: r is NULL",
                 [&] { a.pose(q, y); });
    expect_error("moved-from aba", EKA_NULL_POINTER, "eka_robot_aba: r is NULL",
                 [&] { a.aba(q, q, q, {}, t); });
    expect_error("moved-from limits", EKA_NULL_POINTER, "r is NULL", [&] { a.limits(t, t, t); });
    expect_error("moved-from config", EKA_NULL_POINTER, "eka_robot_config_default: r is NULL",
                 [&] { a.default_config(); });
    expect_error("allocator on moved-from", EKA_NULL_POINTER, "eka_robot_allocator_new: r is NULL",
                 [&] { eka::RobotAllocator x(a, cfg); });
    expect_error("default robot", EKA_NULL_POINTER, "r is NULL",
                 [&] { eka::Robot().jacobian(q, t); });

    /* Assigning over a live handle frees it; assigning to a moved-from one revives it. */
    eka::Robot c = eka::Robot::from_urdf(xml, TIP, eka::Task::position);
    EkaRobot *rc = c.get();
    c = std::move(b);
    CHECK(eka_robot_n_joints(rc) == 0, "the assigned-over Robot was not freed");
    CHECK(c.get() == ra && c.task_dim() == M && !b, "move assignment");
    a = std::move(c);
    CHECK(a.get() == ra && !c, "move assignment to a moved-from robot");
    eka::Robot &alias = a;
    a = std::move(alias); /* self-move keeps the handle */
    CHECK(a.get() == ra && eka_robot_n_joints(ra) == N, "self-move");

    /* An allocator keeps its own robot: it steps after the Robot is gone. */
    eka::RobotAllocator al(a, cfg);
    Vec q0, y_ref;
    start_and_target(a, 1.0, q0, y_ref);
    a = eka::Robot();
    CHECK(eka_robot_n_joints(ra) == 0, "assigning an empty Robot frees");
    Vec qd(N, 0.0), tau(N);
    expect_ok("allocator outlives its robot", [&] { al.step(q0, qd, y_ref, tau); });
    eka::RobotAllocator al2(std::move(al));
    CHECK(!al && al2, "moved allocator");
    expect_error("moved-from step", EKA_NULL_POINTER, "eka_robot_allocator_step: a is NULL",
                 [&] { al.step(q0, qd, y_ref, tau); });
    expect_error("moved-from reset", EKA_NULL_POINTER, "eka_robot_allocator_reset: a is NULL",
                 [&] { al.reset(); });
    EkaRobotAllocator *r2 = al2.get();
    al2 = eka::RobotAllocator();
    CHECK(eka_robot_allocator_reset(r2) == EKA_INVALID_HANDLE, "assigned-over allocator freed");
    eka::Allocator p(eka::Allocator::default_config());
    eka::Allocator p2(std::move(p));
    CHECK(!p && p.n_joints() == 0 && p2.n_joints() == 3, "moved planar allocator");
    expect_error("moved-from planar", EKA_NULL_POINTER, "eka_allocator_step: a is NULL",
                 [&] { p.step(q0, q0, 0.0, 0.0, tau); });
}

/* 8 threads, each its own Robot and RobotAllocator, stepping at once; then 8 threads on one
 * shared Robot computing aba. Every thread's numbers are those of one thread (the C API), and
 * each reads its own error message. */
void threads(const std::string &xml) {
    const int THREADS = 8, SAMPLES = 200, STATES = 40;
    CRobot c(xml);
    EkaRobotConfig cfg;
    eka_robot_config_default(c.r, &cfg, sizeof cfg);
    std::vector<Vec> want(THREADS), got(THREADS);
    std::vector<Vec> starts(THREADS), targets(THREADS);
    {
        const eka::Robot r = eka::Robot::from_urdf(xml, TIP, eka::Task::pose);
        for (int t = 0; t < THREADS; t++) {
            start_and_target(r, 0.5 + 0.1 * t, starts[t], targets[t]);
            CHECK(c_loop(c.r, cfg, starts[t], targets[t], SAMPLES, want[t]), "reference loop %d",
                  t);
        }
    }
    std::vector<std::string> errors(THREADS);
    std::vector<int> own_message(THREADS, 0);
    std::vector<std::thread> pool;
    for (int t = 0; t < THREADS; t++)
        pool.emplace_back([&, t] {
            try {
                const eka::Robot r = eka::Robot::from_urdf(xml, TIP, eka::Task::pose);
                eka::RobotAllocator a(r, r.default_config());
                wrapper_loop(r, a, cfg, starts[t], targets[t], SAMPLES, got[t]);
                Vec j(10 + t);
                try {
                    r.jacobian(starts[t], j);
                } catch (const eka::Error &e) {
                    const std::string part = "len = " + std::to_string(10 + t) + ",";
                    own_message[t] = std::strstr(e.what(), part.c_str()) != nullptr;
                }
            } catch (const std::exception &e) {
                errors[t] = e.what();
            }
        });
    for (std::thread &th : pool) th.join();
    for (int t = 0; t < THREADS; t++) {
        CHECK(errors[t].empty(), "thread %d: %s", t, errors[t].c_str());
        CHECK(same(got[t], want[t]), "thread %d: its loop differs from the C API's alone", t);
        CHECK(own_message[t], "thread %d did not read its own error message", t);
    }

    /* One Robot, aba from every thread at once. */
    const eka::Robot shared = eka::Robot::from_urdf(xml, TIP, eka::Task::pose);
    std::vector<Vec> ref(STATES);
    for (int s = 0; s < STATES; s++) {
        const Vec q = state(N, s), qd = state(N, s + 1000), tau = state(N, s + 2000);
        ref[s].resize(N);
        eka_robot_aba(c.r, q.data(), qd.data(), tau.data(), N, GRAVITY, ref[s].data());
    }
    std::vector<int> wrong(THREADS, 0);
    pool.clear();
    for (int t = 0; t < THREADS; t++)
        pool.emplace_back([&, t] {
            Vec qdd(N);
            for (int rep = 0; rep < 5; rep++)
                for (int k = 0; k < STATES; k++) {
                    const int s = (k + 5 * t) % STATES;
                    const Vec q = state(N, s), qd = state(N, s + 1000), tau = state(N, s + 2000);
                    try {
                        shared.aba(q, qd, tau, GRAVITY, qdd);
                        wrong[t] += !same(qdd, ref[s]);
                    } catch (const std::exception &) {
                        wrong[t]++;
                    }
                }
        });
    for (std::thread &th : pool) th.join();
    for (int t = 0; t < THREADS; t++)
        CHECK(wrong[t] == 0, "shared robot, thread %d: %d aba results differ", t, wrong[t]);
}

} // namespace

int main(int argc, char **argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s <panda.urdf>\n", argv[0]);
        return 2;
    }
    const std::string xml = read_file(argv[1]);
    CHECK(!xml.empty(), "cannot read %s", argv[1]);
    try {
        const eka::Robot robot = eka::Robot::from_urdf_file(argv[1], TIP, eka::Task::pose);
        CHECK(robot.n_joints() == N && robot.task_dim() == M, "the Panda: n %zu m %zu",
              robot.n_joints(), robot.task_dim());
        bad_urdfs(argv[1], xml);
        wrong_sizes(robot);
        same_as_c(robot, xml);
        no_allocation(robot);
        raii_and_moves(xml);
        threads(xml);
    } catch (const std::exception &e) {
        CHECK(false, "unexpected exception: %s", e.what());
    }
    std::printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
