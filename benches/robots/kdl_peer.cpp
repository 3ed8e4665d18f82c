// KDL (Debian's liborocos-kdl-dev) as a peer of eka-chain, on the chain our URDF reader cut out:
// KDL has no URDF parser without ROS, so bench-robots writes the chain (`bench-robots
// --export-kdl`) in KDL's segment convention and this program builds the KDL::Chain from it.
//
//   kdl_peer <chain file>
//
// The chain file, one record a line (lengths in m, angles in rad, masses in kg, inertias in
// kg m^2):
//   gravity gx gy gz
//   joint R|P <name> px py pz ax ay az R00 R01 R02 R10 R11 R12 R20 R21 R22
//         m cx cy cz Ixx Ixy Ixz Iyy Iyz Izz
//   tip R00 .. R22 px py pz
// A joint record is one segment: the joint frame at (R, p) in the parent body's frame, the
// axis a in the joint frame (so R a in the parent's, as KDL's Joint(origin, axis) wants it),
// the child body's frame = the joint frame moved by q, and the child body's mass, centre of mass
// and inertia about the centre of mass in that frame. KDL's Segment(joint, f_tip) keeps
// joint.pose(0)^-1 f_tip, so pose(q) = Frame(Rot(R a, q), p) (R, 0) = (R Rot(a, q), p): the
// URDF's convention. The tip record is a fixed segment from the last body to the tip link.
//
// Commands (peer.hpp), and:
//   ik pinv|wdls q[n] v[6]  -> qdot[n] of ChainIkSolverVel_pinv / _wdls for the twist v
//                              (linear, angular; root frame), and the solver's return code last
//   ikset lambda eps wx[6]  -> wdls: setLambda(lambda), setEps(eps), setWeightTS(diag(wx)); and
//                              pinv is then wdls with these weights and lambda 1e-12 when any
//                              wx is 0 (ChainIkSolverVel_pinv has no task weighting)
//   iklimits lo[n] hi[n]    -> ChainIkSolverPos_NR_JL with these limits, ChainIkSolverVel_pinv,
//                              maxiter 1 and eps 0: one Newton step a call (TRAC-IK's test
//                              calls it so too, the caller holding the budget)
//   iksolve tol budget q0[n] p[3] R[9]
//                           -> found seconds steps q[n]: from q0 towards the frame (p, R
//                              row-major), an NR_JL call at a time until |Δp| < tol (m) and the
//                              angle of diff's rotation < tol (rad), checked before each call by
//                              ChainFkSolverPos_recursive, or `budget` s of steady_clock passed
//   jac q[n]                -> p[3] R[9] J[6n] of ChainFkSolverPos_recursive and
//                              ChainJntToJacSolver (J column-major, linear rows first, root frame,
//                              reference point the tip), the `fkj` that `pair` times
// and capi.hpp's: our robot API in this process, `pair` timing it against KDL's fkj (JntToCart +
// JntToJac), jac (JntToJac), rnea (ChainIdSolver_RNE), fd (ChainFdSolver_RNE) and, for `step`,
// one ChainIkSolverVel_wdls::CartToJnt of the twist v at q0 (KDL's defaults: no damping, unit
// weights), a different computation than the EKF step it is timed next to.
#include <kdl/chain.hpp>
#include <kdl/chainfdsolver_recursive_newton_euler.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainidsolver_recursive_newton_euler.hpp>
#include <kdl/chainiksolverpos_nr_jl.hpp>
#include <kdl/chainiksolvervel_pinv.hpp>
#include <kdl/chainiksolvervel_wdls.hpp>
#include <kdl/chainjnttojacsolver.hpp>

#include <chrono>
#include <fstream>
#include <memory>

#include "capi.hpp"
#include "peer.hpp"

namespace {

KDL::Rotation rotation(std::istringstream& in) {
  auto r = peer::read(in, 9);
  return KDL::Rotation(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]);
}

KDL::Vector vec(std::istringstream& in) {
  auto v = peer::read(in, 3);
  return KDL::Vector(v[0], v[1], v[2]);
}

