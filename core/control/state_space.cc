#include "core/control/state_space.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <unsupported/Eigen/MatrixFunctions>

#include "core/detail/format.h"

namespace modalab::core::control {
namespace {
void check(const Eigen::MatrixXd& M, const char* name, Eigen::Index rows, Eigen::Index cols) {
  if (M.rows() != rows || M.cols() != cols) {
    std::ostringstream s;
    s << "state-space: " << name << " is " << M.rows() << "x" << M.cols() << ", expected " << rows
      << "x" << cols;
    throw std::invalid_argument(s.str());
  }
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j)
      if (!std::isfinite(M(i, j))) {
        std::ostringstream s;
        s << "state-space: " << name << "(" << i << "," << j << ") is " << M(i, j);
        throw std::invalid_argument(s.str());
      }
}
}  // namespace

void StateSpace::validate() const {
  if (A.rows() != A.cols())
    throw std::invalid_argument("state-space: A is " + std::to_string(A.rows()) + "x" +
                                std::to_string(A.cols()) + ", must be square");
  check(A, "A", n(), n());
  check(B, "B", n(), B.cols());
  check(C, "C", C.rows(), n());
  check(D, "D", p(), m());
  if (!inputs.empty() && Eigen::Index(inputs.size()) != m())
    throw std::invalid_argument("state-space: " + std::to_string(inputs.size()) +
                                " input names for " + std::to_string(m()) + " inputs");
  if (!outputs.empty() && Eigen::Index(outputs.size()) != p())
    throw std::invalid_argument("state-space: " + std::to_string(outputs.size()) +
                                " output names for " + std::to_string(p()) + " outputs");
  if (!states.empty() && Eigen::Index(states.size()) != n())
    throw std::invalid_argument("state-space: " + std::to_string(states.size()) +
                                " state names for " + std::to_string(n()) + " states");
  if (dt < 0 || !std::isfinite(dt)) throw std::invalid_argument("state-space: dt must be >= 0");
}

void StateSpace::validate_continuous(const std::string& who) const {
  validate();
  if (dt != 0)
    throw std::invalid_argument(who + ": the model is discrete (dt = " + detail::number(dt) +
                                " s); " + who + " takes continuous models only");
}

StateSpace discretize_zoh(const StateSpace& sys, double dt) {
  sys.validate();
  if (sys.dt != 0) throw std::invalid_argument("discretize_zoh: the model is already discrete");
  if (!(dt > 0) || !std::isfinite(dt))
    throw std::invalid_argument("discretize_zoh: sample time must be positive, is " +
                                detail::number(dt));
  const Eigen::Index n = sys.n(), m = sys.m();
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n + m, n + m);
  M.topLeftCorner(n, n) = sys.A * dt;
  M.topRightCorner(n, m) = sys.B * dt;
  const Eigen::MatrixXd E = M.exp();
  StateSpace d = sys;
  d.A = E.topLeftCorner(n, n);
  d.B = E.topRightCorner(n, m);
  d.dt = dt;
  return d;
}

}  // namespace modalab::core::control
