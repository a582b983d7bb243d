// core/reduction: Lyapunov (Bartels-Stewart, Hammarling), Hankel singular values,
// balanced and modal truncation, and the journal note's test-data indices (Eqs. 2-4).
// Each routine: a known answer, the invariant that defines it, one bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "core/reduction/balanced.h"
#include "core/reduction/lyapunov.h"
#include "core/reduction/modal.h"

using namespace modalab::core::reduction;
using modalab::core::control::StateSpace;

namespace {

Matrix randn(int r, int c, std::mt19937& rng) {
  std::normal_distribution<double> g;
  Matrix M(r, c);
  for (int j = 0; j < c; ++j)
    for (int i = 0; i < r; ++i) M(i, j) = g(rng);
  return M;
}

Matrix random_orthogonal(int n, std::mt19937& rng) {
  Eigen::HouseholderQR<Matrix> qr(randn(n, n, rng));
  return qr.householderQ() * Matrix::Identity(n, n);
}

// Random stable A: spectrum of G/√n in the unit disc, shifted left.
Matrix random_stable(int n, std::mt19937& rng) {
  return randn(n, n, rng) / std::sqrt(double(n)) - 1.5 * Matrix::Identity(n, n);
}

// Lightly damped modal model: modes ω_i = w0·i^1.2 (rad/s), blocks [0 1; −ω² −2ζω] (or
// the scaled form [−ζω ω_d; −ω_d −ζω] when `scaled`), x = [q; q̇], random B, C.
StateSpace modal_model(int modes, double zeta, int m, int p, std::mt19937& rng,
                       bool scaled = true, double w0 = 1.0) {
  const int n = 2 * modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  for (int i = 0; i < modes; ++i) {
    const double w = w0 * std::pow(i + 1.0, 1.2);
    if (scaled) {
      const double wd = w * std::sqrt(1 - zeta * zeta);
      s.A.block(2 * i, 2 * i, 2, 2) << -zeta * w, wd, -wd, -zeta * w;
    } else {
      s.A.block(2 * i, 2 * i, 2, 2) << 0, 1, -w * w, -2 * zeta * w;
    }
  }
  s.B = randn(n, m, rng);
  s.C = randn(p, n, rng);
  s.D = Matrix::Zero(p, m);
  return s;
}

// `flexible` (its A only) with `rigid_modes` rigid-body modes [0 1; 0 0] (a translation or
// rotation: a double eigenvalue at 0) appended, and new random B (m inputs), C (p outputs).
StateSpace with_rigid_body_modes(const StateSpace& flexible, int rigid_modes, int m, int p,
                                 std::mt19937& rng) {
  const Eigen::Index nf = flexible.n(), n = nf + 2 * rigid_modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  s.A.topLeftCorner(nf, nf) = flexible.A;
  for (int k = 0; k < rigid_modes; ++k) s.A(nf + 2 * k, nf + 2 * k + 1) = 1;
  s.B = randn(n, m, rng);
  s.C = randn(p, n, rng);
  s.D = Matrix::Zero(p, m);
  return s;
}

StateSpace similarity(const StateSpace& s, const Matrix& T) {
  const Eigen::PartialPivLU<Matrix> lu(T);
  StateSpace r = s;
  r.A = lu.solve(s.A * T);
  r.B = lu.solve(s.B);
  r.C = s.C * T;
  return r;
}

double lyap_rel_residual(const Matrix& A, const Matrix& X, const Matrix& Q) {
  return (A * X + X * A.transpose() + Q).norm() / (2 * A.norm() * X.norm() + Q.norm());
}

// How far Σ₁ = diag(σ₁..σ_r) is from being both Gramians of a balanced truncation's result
// (the larger of the two normalised Lyapunov residuals).
double balanced_residual(const BalancedTruncationResult& res) {
  const StateSpace& m = res.reduced;
  const Matrix S = res.hsv.head(m.n()).asDiagonal();
  return std::max(lyap_rel_residual(m.A, S, m.B * m.B.transpose()),
                  lyap_rel_residual(m.A.transpose(), S, m.C.transpose() * m.C));
}

// One mode q̈ + 2ζωq̇ + ω²q = b u, y = c q̇ (velocity) or c q (displacement).
StateSpace single_mode(double w, double zeta, double b, double c, bool velocity = true) {
  StateSpace s;
  s.A.resize(2, 2);
  s.A << 0, 1, -w * w, -2 * zeta * w;
  s.B.resize(2, 1);
  s.B << 0, b;
  s.C.resize(1, 2);
  if (velocity)
    s.C << 0, c;
  else
    s.C << c, 0;
  s.D = Matrix::Zero(1, 1);
  return s;
}

}  // namespace

