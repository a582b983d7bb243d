// LAPACK-backed Schur and Sylvester: defining equations and ordering; the block-diagonal scan.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/linalg/diagonal_blocks.h"
#include "core/linalg/schur.h"

using namespace modalab::core::linalg;

namespace {
Matrix random_matrix(int n, unsigned seed) {
  std::mt19937 rng{seed};
  std::normal_distribution<double> g;
  Matrix A(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) A(i, j) = g(rng);
  return A;
}
constexpr double k_real_pole = -7.5;
}  // namespace

TEST(RealSchur, FactorsAndOrdersStableEigenvaluesFirst) {
  const Matrix A = random_matrix(40, 3);
  RealSchur s = real_schur(A, [](std::complex<double> z) { return z.real() < 0; });
  const double eps = std::numeric_limits<double>::epsilon();
  EXPECT_LT((s.U * s.T * s.U.transpose() - A).norm(), 100 * eps * A.norm());
  EXPECT_LT((s.U.transpose() * s.U - Matrix::Identity(40, 40)).norm(), 100 * eps * 40);
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j + 1 < i; ++j) EXPECT_EQ(s.T(i, j), 0.0);
  ASSERT_GT(s.selected, 0);
  for (int i = 0; i < 40; ++i) EXPECT_EQ(s.eigenvalues(i).real() < 0, i < s.selected) << i;
}

TEST(RealSchur, ReorderMovesTheFlaggedEigenvaluesToTheFront) {
  // The LQR detectability check reorders a Schur form with the unstable eigenvalues
  // leading (dtrsen; LAPACKE's own wrapper crashed here, Reference-LAPACK issue 1144).
  const double eps = std::numeric_limits<double>::epsilon();
  for (int n : {1, 2, 40, 300}) {
    const Matrix A = random_matrix(n, 11 + unsigned(n));
    RealSchur s = real_schur(A, [](std::complex<double> z) { return z.real() < 0; });
    std::vector<int> unstable(static_cast<size_t>(n));
    int count = 0;
    for (int i = 0; i < n; ++i) count += unstable[size_t(i)] = s.eigenvalues(i).real() >= 0;
    reorder_schur(s, unstable);
    EXPECT_EQ(s.selected, count) << n;
    for (int i = 0; i < n; ++i) EXPECT_EQ(s.eigenvalues(i).real() >= 0, i < count) << n << " " << i;
    EXPECT_LT((s.U * s.T * s.U.transpose() - A).norm(), 100 * n * eps * A.norm()) << n;
    EXPECT_LT((s.U.transpose() * s.U - Matrix::Identity(n, n)).norm(), 100 * n * eps) << n;
  }
  RealSchur s = real_schur(random_matrix(3, 1));
  EXPECT_THROW(reorder_schur(s, {1, 0}), std::invalid_argument);
}

// A matrix in modal coordinates (2x2 blocks [0 1; -ω² -2ζω] and real poles, plus an
// upper-triangular coupling) takes the O(n²) path: one rotation per block, no QR algorithm.
// Its result must be a Schur form like dgees' (standardised blocks, A = U T Uᵀ, same
// eigenvalues), and the selection must hold.
TEST(RealSchur, AQuasiTriangularMatrixIsStandardisedWithoutTheQrAlgorithm) {
  const double eps = std::numeric_limits<double>::epsilon();
  for (bool coupled : {false, true}) {
    const int n = 41;  // 20 modes and one real pole
    Matrix A = Matrix::Zero(n, n);
    for (int k = 0; k < 20; ++k) {
      const double w = 3.0 * (k + 1), zeta = k % 3 == 0 ? 0.002 : 0.05;
      A(2 * k, 2 * k + 1) = 1;
      A(2 * k + 1, 2 * k) = -w * w;
      A(2 * k + 1, 2 * k + 1) = -2 * zeta * w;
    }
    A(n - 1, n - 1) = k_real_pole;
    if (coupled)
      for (int i = 0; i < n; ++i)
        for (int j = i + 2; j < n; ++j) A(i, j) = std::sin(1.0 + i + 3.0 * j);
    A(4, 4) += 30;  // mode 3 becomes unstable: the selection below has to reorder
    const auto stable = [](std::complex<double> z) { return z.real() < 0; };
    for (bool select : {false, true}) {
      RealSchur s = select ? real_schur(A, stable) : real_schur(A);
      EXPECT_LT((s.U * s.T * s.U.transpose() - A).norm(), 100 * eps * A.norm()) << coupled;
      EXPECT_LT((s.U.transpose() * s.U - Matrix::Identity(n, n)).norm(), 100 * eps * n);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j + 1 < i; ++j) EXPECT_EQ(s.T(i, j), 0.0);
      for (int i = 0; i + 1 < n; ++i)
        if (s.T(i + 1, i) != 0.0) {  // standard form of a complex pair
          EXPECT_EQ(s.T(i, i), s.T(i + 1, i + 1)) << i;
          EXPECT_LT(s.T(i, i + 1) * s.T(i + 1, i), 0.0) << i;
          ++i;
        }
      // The eigenvalues as Eigen's general solver finds them, and as T's blocks hold them.
      Eigen::VectorXcd ours = s.eigenvalues, ref = Eigen::EigenSolver<Matrix>(A).eigenvalues();
      auto by_value = [](std::complex<double> a, std::complex<double> b) {
        return a.real() != b.real() ? a.real() < b.real() : a.imag() < b.imag();
      };
      std::sort(ours.data(), ours.data() + n, by_value);
      std::sort(ref.data(), ref.data() + n, by_value);
      for (int i = 0; i < n; ++i)
        EXPECT_LT(std::abs(ours(i) - ref(i)), 1e-10 * (1 + std::abs(ref(i)))) << i;
      if (select) {
        EXPECT_EQ(s.selected, n - 2);
        for (int i = 0; i < n; ++i) EXPECT_EQ(s.eigenvalues(i).real() < 0, i < s.selected) << i;
      } else {
        EXPECT_EQ(s.selected, 0);
      }
    }
  }
}

