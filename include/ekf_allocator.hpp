/* A header-only C++17 wrapper over the native C API of ekf_allocator.h: the robot API
 * (eka_robot_*) as two RAII handles, eka::Robot and eka::RobotAllocator, and the planar
 * allocator (eka_allocator_*) as eka::Allocator. Link as for the C API (-lekf_allocator, or the
 * CMake target ekf_allocator::ekf_allocator); nothing else to build.
 *
 * Error model: exceptions. Every call that fails throws eka::Error, a std::runtime_error whose
 * status() is the EkaStatus the C function returned and whose what() is its eka_last_error
 * message ("eka_robot_pose: n = 6, but the robot has 7 joints"), read on the calling thread.
 * Exceptions were chosen over returned codes because every failure is a caller's mistake or a
 * bad URDF (wrong sizes, NaN inputs, a freed handle), not a condition a loop tests for every
 * sample, and because a C++ caller cannot forget to check them. A refused call changes nothing
 * (neither the handle's state nor the outputs), as in C, so catching and going on is safe.
 *
 * Arrays: eka::View<T> (ConstView for inputs, MutView for outputs) is a pointer and a size over
 * the caller's memory, made from a std::vector, a std::array, a C array or a pointer and a count;
 * nothing is copied. An empty view is passed as NULL (an optional output, or "no gravity"). The
 * C API checks every count against the robot (n joints, m task values, 6 n and n^2 entries); the
 * wrapper only checks that the arrays which share one count in C have the same size (else it
 * throws EKA_INVALID_INPUT and calls nothing), so that C never reads or writes past a view.
 * A view does not own its memory: never keep one past the call it is made for.
 *
 * The step path allocates nothing: RobotAllocator::step and Allocator::step call the C step
 * directly on the views; only a failure allocates (the exception and its message). Robot's
 * computations are const and may run on one Robot from several threads at once; an allocator
 * takes one thread at a time, as in C.
 *
 * Handles are move-only. A moved-from handle holds NULL: n_joints() is 0 and every other call
 * throws EKA_NULL_POINTER ("r is NULL"); assigning a live handle to it makes it usable again.
 *
 *   eka::Robot robot = eka::Robot::from_urdf_file("panda.urdf", "panda_hand_tcp", eka::Task::pose);
 *   EkaRobotConfig cfg = robot.default_config();
 *   eka::RobotAllocator alloc(robot, cfg);
 *   alloc.step(q, qd, y_ref, tau);                    // std::vector<double> or std::array
 *   robot.integrate(q, qd, tau, cfg.gravity, cfg.ts, q, qd);
 */
#ifndef EKF_ALLOCATOR_HPP
#define EKF_ALLOCATOR_HPP

#include <array>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "ekf_allocator.h"

