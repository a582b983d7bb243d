// core/modal/ssi_cov: covariance-driven stochastic subspace identification, against the 3-DOF chain
// of modal_chain_test_util.h (known answers, invariants and bad input as its comment says).
#include "modal_chain_test_util.h"

TEST(SsiCov, ExactCorrelationsGiveTheExactPolesAndShapes) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  const auto d = random_excitation_model(s);
  modal::SsiCovOptions o;
  o.block_rows = 10;
  o.min_order = 2;
  o.max_order = 20;
  o.svd = modal::ToeplitzSvd::kDivideAndConquer;  // round-off floor ε·σ_1, checked below
  const auto r = modal::ssi_cov(exact_correlations(d, 2 * o.block_rows), kFs, o);
  ASSERT_EQ(r.sweep.size(), 10u);
  // The true order is 6: singular values 7.. are round-off.
  EXPECT_LT(r.singular_values(6), 1e-9 * r.singular_values(0));
  EXPECT_GT(r.singular_values(5), 1e-6 * r.singular_values(0));
  EXPECT_EQ(r.numerical_rank, 6);
  for (int n : {6, 12, 20}) {
    const auto& order = order_of(r.sweep, n);
    for (size_t m = 0; m < 3; ++m) {
      const auto* p = nearest(order, exact.poles[m]);
      ASSERT_NE(p, nullptr);
      EXPECT_LT(std::abs(p->pole - exact.poles[m]) / std::abs(exact.poles[m]), 1e-8)
          << "order " << n << " mode " << m;
      EXPECT_GT(modal::mac(p->shape, exact.shapes[m]), 1 - 1e-10);
    }
  }
  EXPECT_EQ(order_of(r.sweep, 6).poles.size(), 3u);
  // Non-proportional damping: complex modes, and SSI sees the same MPC.
  for (size_t m = 0; m < 3; ++m)
    EXPECT_NEAR(modal::mpc(nearest(order_of(r.sweep, 6), exact.poles[m])->shape),
                modal::mpc(exact.shapes[m]), 1e-8);
  EXPECT_LT(modal::mpc(exact.shapes[2]), 0.9999);
  // The default Gram-matrix SVD: the same poles; its floor is √(size·ε)·σ_1 instead.
  o.svd = modal::ToeplitzSvd::kGramEigen;
  const auto g = modal::ssi_cov(exact_correlations(d, 2 * o.block_rows), kFs, o);
  EXPECT_LT(g.singular_values(6), std::sqrt(30 * 2.3e-16) * g.singular_values(0));
  EXPECT_LT(std::abs(g.singular_values(5) - r.singular_values(5)), 1e-6 * r.singular_values(5));
  EXPECT_EQ(g.numerical_rank, 6);
  for (size_t m = 0; m < 3; ++m) {
    const auto* p = nearest(order_of(g.sweep, 6), exact.poles[m]);
    EXPECT_LT(std::abs(p->pole - exact.poles[m]) / std::abs(exact.poles[m]), 1e-8) << "mode " << m;
    EXPECT_GT(modal::mac(p->shape, exact.shapes[m]), 1 - 1e-10);
  }
}

TEST(SsiCov, OrdersFromOneSvdAgreeWithSeparateComputations) {
  const auto s = chain3();
  const auto d = random_excitation_model(s);
  // Estimated correlations (so every order carries noise poles, a harder comparison).
  const Eigen::MatrixXd y = simulate(d, 20000, 7, 0.05);
  modal::SsiCovOptions o;
  o.block_rows = 8;
  o.min_order = 2;
  o.max_order = 16;
  modal::CorrelationOptions co;
  co.max_lag = 2 * o.block_rows - 1;
  const auto corr = modal::output_correlations(y, co);
  const auto r = modal::ssi_cov(corr, kFs, o);
  // Independent path: Jacobi SVD of the Toeplitz matrix and a QR least squares per order.
  const int i = o.block_rows, p = 3;
  Eigen::MatrixXd T(p * i, p * i);
  for (int a = 0; a < i; ++a)
    for (int b = 0; b < i; ++b) T.block(a * p, b * p, p, p) = corr.lags[size_t(i + a - b)];
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(T, Eigen::ComputeThinU);
  EXPECT_LT((svd.singularValues() - r.singular_values).norm(), 1e-12 * r.singular_values(0));
  for (int n : {4, 6, 10, 16}) {
    const Eigen::MatrixXd O =
        svd.matrixU().leftCols(n) * svd.singularValues().head(n).cwiseSqrt().asDiagonal();
    const Eigen::MatrixXd A =
        O.topRows(p * (i - 1)).colPivHouseholderQr().solve(O.bottomRows(p * (i - 1)));
    const auto separate = modal::discrete_model_poles(A, O.topRows(p), kFs);
    const auto& swept = order_of(r.sweep, n);
    ASSERT_EQ(separate.size(), swept.poles.size()) << "order " << n;
    for (size_t k = 0; k < separate.size(); ++k) {
      EXPECT_LT(std::abs(separate[k].pole - swept.poles[k].pole), 1e-7 * std::abs(separate[k].pole))
          << "order " << n;
      EXPECT_GT(modal::mac(separate[k].shape, swept.poles[k].shape), 1 - 1e-8);
    }
  }
}

