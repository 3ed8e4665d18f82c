// Our side of the timings through the C API: the robot API of libekf_allocator
// (include/ekf_allocator.h) called from a peer's own process, so that a batch of ours and a batch
// of the peer's run in one process, alternated (peer::alternate). Both peers include this;
// the Makefile links them to target/release/libekf_allocator.so. Commands, besides
// peer.hpp's:
//
//   ours <task> <tip> <urdf>     loads the robot (task: an EKA_TASK_* code; the URDF's path is the
//                                rest of the line) and an allocator on it with the defaults of
//                                eka_robot_config_default -> n m
//   capi fk q[n]                 -> y[m] J[6n] (eka_robot_kinematics: one pass; J column-major)
//   capi rnea q qd qdd           -> tau (eka_robot_rnea under the peer's own gravity)
//   capi fd q qd tau             -> qdd (eka_robot_aba under the peer's own gravity)
//   capi step q qd y_ref         -> tau[n] dq[n] of one step of the allocator, reset first
//   bench capi-<what> N R args   -> as peer.hpp's bench, of ours through the C API
//   pair <what> N R args         -> ours[R] theirs[R], ns per call: R rounds in this process, each
//                                   a batch of ours next to one of the peer's (peer::alternate)
//
// <what> and its args: `fkj q` (the tip's pose and Jacobian in one pass: eka_robot_kinematics),
// `jac q` (eka_robot_jacobian alone, whose FK pass gives the pose it does not return), `rnea q qd
// qdd`, `fd q qd tau`, `step q0 y_ref v[6]` (ours: eka_robot_allocator_step in a kinematic loop
// q <- q + dq from q0 towards y_ref with qd = 0, the loop going on across batches; the peer's:
// what it names for it, e.g. KDL's velocity IK of the twist v at q0). A peer answers `err` for a
// <what> it has nothing for.
#pragma once

#include <ekf_allocator.h>

#include <array>
#include <functional>
#include <string>
#include <vector>

#include "peer.hpp"

namespace capi {

using Args = std::vector<std::vector<double>>;
// The peer's computation for <what> on `args` as a timed call, or an empty function.
using Theirs = std::function<std::function<double()>(const std::string&, const Args&)>;

class Ours {
 public:
  explicit Ours(std::array<double, 3> gravity) : g_(gravity) {}
  ~Ours() {
    eka_robot_allocator_free(alloc_);
    eka_robot_free(robot_);
  }
  Ours(const Ours&) = delete;
  Ours& operator=(const Ours&) = delete;

  // Answers one command of the list above; false for a command that is not one of them.
  bool handle(const std::string& cmd, std::istringstream& in, const Theirs& theirs) {
    if (cmd == "ours") {
      load(in);
    } else if (robot_ == nullptr && (cmd == "capi" || cmd == "pair")) {
      err("no robot: send `ours` first");
    } else if (cmd == "capi") {
      check(in);
    } else if (cmd == "bench" || cmd == "pair") {
      const auto at = in.tellg();
      std::string what;
      in >> what;
      const bool pair = cmd == "pair";
      if (!pair) {
        if (what.rfind("capi-", 0) != 0) {
          in.seekg(at);  // the peer's own bench
          return false;
        }
        if (robot_ == nullptr) return fail("no robot: send `ours` first");
        what = what.substr(5);
      }
      long calls;
      int rounds;
      in >> calls >> rounds;
      Args args = read_args(what, in);
      if (args.empty()) return fail("unknown computation " + what);
      int bad = 0;
      std::function<double()> mine = ours(what, args, bad);
      std::vector<double> times;
      if (pair) {
        std::function<double()> other = theirs(what, args);
        if (!other) return fail("the peer has nothing for " + what);
        times = peer::alternate(calls, rounds, mine, other);
      } else {
        times = {peer::median_ns(calls, rounds, mine)};
      }
      if (bad) return fail("a call failed: " + last_error());
      peer::answer(times);
    } else {
      return false;
    }
    return true;
  }

 private:
  std::array<double, 3> g_;
  EkaRobot* robot_ = nullptr;
  EkaRobotAllocator* alloc_ = nullptr;
  std::size_t n_ = 0, m_ = 0;
  std::vector<double> y_, j_, out_, tau_, dq_, zero_, loop_q_;
  bool looping_ = false;

  static std::string last_error() {
    char buf[512];
    eka_last_error(buf, sizeof buf);
    return buf;
  }

  static void err(const std::string& what) { std::cout << "err " << what << '\n' << std::flush; }
  // An answered command that failed.
  static bool fail(const std::string& what) {
    err(what);
    return true;
  }