namespace eka {

/* The task on the robot's tip: the C API's EKA_TASK_* codes. */
enum class Task : std::int32_t {
    planar = EKA_TASK_PLANAR,     /* x y (m = 2) */
    position = EKA_TASK_POSITION, /* x y z (m = 3) */
    pose = EKA_TASK_POSE,         /* x y z qw qx qy qz (m = 7) */
};

/* What a failed call throws: the C status and the library's message. */
class Error : public std::runtime_error {
public:
    Error(EkaStatus status, const std::string &message)
        : std::runtime_error(message), status_(status) {}
    EkaStatus status() const noexcept { return status_; }
    /* "EKA_INVALID_INPUT" and so on. */
    const char *status_name() const noexcept {
        const char *n = eka_status_name(static_cast<int>(status_));
        return n ? n : "EKA_UNKNOWN_STATUS";
    }

private:
    EkaStatus status_;
};

namespace detail {
/* Whether an array of U may be seen as an array of T (double as const double, not the reverse). */
template <class U, class T>
inline constexpr bool viewable = std::is_convertible_v<U (*)[], T (*)[]>;
template <class U, class T> using if_viewable = std::enable_if_t<viewable<U, T>>;
} // namespace detail

/* A non-owning view of `size` contiguous Ts at `data` (C++17 has no std::span). */
template <class T> class View {
public:
    using value_type = std::remove_const_t<T>;

    constexpr View() noexcept = default;
    constexpr View(T *data, std::size_t size) noexcept : data_(data), size_(size) {}
    template <std::size_t N> constexpr View(T (&a)[N]) noexcept : data_(a), size_(N) {}
    template <class U, std::size_t N, class = detail::if_viewable<U, T>>
    constexpr View(std::array<U, N> &a) noexcept : data_(a.data()), size_(N) {}
    template <class U, std::size_t N, class = detail::if_viewable<const U, T>>
    constexpr View(const std::array<U, N> &a) noexcept : data_(a.data()), size_(N) {}
    template <class U, class A, class = detail::if_viewable<U, T>>
    View(std::vector<U, A> &v) noexcept : data_(v.data()), size_(v.size()) {}
    template <class U, class A, class = detail::if_viewable<const U, T>>
    View(const std::vector<U, A> &v) noexcept : data_(v.data()), size_(v.size()) {}
    /* A MutView is a ConstView. */
    template <class U, class = std::enable_if_t<detail::viewable<U, T> && !std::is_same_v<U, T>>>
    constexpr View(View<U> v) noexcept : data_(v.data()), size_(v.size()) {}

    constexpr T *data() const noexcept { return data_; }
    constexpr std::size_t size() const noexcept { return size_; }
    constexpr bool empty() const noexcept { return size_ == 0; }
    constexpr T &operator[](std::size_t i) const noexcept { return data_[i]; }
    constexpr T *begin() const noexcept { return data_; }
    constexpr T *end() const noexcept { return data_ + size_; }
    /* What the C API is given: NULL for an empty view. */
    constexpr T *c_ptr() const noexcept { return size_ ? data_ : nullptr; }

private:
    T *data_ = nullptr;
    std::size_t size_ = 0;
};

using ConstView = View<const double>;
using MutView = View<double>;

namespace detail {

/* The calling thread's eka_last_error message. */
inline std::string last_error() {
    std::size_t len = eka_last_error(nullptr, 0);
    std::string s(len + 1, '\0');
    eka_last_error(&s[0], s.size());
    s.resize(len);
    return s;
}

[[noreturn]] inline void fail(EkaStatus s) { throw Error(s, last_error()); }

inline void check(EkaStatus s) {
    if (s != EKA_OK) fail(s);
}

/* An array argument of a C call, by name and size; an optional one may be empty (NULL). */
struct Arg {
    template <class T>
    Arg(const char *arg_name, View<T> v, bool may_be_empty = false) noexcept
        : name(arg_name), size(v.size()), optional(may_be_empty) {}
    const char *name;
    std::size_t size;
    bool optional;
};

[[noreturn]] inline void size_mismatch(const char *fn, const Arg &arg, const Arg &first) {
    throw Error(EKA_INVALID_INPUT, std::string(fn) + ": " + arg.name + " has " +
                                       std::to_string(arg.size) + " entries, but " + first.name +
                                       " has " + std::to_string(first.size) +
                                       " (they share one count n in C)");
}

/* The count n that C is given for `args`, the arrays of one call that C reads or writes with one
 * count: the size of the first that is required or not empty. Refuses, before C is called, any
 * other of another size (except an empty optional one), so that C never runs past a view. */
inline std::size_t count(const char *fn, std::initializer_list<Arg> args) {
    const Arg *first = nullptr;
    for (const Arg &a : args) {
        if (a.optional && a.size == 0) continue;
        if (!first)
            first = &a;
        else if (a.size != first->size)
            size_mismatch(fn, a, *first);
    }
    return first ? first->size : 0;
}

/* Gravity: empty (none) or 3 values. */
inline const double *gravity(const char *fn, ConstView g) {
    if (g.size() != 0 && g.size() != 3)
        throw Error(EKA_INVALID_INPUT, std::string(fn) + ": gravity has " +
                                           std::to_string(g.size()) +
                                           " entries, but it takes 3 (x y z) or none");
    return g.c_ptr();
}

/* A move-only owner of a C handle, freed by `Free`. */
template <class T, void (*Free)(T *)> class Handle {
public:
    Handle() noexcept = default;
    explicit Handle(T *p) noexcept : p_(p) {}
    Handle(Handle &&o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
    Handle &operator=(Handle &&o) noexcept {
        if (this != &o) {
            Free(p_);
            p_ = std::exchange(o.p_, nullptr);
        }
        return *this;
    }
    Handle(const Handle &) = delete;
    Handle &operator=(const Handle &) = delete;
    ~Handle() { Free(p_); }

    T *get() const noexcept { return p_; }

private:
    T *p_ = nullptr;
};

} // namespace detail

/* A robot: the serial chain of a URDF from its root to a tip, and a task on the tip. */
class Robot {
public:
    /* The joints' limits (eka_robot_limits), n entries each. */
    struct Limits {
        std::vector<double> lower, upper, velocity;
    };

