// core/reduction/balanced.h: Hankel singular values (Hammarling and the modal closed form),
// the frequency response on the Schur form, balanced truncation (square root,
// balancing-free, singular perturbation; Glover's bounds; the note's clustered example).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "reduction_test_util.h"

using namespace modalab::test::reduction;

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

TEST(FrequencyResponseTest, MatchesDenseSolve) {
  std::mt19937 rng(2);
  StateSpace m = modal_model(10, 0.02, 2, 3, rng);
  m = similarity(m, random_orthogonal(20, rng));
  m.D = randn(3, 2, rng);
  const FrequencyResponse fr(m);
  const FrequencyResponse from_schur(linalg::real_schur(m.A), m);  // a Schur form at hand
  for (double w : {0.1, 1.0, 2.3, 17.0}) {
    const Eigen::MatrixXcd G = dense_response(m, w);
    EXPECT_LE((fr(w) - G).norm(), 1e-11 * G.norm()) << w;
    EXPECT_LE((from_schur(w) - G).norm(), 1e-11 * G.norm()) << w;
  }
  EXPECT_THROW(FrequencyResponse(linalg::real_schur(Matrix::Identity(3, 3)), m),
               std::invalid_argument);
}

// The substitution skips the exact zeros above each column's first nonzero (a modal
// model's block-diagonal T costs O(n·m) per frequency): G(jω) must still be the dense
// solve's, for T block diagonal (modal coordinates, the Schur form of a modal A) and for a
// quasi-triangular T coupled in a few scattered entries (columns whose first nonzero lies
// mid-column, one above a 2×2 block, one in row 0).
TEST(FrequencyResponseTest, SparseSchurFormsMatchTheDenseSolve) {
  std::mt19937 rng(5);
  const StateSpace modal = modal_model(10, 0.02, 2, 3, rng);
  StateSpace coupled = modal;
  coupled.A(3, 8) = 0.7;    // above the 2×2 block (8, 9)
  coupled.A(5, 9) = -1.3;   // the block's second column, another row
  coupled.A(1, 9) = 0.4;    // ... and higher than its first column's first nonzero
  coupled.A(0, 15) = -0.2;  // row 0
  coupled.A(12, 19) = 2.0;
  coupled.D = randn(3, 2, rng);
  for (const StateSpace* m : std::vector<const StateSpace*>{&modal, &coupled}) {
    // (T, Uᵀ B, C U, D) with U = I: T = A is already in real Schur form (2×2 blocks).
    const FrequencyResponse from_schur(m->A, m->B, m->C, m->D), from_model(*m);
    for (double w : {0.1, 1.0, 2.3, 4.0, 17.0}) {
      const Eigen::MatrixXcd G = dense_response(*m, w);
      EXPECT_LE((from_schur(w) - G).norm(), 1e-12 * G.norm()) << w;
      EXPECT_LE((from_model(w) - G).norm(), 1e-11 * G.norm()) << w;
    }
  }
}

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
        EXPECT_LE(((hr - res.hsv.head(r)).array() / res.hsv.head(r).array()).abs().maxCoeff(), 1e-7)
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

// The H∞ error estimate of a model of ≥ 200 states is evaluated in the stable part's modal
// form when its eigenvectors are well conditioned, on its Schur form when not (a nearly
// defective pair). Either way the estimate is ‖G − G_r‖ at the frequency it reports, by a
// dense solve of both models there, and obeys Glover's bounds σ_{r+1} ≤ ‖G − G_r‖∞ ≤ 2Σσ.
TEST(BalancedTruncation, TheErrorEstimateOfALargeModelIsTheDenseSolvesError) {
  std::mt19937 rng(23);
  const StateSpace modal = modal_model(120, 0.01, 2, 2, rng);
  StateSpace defective = modal;  // one stable Jordan-like pair: eigenvectors nearly parallel
  defective.A.block(0, 0, 2, 2) << -1.0, 1.0, 0.0, -1.0 - 1e-9;
  for (const StateSpace* base : std::vector<const StateSpace*>{&modal, &defective}) {
    const StateSpace m = similarity(*base, random_orthogonal(240, rng));
    BalancedTruncationOptions o;
    o.order = 20;
    const BalancedTruncationResult r = balanced_truncation(m, o);
    ASSERT_EQ(r.order, 20);
    EXPECT_GE(r.hinf_error, r.hsv(20) * (1 - 1e-6));
    EXPECT_LE(r.hinf_error, r.error_bound * (1 + 1e-9));
    const double w = r.hinf_frequency;
    const double dense = spectral_norm(dense_response(m, w) - dense_response(r.reduced, w));
    EXPECT_NEAR(r.hinf_error, dense, 1e-9 * dense) << (base == &modal ? "modal" : "defective");
    EXPECT_EQ(r.error_grid_in_modal_form, base == &modal) << "the route taken";
  }
}