bool load(const char* path, KDL::Chain& chain, KDL::Vector& gravity) {
  std::ifstream f(path);
  if (!f) return false;
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream in(line);
    std::string what;
    in >> what;
    if (what == "gravity") {
      gravity = vec(in);
    } else if (what == "joint") {
      std::string kind, name;
      in >> kind >> name;
      KDL::Vector p = vec(in), a = vec(in);
      KDL::Rotation r = rotation(in);
      double m;
      in >> m;
      KDL::Vector c = vec(in);
      auto i = peer::read(in, 6);  // Ixx Ixy Ixz Iyy Iyz Izz
      KDL::RotationalInertia ic(i[0], i[3], i[5], i[1], i[2], i[4]);
      KDL::Joint j(name, p, r * a, kind == "P" ? KDL::Joint::TransAxis : KDL::Joint::RotAxis);
      chain.addSegment(KDL::Segment(name, j, KDL::Frame(r, p), KDL::RigidBodyInertia(m, c, ic)));
    } else if (what == "tip") {
      KDL::Rotation r = rotation(in);
      KDL::Vector p = vec(in);
      chain.addSegment(KDL::Segment("tip", KDL::Joint(KDL::Joint::Fixed), KDL::Frame(r, p)));
    } else if (!what.empty()) {
      return false;
    }
  }
  return chain.getNrOfJoints() > 0;
}

KDL::JntArray jnt(const std::vector<double>& v) {
  KDL::JntArray a(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) a(i) = v[i];
  return a;
}

// p[3] R[9] (row-major) of a frame, as the answer of `fk` gives them.
std::vector<double> pose(const KDL::Frame& f) {
  std::vector<double> v{f.p.x(), f.p.y(), f.p.z()};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) v.push_back(f.M(r, c));
  return v;
}

std::vector<double> vals(const KDL::JntArray& a) {
  return std::vector<double>(a.data.data(), a.data.data() + a.rows());
}

}  // namespace