    /* Throws EKA_INVALID_ROBOT with the file, the element and the rule for a bad URDF. */
    static Robot from_urdf_file(const std::string &path, const std::string &tip, Task task) {
        EkaRobot *r = nullptr;
        detail::check(eka_robot_from_urdf_file(path.c_str(), tip.c_str(),
                                               static_cast<EkaTask>(task), &r));
        return Robot(r);
    }

    /* From the URDF text itself (UTF-8; not kept). */
    static Robot from_urdf(std::string_view xml, const std::string &tip, Task task) {
        EkaRobot *r = nullptr;
        detail::check(eka_robot_from_urdf(xml.data(), xml.size(), tip.c_str(),
                                          static_cast<EkaTask>(task), &r));
        return Robot(r);
    }

    Robot() noexcept = default; /* holds nothing, as a moved-from robot */

    /* The C handle (NULL when moved from), still owned by this Robot. */
    EkaRobot *get() const noexcept { return h_.get(); }
    explicit operator bool() const noexcept { return get() != nullptr; }

    /* n, the moving joints from the root to the tip; 0 when moved from. */
    std::size_t n_joints() const noexcept { return eka_robot_n_joints(get()); }
    /* m, the task's number of values: 2, 3 or 7; 0 when moved from. */
    std::size_t task_dim() const noexcept { return eka_robot_task_dim(get()); }

    /* Any output may be empty (not written); the others have the size n of the first given. */
    void limits(MutView lower, MutView upper, MutView velocity) const {
        const std::size_t n = detail::count(
            "eka::Robot::limits",
            {{"lower", lower, true}, {"upper", upper, true}, {"velocity", velocity, true}});
        detail::check(
            eka_robot_limits(get(), n, lower.c_ptr(), upper.c_ptr(), velocity.c_ptr()));
    }

    Limits limits() const {
        const std::size_t n = n_joints();
        Limits l{std::vector<double>(n), std::vector<double>(n), std::vector<double>(n)};
        limits(l.lower, l.upper, l.velocity);
        return l;
    }

    /* The defaults of an allocator on this robot (those of its <Name>Allocator FMU). */
    EkaRobotConfig default_config() const {
        EkaRobotConfig cfg;
        detail::check(eka_robot_config_default(get(), &cfg, sizeof cfg));
        return cfg;
    }

    /* y (m values) at q (n). */
    void pose(ConstView q, MutView y_out) const {
        detail::check(eka_robot_pose(get(), q.data(), q.size(), y_out.data(), y_out.size()));
    }

    std::vector<double> pose(ConstView q) const {
        std::vector<double> y(task_dim());
        pose(q, y);
        return y;
    }

    /* The 6 x n geometric Jacobian, column-major (entry (i, j) at j_out[6 j + i]). */
    void jacobian(ConstView q, MutView j_out) const {
        detail::check(eka_robot_jacobian(get(), q.data(), q.size(), j_out.data(), j_out.size()));
    }

    /* pose and jacobian in one forward-kinematics pass: the same values for half the work. */
    void kinematics(ConstView q, MutView y_out, MutView j_out) const {
        detail::check(eka_robot_kinematics(get(), q.data(), q.size(), y_out.data(), y_out.size(),
                                           j_out.data(), j_out.size()));
    }

    /* Inverse dynamics: tau (n) for qdd at (q, qd) under gravity (3 values, or empty: none). */
    void rnea(ConstView q, ConstView qd, ConstView qdd, ConstView gravity, MutView tau_out) const {
        static const char fn[] = "eka::Robot::rnea";
        const std::size_t n =
            detail::count(fn, {{"q", q}, {"qd", qd}, {"qdd", qdd}, {"tau_out", tau_out}});
        detail::check(eka_robot_rnea(get(), q.data(), qd.data(), qdd.data(), n,
                                     detail::gravity(fn, gravity), tau_out.data()));
    }

    /* The gravity torques g(q) (n). */
    void gravity(ConstView q, ConstView gravity, MutView tau_out) const {
        static const char fn[] = "eka::Robot::gravity";
        const std::size_t n = detail::count(fn, {{"q", q}, {"tau_out", tau_out}});
        detail::check(eka_robot_gravity(get(), q.data(), n, detail::gravity(fn, gravity),
                                        tau_out.data()));
    }

    /* M(q), n x n (symmetric). */
    void mass_matrix(ConstView q, MutView m_out) const {
        detail::check(
            eka_robot_mass_matrix(get(), q.data(), q.size(), m_out.data(), m_out.size()));
    }

