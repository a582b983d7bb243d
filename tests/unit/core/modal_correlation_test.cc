// core/modal/correlation: output correlations, against the 3-DOF chain of modal_chain_test_util.h
// (known answers, invariants and bad input as its comment says).
#include "modal_chain_test_util.h"

TEST(OutputCorrelations, FftEqualsTheDirectSumAndIsUnbiased) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  Eigen::MatrixXd y(5000, 4);
  for (long t = 0; t < y.rows(); ++t)
    for (long c = 0; c < y.cols(); ++c)
      y(t, c) = g(rng) + (t > 0 ? 0.5 * y(t - 1, c) : 0) + 0.3 * c;
  modal::CorrelationOptions o;
  o.max_lag = 37;
  o.reference_channels = {2, 0};
  o.fft_length = 128;  // many segments, the last one partial: exercises the bookkeeping
  const auto fft = modal::output_correlations(y, o);
  o.method = modal::CorrelationMethod::kDirect;
  const auto direct = modal::output_correlations(y, o);
  ASSERT_EQ(fft.lags.size(), 38u);
  for (int k = 0; k <= 37; ++k)
    EXPECT_LT((fft.lags[k] - direct.lags[k]).norm(), 1e-12 * direct.lags[0].norm()) << "lag " << k;
  // Definition, by hand: R_k(i, j) = 1/(N-k) Σ_t (y_i(t+k)-ȳ_i)(y_ref_j(t)-ȳ_ref_j).
  const long N = y.rows();
  for (int k : {0, 1, 37}) {
    double s = 0;
    const double mi = y.col(3).mean(), mj = y.col(0).mean();
    for (long t = 0; t + k < N; ++t) s += (y(t + k, 3) - mi) * (y(t, 0) - mj);
    EXPECT_NEAR(fft.lags[size_t(k)](3, 1), s / double(N - k), 1e-12 * std::abs(s / N) + 1e-14);
  }
  EXPECT_EQ(fft.reference_channels, (std::vector<int>{2, 0}));
  EXPECT_NEAR(fft.channel_mean(3), y.col(3).mean(), 1e-12);
  // float input gives the same to float rounding
  const Eigen::MatrixXf yf = y.cast<float>();
  o.method = modal::CorrelationMethod::kFft;
  o.fft_length = 0;
  const auto ff = modal::output_correlations(yf, o);
  EXPECT_LT((ff.lags[5] - direct.lags[5]).norm(), 1e-6 * direct.lags[0].norm());
}