// ---- Lyapunov ---------------------------------------------------------------------------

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

// ---- Hammarling -------------------------------------------------------------------------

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

// ---- Gramians and Hankel singular values ------------------------------------------------

TEST(Hsv, SingleModeKnownAnswer) {
  // Velocity output: both HSVs are exactly |b||c|/(4ζω). Displacement output: the note's
  // γ = Y/2 = |b||c|/(4ζω²) to within about ζ.
  const double w = 3, z = 0.01, b = 2, c = 0.5;
  const HsvResult v = hankel_singular_values(single_mode(w, z, b, c, true));
  ASSERT_EQ(v.hsv.size(), 2);
  EXPECT_NEAR(v.hsv(0), b * c / (4 * z * w), 1e-12 * b * c / (4 * z * w));
  EXPECT_NEAR(v.hsv(1), b * c / (4 * z * w), 1e-12 * b * c / (4 * z * w));
  const HsvResult d = hankel_singular_values(single_mode(w, z, b, c, false));
  const double g = b * c / (4 * z * w * w);
  EXPECT_NEAR(d.hsv(0), g, 1.5 * z * g);
  EXPECT_NEAR(d.hsv(1), g, 1.5 * z * g);
}

TEST(Hsv, InvariantUnderSimilarityAndMatchesGramianFactors) {
  std::mt19937 rng(21);
  StateSpace m = modal_model(30, 0.005, 2, 2, rng, false, 0.3);
  const HsvResult a = hankel_singular_values(m);
  Matrix T = Matrix::Identity(60, 60) + 0.3 * randn(60, 60, rng) / std::sqrt(60.0);
  const HsvResult b = hankel_singular_values(similarity(m, T));
  ASSERT_EQ(a.hsv.size(), 60);
  ASSERT_EQ(b.hsv.size(), 60);
  EXPECT_LE(((a.hsv - b.hsv).array() / a.hsv.array()).abs().maxCoeff(), 1e-10);
  // The same from gramian_factors: svd(Loᵀ Lc).
  GramianOptions go;
  go.compute_residuals = true;
  const GramianFactors f = gramian_factors(m, go);
  const Eigen::VectorXd s = Eigen::JacobiSVD<Matrix>(f.Lo.transpose() * f.Lc).singularValues();
  EXPECT_LE(((s - a.hsv).array() / a.hsv.array()).abs().maxCoeff(), 1e-10);
  EXPECT_LE(f.residual_c, 1e-13);
  EXPECT_LE(f.residual_o, 1e-13);
  // P = U Lc Lcᵀ Uᵀ solves the controllability equation.
  const Matrix U = f.schur.U;
  const Matrix P = U * f.Lc * f.Lc.transpose() * U.transpose();
  EXPECT_LE(lyap_rel_residual(m.A, P, m.B * m.B.transpose()), 1e-13);
}

TEST(Hsv, RigidBodyModesExcludedAndUnstableGramianRefused) {
  std::mt19937 rng(3);
  StateSpace m = modal_model(8, 0.01, 1, 1, rng);
  const StateSpace s = with_rigid_body_modes(m, 1, 1, 1, rng);
  const StateSpace dense = similarity(s, random_orthogonal(18, rng));
  const HsvResult h = hankel_singular_values(dense);
  EXPECT_EQ(h.n_unstable, 2);
  EXPECT_EQ(h.hsv.size(), 16);
  // The stable part's HSVs are those of the flexible modes (the split is exact).
  StateSpace flex = m;
  flex.B = s.B.topRows(16);
  flex.C = s.C.leftCols(16);
  const Eigen::VectorXd hf = hankel_singular_values(flex).hsv;
  EXPECT_LE(((h.hsv - hf).array() / hf.array()).abs().maxCoeff(), 1e-8);
  EXPECT_THROW(gramian_factors(dense), std::invalid_argument);
}

TEST(Hsv, BadModels) {
  StateSpace s;
  s.A = Matrix::Ones(2, 3);
  s.B = Matrix::Ones(2, 1);
  s.C = Matrix::Ones(1, 2);
  s.D = Matrix::Zero(1, 1);
  EXPECT_THROW(hankel_singular_values(s), std::invalid_argument);  // non-square
  s.A = -Matrix::Identity(2, 2);
  s.B = Matrix::Ones(3, 1);
  EXPECT_THROW(hankel_singular_values(s), std::invalid_argument);  // dimension mismatch
  s.B = Matrix::Ones(2, 1);
  s.C(0, 1) = NAN;
  EXPECT_THROW(hankel_singular_values(s), std::invalid_argument);  // NaN
  s.C(0, 1) = 1;
  s.dt = 0.01;
  EXPECT_THROW(hankel_singular_values(s), std::invalid_argument);  // discrete
}

