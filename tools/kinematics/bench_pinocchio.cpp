// Pinocchio's forward kinematics and Jacobian on the kernel's benchmark
// workload (kernel/examples/support/kinematics_workload.rs), built by
// tools/kinematics/bench.py against the Pinocchio of the pinned `pin` wheel.
//
//   bench_pinocchio WHAT COUNT ROWS...
//
// WHAT: fk (forwardKinematics), jac (computeJointJacobians, which includes
// the forward pass), fjac (computeJointJacobians + updateFramePlacements +
// getFrameJacobian LOCAL_WORLD_ALIGNED at the flange: pose and 6xN Jacobian,
// what the kernel's forward_jacobian returns). COUNT calls, cycling over the
// 1024 configurations, timed 5 times; a negative COUNT runs |COUNT| calls
// once, untimed (for callgrind). ROWS: per joint alpha a d theta_offset lo
// hi, then the flange row alpha a d theta. Prints the best ns per call of the
// timed runs (0 untimed) and a checksum.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>

using pinocchio::SE3;

static SE3 mdh(double alpha, double a, double d, double theta) {
  const Eigen::Matrix3d rx = Eigen::AngleAxisd(alpha, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d rz = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return SE3(rx, Eigen::Vector3d::Zero()) * SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(a, 0, 0)) *
         SE3(rz, Eigen::Vector3d::Zero()) * SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, d));
}

__attribute__((noinline)) static double fk(const pinocchio::Model& m, pinocchio::Data& d, const Eigen::VectorXd& q) {
  pinocchio::forwardKinematics(m, d, q);
  return d.oMi[m.njoints - 1].translation()[0];
}

__attribute__((noinline)) static double jac(const pinocchio::Model& m, pinocchio::Data& d, const Eigen::VectorXd& q) {
  pinocchio::computeJointJacobians(m, d, q);
  return d.J(0, m.nv - 1);
}

__attribute__((noinline)) static double fjac(const pinocchio::Model& m, pinocchio::Data& d, const Eigen::VectorXd& q,
                                            pinocchio::FrameIndex f, pinocchio::Data::Matrix6x& j) {
  pinocchio::computeJointJacobians(m, d, q);
  pinocchio::updateFramePlacements(m, d);
  pinocchio::getFrameJacobian(m, d, f, pinocchio::LOCAL_WORLD_ALIGNED, j);
  return j(0, 0) + d.oMf[f].translation()[0];
}

int main(int argc, char** argv) {
  if (argc < 3 || (argc - 3 - 4) % 6 != 0) {
    std::fprintf(stderr, "usage: bench_pinocchio (fk|jac|fjac) COUNT (alpha a d theta lo hi)... alpha a d theta\n");
    return 2;
  }
  const std::string what = argv[1];
  const long arg = std::atol(argv[2]);
  const bool timed = arg > 0;
  const long count = timed ? arg : -arg;
  const int n = (argc - 3 - 4) / 6;
  pinocchio::Model model;
  pinocchio::JointIndex parent = 0;
  std::vector<double> lo(n), hi(n);
  for (int i = 0; i < n; ++i) {
    double r[6];
    for (int k = 0; k < 6; ++k) r[k] = std::atof(argv[3 + 6 * i + k]);
    parent = model.addJoint(parent, pinocchio::JointModelRZ(), mdh(r[0], r[1], r[2], r[3]), "joint" + std::to_string(i + 1));
    lo[i] = r[4];
    hi[i] = r[5];
  }
  double fl[4];
  for (int k = 0; k < 4; ++k) fl[k] = std::atof(argv[3 + 6 * n + k]);
  const auto f = model.addFrame(pinocchio::Frame("flange", parent, mdh(fl[0], fl[1], fl[2], fl[3]), pinocchio::OP_FRAME));
  pinocchio::Data data(model);
  // The kernel's workload: joint i of configuration k at lo + (hi - lo) frac((k + 1) sqrt(p_i)).
  const double primes[8] = {2, 3, 5, 7, 11, 13, 17, 19};
  std::vector<Eigen::VectorXd> qs(1024, Eigen::VectorXd(n));
  for (int k = 0; k < 1024; ++k)
    for (int i = 0; i < n; ++i) {
      double g = (k + 1) * std::sqrt(primes[i]);
      g -= std::floor(g);
      qs[k][i] = lo[i] + (hi[i] - lo[i]) * g;
    }
  pinocchio::Data::Matrix6x j = pinocchio::Data::Matrix6x::Zero(6, model.nv);
  double acc = 0, best = 1e300;
  const int runs = timed ? 5 : 1;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < count; ++k) {
      const Eigen::VectorXd& q = qs[k % 1024];
      if (what == "fk")
        acc += fk(model, data, q);
      else if (what == "jac")
        acc += jac(model, data, q);
      else
        acc += fjac(model, data, q, f, j);
    }
    const double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count();
    if (timed && ns / count < best) best = ns / count;
  }
  std::printf("%.3f %.17g\n", timed ? best : 0.0, acc);
  return 0;
}