// The eigenvectors from a Schur form satisfy A [u v] = [u v] [a b; −b a] for each complex
// pair a ± ib (b > 0 first) and A x = λ x for each real λ, to rounding (a backward-stable
// Schur form and triangular solves: n·ε·‖A‖‖V‖), with unit 2-norm per eigenvector (as
// dgeev's), for a dense A (dgees) and a quasi-triangular one (the O(n²) path).
TEST(RealSchur, EigenvectorsSatisfyTheEigenEquationInTheSchurFormsOrder) {
  const double eps = std::numeric_limits<double>::epsilon();
  Matrix modal = Matrix::Zero(7, 7);
  modal.block(0, 0, 2, 2) << 0, 1, -4, -0.04;
  modal.block(2, 2, 2, 2) << 0, 1, -9, -0.06;
  modal(4, 4) = k_real_pole;
  modal.block(5, 5, 2, 2) << -0.1, 3, -3, -0.1;
  for (const Matrix& A : {random_matrix(60, 5), modal}) {
    const Eigen::Index n = A.rows();
    const RealSchur s = real_schur(A);
    const Matrix V = eigenvectors(s);
    ASSERT_EQ(V.rows(), n);
    ASSERT_EQ(V.cols(), n);
    int pairs = 0;
    for (Eigen::Index j = 0; j < n;) {
      const std::complex<double> l = s.eigenvalues(j);
      if (l.imag() != 0) {
        ASSERT_GT(l.imag(), 0) << j;
        ASSERT_EQ(s.eigenvalues(j + 1), std::conj(l)) << j;
        Eigen::Matrix2d L;
        L << l.real(), l.imag(), -l.imag(), l.real();
        const Matrix R = A * V.middleCols(j, 2) - V.middleCols(j, 2) * L;
        EXPECT_LT(R.norm(), 100 * n * eps * A.norm()) << j;
        EXPECT_NEAR(V.middleCols(j, 2).norm(), 1.0, 1e-14) << j;
        ++pairs;
        j += 2;
      } else {
        EXPECT_LT((A * V.col(j) - l.real() * V.col(j)).norm(), 100 * n * eps * A.norm()) << j;
        EXPECT_NEAR(V.col(j).norm(), 1.0, 1e-14) << j;
        ++j;
      }
    }
    EXPECT_GT(pairs, 0);
  }
  RealSchur bad = real_schur(random_matrix(4, 2));
  bad.U.resize(3, 3);
  EXPECT_THROW(eigenvectors(bad), std::invalid_argument);
}

// select_leading on an existing Schur form: the selected eigenvalues lead afterwards and
// A = U T Uᵀ still holds; when they lead already nothing moves (the same T to the bit).
TEST(RealSchur, SelectLeadingMovesOnlyWhenNeeded) {
  const double eps = std::numeric_limits<double>::epsilon();
  const Matrix A = random_matrix(50, 9);
  RealSchur s = real_schur(A);
  const auto stable = [](std::complex<double> z) { return z.real() < 0; };
  select_leading(s, stable);
  ASSERT_GT(s.selected, 0);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(stable(s.eigenvalues(i)), i < s.selected) << i;
  EXPECT_LT((s.U * s.T * s.U.transpose() - A).norm(), 100 * 50 * eps * A.norm());
  const Matrix T = s.T;
  const int selected = s.selected;
  select_leading(s, stable);
  EXPECT_EQ(s.T, T);
  EXPECT_EQ(s.selected, selected);
  // A complex pair counts as selected when either of its eigenvalues is (as dgees): those
  // with Im λ > 0 select whole pairs, the real eigenvalues go behind them.
  RealSchur p = real_schur(A);
  select_leading(p, [](std::complex<double> z) { return z.imag() > 0; });
  ASSERT_GT(p.selected, 0);
  EXPECT_EQ(p.selected % 2, 0);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(p.eigenvalues(i).imag() != 0, i < p.selected) << i;
  EXPECT_LT((p.U * p.T * p.U.transpose() - A).norm(), 100 * 50 * eps * A.norm());
}