// ---- Gramians of a modal model in closed form --------------------------------------------

// Modes ω_k = k rad/s (k = 1..modes) in [q; q̇] blocks, ζ = 0.005: bench_reduction's model.
StateSpace bench_modal(int modes, std::mt19937& rng) {
  const int n = 2 * modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  for (int k = 0; k < modes; ++k) {
    const double w = k + 1.0;
    s.A.block(2 * k, 2 * k, 2, 2) << 0, 1, -w * w, -2 * 0.005 * w;
  }
  s.B = randn(n, 2, rng);
  s.C = randn(2, n, rng);
  s.D = Matrix::Zero(2, 2);
  return s;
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
  EXPECT_LE((T * X + X * T.transpose() + FF).norm() / (2 * T.norm() * X.norm() + FF.norm()),
            1e-15);
  EXPECT_LE((T.transpose() * Y + Y * T + GG).norm() / (2 * T.norm() * Y.norm() + GG.norm()),
            1e-15);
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

TEST(Hsv, ModalClosedFormAgreesWithHammarlingWithinTheIssuesBound) {
  // Issue 18: a faster method's HSVs agree with the square-root method's (Hammarling) to
  // 1e-10 of σ₁, all of them; the closed form is chosen by itself for a modal model.
  std::mt19937 rng(18);
  const StateSpace m = bench_modal(200, rng);
  HsvOptions ham;
  ham.gramian_method = GramianMethod::kHammarling;
  ham.compute_residuals = true;
  const HsvResult h = hankel_singular_values(m, ham);
  HsvOptions automatic;
  automatic.compute_residuals = true;
  const HsvResult c = hankel_singular_values(m, automatic);
  EXPECT_EQ(h.gramian_method, GramianMethod::kHammarling);
  ASSERT_EQ(c.gramian_method, GramianMethod::kModalClosedForm);
  ASSERT_EQ(c.hsv.size(), 400);
  EXPECT_LE((c.hsv - h.hsv).cwiseAbs().maxCoeff(), 1e-10 * h.hsv(0));
  // Relative agreement down to σ_n (≈ σ₁/1e4 here), both Gramians solved to rounding.
  EXPECT_LE(((c.hsv - h.hsv).array() / h.hsv.array()).abs().maxCoeff(), 1e-9);
  EXPECT_LE(c.residual_c, 1e-14);
  EXPECT_LE(c.residual_o, 1e-14);
  EXPECT_GT(c.seconds.total, 0.0);
  EXPECT_GE(c.seconds.total, c.seconds.schur + c.seconds.gramians + c.seconds.svd);

  // Truncation from the closed-form factors is balanced and meets Glover's bounds.
  BalancedTruncationOptions o;
  o.order = 20;
  const BalancedTruncationResult bt = balanced_truncation(m, o);
  EXPECT_EQ(bt.gramian_method, GramianMethod::kModalClosedForm);
  EXPECT_LE(balanced_residual(bt), 1e-12);
  EXPECT_GE(bt.hinf_error, bt.hsv(20) * (1 - 1e-6));
  EXPECT_LE(bt.hinf_error, bt.error_bound * (1 + 1e-9));
  o.method = BalancingMethod::kBalancingFree;
  const BalancedTruncationResult bf = balanced_truncation(m, o);
  EXPECT_LE(bf.hinf_error, bf.error_bound * (1 + 1e-9));
}

TEST(Hsv, ModalClosedFormWithAnUncontrollableModeAndOnADenseModel) {
  std::mt19937 rng(19);
  StateSpace m = bench_modal(20, rng);
  m.B.middleRows(10, 2).setZero();  // mode 6 cannot be excited: P is singular
  HsvOptions ham;
  ham.gramian_method = GramianMethod::kHammarling;
  const HsvResult h = hankel_singular_values(m, ham);
  const HsvResult c = hankel_singular_values(m);
  ASSERT_EQ(c.gramian_method, GramianMethod::kModalClosedForm);
  EXPECT_LE((c.hsv - h.hsv).cwiseAbs().maxCoeff(), 1e-10 * h.hsv(0));
  EXPECT_LE(c.hsv(39), 1e-12 * c.hsv(0));  // the two states of the hidden mode
  // Asked for explicitly on a model that is not in modal coordinates: refused, named.
  HsvOptions closed;
  closed.gramian_method = GramianMethod::kModalClosedForm;
  const StateSpace dense = similarity(m, random_orthogonal(40, rng));
  EXPECT_THROW(hankel_singular_values(dense, closed), std::invalid_argument);
  EXPECT_EQ(hankel_singular_values(dense).gramian_method, GramianMethod::kHammarling);
}

TEST(BalancedTruncation, LargeModalModelWithFewKeptVectors) {
  // n = 2600, order 20: the leading singular vectors by dbdsvdx, whose Z needs one column
  // more than it returns. With exactly 20 columns LAPACK wrote 2n doubles past the end and
  // glibc aborted ("free(): invalid pointer") from n ≈ 2500 on; the unsanitised LAPACK hid
  // it from ASan at the suite's sizes.
  std::mt19937 rng(26);
  const StateSpace m = bench_modal(1300, rng);
  BalancedTruncationOptions o;
  o.order = 20;
  o.frequency_points = 0;
  const BalancedTruncationResult r = balanced_truncation(m, o);
  ASSERT_EQ(r.order, 20);
  EXPECT_EQ(r.gramian_method, GramianMethod::kModalClosedForm);
  EXPECT_LE(balanced_residual(r), 1e-12);
  EXPECT_NEAR(r.error_bound, 2 * r.hsv.tail(2600 - 20).sum(), 1e-12 * r.error_bound);
}

// ---- Frequency response -----------------------------------------------------------------

TEST(FrequencyResponseTest, MatchesDenseSolve) {
  std::mt19937 rng(2);
  StateSpace m = modal_model(10, 0.02, 2, 3, rng);
  m = similarity(m, random_orthogonal(20, rng));
  m.D = randn(3, 2, rng);
  const FrequencyResponse fr(m);
  for (double w : {0.1, 1.0, 2.3, 17.0}) {
    const Eigen::MatrixXcd A = std::complex<double>(0, w) * Eigen::MatrixXcd::Identity(20, 20) -
                               m.A.cast<std::complex<double>>();
    const Eigen::MatrixXcd G =
        m.C.cast<std::complex<double>>() * A.partialPivLu().solve(m.B.cast<std::complex<double>>()) +
        m.D.cast<std::complex<double>>();
    EXPECT_LE((fr(w) - G).norm(), 1e-11 * G.norm()) << w;
  }
}

// ---- Balanced truncation ----------------------------------------------------------------

TEST(BalancedTruncation, GloverBoundsOnTwentyLightlyDampedModes) {
  std::mt19937 rng(17);
  StateSpace m = modal_model(20, 0.005, 2, 2, rng, false, 1.0);
  m = similarity(m, random_orthogonal(40, rng));
  for (BalancingMethod method : {BalancingMethod::kSquareRoot, BalancingMethod::kBalancingFree})
    for (bool spa : {false, true}) {
      if (spa && method == BalancingMethod::kBalancingFree) continue;
      for (int r : {4, 10, 16, 24}) {
        BalancedTruncationOptions o;
        o.order = r;
        o.method = method;
        o.match_dc_gain = spa;
        o.compute_residuals = true;
        const BalancedTruncationResult res = balanced_truncation(m, o);
        ASSERT_EQ(res.order, r);
        ASSERT_EQ(res.reduced.n(), r);
        EXPECT_NO_THROW(res.reduced.validate());
        EXPECT_LE(res.residual_c, 1e-13);
        EXPECT_LE(res.residual_o, 1e-13);
        const double tail = 2 * res.hsv.tail(40 - r).sum();
        EXPECT_DOUBLE_EQ(res.error_bound, tail);
        EXPECT_GE(res.hinf_error, res.hsv(r) * (1 - 1e-6)) << "r=" << r << " spa=" << spa;
        EXPECT_LE(res.hinf_error, tail * (1 + 1e-9)) << "r=" << r << " spa=" << spa;
        // The reduced model is stable and keeps the leading HSVs (σ₁..σ_r).
        const Eigen::VectorXd hr = hankel_singular_values(res.reduced).hsv;
        ASSERT_EQ(hr.size(), r);
        EXPECT_LE(((hr - res.hsv.head(r)).array() / res.hsv.head(r).array()).abs().maxCoeff(),
                  1e-7)
            << "r=" << r;
        if (method == BalancingMethod::kSquareRoot && !spa) {
          // Balanced: Σ₁ = diag(σ₁..σ_r) solves both Lyapunov equations of the truncated
          // balanced realisation (they are the leading blocks of the full ones).
          // r ≤ n/4 takes its singular vectors from dbdsvdx, larger r from dbdsdc.
          std::printf("  r=%d balanced residual %.2e\n", r, balanced_residual(res));
    EXPECT_LE(balanced_residual(res), 1e-13) << "r=" << r;
        }
        if (spa) {  // matched DC gain
          const Matrix G0 = -m.C * m.A.partialPivLu().solve(m.B) + m.D;
          const Matrix Gr0 =
              -res.reduced.C * res.reduced.A.partialPivLu().solve(res.reduced.B) + res.reduced.D;
          EXPECT_LE((G0 - Gr0).norm(), 1e-9 * G0.norm());
        }
      }
    }
}

TEST(BalancedTruncation, ToleranceChoosesTheOrder) {
  std::mt19937 rng(4);
  const StateSpace m = modal_model(15, 0.01, 1, 1, rng);
  const Eigen::VectorXd hsv = hankel_singular_values(m).hsv;
  BalancedTruncationOptions o;
  o.tolerance = 2 * hsv.tail(18).sum() * 1.0000001;  // allows dropping 18 states
  const BalancedTruncationResult r = balanced_truncation(m, o);
  EXPECT_EQ(r.order, 12);
  EXPECT_LE(r.error_bound, o.tolerance);
}

TEST(BalancedTruncation, RigidBodyModesKeptUnreduced) {
  std::mt19937 rng(9);
  StateSpace m = modal_model(12, 0.01, 2, 2, rng);
  const int n = 28;
  const StateSpace s = with_rigid_body_modes(m, 2, 2, 2, rng);  // translation, rotation
  const StateSpace dense = similarity(s, random_orthogonal(n, rng));
  BalancedTruncationOptions o;
  o.order = 12;
  const BalancedTruncationResult r = balanced_truncation(dense, o);
  EXPECT_EQ(r.n_unstable, 4);
  EXPECT_EQ(r.order, 12);
  // Four eigenvalues of the reduced model at 0 (to the rigid-body accuracy), the rest stable.
  Eigen::VectorXcd ev = r.reduced.A.eigenvalues();
  int at_zero = 0;
  for (int i = 0; i < ev.size(); ++i) {
    if (std::abs(ev(i)) < 1e-6)
      ++at_zero;
    else
      EXPECT_LT(ev(i).real(), 0);
  }
  EXPECT_EQ(at_zero, 4);
  EXPECT_GE(r.hinf_error, r.hsv(8) * (1 - 1e-6));
  EXPECT_LE(r.hinf_error, r.error_bound * (1 + 1e-9));
  // G − G_r at a frequency away from 0 (the rigid-body part cancels exactly).
  const FrequencyResponse g(dense), gr(r.reduced);
  EXPECT_LE(spectral_norm(g(0.37) - gr(0.37)), r.error_bound * (1 + 1e-9));
  o.order = 3;  // below the 4 rigid-body states
  EXPECT_THROW(balanced_truncation(dense, o), std::invalid_argument);
}

TEST(BalancedTruncation, BadInput) {
  std::mt19937 rng(1);
  StateSpace m = modal_model(3, 0.01, 1, 1, rng);
  BalancedTruncationOptions o;
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);  // neither order nor tol
  o.order = 7;
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);  // order > n
  o.order = 2;
  o.method = BalancingMethod::kBalancingFree;
  o.match_dc_gain = true;
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);
  o = {};
  o.order = 2;
  m.A(0, 0) = NAN;
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);
  m.A(0, 0) = 0;
  m.C = Matrix::Ones(1, 5);
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);
}