  void load(std::istringstream& in) {
    int task;
    std::string tip, path;
    in >> task >> tip >> std::ws;
    std::getline(in, path);
    eka_robot_allocator_free(alloc_);
    eka_robot_free(robot_);
    alloc_ = nullptr;
    robot_ = nullptr;
    looping_ = false;
    EkaRobotConfig cfg;
    if (eka_robot_from_urdf_file(path.c_str(), tip.c_str(), EkaTask(task), &robot_) != EKA_OK ||
        eka_robot_config_default(robot_, &cfg, sizeof cfg) != EKA_OK ||
        eka_robot_allocator_new(robot_, &cfg, &alloc_) != EKA_OK) {
      err(last_error());
      return;
    }
    n_ = eka_robot_n_joints(robot_);
    m_ = eka_robot_task_dim(robot_);
    y_.assign(m_, 0.0);
    j_.assign(6 * n_, 0.0);
    for (auto* v : {&out_, &tau_, &dq_, &zero_, &loop_q_}) v->assign(n_, 0.0);
    peer::answer({double(n_), double(m_)});
  }

  // The arguments of <what> (see the list above); empty for an unknown <what>.
  Args read_args(const std::string& what, std::istringstream& in) const {
    if (what == "fkj" || what == "jac") return {peer::read(in, n_)};
    if (what == "rnea" || what == "fd")
      return {peer::read(in, n_), peer::read(in, n_), peer::read(in, n_)};
    if (what == "step") return {peer::read(in, n_), peer::read(in, m_), peer::read(in, 6)};
    return {};
  }

  // Our call of <what>, through the C API; `bad` counts the calls that did not return EKA_OK.
  std::function<double()> ours(const std::string& what, const Args& a, int& bad) {
    const double* g = g_.data();
    if (what == "fkj")
      return [this, &a, &bad] {
        bad += eka_robot_kinematics(robot_, a[0].data(), n_, y_.data(), m_, j_.data(),
                                    j_.size()) != EKA_OK;
        return y_[0] + j_[0];
      };
    if (what == "jac")
      return [this, &a, &bad] {
        bad += eka_robot_jacobian(robot_, a[0].data(), n_, j_.data(), j_.size()) != EKA_OK;
        return j_[0];
      };
    if (what == "rnea")
      return [this, &a, &bad, g] {
        bad += eka_robot_rnea(robot_, a[0].data(), a[1].data(), a[2].data(), n_, g,
                              out_.data()) != EKA_OK;
        return out_[0];
      };
    if (what == "fd")
      return [this, &a, &bad, g] {
        bad += eka_robot_aba(robot_, a[0].data(), a[1].data(), a[2].data(), n_, g,
                             out_.data()) != EKA_OK;
        return out_[0];
      };
    // step
    if (!looping_) {
      loop_q_ = a[0];
      looping_ = true;
    }
    return [this, &a, &bad] {
      bad += eka_robot_allocator_step(alloc_, loop_q_.data(), zero_.data(), n_, a[1].data(), m_,
                                      tau_.data(), dq_.data()) != EKA_OK;
      for (std::size_t i = 0; i < n_; ++i) loop_q_[i] += dq_[i];
      return dq_[0];
    };
  }

  // `capi fk|rnea|fd|step ...`: one call of ours, its outputs.
  void check(std::istringstream& in) {
    std::string what;
    in >> what;
    auto q = peer::read(in, n_);
    EkaStatus s;
    std::vector<double> v;
    if (what == "fk") {
      s = eka_robot_kinematics(robot_, q.data(), n_, y_.data(), m_, j_.data(), j_.size());
      v = y_;
      v.insert(v.end(), j_.begin(), j_.end());
    } else if (what == "rnea" || what == "fd") {
      auto qd = peer::read(in, n_), x = peer::read(in, n_);
      s = (what == "rnea" ? eka_robot_rnea : eka_robot_aba)(robot_, q.data(), qd.data(),
                                                             x.data(), n_, g_.data(), out_.data());
      v = out_;
    } else if (what == "step") {
      auto qd = peer::read(in, n_), y_ref = peer::read(in, m_);
      s = eka_robot_allocator_reset(alloc_);
      if (s == EKA_OK)
        s = eka_robot_allocator_step(alloc_, q.data(), qd.data(), n_, y_ref.data(), m_,
                                     tau_.data(), dq_.data());
      looping_ = false;  // a timed loop starts again from its q0
      v = tau_;
      v.insert(v.end(), dq_.begin(), dq_.end());
    } else {
      return err("unknown capi " + what);
    }
    if (s != EKA_OK) return err(last_error());
    peer::answer(v);
  }
};

}  // namespace capi