    /* Forward dynamics: qdd (n) at (q, qd) under tau and gravity. */
    void aba(ConstView q, ConstView qd, ConstView tau, ConstView gravity, MutView qdd_out) const {
        static const char fn[] = "eka::Robot::aba";
        const std::size_t n =
            detail::count(fn, {{"q", q}, {"qd", qd}, {"tau", tau}, {"qdd_out", qdd_out}});
        detail::check(eka_robot_aba(get(), q.data(), qd.data(), tau.data(), n,
                                    detail::gravity(fn, gravity), qdd_out.data()));
    }

    /* The arm FMU's plant: (q, qd) advanced by h s under tau held; the outputs may be q, qd. */
    void integrate(ConstView q, ConstView qd, ConstView tau, ConstView gravity, double h,
                   MutView q_out, MutView qd_out) const {
        static const char fn[] = "eka::Robot::integrate";
        const std::size_t n = detail::count(
            fn, {{"q", q}, {"qd", qd}, {"tau", tau}, {"q_out", q_out}, {"qd_out", qd_out}});
        detail::check(eka_robot_integrate(get(), q.data(), qd.data(), tau.data(), n,
                                          detail::gravity(fn, gravity), h, q_out.data(),
                                          qd_out.data()));
    }

private:
    explicit Robot(EkaRobot *r) noexcept : h_(r) {}
    detail::Handle<EkaRobot, eka_robot_free> h_;
};

/* The allocator on a robot: it keeps its own copy of the robot, which may be destroyed first. */
class RobotAllocator {
public:
    /* Throws EKA_INVALID_CONFIG naming the field of a `cfg` out of range. */
    RobotAllocator(const Robot &robot, const EkaRobotConfig &cfg) {
        EkaRobotAllocator *a = nullptr;
        detail::check(eka_robot_allocator_new(robot.get(), &cfg, &a));
        h_ = Handle(a);
    }

    RobotAllocator() noexcept = default; /* holds nothing, as a moved-from allocator */

    EkaRobotAllocator *get() const noexcept { return h_.get(); }
    explicit operator bool() const noexcept { return get() != nullptr; }

    /* One sample every Ts: tau (n, gravity compensation included) and, unless dq_out is empty,
     * the increments dq (n) from q, qd (n) and y_ref (m). Allocates nothing unless it throws. */
    void step(ConstView q, ConstView qd, ConstView y_ref, MutView tau_out,
              MutView dq_out = MutView()) {
        const std::size_t n =
            detail::count("eka::RobotAllocator::step",
                          {{"q", q}, {"qd", qd}, {"tau_out", tau_out}, {"dq_out", dq_out, true}});
        detail::check(eka_robot_allocator_step(get(), q.data(), qd.data(), n, y_ref.data(),
                                               y_ref.size(), tau_out.data(), dq_out.c_ptr()));
    }

    /* Back to the state right after construction. */
    void reset() { detail::check(eka_robot_allocator_reset(get())); }

private:
    using Handle = detail::Handle<EkaRobotAllocator, eka_robot_allocator_free>;
    Handle h_;
};

/* The planar allocator of the paper's arm (eka_allocator_*), for completeness. */
class Allocator {
public:
    /* The crate's defaults: the paper's arm and tuning. */
    static EkaConfig default_config() {
        EkaConfig cfg;
        detail::check(eka_config_default(&cfg, sizeof cfg));
        return cfg;
    }

    explicit Allocator(const EkaConfig &cfg) {
        EkaAllocator *a = nullptr;
        detail::check(eka_allocator_new(&cfg, &a));
        h_ = Handle(a);
    }

    Allocator() noexcept = default;

    EkaAllocator *get() const noexcept { return h_.get(); }
    explicit operator bool() const noexcept { return get() != nullptr; }
    std::size_t n_joints() const noexcept { return eka_allocator_n_joints(get()); }

    /* One sample: tau (n) and, unless dq_out is empty, dq (n) toward (x, y). */
    void step(ConstView q, ConstView qd, double y_ref_x, double y_ref_y, MutView tau_out,
              MutView dq_out = MutView()) {
        const std::size_t n =
            detail::count("eka::Allocator::step",
                          {{"q", q}, {"qd", qd}, {"tau_out", tau_out}, {"dq_out", dq_out, true}});
        detail::check(eka_allocator_step(get(), q.data(), qd.data(), n, y_ref_x, y_ref_y,
                                         tau_out.data(), dq_out.c_ptr()));
    }

    void reset() { detail::check(eka_allocator_reset(get())); }

private:
    using Handle = detail::Handle<EkaAllocator, eka_allocator_free>;
    Handle h_;
};

} // namespace eka

#endif /* EKF_ALLOCATOR_HPP */
