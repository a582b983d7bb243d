// Discrete algebraic Riccati equation in the filter (Kalman one-step predictor) form
//   P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q:
// P is the steady-state covariance of the one-step prediction error of
// x_{k+1} = A x_k + w_k, y_k = C x_k + v_k with cov(w) = Q, cov(v) = R (units of the state
// squared), and K = A P Cᵀ (C P Cᵀ + R)⁻¹ the predictor's gain. The joint identification
// (traction_drive_identification.h) solves it once per likelihood evaluation.
#pragma once

#include <Eigen/Dense>

namespace modalab::core::control {

struct DareOptions {
  // Done when ‖P_{k+1} − P_k‖_F ≤ tolerance·‖P_{k+1}‖_F (or the doubled A_k vanishes).
  int max_steps = 80;
  double tolerance = 1e-14;
  void validate() const;  // throws std::invalid_argument naming the field
};

struct DareResult {
  Eigen::MatrixXd P;       // the stabilising solution, symmetric (units of Q)
  bool converged = false;  // false: no stabilising solution reached in max_steps, or the
                           // iteration stood still at a P whose predictor is not stable
  int steps = 0;           // doubling steps taken
};

// The stabilising solution (eigenvalues of A − K C inside the unit circle) by the
// structure-preserving doubling algorithm, the dual of the control form (Chu, Fan, Lin &
// Wang, "Structure-preserving algorithms for periodic discrete-time algebraic Riccati
// equations", Int. J. Control 77, 2004): A₀ = Aᵀ, G₀ = Cᵀ R⁻¹ C, H₀ = Q and with
// W = I + G_k H_k
//   A_{k+1} = A_k W⁻¹ A_k,  G_{k+1} = G_k + A_k W⁻¹ G_k A_kᵀ,  H_{k+1} = H_k + A_kᵀ H_k W⁻¹ A_k,
// H_k → P quadratically. Preconditions: A n×n, C p×n, Q n×n symmetric positive
// semidefinite, R p×p symmetric positive definite, all finite; (A, C) detectable and
// (A, Q^½) stabilisable for the solution to exist (else converged = false).
// Throws std::invalid_argument for a wrong shape, a NaN/Inf entry or an R that is not
// positive definite.
DareResult solve_filter_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                             const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                             const DareOptions& options = {});

}  // namespace modalab::core::control