// ---- Modal costs and truncation ---------------------------------------------------------

TEST(ModalCosts, KnownAnswersRankingAndTruncation) {
  // Three modes with known H2 norms ‖b‖‖c‖/(2√(ζω)) (velocity output).
  const double w[3] = {1, 4, 9}, z = 0.02, b[3] = {1, 0.1, 3}, c[3] = {1, 2, 0.5};
  StateSpace s;
  s.A = Matrix::Zero(6, 6);
  s.B = Matrix::Zero(6, 1);
  s.C = Matrix::Zero(1, 6);
  s.D = Matrix::Zero(1, 1);
  for (int i = 0; i < 3; ++i) {
    const StateSpace one = single_mode(w[i], z, b[i], c[i]);
    s.A.block(2 * i, 2 * i, 2, 2) = one.A;
    s.B.middleRows(2 * i, 2) = one.B;
    s.C.middleCols(2 * i, 2) = one.C;
  }
  const ModalCostResult mc = modal_costs(s);
  ASSERT_EQ(mc.modes.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const double h2 = b[i] * c[i] / (2 * std::sqrt(z * w[i]));
    EXPECT_NEAR(mc.modes[i].h2_norm, h2, 1e-12 * h2);
    EXPECT_NEAR(mc.modes[i].cost, h2, 1e-12 * h2);
    EXPECT_NEAR(mc.modes[i].omega, w[i], 1e-12);
    EXPECT_NEAR(mc.modes[i].zeta, z, 1e-12);
    EXPECT_NEAR(mc.modes[i].hsv(0), b[i] * c[i] / (4 * z * w[i]), 1e-10);
  }
  // Costs: mode 0: 3.54, mode 1: 0.35, mode 2: 2.5. HSVs: 12.5, 0.625, 2.08.
  ModalTruncationOptions o;
  o.order = 4;
  o.ranking = ModalRanking::kCost;
  ModalTruncationResult t = modal_truncation(s, o);
  EXPECT_EQ(t.kept, (std::vector<int>{0, 2}));
  EXPECT_EQ(t.order, 4);
  // The error is the dropped mode's peak 2γ = |b||c|/(2ζω).
  EXPECT_NEAR(t.hinf_error, b[1] * c[1] / (2 * z * w[1]), 1e-3 * b[1] * c[1] / (2 * z * w[1]));
  o.order = 3;  // rounded up to whole modes
  EXPECT_EQ(modal_truncation(s, o).order, 4);
  o.order = -1;
  o.tolerance = 1.0;  // HSV ranking: keep modes with γ ≥ 1
  o.ranking = ModalRanking::kHankelSingularValue;
  EXPECT_EQ(modal_truncation(s, o).kept, (std::vector<int>{0, 2}));
  // Per-state convention: /√2.
  ModalCostOptions ps;
  ps.convention = CostConvention::kNotePerState;
  EXPECT_NEAR(modal_costs(s, ps).modes[0].cost, mc.modes[0].cost / std::sqrt(2.0), 1e-12);
}