int main(int argc, char** argv) {
  KDL::Chain chain;
  KDL::Vector gravity(0, 0, -9.81);
  if (argc != 2 || !load(argv[1], chain, gravity)) {
    std::cerr << "usage: kdl_peer <chain file> (a file bench-robots --export-kdl wrote)\n";
    return 2;
  }
  const std::size_t n = chain.getNrOfJoints();
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::ChainIdSolver_RNE id(chain, gravity);
  KDL::ChainFdSolver_RNE fd(chain, gravity);
  KDL::ChainIkSolverVel_pinv pinv(chain);
  KDL::ChainIkSolverVel_wdls wdls(chain);
  auto weighted_pinv = std::make_unique<KDL::ChainIkSolverVel_wdls>(chain);
  bool weighted = false;
  KDL::ChainJntToJacSolver jac(chain);
  KDL::ChainIkSolverVel_pinv nr_vel(chain);  // NR_JL's, never changed by ikset
  std::unique_ptr<KDL::ChainIkSolverPos_NR_JL> nr_jl;
  KDL::ChainIkSolverVel_wdls wdls_speed(chain);  // never changed by ikset
  KDL::Wrenches none(chain.getNrOfSegments(), KDL::Wrench::Zero());
  KDL::JntArray out(n);
  KDL::Jacobian J(n);
  KDL::Frame f;
  capi::Ours ours({gravity.x(), gravity.y(), gravity.z()});
  // KDL's side of capi.hpp's `pair`: the arrays converted once, before the timed calls.
  KDL::JntArray a0, a1, a2;
  KDL::Twist twist;
  capi::Theirs theirs = [&](const std::string& what, const capi::Args& a) {
    std::function<double()> f0;
    a0 = jnt(a[0]);
    if (what == "fkj")
      f0 = [&] {
        fk.JntToCart(a0, f);
        jac.JntToJac(a0, J);
        return f.p.x() + J(0, 0);
      };
    else if (what == "jac")
      f0 = [&] {
        jac.JntToJac(a0, J);
        return J(0, 0);
      };
    else if (what == "rnea" || what == "fd") {
      a1 = jnt(a[1]);
      a2 = jnt(a[2]);
      if (what == "rnea")
        f0 = [&] {
          id.CartToJnt(a0, a1, a2, none, out);
          return out(0);
        };
      else
        f0 = [&] {
          fd.CartToJnt(a0, a1, a2, none, out);
          return out(0);
        };
    } else if (what == "step") {
      const auto& v = a[2];
      twist = KDL::Twist(KDL::Vector(v[0], v[1], v[2]), KDL::Vector(v[3], v[4], v[5]));
      f0 = [&] {
        wdls_speed.CartToJnt(a0, twist, out);
        return out(0);
      };
    }
    return f0;
  };
  peer::serve([&](const std::string& cmd, std::istringstream& in) {
    if (ours.handle(cmd, in, theirs)) return true;
    if (cmd == "fk") {
      fk.JntToCart(jnt(peer::read(in, n)), f);
      peer::answer(pose(f));
    } else if (cmd == "jac") {
      auto q = jnt(peer::read(in, n));
      fk.JntToCart(q, f);
      jac.JntToJac(q, J);
      std::vector<double> v = pose(f);
      v.insert(v.end(), J.data.data(), J.data.data() + 6 * n);
      peer::answer(v);
    } else if (cmd == "rnea" || cmd == "fd") {
      auto q = jnt(peer::read(in, n)), qd = jnt(peer::read(in, n)), x = jnt(peer::read(in, n));
      if (cmd == "rnea")
        id.CartToJnt(q, qd, x, none, out);
      else
        fd.CartToJnt(q, qd, x, none, out);
      peer::answer(vals(out));
    } else if (cmd == "bench") {
      std::string what;
      long calls;
      int batches;
      in >> what >> calls >> batches;
      auto q = jnt(peer::read(in, n)), qd = jnt(peer::read(in, n)), x = jnt(peer::read(in, n));
      const bool rnea = what == "rnea";  // not a string compare per timed call
      double ns = peer::median_ns(calls, batches, [&] {
        if (rnea)
          id.CartToJnt(q, qd, x, none, out);
        else
          fd.CartToJnt(q, qd, x, none, out);
        return out(0);
      });
      peer::answer({ns});
    } else if (cmd == "ikset") {
      double lambda, eps;
      in >> lambda >> eps;
      auto w = peer::read(in, 6);
      Eigen::MatrixXd wx = Eigen::MatrixXd::Zero(6, 6);
      weighted = false;
      for (int i = 0; i < 6; ++i) {
        wx(i, i) = w[i];
        weighted = weighted || w[i] == 0.0;
      }
      wdls.setLambda(lambda);
      wdls.setEps(eps);
      wdls.setWeightTS(wx);
      weighted_pinv->setLambda(1e-12);
      weighted_pinv->setWeightTS(wx);
      peer::answer({});
    } else if (cmd == "iklimits") {
      auto lo = jnt(peer::read(in, n)), hi = jnt(peer::read(in, n));
      nr_jl = std::make_unique<KDL::ChainIkSolverPos_NR_JL>(chain, lo, hi, fk, nr_vel, 1, 0.0);
      peer::answer({});
    } else if (cmd == "iksolve") {
      if (!nr_jl) return false;
      double tol, budget;
      in >> tol >> budget;
      KDL::JntArray q = jnt(peer::read(in, n)), next(n);
      KDL::Vector p = vec(in);
      KDL::Frame target(rotation(in), p);
      auto t0 = std::chrono::steady_clock::now();
      double found = 0, seconds = 0, steps = 0;
      for (;;) {
        fk.JntToCart(q, f);
        KDL::Twist d = KDL::diff(f, target);
        found = d.vel.Norm() < tol && d.rot.Norm() < tol;
        seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (found || seconds >= budget) break;
        nr_jl->CartToJnt(q, target, next);
        q = next;
        ++steps;
      }
      std::vector<double> r{found, seconds, steps};
      auto v = vals(q);
      r.insert(r.end(), v.begin(), v.end());
      peer::answer(r);
    } else if (cmd == "ik") {
      std::string which;
      in >> which;
      auto q = jnt(peer::read(in, n));
      auto v = peer::read(in, 6);
      KDL::Twist t(KDL::Vector(v[0], v[1], v[2]), KDL::Vector(v[3], v[4], v[5]));
      int rc;
      if (which == "wdls")
        rc = wdls.CartToJnt(q, t, out);
      else if (weighted)
        rc = weighted_pinv->CartToJnt(q, t, out);
      else
        rc = pinv.CartToJnt(q, t, out);
      auto r = vals(out);
      r.push_back(rc);
      peer::answer(r);
    } else {
      return false;
    }
    return true;
  });
  return 0;
}
