// core/modal/era: the eigensystem realization algorithm, against the 3-DOF chain of
// modal_chain_test_util.h (known answers, invariants and bad input as its comment says).
#include "modal_chain_test_util.h"

TEST(Era, ImpulseResponseGivesTheExactPolesWithUnitEmac) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  control::StateSpace ss = s.state_space();
  ss.C = ss.C.topRows(3).eval();  // accelerations
  ss.D = ss.D.topRows(3).eval();
  const auto d = control::discretize_zoh(ss, 1 / kFs);
  // Markov parameters of the discrete impulse response: Y_0 = D, Y_k = C A^{k-1} B.
  std::vector<Eigen::MatrixXd> markov{d.D};
  Eigen::MatrixXd cak = d.C;
  for (int k = 1; k < 200; ++k) {
    markov.push_back(cak * d.B);
    cak = cak * d.A;
  }
  modal::EraOptions o;
  o.block_rows = 30;
  o.block_columns = 60;
  o.min_order = 2;
  o.max_order = 16;
  const auto r = modal::era(markov, kFs, o);
  EXPECT_EQ(r.numerical_rank, 6);
  const auto& order = order_of(r.sweep, 6);
  ASSERT_EQ(order.poles.size(), 3u);
  for (size_t m = 0; m < 3; ++m) {
    EXPECT_LT(std::abs(order.poles[m].pole - exact.poles[m]) / std::abs(exact.poles[m]), 1e-8);
    EXPECT_GT(modal::mac(order.poles[m].shape, exact.shapes[m]), 1 - 1e-10);
    const auto& q = r.quality[2][m];
    EXPECT_GT(q.emac, 0.999) << m;
    EXPECT_NEAR(q.mpc, modal::mpc(exact.shapes[m]), 1e-8);
  }
  // At higher orders the true modes persist with EMAC ≈ 1; the extra poles fit round-off
  // and are inconsistent.
  const auto& high = order_of(r.sweep, 16);
  const size_t hi = r.sweep.size() - 1;
  for (size_t k = 0; k < high.poles.size(); ++k) {
    bool is_true = false;
    for (const Cd p : exact.poles) is_true |= std::abs(high.poles[k].pole - p) < 1e-6 * std::abs(p);
    if (is_true)
      EXPECT_GT(r.quality[hi][k].emac, 0.99);
    else
      EXPECT_LT(r.quality[hi][k].relative_amplitude, 1e-4);
  }
}

TEST(Era, FreeDecayRecordsMeetTheNoiseFreeAcceptance) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  // Two releases from different initial states, 4 s of free decay each.
  const auto records = free_decay_records(s, 2, 1024, 2);
  const auto markov = modal::free_decay_markov(records);
  ASSERT_EQ(markov.size(), 1024u);
  EXPECT_EQ(markov[5](1, 1), records[1](5, 1));
  modal::EraOptions o;
  o.first_sample = 0;
  o.min_order = 2;
  o.max_order = 12;
  const auto r = modal::era(markov, kFs, o);
  const auto& order = order_of(r.sweep, 6);
  ASSERT_EQ(order.poles.size(), 3u);
  for (size_t m = 0; m < 3; ++m) {
    const auto& p = order.poles[m];
    EXPECT_LT(rel(modal::natural_frequency_hz(p.pole), modal::natural_frequency_hz(exact.poles[m])),
              1e-4);
    EXPECT_LT(rel(modal::damping_ratio(p.pole), modal::damping_ratio(exact.poles[m])), 5e-3);
    EXPECT_GT(modal::mac(p.shape, exact.shapes[m]), 0.999);
    EXPECT_EQ(p.participation.size(), 2);  // one initial amplitude per record
  }
}