TEST(ModalCosts, RigidModeAlwaysKeptAndNonModalRefused) {
  std::mt19937 rng(6);
  StateSpace m = modal_model(4, 0.01, 1, 1, rng);
  StateSpace s = with_rigid_body_modes(m, 1, 1, 1, rng);
  ModalTruncationOptions o;
  o.order = 4;
  const ModalTruncationResult t = modal_truncation(s, o);
  EXPECT_TRUE(t.indices.modes[4].unstable);
  EXPECT_EQ(t.kept.back(), 4);
  EXPECT_EQ(t.order, 4);
  // A coupled (non-modal) A is refused with the entry named.
  s.A(0, 5) = 0.3;
  try {
    modal_costs(s);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("A(0,5)"), std::string::npos) << e.what();
  }
}

TEST(ModalCosts, ModalFormOfADenseModel) {
  std::mt19937 rng(12);
  StateSpace m = modal_model(6, 0.02, 1, 1, rng);
  const StateSpace dense = similarity(m, random_orthogonal(12, rng));
  const StateSpace mf = modal_form(dense);
  EXPECT_NO_THROW(modal_blocks(mf.A));
  const FrequencyResponse a(dense), b(mf);
  EXPECT_LE((a(2.0) - b(2.0)).norm(), 1e-10 * a(2.0).norm());
  StateSpace rigid = m;
  rigid.A.topLeftCorner(2, 2) << 0, 1, 0, 0;
  EXPECT_THROW(modal_form(rigid), std::invalid_argument);
}

