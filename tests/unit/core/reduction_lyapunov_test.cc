// core/reduction/lyapunov.h: Bartels-Stewart, Hammarling's Cholesky factors and the
// closed-form Gramian of a modal model. Each routine: a known answer, the equation that
// defines it written in the test, one bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "reduction_test_util.h"

using namespace modalab::test::reduction;

TEST(Lyapunov, SingleModeKnownAnswer) {
  const double w = 7, z = 0.01, b = 2;
  const StateSpace s = single_mode(w, z, b, 1);
  const LyapunovResult r = solve_continuous_lyapunov(s.A, s.B * s.B.transpose());
  Eigen::Matrix2d P;
  P << b * b / (4 * z * w * w * w), 0, 0, b * b / (4 * z * w);
  EXPECT_LT((r.X - P).norm(), 1e-13 * P.norm());
  EXPECT_EQ(r.scale, 1.0);
}

TEST(Lyapunov, BartelsStewartResidualRandomAndModal) {
  std::mt19937 rng(11);
  for (int n : {10, 50, 100, 200}) {
    const Matrix A1 = random_stable(n, rng);
    const Matrix B1 = randn(n, 3, rng);
    const LyapunovResult r1 = solve_continuous_lyapunov(A1, B1 * B1.transpose());
    EXPECT_LE(r1.relative_residual, 1e-13) << "random n=" << n;
    EXPECT_LE(lyap_rel_residual(A1, r1.X, B1 * B1.transpose()), 1e-13);
    EXPECT_EQ((r1.X - r1.X.transpose()).norm(), 0.0);
    // Lightly damped modal system, made dense by an orthogonal similarity.
    StateSpace m = modal_model(n / 2, 0.005, 2, 2, rng);
    m = similarity(m, random_orthogonal(n, rng));
    const LyapunovResult r2 = solve_continuous_lyapunov(m.A, m.B * m.B.transpose());
    EXPECT_LE(r2.relative_residual, 1e-13) << "modal n=" << n;
    EXPECT_LE(lyap_rel_residual(m.A, r2.X, m.B * m.B.transpose()), 1e-13);
  }
}

TEST(Lyapunov, BadInput) {
  EXPECT_THROW(solve_continuous_lyapunov(Matrix::Ones(2, 3), Matrix::Identity(2, 2)),
               std::invalid_argument);
  EXPECT_THROW(solve_continuous_lyapunov(-Matrix::Identity(3, 3), Matrix::Identity(2, 2)),
               std::invalid_argument);
  Matrix A = -Matrix::Identity(2, 2);
  A(1, 0) = NAN;
  EXPECT_THROW(solve_continuous_lyapunov(A, Matrix::Identity(2, 2)), std::invalid_argument);
  // Eigenvalues ±i: λ + λ̄ = 0, singular.
  Matrix R(2, 2);
  R << 0, 1, -1, 0;
  EXPECT_THROW(solve_continuous_lyapunov(R, Matrix::Identity(2, 2)), std::invalid_argument);
}

TEST(Hammarling, ScalarAndSingleModeKnownAnswers) {
  Matrix a(1, 1), b(1, 1);
  a << -2;
  b << 3;
  const CholeskyFactorResult r = lyapunov_cholesky_factor(a, b);
  EXPECT_NEAR(r.L(0, 0), 3 / std::sqrt(4.0), 1e-15);  // x = b²/(−2a)
  const double w = 5, z = 0.02, bb = 1.5;
  const StateSpace s = single_mode(w, z, bb, 1);
  const CholeskyFactorResult m = lyapunov_cholesky_factor(s.A, s.B);
  EXPECT_NEAR(m.L(0, 0), bb / std::sqrt(4 * z * w * w * w), 1e-13);
  EXPECT_NEAR(m.L(1, 1), bb / std::sqrt(4 * z * w), 1e-13);
  EXPECT_NEAR(m.L(1, 0), 0, 1e-13);
  EXPECT_EQ(m.L(0, 1), 0.0);
}