TEST(Sylvester, SolvesTheQuasiTriangularEquationAtBlockedSizes) {
  // dtrsyl3 blocks beyond a few dozen rows; the residual must stay at rounding level.
  const int m = 260, n = 190;
  const Matrix A = random_matrix(m, 21) - 40 * Matrix::Identity(m, m);
  const Matrix B = random_matrix(n, 22) - 40 * Matrix::Identity(n, n);
  RealSchur sa = real_schur(A), sb = real_schur(B);
  const Matrix C = random_matrix(m, 23).leftCols(n);
  for (bool transA : {false, true}) {
    double scale = 0;
    Matrix X = solve_quasi_triangular_sylvester(sa.T, sb.T, C, +1, transA, false, &scale);
    EXPECT_GT(scale, 0.0);
    const Matrix opA = transA ? Matrix(sa.T.transpose()) : sa.T;
    const double r = (opA * X + X * sb.T - scale * C).norm();
    EXPECT_LT(r, 1e-13 * (sa.T.norm() + sb.T.norm()) * X.norm() + 1e-14 * C.norm()) << transA;
  }
}

TEST(Sylvester, SolvesTheQuasiTriangularEquation) {
  const Matrix A = random_matrix(12, 5) - 8 * Matrix::Identity(12, 12);
  const Matrix B = random_matrix(7, 6) - 8 * Matrix::Identity(7, 7);
  RealSchur sa = real_schur(A), sb = real_schur(B);
  const Matrix C = random_matrix(12, 9).leftCols(7);
  double scale = 0;
  Matrix X = solve_quasi_triangular_sylvester(sa.T, sb.T, C, +1, false, true, &scale);
  EXPECT_EQ(scale, 1.0);
  const double r = (sa.T * X + X * sb.T.transpose() - C).norm();
  EXPECT_LT(r, 1e-13 * (sa.T.norm() + sb.T.norm()) * X.norm() + 1e-14 * C.norm());
}

TEST(Sylvester, RefusesBadShapesAndSingularEquations) {
  Matrix A = Matrix::Identity(3, 3), B = -Matrix::Identity(2, 2), C = Matrix::Ones(3, 2);
  // A X + X B = C with eig(A) = 1 and eig(-B) = 1: singular.
  EXPECT_THROW(solve_quasi_triangular_sylvester(A, B, C), std::runtime_error);
  EXPECT_THROW(solve_quasi_triangular_sylvester(A, B, Matrix::Ones(2, 2)), std::invalid_argument);
  Matrix bad = A;
  bad(0, 0) = NAN;
  EXPECT_THROW(real_schur(bad), std::invalid_argument);
  EXPECT_THROW(real_schur(Matrix::Ones(2, 3)), std::invalid_argument);
}

// The block-diagonal scan: a modal-coordinates A (1×1 and 2×2 blocks) is found block by
// block; any entry outside the blocks above the threshold is reported where it is, the
// first in column order; an entry at or below the threshold neither starts a 2×2 block
// nor couples two.
TEST(DiagonalBlocks, FindsTheModalBlocksAndTheFirstCouplingEntry) {
  Matrix A = Matrix::Zero(6, 6);
  A(0, 0) = -1;                                                 // a real mode
  A(1, 1) = -0.2, A(1, 2) = 10, A(2, 1) = -10, A(2, 2) = -0.2;  // a complex pair
  A(3, 3) = -3;                                                 // a real mode
  A(4, 4) = -0.1, A(4, 5) = 5, A(5, 4) = -5, A(5, 5) = -0.1;    // another pair
  DiagonalBlocks d = diagonal_blocks(A);
  EXPECT_FALSE(d.coupling);
  ASSERT_EQ(d.blocks.size(), 4u);
  const Eigen::Index first[] = {0, 1, 3, 4}, size[] = {1, 2, 1, 2};
  for (size_t b = 0; b < 4; ++b) {
    EXPECT_EQ(d.blocks[b].first, first[b]);
    EXPECT_EQ(d.blocks[b].size, size[b]);
  }
  // Couplings at (5, 0) and (0, 3): column order finds (5, 0) first.
  Matrix C = A;
  C(0, 3) = 1e-3;
  C(5, 0) = 2e-3;
  d = diagonal_blocks(C);
  ASSERT_TRUE(d.coupling);
  EXPECT_EQ(*d.coupling, (std::pair<Eigen::Index, Eigen::Index>{5, 0}));
  // At or below the threshold: ignored; a block's off-diagonal at or below it is two 1×1.
  d = diagonal_blocks(C, 2e-3);
  EXPECT_FALSE(d.coupling);
  Matrix W = A;
  W(4, 5) = W(5, 4) = 1e-9;
  d = diagonal_blocks(W, 1e-9);
  EXPECT_FALSE(d.coupling);
  EXPECT_EQ(d.blocks.size(), 5u);
  // A dense matrix: the first 2×2 block is coupled to the rest at once.
  d = diagonal_blocks(random_matrix(5, 1));
  ASSERT_TRUE(d.coupling);
  EXPECT_TRUE(diagonal_blocks(Matrix(0, 0)).blocks.empty());
}