// ‖G − G_r‖∞ of a lightly damped model peaks at a resonance of G or of G_r; the reduced
// model's poles are not the full model's (balanced truncation moves them). The grid at the
// full model's poles with one peak refined missed it: 255.4 here against the sweep's
// 277.6 (bench modal n = 100 and 400: 1.7 % and 3.2 % below Octave's norm(G − G_r, inf),
// the n = 400 peak at a pole of G_r); either the reduced poles on the grid or the 8 largest
// grid maxima refined finds this one, both are done. The reference here is an
// independent sweep: G summed mode by mode (2×2 blocks inverted in closed form), G_r by a
// dense solve, 2001 points across ±10·|Re λ| of every pole of both models plus a log sweep.
// A resonance's peak is |Re λ| wide, so at the sweep's step of 0.01·|Re λ| its largest
// point is within (0.01)²/2 = 5e-5 of the peak, relative: the estimate must lie in
// [sweep, sweep·(1 + 1e-4)].
TEST(BalancedTruncation, TheErrorEstimateIsTheSweptPeakAlsoAtAReducedModelsPole) {
  using cd = std::complex<double>;
  std::mt19937 rng(31);
  const int modes = 50;
  const StateSpace g = bench_modal(modes, rng);
  BalancedTruncationOptions o;
  o.order = 20;
  const BalancedTruncationResult r = balanced_truncation(g, o);
  ASSERT_EQ(r.order, 20);
  const auto full = [&](double w) {
    Eigen::MatrixXcd G = g.D.cast<cd>();
    for (int k = 0; k < modes; ++k) {
      const Eigen::Matrix2d a = g.A.block<2, 2>(2 * k, 2 * k);
      // (jωI − a)⁻¹ = adj / det for a 2×2 block.
      const cd m00 = cd(0, w) - a(0, 0), m11 = cd(0, w) - a(1, 1);
      const cd det = m00 * m11 - a(0, 1) * a(1, 0);
      Eigen::Matrix2cd inv;
      inv << m11 / det, cd(a(0, 1)) / det, cd(a(1, 0)) / det, m00 / det;
      G += g.C.middleCols<2>(2 * k).cast<cd>() * inv * g.B.middleRows<2>(2 * k).cast<cd>();
    }
    return G;
  };
  const StateSpace& gr = r.reduced;
  std::vector<double> sweep;
  Eigen::VectorXcd poles(g.n() + gr.n());
  poles << Eigen::EigenSolver<Matrix>(g.A).eigenvalues(),
      Eigen::EigenSolver<Matrix>(gr.A).eigenvalues();
  for (const cd& l : poles) {
    if (l.imag() <= 0) continue;
    for (int i = -1000; i <= 1000; ++i) sweep.push_back(l.imag() + i * 0.01 * std::abs(l.real()));
  }
  for (int i = 0; i <= 20000; ++i) sweep.push_back(0.1 * std::pow(1e3, i / 20000.0));
  double peak = 0, peak_w = 0;
  for (double w : sweep) {
    if (!(w > 0)) continue;
    const double s = spectral_norm(full(w) - dense_response(gr, w));
    if (s > peak) peak = s, peak_w = w;
  }
  std::printf("  estimate %.9g at %.7g rad/s, sweep %.9g at %.7g rad/s\n", r.hinf_error,
              r.hinf_frequency, peak, peak_w);
  EXPECT_GE(r.hinf_error, peak * (1 - 1e-9));
  EXPECT_LE(r.hinf_error, peak * (1 + 1e-4));
  EXPECT_GE(r.hinf_error, r.hsv(20) * (1 - 1e-6));  // Glover's bounds
  EXPECT_LE(r.hinf_error, r.error_bound * (1 + 1e-9));
}