TEST(Hammarling, EqualsBartelsStewartRandomAndModal) {
  std::mt19937 rng(5);
  for (int n : {10, 40, 100, 200}) {
    for (int kind = 0; kind < 3; ++kind) {
      Matrix A, B;
      if (kind == 0) {
        A = random_stable(n, rng);
        B = randn(n, 2, rng);
      } else {  // lightly damped modes: complex pairs (2x2 Schur blocks), dense
        StateSpace m = modal_model(n / 2, kind == 1 ? 0.005 : 0.02, 1, 1, rng, kind == 1, 0.5);
        m = similarity(m, random_orthogonal(n, rng));
        A = m.A;
        B = m.B;
      }
      const Matrix Q = B * B.transpose();
      const LyapunovResult bs = solve_continuous_lyapunov(A, Q);
      const CholeskyFactorResult h = lyapunov_cholesky_factor(A, B);
      const Matrix X = h.L * h.L.transpose();
      EXPECT_LE((X - bs.X).norm(), 1e-12 * bs.X.norm()) << "n=" << n << " kind=" << kind;
      EXPECT_LE(h.relative_residual, 1e-13) << "n=" << n << " kind=" << kind;
      EXPECT_LT(h.spectral_abscissa, 0);
      // Lower triangular with non-negative diagonal.
      EXPECT_EQ(Matrix(h.L.triangularView<Eigen::StrictlyUpper>()).norm(), 0.0);
      EXPECT_GE(h.L.diagonal().minCoeff(), 0.0);
    }
  }
}

TEST(Hammarling, ShapesWideRankDeficientAndEmptyB) {
  std::mt19937 rng(8);
  const int n = 30;
  StateSpace m = modal_model(n / 2, 0.01, 1, 1, rng);
  m = similarity(m, random_orthogonal(n, rng));
  for (int cols : {0, 1, 45}) {
    const Matrix B = randn(n, cols, rng);
    const Matrix X = solve_continuous_lyapunov(m.A, B * B.transpose()).X;
    for (FactorShape shape : {FactorShape::kLower, FactorShape::kUpper, FactorShape::kAny}) {
      CholeskyFactorOptions o;
      o.shape = shape;
      const Matrix L = lyapunov_cholesky_factor(m.A, B, o).L;
      EXPECT_LE((L * L.transpose() - X).norm(), 1e-12 * std::max(X.norm(), 1e-300) + 1e-300)
          << cols;
      if (shape == FactorShape::kUpper) {
        EXPECT_EQ(Matrix(L.triangularView<Eigen::StrictlyLower>()).norm(), 0.0);
      }
    }
  }
  // B that does not reach some modes (zero rows in the modal basis): rank-deficient X.
  StateSpace d = modal_model(10, 0.01, 1, 1, rng);
  d.B.middleRows(4, 6).setZero();
  const Matrix X = solve_continuous_lyapunov(d.A, d.B * d.B.transpose()).X;
  const Matrix L = lyapunov_cholesky_factor(d.A, d.B).L;
  EXPECT_LE((L * L.transpose() - X).norm(), 1e-12 * X.norm());
}

TEST(Hammarling, BadInput) {
  Matrix A(3, 3);
  A << -1, 2, 0, 0, 0.25, 1, 0, 0, -3;  // eigenvalue 0.25
  try {
    lyapunov_cholesky_factor(A, Matrix::Ones(3, 1));
    FAIL() << "no throw for an unstable A";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("0.25"), std::string::npos) << e.what();
  }
  EXPECT_THROW(lyapunov_cholesky_factor(Matrix::Ones(2, 3), Matrix::Ones(2, 1)),
               std::invalid_argument);
  EXPECT_THROW(lyapunov_cholesky_factor(-Matrix::Identity(3, 3), Matrix::Ones(2, 1)),
               std::invalid_argument);
  Matrix B = Matrix::Ones(3, 1);
  B(2, 0) = NAN;
  EXPECT_THROW(lyapunov_cholesky_factor(-Matrix::Identity(3, 3), B), std::invalid_argument);
}