// ---- The journal note: indices from test data -------------------------------------------

TEST(TestData, SingleModeHsvAndTheSqrtTwoBetweenCosts) {
  // γ = 0.5·|H(jω)| against |b||c|/(4ζω), and ‖G‖₂ = √2·γ·√Δ (see modal.cc).
  for (double z : {0.001, 0.005, 0.02, 0.05}) {
    for (bool velocity : {true, false}) {
      const double w = 12, b = 0.7, c = 1.9;
      const StateSpace s = single_mode(w, z, b, c, velocity);
      const std::vector<Resonance> res = resonances_from_model(s);
      ASSERT_EQ(res.size(), 1u);
      EXPECT_NEAR(res[0].omega, w, 1e-12 * w);
      EXPECT_NEAR(res[0].zeta, z, 1e-12);
      const TestDataResult td = test_data_indices(res);
      const double gamma_exact = b * c / (4 * z * w) / (velocity ? 1 : w);
      EXPECT_NEAR(td.modes[0].hsv, gamma_exact, z * gamma_exact);
      const Eigen::VectorXd hsv = hankel_singular_values(s).hsv;
      EXPECT_NEAR(td.modes[0].hsv, hsv(0), z * hsv(0));
      // Skelton's mode cost (H2) vs the note's σ = γ√Δ: the ratio is √2.
      const double h2 = modal_costs(s).modes[0].h2_norm;
      const double ratio = h2 / td.modes[0].cost;
      if (velocity)
        EXPECT_NEAR(ratio, std::sqrt(2.0), 1e-12);
      else
        EXPECT_NEAR(ratio, std::sqrt(2.0), 2 * z * std::sqrt(2.0));
      TestDataOptions mo;
      mo.convention = CostConvention::kModeH2;
      EXPECT_NEAR(test_data_indices(res, mo).modes[0].cost / h2, 1.0, velocity ? 1e-12 : 2 * z);
      // Per-coordinate Skelton costs in balanced coordinates average the note's σ²:
      // each balanced state carries γ·‖C_b e_k‖², the two sum to ‖G‖₂².
      BalancedTruncationOptions o;
      o.order = 2;
      o.frequency_points = 0;
      const StateSpace bal = balanced_truncation(s, o).reduced;
      const double c0 = hsv(0) * bal.C.col(0).squaredNorm(), c1 = hsv(1) * bal.C.col(1).squaredNorm();
      EXPECT_NEAR(c0 + c1, h2 * h2, 1e-9 * h2 * h2);
      EXPECT_NEAR(0.5 * (c0 + c1), td.modes[0].cost * td.modes[0].cost,
                  (velocity ? 1e-9 : 4 * z) * h2 * h2);
    }
  }
}