// The caller's modal form of the whole model (one eigendecomposition for a reduce request)
// serves the error grid when the whole model is stable: the same estimate as the stable
// part's own modal form, to its rounding (κ·ε·‖G‖ with κ ≈ 1e3). With an unstable pole it
// is not used (the stable part is not the model): the result is the same to the bit. A
// modal form of another shape is refused.
TEST(BalancedTruncation, TheCallersModalFormServesTheErrorGrid) {
  std::mt19937 rng(41);
  const StateSpace base = modal_model(120, 0.01, 2, 2, rng);
  const StateSpace m = similarity(base, random_orthogonal(240, rng));
  const ModalForm mf = modal_form_with_condition(m);
  BalancedTruncationOptions o;
  o.order = 20;
  const BalancedTruncationResult own = balanced_truncation(m, o);
  o.model_modal_form = &mf;
  const BalancedTruncationResult shared = balanced_truncation(m, o);
  EXPECT_TRUE(own.error_grid_in_modal_form);
  EXPECT_TRUE(shared.error_grid_in_modal_form);
  EXPECT_NEAR(shared.hinf_error, own.hinf_error, 1e-9 * own.hinf_error);
  const double w = shared.hinf_frequency;
  const double dense = spectral_norm(dense_response(m, w) - dense_response(shared.reduced, w));
  EXPECT_NEAR(shared.hinf_error, dense, 1e-9 * dense);
  // It is the caller's form that is used: one of another model of the same shape (which
  // the precondition rules out) changes the estimate.
  const ModalForm impostor = modal_form_with_condition(modal_model(120, 0.01, 2, 2, rng));
  o.model_modal_form = &impostor;
  EXPECT_GT(std::abs(balanced_truncation(m, o).hinf_error - own.hinf_error), 1e-3 * own.hinf_error);
  // One unstable pair (kept unreduced): the whole model is not its stable part, so the
  // grid takes the stable part's own modal form.
  StateSpace unstable = base;
  unstable.A.topLeftCorner(2, 2) << 0.5, 1, -1, 0.5;  // Re λ = 0.5 > 0
  unstable = similarity(unstable, random_orthogonal(240, rng));
  const ModalForm umf = modal_form_with_condition(unstable);
  o.model_modal_form = nullptr;
  const BalancedTruncationResult u_own = balanced_truncation(unstable, o);
  o.model_modal_form = &umf;
  const BalancedTruncationResult u_shared = balanced_truncation(unstable, o);
  ASSERT_EQ(u_own.n_unstable, 2);
  EXPECT_EQ(u_shared.hinf_error, u_own.hinf_error);
  EXPECT_EQ(u_shared.hinf_frequency, u_own.hinf_frequency);
  const ModalForm other = modal_form_with_condition(modal_model(10, 0.01, 2, 2, rng));
  o.model_modal_form = &other;
  EXPECT_THROW(balanced_truncation(m, o), std::invalid_argument);
}

// A Schur form given by the caller (the reduce request's one) serves the truncation: the
// same HSVs and reduced response as the truncation's own, also when its unstable
// eigenvalues must first move behind the stable ones; one of another size is refused.
TEST(BalancedTruncation, TheCallersSchurFormServesTheTruncation) {
  std::mt19937 rng(43);
  StateSpace base = modal_model(40, 0.01, 2, 2, rng);
  for (bool unstable : {false, true}) {
    StateSpace m = base;
    if (unstable) m.A.topLeftCorner(2, 2) << 0.5, 1, -1, 0.5;
    m = similarity(m, random_orthogonal(80, rng));
    const linalg::RealSchur s = linalg::real_schur(m.A);  // in dgees' order, not by stability
    BalancedTruncationOptions o;
    o.order = 12;
    const BalancedTruncationResult own = balanced_truncation(m, o);
    o.model_schur = &s;
    const BalancedTruncationResult given = balanced_truncation(m, o);
    ASSERT_EQ(given.n_unstable, unstable ? 2 : 0);
    ASSERT_EQ(given.hsv.size(), own.hsv.size());
    EXPECT_LE((given.hsv - own.hsv).cwiseAbs().maxCoeff(), 1e-10 * own.hsv(0));
    for (double w : {0.5, 3.0, 12.5, 33.0}) {
      const Eigen::MatrixXcd a = dense_response(own.reduced, w),
                             b = dense_response(given.reduced, w);
      EXPECT_LE((a - b).norm(), 1e-8 * a.norm()) << w;
    }
    EXPECT_NEAR(given.hinf_error, own.hinf_error, 1e-8 * own.hinf_error);
  }
  const linalg::RealSchur small = linalg::real_schur(Matrix::Identity(3, 3) * -1.0);
  BalancedTruncationOptions o;
  o.order = 4;
  o.model_schur = &small;
  EXPECT_THROW(balanced_truncation(base, o), std::invalid_argument);
}

// A truncation that keeps nearly everything leaves an error far below the rounding the
// modal route would add (κ·ε·‖G‖): the grid is then taken on the Schur form.
TEST(BalancedTruncation, ATightTruncationsErrorGridStaysOnTheSchurForm) {
  std::mt19937 rng(29);
  StateSpace m = modal_model(120, 0.01, 2, 2, rng);
  m.B.bottomRows(2) *= 1e-7;  // the highest mode: HSVs ~1e-14 of σ₁
  m.C.rightCols(2) *= 1e-7;
  m = similarity(m, random_orthogonal(240, rng));
  BalancedTruncationOptions o;
  o.order = 238;
  const BalancedTruncationResult r = balanced_truncation(m, o);
  ASSERT_EQ(r.order, 238);
  EXPECT_LT(r.hsv(238), 1e-12 * r.hsv(0));
  EXPECT_FALSE(r.error_grid_in_modal_form);
  // What is left is the Schur route's own rounding, about n·ε/ζ·‖G‖ at a resonance
  // (‖G‖∞ ≤ 2Σσ; n = 240, ζ = 0.01: 5e-12), not the modal route's κ·ε.
  EXPECT_LE(r.hinf_error, r.error_bound + 1e-11 * 2 * r.hsv.sum());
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
