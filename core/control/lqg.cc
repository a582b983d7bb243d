#include "core/control/lqg.h"

#include <Eigen/Eigenvalues>
#include <stdexcept>
#include <string>

namespace modalab::core::control {
namespace {

void require_shape(const Eigen::MatrixXd& M, const char* what, const char* name, Eigen::Index r,
                   Eigen::Index c) {
  if (M.rows() != r || M.cols() != c)
    throw std::invalid_argument(std::string(what) + ": " + name + " is " +
                                std::to_string(M.rows()) + "x" + std::to_string(M.cols()) +
                                ", expected " + std::to_string(r) + "x" + std::to_string(c));
  if (!M.allFinite())
    throw std::invalid_argument(std::string(what) + ": " + name + " has NaN or Inf entries");
}

}  // namespace

KalmanResult kalman_filter(const StateSpace& sys, const Eigen::MatrixXd& W,
                           const Eigen::MatrixXd& V, const KalmanOptions& options) {
  options.validate();
  const char* what = "Kalman filter";
  sys.validate_continuous(what);
  if (sys.p() == 0) throw std::invalid_argument(std::string(what) + ": the model has no outputs");
  require_shape(W, what, "W (process noise on the inputs)", sys.m(), sys.m());
  require_shape(V, what, "V (measurement noise)", sys.p(), sys.p());
  if ((W - W.transpose()).norm() > 1e-12 * W.norm())
    throw std::invalid_argument(std::string(what) + ": W is not symmetric");

  CareOptions care = options.care;
  care.names.equation = what;
  care.names.Q = "B W Bᵀ";
  care.names.R = "V";
  care.names.b_pair = "(A, C)";
  care.names.b_property = "detectable";
  care.names.b_mode = "unobservable by the measured outputs";
  care.names.q_pair = "(A, B W^{1/2})";
  care.names.q_property = "stabilisable";
  care.names.q_mode = "not excited by the process noise";
  const Eigen::MatrixXd BWBt = sys.B * (0.5 * (W + W.transpose())) * sys.B.transpose();
  CareResult c =
      solve_care(sys.A.transpose(), sys.C.transpose(), 0.5 * (BWBt + BWBt.transpose()), V, care);
  KalmanResult r;
  // L = P Cᵀ V⁻¹ = (V⁻¹ C P)ᵀ by the Cholesky factor of V (positive definite: checked).
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (V + V.transpose()));
  r.L = llt.solve(sys.C * c.X).transpose();
  r.P = std::move(c.X);
  r.observer_eigenvalues = std::move(c.closed_loop_eigenvalues);  // eig(Aᵀ − Cᵀ Lᵀ)
  r.residual = c.residual;
  r.schur_residual = c.schur_residual;
  r.refinement_steps = c.refinement_steps;
  return r;
}

StateSpace lqg_closed_loop(const StateSpace& sys, const Eigen::MatrixXd& K,
                           const Eigen::MatrixXd& L, const std::vector<int>& measured) {
  sys.validate();
  const Eigen::Index n = sys.n(), m = sys.m(), p = sys.p();
  Eigen::MatrixXd Cm = sys.C;
  if (!measured.empty()) {
    Cm.resize(Eigen::Index(measured.size()), n);
    for (size_t k = 0; k < measured.size(); ++k) {
      if (measured[k] < 0 || measured[k] >= p)
        throw std::invalid_argument("lqg_closed_loop: measured output " +
                                    std::to_string(measured[k]) + " is not one of the " +
                                    std::to_string(p) + " outputs");
      Cm.row(Eigen::Index(k)) = sys.C.row(measured[k]);
    }
  }
  require_shape(K, "lqg_closed_loop", "K", m, n);
  require_shape(L, "lqg_closed_loop", "L", n, Cm.rows());
  StateSpace cl;
  cl.dt = sys.dt;
  cl.A.resize(2 * n, 2 * n);
  cl.A << sys.A, -sys.B * K, L * Cm, sys.A - sys.B * K - L * Cm;
  cl.B.resize(2 * n, m);
  cl.B << sys.B, sys.B;
  cl.C.resize(p, 2 * n);
  cl.C << sys.C, -sys.D * K;
  cl.D = sys.D;
  cl.inputs = sys.inputs;
  cl.outputs = sys.outputs;
  if (!sys.states.empty()) {
    cl.states = sys.states;
    for (const std::string& s : sys.states) cl.states.push_back(s + " estimate");
  }
  return cl;
}

}  // namespace modalab::core::control