TEST(TestData, MimoUsesTheSpectralNorm) {
  // One mode, 2 inputs, 3 outputs: H(jω) ≈ c bᵀ/(2ζω), spectral norm ‖b‖‖c‖/(2ζω).
  const double w = 2, z = 0.01;
  StateSpace s;
  s.A.resize(2, 2);
  s.A << 0, 1, -w * w, -2 * z * w;
  s.B.resize(2, 2);
  s.B << 0, 0, 1, -2;
  s.C.resize(3, 2);
  s.C << 0, 1, 0, 2, 0, -0.5;
  s.D = Matrix::Zero(3, 2);
  const std::vector<Resonance> r = resonances_from_model(s);
  ASSERT_EQ(r.size(), 1u);
  const double bn = std::sqrt(5.0), cn = std::sqrt(5.25);
  EXPECT_NEAR(r[0].peak_norm, bn * cn / (2 * z * w), 1e-9 * bn * cn / (2 * z * w));
  EXPECT_NEAR(test_data_indices(r).modes[0].hsv, hankel_singular_values(s).hsv(0), 1e-9 * r[0].peak_norm);
}

TEST(TestData, BadResonances) {
  EXPECT_THROW(test_data_indices({{10, -0.01, 1}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{0, 0.01, 1}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{10, 0.01, NAN}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{10, 0.01, -1}}), std::invalid_argument);
  EXPECT_EQ(test_data_indices({{10, 0.01, 4}}).modes[0].hsv, 2.0);
}

// The note's example: a flexible structure with 42 states (21 modes), one input, one output,
// actuator and sensor placed so that every Hankel singular value is 1. Here a pinned beam
// (bending frequencies ω_k = k² rad/s, k = 1..21, ζ = 0.005) in modal coordinates with
// b_k = 1 and velocity gains c_k = 4ζω_k, so that each mode alone has |b||c|/(4ζω) = 1.
// Exact HSVs of the coupled 42-state model vs the test-data γ_k = 0.5·|H(jω_k)|, both sorted
// against the state number nr as in the note's Fig. 3 (γ_k counted twice: two states a mode).
namespace {
StateSpace beam_42(double zeta, bool alternate_signs) {
  StateSpace s;
  s.A = Matrix::Zero(42, 42);
  s.B = Matrix::Zero(42, 1);
  s.C = Matrix::Zero(1, 42);
  s.D = Matrix::Zero(1, 1);
  for (int k = 0; k < 21; ++k) {
    const double w = (k + 1.0) * (k + 1.0);
    const StateSpace one = single_mode(w, zeta, 1.0, 4 * zeta * w);
    s.A.block(2 * k, 2 * k, 2, 2) = one.A;
    s.B.middleRows(2 * k, 2) = one.B;
    s.C.middleCols(2 * k, 2) = (alternate_signs && k % 2 ? -1.0 : 1.0) * one.C;
  }
  return s;
}
std::vector<double> sorted_test_data_hsv(const StateSpace& s) {
  std::vector<double> t;
  for (const auto& m : test_data_indices(resonances_from_model(s)).modes)
    t.insert(t.end(), {m.hsv, m.hsv});
  std::sort(t.rbegin(), t.rend());
  return t;
}
}  // namespace

