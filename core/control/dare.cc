#include "core/control/dare.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <sstream>
#include <stdexcept>
#include <string>

namespace modalab::core::control {

void DareOptions::validate() const {
  if (max_steps < 1 || max_steps > 1000)
    throw std::invalid_argument("DARE options: max_steps must be in [1, 1000], is " +
                                std::to_string(max_steps));
  if (!(tolerance > 0 && tolerance < 1))
    throw std::invalid_argument("DARE options: tolerance must be in (0, 1)");
}

DareResult solve_filter_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                             const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                             const DareOptions& options) {
  options.validate();
  const Eigen::Index n = A.rows(), p = C.rows();
  auto shape = [](const Eigen::MatrixXd& M, const char* name, Eigen::Index r, Eigen::Index c) {
    if (M.rows() != r || M.cols() != c) {
      std::ostringstream m;
      m << "DARE: " << name << " is " << M.rows() << "x" << M.cols() << ", expected " << r << "x"
        << c;
      throw std::invalid_argument(m.str());
    }
    if (!M.allFinite())
      throw std::invalid_argument(std::string("DARE: ") + name + " has NaN or Inf entries");
  };
  shape(A, "A", n, n);
  shape(C, "C", p, n);
  shape(Q, "Q", n, n);
  shape(R, "R", p, p);
  const Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (R + R.transpose()));
  if (llt.info() != Eigen::Success)
    throw std::invalid_argument("DARE: R is not positive definite (Cholesky failed)");

  DareResult res;
  Eigen::MatrixXd Ak = A.transpose();
  Eigen::MatrixXd G = C.transpose() * llt.solve(C);  // Cᵀ R⁻¹ C
  G = (0.5 * (G + G.transpose())).eval();
  Eigen::MatrixXd H = 0.5 * (Q + Q.transpose());
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  for (res.steps = 1; res.steps <= options.max_steps; ++res.steps) {
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(I + G * H);
    const Eigen::MatrixXd WA = lu.solve(Ak), WG = lu.solve(G);
    Eigen::MatrixXd Hn = H + Ak.transpose() * H * WA;
    Eigen::MatrixXd Gn = G + Ak * WG * Ak.transpose();
    Ak = Ak * WA;
    Hn = (0.5 * (Hn + Hn.transpose())).eval();
    Gn = (0.5 * (Gn + Gn.transpose())).eval();
    if (!Hn.allFinite()) break;
    const double change = (Hn - H).norm();
    H = std::move(Hn);
    G = std::move(Gn);
    if (change <= options.tolerance * H.norm() || Ak.norm() <= options.tolerance) {
      // H also stands still when Q does not reach an unstable mode (H = 0 for A = 2,
      // Q = 0): only a predictor A − K C inside the unit circle makes P the stabilising
      // solution.
      const Eigen::MatrixXd S = C * H * C.transpose() + R;
      const Eigen::MatrixXd K =
          (A * H * C.transpose()) * S.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
      const double radius = n ? Eigen::EigenSolver<Eigen::MatrixXd>(A - K * C, false)
                                    .eigenvalues()
                                    .cwiseAbs()
                                    .maxCoeff()
                              : 0.0;
      res.converged = radius < 1;
      res.P = std::move(H);
      return res;
    }
  }
  res.steps = std::min(res.steps, options.max_steps);
  return res;
}

}  // namespace modalab::core::control
