// Pinocchio's C++ (the headers and libraries the `pin` wheel ships in the venv's cmeel.prefix)
// as a peer of eka-chain. It reads the URDF itself (its urdfdom parser), then locks every joint
// that is not in our chain at 0 (pinocchio::buildReducedModel), as tests/python's Pinocchio
// checks do; the tip is the frame of the tip link.
//
//   pin_peer <urdf> <tip link> <joint name>...     (the chain's joints, root to tip)
//
// Commands: those of peer.hpp (fk of the tip frame, rnea, fd = aba, bench rnea|fd, jac) and
// capi.hpp's: our robot API in this process, `pair` timing it against Pinocchio's fkj and jac
// (both computeFrameJacobian(LOCAL_WORLD_ALIGNED) of the tip frame, which also sets the frame's
// placement data.oMf[tip]: the pose and J in one pass), rnea (pinocchio::rnea) and fd
// (pinocchio::aba); it has nothing for `step`.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include "capi.hpp"
#include "peer.hpp"

int main(int argc, char** argv) {
  if (argc < 4) {
    std::cerr << "usage: pin_peer <urdf> <tip link> <joint name>...\n";
    return 2;
  }
  pinocchio::Model full;
  pinocchio::urdf::buildModel(argv[1], full);
  std::vector<std::string> chain(argv + 3, argv + argc);
  std::vector<pinocchio::JointIndex> lock;
  for (pinocchio::JointIndex j = 1; j < (pinocchio::JointIndex)full.njoints; ++j)
    if (std::find(chain.begin(), chain.end(), full.names[j]) == chain.end()) lock.push_back(j);
  pinocchio::Model model =
      pinocchio::buildReducedModel(full, lock, pinocchio::neutral(full));
  const std::size_t n = model.nv;
  if (n != chain.size() || model.nq != model.nv || !model.existFrame(argv[2])) {
    std::cerr << "pin_peer: the reduced model has nq = " << model.nq << ", nv = " << model.nv
              << " for " << chain.size() << " chain joints, or no frame " << argv[2] << "\n";
    return 1;
  }
  for (std::size_t i = 0; i < n; ++i)
    if (model.names[i + 1] != chain[i]) {
      std::cerr << "pin_peer: joint " << i + 1 << " is " << model.names[i + 1] << ", not "
                << chain[i] << "\n";
      return 1;
    }
  const auto tip = model.getFrameId(argv[2]);
  pinocchio::Data data(model);
  auto vec = [&](std::istringstream& in) {
    auto v = peer::read(in, n);
    return Eigen::VectorXd(Eigen::Map<Eigen::VectorXd>(v.data(), n));
  };
  auto vals = [](const Eigen::VectorXd& x) {
    return std::vector<double>(x.data(), x.data() + x.size());
  };
  // p[3] R[9] (row-major) of a placement, as the answer of `fk` gives them.
  auto pose = [](const pinocchio::SE3& f) {
    std::vector<double> v{f.translation()(0), f.translation()(1), f.translation()(2)};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) v.push_back(f.rotation()(r, c));
    return v;
  };
  // Every column of the tip's Jacobian is written by computeFrameJacobian (all joints support
  // the tip), so it is zeroed once, not before each call.
  pinocchio::Data::Matrix6x J = pinocchio::Data::Matrix6x::Zero(6, n);
  const auto& g = model.gravity.linear();
  capi::Ours ours({g(0), g(1), g(2)});
  // Pinocchio's side of capi.hpp's `pair`: the arrays converted once, before the timed calls.
  Eigen::VectorXd a0, a1, a2;
  capi::Theirs theirs = [&](const std::string& what, const capi::Args& a) {
    std::function<double()> f;
    auto eig = [](const std::vector<double>& v) {
      return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(v.data(), v.size()));
    };
    a0 = eig(a[0]);
    if (what == "fkj" || what == "jac")
      f = [&] {
        pinocchio::computeFrameJacobian(model, data, a0, tip, pinocchio::LOCAL_WORLD_ALIGNED, J);
        return data.oMf[tip].translation()(0) + J(0, 0);
      };
    else if (what == "rnea" || what == "fd") {
      a1 = eig(a[1]);
      a2 = eig(a[2]);
      if (what == "rnea")
        f = [&] { return pinocchio::rnea(model, data, a0, a1, a2)(0); };
      else
        f = [&] { return pinocchio::aba(model, data, a0, a1, a2)(0); };
    }
    return f;
  };
  peer::serve([&](const std::string& cmd, std::istringstream& in) {
    if (ours.handle(cmd, in, theirs)) return true;
    if (cmd == "jac") {
      Eigen::VectorXd q = vec(in);
      pinocchio::computeFrameJacobian(model, data, q, tip, pinocchio::LOCAL_WORLD_ALIGNED, J);
      std::vector<double> v = pose(data.oMf[tip]);
      v.insert(v.end(), J.data(), J.data() + 6 * n);
      peer::answer(v);
    } else if (cmd == "fk") {
      Eigen::VectorXd q = vec(in);
      pinocchio::forwardKinematics(model, data, q);
      peer::answer(pose(pinocchio::updateFramePlacement(model, data, tip)));
    } else if (cmd == "rnea" || cmd == "fd") {
      Eigen::VectorXd q = vec(in), qd = vec(in), x = vec(in);
      if (cmd == "rnea")
        peer::answer(vals(pinocchio::rnea(model, data, q, qd, x)));
      else
        peer::answer(vals(pinocchio::aba(model, data, q, qd, x)));
    } else if (cmd == "bench") {
      std::string what;
      long calls;
      int batches;
      in >> what >> calls >> batches;
      Eigen::VectorXd q = vec(in), qd = vec(in), x = vec(in);
      const bool rnea = what == "rnea";  // not a string compare per timed call
      double ns = peer::median_ns(calls, batches, [&] {
        if (rnea) return pinocchio::rnea(model, data, q, qd, x)(0);
        return pinocchio::aba(model, data, q, qd, x)(0);
      });
      peer::answer({ns});
    } else {
      return false;
    }
    return true;
  });
  return 0;
}