// Correlations fed piece by piece, of records with a DC offset 10⁴ × their RMS (a sensor's
// bias): the means come out exactly though the pieces arrive before the mean is known.
// The defining sum is written here; pieces of every length up to longer than a segment.
TEST(OutputCorrelations, PiecesOfAnyLengthGiveTheWholeRecordsCorrelations) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  const long N = 9000;
  Eigen::MatrixXf y(N, 3);
  for (long t = 0; t < N; ++t)
    for (long c = 0; c < 3; ++c)
      y(t, c) = float(g(rng) + (t > 0 ? 0.7 * (y(t - 1, c) - 1e4 * (c + 1)) : 0) + 1e4 * (c + 1));
  modal::CorrelationOptions o;
  o.max_lag = 40;
  o.reference_channels = {1};
  o.fft_length = 256;
  modal::CorrelationAccumulator accumulator(3, o);
  const std::vector<long> cuts{1, 0, 39, 40, 41, 215, 216, 217, 1000, 3};
  long at = 0;
  for (size_t k = 0; at < N; ++k) {
    const long len = std::min(N - at, k < cuts.size() ? cuts[k] : 1777L);
    accumulator.add(
        std::vector<const float*>{y.col(0).data() + at, y.col(1).data() + at, y.col(2).data() + at},
        len);
    at += len;
  }
  const auto pieces = accumulator.result();
  ASSERT_EQ(pieces.lags.size(), 41u);
  EXPECT_EQ(pieces.samples, N);
  // R_k(i, 0) = 1/(N-k) Σ_{t<N-k} (y_i(t+k) - ȳ_i)(y_1(t) - ȳ_1), in long double.
  for (int i = 0; i < 3; ++i) {
    long double mi = 0, m1 = 0;
    for (long t = 0; t < N; ++t) mi += y(t, i), m1 += y(t, 1);
    mi /= N;
    m1 /= N;
    EXPECT_NEAR(pieces.channel_mean(i), double(mi), 1e-9 * std::abs(double(mi)));
    for (int k : {0, 1, 17, 40}) {
      long double s = 0;
      for (long t = 0; t + k < N; ++t) s += (y(t + k, i) - mi) * (y(t, 1) - m1);
      const double exact = double(s / (N - k));
      // Float samples of 3·10⁴ carry 2⁻²⁴·3·10⁴ ≈ 2e-3 of rounding each, known exactly
      // here; the sums' double rounding over 9000 terms of ~1 is far below 1e-10.
      EXPECT_NEAR(pieces.lags[size_t(k)](i, 0), exact, 1e-10 * double(std::abs(s / N)) + 1e-12)
          << "channel " << i << " lag " << k;
    }
  }
  // The same as the whole record at once (one piece), and without mean removal the raw sums.
  const auto whole = modal::output_correlations(y, o);
  for (int k = 0; k <= 40; ++k)
    EXPECT_LT((pieces.lags[size_t(k)] - whole.lags[size_t(k)]).norm(),
              1e-10 * whole.lags[0].norm());
  o.remove_mean = false;
  modal::CorrelationAccumulator raw(3, o);
  raw.add(std::vector<const float*>{y.col(0).data(), y.col(1).data(), y.col(2).data()}, 5000);
  raw.add(std::vector<const float*>{y.col(0).data() + 5000, y.col(1).data() + 5000,
                                    y.col(2).data() + 5000},
          N - 5000);
  const auto r = raw.result();
  long double s = 0;
  for (long t = 0; t + 3 < N; ++t) s += (long double)y(t + 3, 2) * y(t, 1);
  EXPECT_NEAR(r.lags[3](2, 0), double(s / (N - 3)), 1e-12 * double(s / (N - 3)));
  EXPECT_EQ(r.channel_mean, Eigen::VectorXd::Zero(3));
  // Bad input: a NaN in a later piece named by its sample; too few samples; kDirect.
  modal::CorrelationAccumulator bad(1, {.max_lag = 10});
  std::vector<float> a(100, 1.0f), b(100, 1.0f);
  b[3] = NAN;
  bad.add(std::vector<const float*>{a.data()}, 100);
  try {
    bad.add(std::vector<const float*>{b.data()}, 100);
    ADD_FAILURE() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("channel 0 sample 103 is not finite"), std::string::npos)
        << e.what();
  }
  modal::CorrelationAccumulator few(1, {.max_lag = 10});
  few.add(std::vector<const float*>{a.data()}, 10);
  EXPECT_THROW(few.result(), std::invalid_argument);
  EXPECT_THROW(modal::CorrelationAccumulator(
                   1, {.max_lag = 10, .method = modal::CorrelationMethod::kDirect}),
               std::invalid_argument);
}

TEST(OutputCorrelations, BadInputThrowsNamingTheProblem) {
  Eigen::MatrixXd y = Eigen::MatrixXd::Random(100, 3);
  modal::CorrelationOptions o;
  o.max_lag = 100;
  try {
    modal::output_correlations(y, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("max_lag 100"), std::string::npos) << e.what();
  }
  o.max_lag = 10;
  o.reference_channels = {3};
  EXPECT_THROW(modal::output_correlations(y, o), std::invalid_argument);
  o.reference_channels = {};
  o.fft_length = 100;
  EXPECT_THROW(modal::output_correlations(y, o), std::invalid_argument);
  o.fft_length = 0;
  y(42, 1) = std::numeric_limits<double>::quiet_NaN();
  try {
    modal::output_correlations(y, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("channel 1 sample 42"), std::string::npos) << e.what();
  }
}