TEST(Era, NoisyFreeDecayMeetsTheNoisyAcceptanceAfterSelection) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  // Six releases, 8 s each, with 5 % sensor noise.
  const auto records = free_decay_records(s, 6, 2048, 4, 0.05);
  modal::EraOptions o;
  o.first_sample = 0;
  o.block_rows = 60;
  o.block_columns = 200;
  o.min_order = 2;
  o.max_order = 40;
  const auto r = modal::era(modal::free_decay_markov(records), kFs, o);
  modal::StabilizationOptions so;
  so.band_max_hz = 100;
  so.mpc_min = 0.5;
  modal::SelectionOptions sel;
  const auto chosen = modal::select_modes(r.sweep, so, sel, kFs);
  ASSERT_EQ(chosen.model.modes.size(), 3u);
  for (size_t m = 0; m < 3; ++m) {
    const auto& mode = chosen.model.modes[m];
    EXPECT_LT(rel(mode.frequency_hz, modal::natural_frequency_hz(exact.poles[m])), 0.005) << m;
    EXPECT_LT(rel(mode.damping_ratio, modal::damping_ratio(exact.poles[m])), 0.10) << m;
    EXPECT_GT(modal::mac(mode.shape, exact.shapes[m]), 0.98) << m;
  }
}

TEST(Era, OrdersFromOneSvdAgreeWithSeparateRealizations) {
  const auto s = chain3();
  const auto d = random_excitation_model(s);
  // Correlation functions as Markov parameters (NExT-ERA), estimated: noise poles too.
  modal::CorrelationOptions co;
  co.max_lag = 60;
  const auto corr = modal::output_correlations(simulate(d, 20000, 9), co);
  modal::EraOptions o;
  o.block_rows = 10;
  o.block_columns = 20;
  o.max_order = 14;
  const auto r = modal::era(corr.lags, kFs, o);
  const int p = 3, i = 10, j = 20;
  Eigen::MatrixXd h0(p * i, p * j), h1(p * i, p * j);
  for (int a = 0; a < i; ++a)
    for (int b = 0; b < j; ++b) {
      h0.block(a * p, b * p, p, p) = corr.lags[size_t(1 + a + b)];
      h1.block(a * p, b * p, p, p) = corr.lags[size_t(2 + a + b)];
    }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(h0, Eigen::ComputeThinU | Eigen::ComputeThinV);
  for (int n : {6, 10, 14}) {
    const Eigen::VectorXd is = svd.singularValues().head(n).cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd A = is.asDiagonal() * svd.matrixU().leftCols(n).transpose() * h1 *
                              svd.matrixV().leftCols(n) * is.asDiagonal();
    const Eigen::MatrixXd Cm = svd.matrixU().topLeftCorner(p, n) * is.cwiseInverse().asDiagonal();
    const auto separate = modal::discrete_model_poles(A, Cm, kFs);
    const auto& swept = order_of(r.sweep, n);
    ASSERT_EQ(separate.size(), swept.poles.size());
    for (size_t k = 0; k < separate.size(); ++k) {
      EXPECT_LT(std::abs(separate[k].pole - swept.poles[k].pole),
                1e-7 * std::abs(separate[k].pole));
      EXPECT_GT(modal::mac(separate[k].shape, swept.poles[k].shape), 1 - 1e-8);
    }
  }
}

TEST(Era, BadInputThrowsNamingTheProblem) {
  std::vector<Eigen::MatrixXd> markov(50, Eigen::MatrixXd::Random(3, 2));
  modal::EraOptions o;
  o.block_rows = 10;
  o.block_columns = 10;
  o.max_order = 21;  // min(3·10, 2·10) = 20
  EXPECT_NE(modalab::test::error_message([&] {
              modal::era(markov, kFs, o);
            }).find("max_order 21 exceeds"),
            std::string::npos);
  o.max_order = 10;
  o.block_columns = 45;
  EXPECT_NE(modalab::test::error_message([&] { modal::era(markov, kFs, o); }).find("too few"),
            std::string::npos);
  o.block_columns = 10;
  markov[7](1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(modalab::test::error_message([&] { modal::era(markov, kFs, o); }).find("parameter 7"),
            std::string::npos);
  markov[7] = Eigen::MatrixXd::Random(2, 2);
  EXPECT_NE(
      modalab::test::error_message([&] { modal::era(markov, kFs, o); }).find("parameter 7 is 2×2"),
      std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] { modal::free_decay_markov({}); }).find("no records"),
            std::string::npos);
}