TEST(SsiCov, PolesAreInvariantToChannelScalingAndSimilarityTransforms) {
  const auto s = chain3();
  const auto d = random_excitation_model(s);
  modal::SsiCovOptions o;
  o.block_rows = 10;
  o.min_order = 6;
  o.max_order = 6;
  const auto base = modal::ssi_cov(exact_correlations(d, 20), kFs, o);
  // Channel scaling (units, sensitivities): y' = S y.
  control::StateSpace scaled = d;
  const Eigen::Vector3d sc(1e-3, 7.0, 250.0);
  scaled.C = sc.asDiagonal() * d.C;
  scaled.D = sc.asDiagonal() * d.D;
  // Similarity: x' = T x.
  control::StateSpace similar = d;
  Eigen::MatrixXd Tm = Eigen::MatrixXd::Identity(6, 6) + 0.3 * Eigen::MatrixXd::Random(6, 6);
  similar.A = Tm * d.A * Tm.inverse();
  similar.B = Tm * d.B;
  similar.C = d.C * Tm.inverse();
  for (const auto* sys : {&scaled, &similar}) {
    const auto r = modal::ssi_cov(exact_correlations(*sys, 20), kFs, o);
    ASSERT_EQ(r.sweep[0].poles.size(), 3u);
    for (size_t k = 0; k < 3; ++k)
      EXPECT_LT(std::abs(r.sweep[0].poles[k].pole - base.sweep[0].poles[k].pole),
                1e-8 * std::abs(base.sweep[0].poles[k].pole));
  }
  // The scaled shapes are the base shapes scaled per channel.
  const auto r = modal::ssi_cov(exact_correlations(scaled, 20), kFs, o);
  for (size_t k = 0; k < 3; ++k) {
    const Eigen::VectorXcd expected = sc.cast<Cd>().cwiseProduct(base.sweep[0].poles[k].shape);
    EXPECT_GT(modal::mac(r.sweep[0].poles[k].shape, expected), 1 - 1e-10);
  }
}

TEST(SsiCov, RandomResponseRecoversTheModesWithinTheStatisticalError) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  const auto d = random_excitation_model(s);
  const long N = 1L << 21;  // 8192 s at 256 Hz
  const double T = double(N) / kFs;
  const Eigen::MatrixXd y = simulate(d, N, 11);
  modal::SsiCovOptions o;
  o.block_rows = 20;
  o.min_order = 2;
  o.max_order = 30;
  const auto r = modal::ssi_cov(y, kFs, o);
  EXPECT_EQ(r.samples, N);
  for (int n : {6, 10, 20, 30}) {
    for (size_t m = 0; m < 3; ++m) {
      const auto* p = nearest(order_of(r.sweep, n), exact.poles[m]);
      const double df =
          rel(modal::natural_frequency_hz(p->pole), modal::natural_frequency_hz(exact.poles[m]));
      const double dz = rel(modal::damping_ratio(p->pole), modal::damping_ratio(exact.poles[m]));
      EXPECT_LT(df, freq_tolerance(exact.poles[m], T)) << "order " << n << " mode " << m;
      EXPECT_LT(dz, damping_tolerance(exact.poles[m], T)) << "order " << n << " mode " << m;
      EXPECT_GT(modal::mac(p->shape, exact.shapes[m]), 0.999) << "order " << n << " mode " << m;
    }
  }
}