TEST(TestData, NoteExample42StatesAllHsvOne) {
  const double zeta = 0.005;
  const StateSpace s = beam_42(zeta, false);
  const Eigen::VectorXd exact = hankel_singular_values(s).hsv;
  ASSERT_EQ(exact.size(), 42);
  const std::vector<double> test = sorted_test_data_hsv(s);
  ASSERT_EQ(test.size(), 42u);
  std::printf("  note example: 42 states, beam w_k = k^2 rad/s, zeta = %.3f\n", zeta);
  std::printf("  %3s %10s %10s %10s\n", "nr", "exact", "test data", "rel diff");
  double worst_low = 0, worst = 0;
  for (int i = 0; i < 42; ++i) {
    const double d = (test[size_t(i)] - exact(i)) / exact(i);
    std::printf("  %3d %10.5f %10.5f %10.2e\n", i + 1, exact(i), test[size_t(i)], d);
    if (i < 16) worst_low = std::max(worst_low, std::abs(d));
    worst = std::max(worst, std::abs(d));
  }
  std::printf("  max |rel diff|: nr <= 16: %.3g, all: %.3g\n", worst_low, worst);
  for (int i = 0; i < 42; ++i) EXPECT_NEAR(exact(i), 1.0, 0.03) << i;
  EXPECT_LT(worst_low, 0.02);
  EXPECT_LT(worst, 0.03);
  // Mode by mode: the lowest modes' γ_k are within 0.5% of their exact value 1.
  const TestDataResult td = test_data_indices(resonances_from_model(s));
  for (int k = 0; k < 8; ++k) EXPECT_NEAR(td.modes[size_t(k)].hsv, 1.0, 5e-3) << k;

  // The same structure with alternating mode-shape signs at the sensor (non-collocated):
  // the Gramians' coupling adds up coherently and the exact HSVs spread to about ±15 %,
  // while the test-data values stay near 1. Printed, and bounded loosely.
  const StateSpace alt = beam_42(zeta, true);
  const Eigen::VectorXd ex2 = hankel_singular_values(alt).hsv;
  const std::vector<double> t2 = sorted_test_data_hsv(alt);
  double w2 = 0;
  for (int i = 0; i < 42; ++i) w2 = std::max(w2, std::abs(t2[size_t(i)] - ex2(i)) / ex2(i));
  std::printf("  alternating signs: exact HSVs %.4f .. %.4f, test data %.4f .. %.4f, max rel "
              "diff %.3g\n", ex2(0), ex2(41), t2.front(), t2.back(), w2);
  EXPECT_LT(w2, 0.3);
}

TEST(BalancedTruncation, ClusteredHsvsOfTheNoteExampleStayBalanced) {
  // All 42 HSVs within 3 % of 1: the leading singular vectors come from one cluster
  // (dbdsvdx, inverse iteration with reorthogonalisation inside clusters; σ₄/σ₅ differ by
  // 3e-6). The truncated realisation is still balanced (Σ₁ solves its Lyapunov equations to
  // rounding; solving them instead would measure the reduced model's conditioning, poles
  // near the axis when σ_r ≈ σ_r+1), and Glover holds.
  const StateSpace s = beam_42(0.005, false);
  for (int r : {4, 8, 10}) {
    BalancedTruncationOptions o;
    o.order = r;
    const BalancedTruncationResult res = balanced_truncation(s, o);
    std::printf("  r=%d balanced residual %.2e\n", r, balanced_residual(res));
    EXPECT_LE(balanced_residual(res), 1e-13) << "r=" << r;
    EXPECT_GE(res.hinf_error, res.hsv(r) * (1 - 1e-6)) << "r=" << r;
    EXPECT_LE(res.hinf_error, res.error_bound * (1 + 1e-9)) << "r=" << r;
  }
}