TEST(BlockDiagonalGramian, SingleModeKnownAnswerAndBothDefiningEquations) {
  // One mode q̈ + 2ζωq̇ + ω²q = b u: P = diag(b²/(4ζω³), b²/(4ζω)).
  const double w = 7, z = 0.01, b = 2;
  const StateSpace one = single_mode(w, z, b, 1);
  Eigen::Matrix2d P;
  P << b * b / (4 * z * w * w * w), 0, 0, b * b / (4 * z * w);
  EXPECT_LE((block_diagonal_gramian(one.A, one.B, false) - P).norm(), 1e-14 * P.norm());

  // Mixed blocks: lightly damped modes in both 2×2 forms, overdamped 1×1 ones between them.
  std::mt19937 rng(5);
  const int n = 2 * 12 + 5;
  Matrix T = Matrix::Zero(n, n);
  int j = 0;
  for (int k = 0; k < 12; ++k, j += 2) {
    const double wk = 0.5 * (k + 1) * (k + 1), zk = 0.002 * (k + 1);
    if (k % 2)
      T.block(j, j, 2, 2) << 0, 1, -wk * wk, -2 * zk * wk;
    else
      T.block(j, j, 2, 2) << -zk * wk, wk, -wk, -zk * wk;
    if (k % 5 == 4) T(j + 2, j + 2) = -3.0 * (k + 1), ++j;
  }
  while (j < n) T(j, j) = -0.7 * (j + 1), ++j;
  ASSERT_TRUE(is_block_diagonal(T));
  const Matrix F = randn(n, 3, rng), G = randn(2, n, rng);
  const Matrix X = block_diagonal_gramian(T, F, false);
  const Matrix Y = block_diagonal_gramian(T, G, true);
  // T X + X Tᵀ + F Fᵀ = 0 and Tᵀ Y + Y T + Gᵀ G = 0, normalised as lyapunov.h does; each entry
  // comes from one 2×2 solve, so the residual is a few ε.
  const Matrix FF = F * F.transpose(), GG = G.transpose() * G;
  EXPECT_LE((T * X + X * T.transpose() + FF).norm() / (2 * T.norm() * X.norm() + FF.norm()), 1e-15);
  EXPECT_LE((T.transpose() * Y + Y * T + GG).norm() / (2 * T.norm() * Y.norm() + GG.norm()), 1e-15);
  EXPECT_EQ((X - X.transpose()).norm(), 0.0);
  // The same as Bartels-Stewart on the full equation.
  const Matrix Xbs = solve_continuous_lyapunov(T, FF).X;
  EXPECT_LE((X - Xbs).norm(), 1e-12 * X.norm());
}

TEST(BlockDiagonalGramian, BadInput) {
  Matrix T(4, 4);
  T << -1, 2, 0, 0, -2, -1, 0, 0, 0, 0, -3, 0, 0, 0, 0, -4;
  const Matrix F = Matrix::Ones(4, 1);
  EXPECT_NO_THROW(block_diagonal_gramian(T, F, false));
  Matrix coupled = T;
  coupled(0, 3) = 1e-3;  // one coupling term: not a modal model
  EXPECT_FALSE(is_block_diagonal(coupled));
  EXPECT_THROW(block_diagonal_gramian(coupled, F, false), std::invalid_argument);
  Matrix unstable = T;
  unstable(2, 2) = 0.5;
  try {
    block_diagonal_gramian(unstable, F, false);
    ADD_FAILURE() << "an unstable block was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("eigenvalue 0.5"), std::string::npos) << e.what();
  }
  Matrix undamped = T;
  undamped(0, 0) = undamped(1, 1) = 0;  // ±2i: on the axis
  EXPECT_THROW(block_diagonal_gramian(undamped, F, false), std::invalid_argument);
  EXPECT_THROW(block_diagonal_gramian(T, Matrix::Ones(3, 1), false), std::invalid_argument);
  EXPECT_THROW(block_diagonal_gramian(T, Matrix::Ones(4, 1), true), std::invalid_argument);
}
