// The filter DARE (core/control/dare.h): the scalar closed form, the defining equation
// written here on random and lightly damped systems, the predictor's stability, and bad
// input. Tolerances: the doubling stops at a relative change of 1e-14, so the equation
// holds to a few 1e-14 of the size of its terms.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>

#include "core/control/dare.h"

using namespace modalab::core::control;
using Eigen::MatrixXd;

namespace {

// ‖P − (A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q)‖_F relative to the sum of its terms'
// norms (as care.h normalises the CARE residual): the two middle terms cancel to the size
// of P only when the filter gain is large.
double defining_residual(const MatrixXd& A, const MatrixXd& C, const MatrixXd& Q, const MatrixXd& R,
                         const MatrixXd& P) {
  const MatrixXd S = C * P * C.transpose() + R;
  const MatrixXd APC = A * P * C.transpose();
  const MatrixXd APA = A * P * A.transpose(), gain_term = APC * S.ldlt().solve(APC.transpose());
  return (P - (APA - gain_term + Q)).norm() / (P.norm() + APA.norm() + gain_term.norm() + Q.norm());
}

// Spectral radius of the predictor's closed loop A − K C, K = A P Cᵀ (C P Cᵀ + R)⁻¹.
double predictor_radius(const MatrixXd& A, const MatrixXd& C, const MatrixXd& R,
                        const MatrixXd& P) {
  const MatrixXd S = C * P * C.transpose() + R;
  const MatrixXd K = (A * P * C.transpose()) * S.inverse();
  return Eigen::EigenSolver<MatrixXd>(A - K * C, false).eigenvalues().cwiseAbs().maxCoeff();
}

// exp(M) by scaling and squaring of its Taylor series (a 2×2 ZOH in the test only).
MatrixXd expm(const MatrixXd& M) {
  int s = 0;
  while (M.norm() / std::pow(2.0, s) > 0.5) ++s;
  const MatrixXd X = M / std::pow(2.0, s);
  MatrixXd E = MatrixXd::Identity(M.rows(), M.cols()), term = E;
  for (int k = 1; k <= 20; ++k) {
    term = term * X / k;
    E += term;
  }
  for (int i = 0; i < s; ++i) E = E * E;
  return E;
}

}  // namespace

TEST(FilterDare, ScalarClosedForm) {
  // p = a²p − a²c²p²/(c²p + r) + q  ⇔  c²p² + (r − a²r − c²q) p − q r = 0 (positive root).
  for (double a : {0.5, 0.99, 1.0, 1.7}) {
    const double c = 2, q = 0.3, r = 0.05;
    MatrixXd A(1, 1), C(1, 1), Q(1, 1), R(1, 1);
    A << a;
    C << c;
    Q << q;
    R << r;
    const DareResult d = solve_filter_dare(A, C, Q, R);
    ASSERT_TRUE(d.converged) << "a = " << a;
    const double b = r - a * a * r - c * c * q;
    const double p = (-b + std::sqrt(b * b + 4 * c * c * q * r)) / (2 * c * c);
    EXPECT_NEAR(d.P(0, 0), p, 1e-13 * p) << "a = " << a;
    EXPECT_LT(predictor_radius(A, C, R, d.P), 1.0);
  }
}

TEST(FilterDare, DefiningEquationOnRandomAndLightlyDampedSystems) {
  std::mt19937 g(31);
  std::normal_distribution<double> nd;
  for (int n : {2, 6, 20}) {
    // Random A scaled to spectral radius 1.2 (unstable modes: the filter must stabilise).
    MatrixXd A(n, n), C(2, n), W(n, 2);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = nd(g);
    A *= 1.2 / Eigen::EigenSolver<MatrixXd>(A, false).eigenvalues().cwiseAbs().maxCoeff();
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < 2; ++j) C(j, i) = nd(g), W(i, j) = nd(g);
    const MatrixXd Q = W * W.transpose();  // rank 2: only positive semidefinite
    const MatrixXd R = MatrixXd::Identity(2, 2) * 0.1;
    const DareResult d = solve_filter_dare(A, C, Q, R);
    SCOPED_TRACE("n = " + std::to_string(n));
    ASSERT_TRUE(d.converged);
    const double res = defining_residual(A, C, Q, R, d.P);
    std::printf("  n = %d: %d doubling steps, relative residual %.2e\n", n, d.steps, res);
    EXPECT_LE(res, 1e-12);
    EXPECT_EQ((d.P - d.P.transpose()).norm(), 0.0);
    EXPECT_GE(Eigen::SelfAdjointEigenSolver<MatrixXd>(d.P).eigenvalues()(0), -1e-12 * d.P.norm());
    EXPECT_LT(predictor_radius(A, C, R, d.P), 1.0);
  }
  // A lightly damped mode sampled at 1 kHz (ζ = 0.002, 50 Hz): poles at radius 0.9994.
  const double w = 2 * std::numbers::pi * 50, z = 0.002, dt = 1e-3;
  MatrixXd Ac(2, 2);
  Ac << 0, 1, -w * w, -2 * z * w;
  const MatrixXd A = expm(Ac * dt);
  MatrixXd C(1, 2), Q = MatrixXd::Identity(2, 2) * 1e-6, R(1, 1);
  C << 1, 0;
  R << 1e-4;
  const DareResult d = solve_filter_dare(A, C, Q, R);
  ASSERT_TRUE(d.converged);
  EXPECT_LE(defining_residual(A, C, Q, R, d.P), 1e-12);
  EXPECT_LT(predictor_radius(A, C, R, d.P), 1.0);
}

TEST(FilterDare, UndetectableModeDoesNotConvergeAndBadInputIsRefused) {
  // A mode on the unit circle that C does not see: no stabilising solution.
  MatrixXd A(2, 2), C(1, 2), Q = MatrixXd::Identity(2, 2), R = MatrixXd::Identity(1, 1);
  A << 1, 0, 0, 0.5;
  C << 0, 1;
  DareOptions o;
  o.max_steps = 40;
  EXPECT_FALSE(solve_filter_dare(A, C, Q, R, o).converged);
  C << 1, 1;
  EXPECT_TRUE(solve_filter_dare(A, C, Q, R, o).converged);
  // An unstable mode the process noise does not reach: H stays 0 and stands still, which
  // is no convergence to a stabilising P (the predictor A − K C = A would be unstable).
  MatrixXd a(1, 1), c(1, 1), q(1, 1), r(1, 1);
  a << 2;
  c << 1;
  q << 0;
  r << 1;
  EXPECT_FALSE(solve_filter_dare(a, c, q, r).converged);
  q << 1e-6;
  EXPECT_TRUE(solve_filter_dare(a, c, q, r).converged);
  EXPECT_THROW(solve_filter_dare(A, MatrixXd::Ones(1, 3), Q, R), std::invalid_argument);
  EXPECT_THROW(solve_filter_dare(A, C, Q, -R), std::invalid_argument);
  MatrixXd bad = Q;
  bad(0, 1) = NAN;
  EXPECT_THROW(solve_filter_dare(A, C, bad, R), std::invalid_argument);
  o.max_steps = 0;
  EXPECT_THROW(solve_filter_dare(A, C, Q, R, o), std::invalid_argument);
}
