// Pinocchio's C++ (the headers and libraries the `pin` wheel ships in the venv's cmeel.prefix)
// as a peer of eka-chain. It reads the URDF itself (its urdfdom parser), then locks every joint
// that is not in our chain at 0 (pinocchio::buildReducedModel), as tests/python's Pinocchio
// checks do; the tip is the frame of the tip link.
//
//   pin_peer <urdf> <tip link> <joint name>...     (the chain's joints, root to tip)
//
// Commands: those of peer.hpp (fk of the tip frame, rnea, fd = aba, bench rnea|fd).
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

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
  peer::serve([&](const std::string& cmd, std::istringstream& in) {
    if (cmd == "fk") {
      Eigen::VectorXd q = vec(in);
      pinocchio::forwardKinematics(model, data, q);
      const auto& f = pinocchio::updateFramePlacement(model, data, tip);
      std::vector<double> v{f.translation()(0), f.translation()(1), f.translation()(2)};
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) v.push_back(f.rotation()(r, c));
      peer::answer(v);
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
