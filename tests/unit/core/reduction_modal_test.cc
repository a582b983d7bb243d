// core/reduction/modal.h: modal costs and truncation, and the journal note's indices from
// test data (Eqs. 2-4), including its 42-state example.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "reduction_test_util.h"
#include "tests/support/error_message.h"

using namespace modalab::test::reduction;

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
  std::vector<ModalBlock> blocks;
  ASSERT_NO_THROW(blocks = modal_blocks(mf.A));
  // The same transfer function (a similarity), at and between the modes.
  const FrequencyResponse a(dense), b(mf);
  for (double w : {0.3, 2.0, 3.7, 11.0, 40.0})
    EXPECT_LE((a(w) - b(w)).norm(), 1e-10 * a(w).norm()) << w;
  // The blocks in ascending natural frequency, each the [σ ω; −ω σ] of its complex pair.
  ASSERT_EQ(blocks.size(), 6u);
  double last = 0;
  for (const ModalBlock& blk : blocks) {
    ASSERT_EQ(blk.size, 2);
    const auto B2 = mf.A.block(blk.first, blk.first, 2, 2);
    EXPECT_EQ(B2(0, 0), B2(1, 1));
    EXPECT_EQ(B2(0, 1), -B2(1, 0));
    const double w = std::sqrt(B2.determinant());
    EXPECT_GE(w, last);
    last = w;
  }
  // A model already modal keeps its blocks as they are (no eigendecomposition), ordered.
  const StateSpace kept = modal_form(m);
  EXPECT_EQ(kept.A, m.A);
  EXPECT_EQ(kept.B, m.B);
  EXPECT_EQ(kept.C, m.C);
  StateSpace rigid = m;
  rigid.A.topLeftCorner(2, 2) << 0, 1, 0, 0;
  EXPECT_THROW(modal_form(rigid), std::invalid_argument);
  // A nearly defective pair (eigenvalues −1 and −1 − 1e-7, eigenvectors 1e-7 apart: κ₁
  // about 4e7) passes the default limit 1e10 and is refused under a limit of 1e6, naming
  // the condition number; a limit below 1 or NaN is refused.
  StateSpace close = m;
  close.A.topLeftCorner(2, 2) << -1, 1, 0, -1 - 1e-7;
  close = similarity(close, random_orthogonal(12, rng));
  EXPECT_NO_THROW(modal_form(close));
  EXPECT_THAT(modalab::test::error_message([&] { modal_form(close, 1e6); }),
              ::testing::HasSubstr("eigenvector condition number"));
  for (double bad : {0.5, std::nan("")})
    EXPECT_THROW(modal_form(m, bad), std::invalid_argument) << bad;
}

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
      const double c0 = hsv(0) * bal.C.col(0).squaredNorm(),
                   c1 = hsv(1) * bal.C.col(1).squaredNorm();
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
  EXPECT_NEAR(test_data_indices(r).modes[0].hsv, hankel_singular_values(s).hsv(0),
              1e-9 * r[0].peak_norm);
}

// One eigendecomposition serves a request: the resonances taken from the model's modal
// form (O(n·m) a frequency) are the Schur route's, and both are the dense solve's ‖G(jω)‖
// at each ω (a modal form's rounding is κ·ε relative, κ ≈ 1e3 here). A nearly defective
// model's modal form (κ above 1e6) is not used: the result is the Schur route's to the bit.
TEST(TestData, ResonancesFromTheModalFormAreTheSchurRoutes) {
  std::mt19937 rng(37);
  const StateSpace dense =
      similarity(modal_model(60, 0.01, 2, 3, rng), random_orthogonal(120, rng));
  const ModalForm mf = modal_form_with_condition(dense);
  EXPECT_GT(mf.eigenvector_condition, 1.0);
  EXPECT_LT(mf.eigenvector_condition, 1e6);
  const std::vector<Resonance> schur = resonances_from_model(dense);
  const std::vector<Resonance> modal = resonances_from_model(dense, -1, &mf);
  ASSERT_EQ(schur.size(), 60u);
  ASSERT_EQ(modal.size(), schur.size());
  for (size_t i = 0; i < schur.size(); ++i) {
    EXPECT_NEAR(modal[i].omega, schur[i].omega, 1e-12 * schur[i].omega) << i;
    EXPECT_NEAR(modal[i].zeta, schur[i].zeta, 1e-9 * schur[i].zeta) << i;
    const double dense_norm = spectral_norm(dense_response(dense, schur[i].omega));
    EXPECT_NEAR(schur[i].peak_norm, dense_norm, 1e-9 * dense_norm) << i;
    EXPECT_NEAR(modal[i].peak_norm, dense_norm, 1e-9 * dense_norm) << i;
  }
  // Nearly defective (κ about 4e7): its modal form exists but is not used.
  StateSpace close = modal_model(60, 0.01, 2, 3, rng);
  close.A.topLeftCorner(2, 2) << -1, 1, 0, -1 - 1e-7;
  close = similarity(close, random_orthogonal(120, rng));
  const ModalForm loose = modal_form_with_condition(close);
  ASSERT_GT(loose.eigenvector_condition, 1e6);
  const std::vector<Resonance> a = resonances_from_model(close),
                               b = resonances_from_model(close, -1, &loose);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].peak_norm, b[i].peak_norm) << i;
  // From a Schur form at hand (dtrevc3 instead of dgeev): the same resonances, to the
  // rounding of the two eigenvector computations; a Schur form of another size refused.
  const linalg::RealSchur schur_form = linalg::real_schur(dense.A);
  const ModalForm from_schur = modal_form_with_condition(dense, 1e10, &schur_form);
  EXPECT_LT(from_schur.eigenvector_condition, 10 * mf.eigenvector_condition);
  const std::vector<Resonance> via_schur = resonances_from_model(dense, -1, &from_schur);
  ASSERT_EQ(via_schur.size(), modal.size());
  for (size_t i = 0; i < via_schur.size(); ++i)
    EXPECT_NEAR(via_schur[i].peak_norm, modal[i].peak_norm, 1e-9 * modal[i].peak_norm) << i;
  const linalg::RealSchur other_schur = linalg::real_schur(Matrix::Identity(4, 4));
  EXPECT_THAT(
      modalab::test::error_message([&] { modal_form_with_condition(dense, 1e10, &other_schur); }),
      ::testing::HasSubstr("Schur form has 4 states"));
  // Another model's modal form is refused, naming it.
  const ModalForm other = modal_form_with_condition(modal_model(10, 0.01, 2, 3, rng));
  EXPECT_THAT(modalab::test::error_message([&] { resonances_from_model(dense, -1, &other); }),
              ::testing::HasSubstr("modal form is of another model"));
}

TEST(TestData, BadResonances) {
  EXPECT_THROW(test_data_indices({{10, -0.01, 1}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{0, 0.01, 1}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{10, 0.01, NAN}}), std::invalid_argument);
  EXPECT_THROW(test_data_indices({{10, 0.01, -1}}), std::invalid_argument);
  EXPECT_EQ(test_data_indices({{10, 0.01, 4}}).modes[0].hsv, 2.0);
}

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
  std::printf(
      "  alternating signs: exact HSVs %.4f .. %.4f, test data %.4f .. %.4f, max rel "
      "diff %.3g\n",
      ex2(0), ex2(41), t2.front(), t2.back(), w2);
  EXPECT_LT(w2, 0.3);
}