// The rig (JSON lumped structure, one random force at mass 3) with 5 % sensor noise, SSI-COV
// and the automatic selection: every mode of the band, no spurious one.
TEST(SsiCov, NoisyRigResponseAndAutomaticSelectionFindEveryModeAndNoOther) {
  const auto s = chain3();
  const ExactModes exact = exact_modes(s);
  const std::string file = ::testing::TempDir() + "/ssi_chain3.json";
  {
    std::ofstream f(file);
    f << R"({"type": "lumped", "name": "ssi-chain3",
      "M": [[1,0,0],[0,1.5,0],[0,0,2]],
      "K": [[100000,-40000,0],[-40000,70000,-30000],[0,-30000,30000]],
      "C": [[18,-8,0],[-8,14,-6],[0,-6,36]],
      "force_dof": 2, "nodes": [1,2,3], "direction": "+Z", "excitation": "random", "force_rms": 10})";
  }
  sim::RigOptions ro;
  ro.sample_rate_hz = kFs;
  ro.noise_percent = 5;
  ro.seed = 5;
  auto rig = sim::make_rig(file, ro);
  const uint32_t N = 1u << 21;
  std::vector<float> buf;
  rig->generate(N, buf);  // channel-major: 3 accelerations, then the force
  const Eigen::Map<const Eigen::MatrixXf> all(buf.data(), N, 4);
  const Eigen::MatrixXf acc = all.leftCols(3);  // output-only: the force is not used
  modal::SsiCovOptions o;
  o.block_rows = 20;
  o.min_order = 2;
  o.max_order = 40;
  const auto r = modal::ssi_cov(acc, kFs, o);
  modal::StabilizationOptions so;
  so.band_max_hz = 100;
  modal::SelectionOptions sel;
  sel.method = "ssi-cov";
  const auto chosen = modal::select_modes(r.sweep, so, sel, kFs);
  ASSERT_EQ(chosen.model.modes.size(), 3u);
  const double T = double(N) / kFs;
  for (size_t m = 0; m < 3; ++m) {
    const auto& mode = chosen.model.modes[m];
    const double f = modal::natural_frequency_hz(exact.poles[m]),
                 z = modal::damping_ratio(exact.poles[m]);
    EXPECT_LT(rel(mode.frequency_hz, f), std::min(0.005, freq_tolerance(exact.poles[m], T))) << m;
    EXPECT_LT(rel(mode.damping_ratio, z), std::min(0.10, damping_tolerance(exact.poles[m], T)))
        << m;
    EXPECT_GT(modal::mac(mode.shape, exact.shapes[m]), 0.98) << m;
    EXPECT_GT(mode.cluster_size, 8);
    // The cluster's spread is an uncertainty of the same order as the statistical error.
    EXPECT_LT(mode.frequency_std_hz, 0.005 * f);
    EXPECT_GE(mode.frequency_std_hz, 0);
  }
  EXPECT_EQ(chosen.model.method, "ssi-cov");
}

TEST(SsiCov, BadInputThrowsNamingTheProblem) {
  Eigen::MatrixXd y = Eigen::MatrixXd::Random(4000, 3);
  modal::SsiCovOptions o;
  o.block_rows = 10;
  o.max_order = 31;  // limit min(10·3, 9·3) = 27
  EXPECT_NE(
      modalab::test::error_message([&] { modal::ssi_cov(y, kFs, o); }).find("max_order 31 exceeds"),
      std::string::npos);
  o.max_order = 20;
  o.reference_channels = {0};  // limit 10·1 = 10
  EXPECT_NE(modalab::test::error_message([&] { modal::ssi_cov(y, kFs, o); }).find("references 1"),
            std::string::npos);
  o.reference_channels = {};
  EXPECT_NE(modalab::test::error_message([&] {
              modal::ssi_cov(Eigen::MatrixXd(y.topRows(300)), kFs, o);
            }).find("too few"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] { modal::ssi_cov(y, 0.0, o); }).find("sample rate"),
            std::string::npos);
  y(17, 2) = std::numeric_limits<double>::infinity();
  EXPECT_NE(
      modalab::test::error_message([&] { modal::ssi_cov(y, kFs, o); }).find("channel 2 sample 17"),
      std::string::npos);
  o.min_order = 0;
  EXPECT_NE(modalab::test::error_message([&] { o.validate(); }).find("min_order"),
            std::string::npos);
  o.min_order = 10;
  o.max_order = 4;
  EXPECT_NE(modalab::test::error_message([&] { o.validate(); }).find("max_order 4"),
            std::string::npos);
  // Band above Nyquist in the selection that follows.
  modal::StabilizationOptions so;
  so.band_max_hz = 200;
  EXPECT_NE(modalab::test::error_message([&] { so.validate(kFs); }).find("Nyquist 128"),
            std::string::npos);
}
