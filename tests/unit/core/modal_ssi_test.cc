// Output correlations, SSI-COV and ERA against a 3-DOF chain with non-proportional damping
// whose exact poles are the eigenvalues of its state matrix (LumpedStructure::state_space)
// and exact shapes the acceleration part C·ψ of its eigenvectors. Known answers:
//   - exact correlations / Markov parameters (discrete Lyapunov, no estimation error):
//     poles to ~1e-8, the realization is exact;
//   - simulated random response: statistical error only, tolerances from the variance of
//     modal estimates from a record of length T (see kStatSigmas below);
//   - 5 % sensor noise: the brief's 0.5 % / 10 % / MAC 0.98.
// Invariants: orders from the one SVD equal separate computations; poles invariant to a
// channel scaling and to a state similarity transform. Bad input throws naming the field.
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <fstream>
#include <limits>
#include <random>

#include "core/control/state_space.h"
#include "core/modal/correlation.h"
#include "core/modal/era.h"
#include "core/modal/ssi_cov.h"
#include "core/modal/stabilization.h"
#include "core/sim/rig.h"

namespace modal = modalab::core::modal;
namespace sim = modalab::core::sim;
namespace control = modalab::core::control;
using Cd = std::complex<double>;

namespace {

constexpr double kFs = 256;  // Hz: the three modes (≈ 20-60 Hz) well below Nyquist

// M q'' + C q' + K q = f: masses 1, 1.5, 2 kg, springs 60/40/30 kN/m (ground-1, 1-2, 2-3),
// a dashpot chain plus an extra 30 N·s/m dashpot at mass 3: not proportional, so the
// modes are complex (MPC < 1).
sim::LumpedStructure chain3() {
  sim::LumpedStructure s;
  const int n = 3;
  s.M = Eigen::MatrixXd::Zero(n, n);
  s.K = s.M;
  s.C = s.M;
  const double m[] = {1, 1.5, 2}, k[] = {6e4, 4e4, 3e4}, c[] = {10, 8, 6};
  for (int i = 0; i < n; ++i) {
    s.M(i, i) = m[i];
    s.K(i, i) += k[i];
    s.C(i, i) += c[i];
    if (i > 0) {
      s.K(i - 1, i - 1) += k[i];
      s.K(i - 1, i) -= k[i];
      s.K(i, i - 1) -= k[i];
      s.C(i - 1, i - 1) += c[i];
      s.C(i - 1, i) -= c[i];
      s.C(i, i - 1) -= c[i];
    }
  }
  s.C(2, 2) += 30;
  s.force_dof = 2;
  s.nodes = {1, 2, 3};
  return s;
}

struct ExactModes {
  std::vector<Cd> poles;                // rad/s, Im > 0, ascending
  std::vector<Eigen::VectorXcd> shapes;  // accelerations, normalised
};

ExactModes exact_modes(const sim::LumpedStructure& s) {
  const control::StateSpace ss = s.state_space();
  Eigen::EigenSolver<Eigen::MatrixXd> eig(ss.A);
  const long n = s.M.rows();
  const Eigen::MatrixXcd acc = ss.A.bottomRows(n).cast<Cd>() * eig.eigenvectors();
  std::vector<std::pair<Cd, Eigen::VectorXcd>> v;
  for (long k = 0; k < eig.eigenvalues().size(); ++k)
    if (eig.eigenvalues()(k).imag() > 0) v.push_back({eig.eigenvalues()(k), modal::normalize_shape(acc.col(k))});
  std::sort(v.begin(), v.end(), [](auto& a, auto& b) { return std::abs(a.first) < std::abs(b.first); });
  ExactModes e;
  for (auto& [p, sh] : v) {
    e.poles.push_back(p);
    e.shapes.push_back(sh);
  }
  return e;
}

// The chain driven by independent unit-variance white forces at every mass (held per
// sample), outputs the accelerations: continuous model and its exact ZOH discretisation.
control::StateSpace random_excitation_model(const sim::LumpedStructure& s) {
  control::StateSpace ss = s.state_space();
  const long n = s.M.rows();
  const Eigen::MatrixXd minv = s.M.inverse();
  ss.B = Eigen::MatrixXd::Zero(2 * n, n);
  ss.B.bottomRows(n) = minv;
  ss.C = ss.A.bottomRows(n);
  ss.D = minv;
  return control::discretize_zoh(ss, 1 / kFs);
}

// Exact output correlations of the discrete model with white unit input:
// Σ = A Σ Aᵀ + B Bᵀ, R_0 = CΣCᵀ + DDᵀ, R_k = C A^{k-1} (A Σ Cᵀ + B Dᵀ) for k ≥ 1.
modal::OutputCorrelations exact_correlations(const control::StateSpace& d, int max_lag) {
  Eigen::MatrixXd sigma = d.B * d.B.transpose(), ak = d.A;
  for (int it = 0; it < 80; ++it) {  // doubling: Σ = Σ_k A^k B Bᵀ A^kᵀ
    sigma += ak * sigma * ak.transpose();
    ak = ak * ak;
  }
  modal::OutputCorrelations r;
  const Eigen::MatrixXd g = d.A * sigma * d.C.transpose() + d.B * d.D.transpose();
  r.lags.push_back(d.C * sigma * d.C.transpose() + d.D * d.D.transpose());
  Eigen::MatrixXd cak = d.C;
  for (int k = 1; k <= max_lag; ++k) {
    r.lags.push_back(cak * g);
    cak = cak * d.A;
  }
  for (long c = 0; c < d.C.rows(); ++c) r.reference_channels.push_back(int(c));
  return r;
}

// samples × channels response to white input (unit variance), plus white sensor noise of
// noise_fraction × each channel's RMS.
Eigen::MatrixXd simulate(const control::StateSpace& d, long samples, uint64_t seed, double noise_fraction = 0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(d.n()), u(d.m());
  Eigen::MatrixXd y(samples, d.p());
  for (long t = -2000; t < samples; ++t) {  // 2000 samples of warm-up into steady state
    for (long j = 0; j < d.m(); ++j) u(j) = g(rng);
    if (t >= 0) y.row(t) = (d.C * x + d.D * u).transpose();
    x = d.A * x + d.B * u;
  }
  if (noise_fraction > 0) {
    const Eigen::VectorXd rms = (y.colwise().squaredNorm() / double(samples)).cwiseSqrt();
    for (long c = 0; c < y.cols(); ++c)
      for (long t = 0; t < samples; ++t) y(t, c) += noise_fraction * rms(c) * g(rng);
  }
  return y;
}

// `count` free-decay records (samples × accelerations) of the chain, each released from a
// random initial state, plus white sensor noise of noise_fraction × each channel's RMS over
// the first second (where the decay carries energy).
std::vector<Eigen::MatrixXd> free_decay_records(const sim::LumpedStructure& s, int count, long samples,
                                                uint64_t seed, double noise_fraction = 0) {
  const control::StateSpace ss = s.state_space();
  const auto d = control::discretize_zoh(ss, 1 / kFs);
  const long n = s.M.rows();
  const Eigen::MatrixXd C = ss.A.bottomRows(n);
  std::vector<Eigen::MatrixXd> records;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  for (int q = 0; q < count; ++q) {
    Eigen::VectorXd x(2 * n);
    for (long k = 0; k < 2 * n; ++k) x(k) = g(rng) * (k < n ? 1e-3 : 0.1);
    Eigen::MatrixXd rec(samples, n);
    for (long t = 0; t < rec.rows(); ++t) {
      rec.row(t) = (C * x).transpose();
      x = d.A * x;
    }
    if (noise_fraction > 0) {
      const Eigen::VectorXd rms = (rec.topRows(256).colwise().squaredNorm() / 256.0).cwiseSqrt();
      for (long c = 0; c < n; ++c)
        for (long t = 0; t < rec.rows(); ++t) rec(t, c) += noise_fraction * rms(c) * g(rng);
    }
    records.push_back(rec);
  }
  return records;
}

// The message of the std::invalid_argument that call() throws, or "no exception".
template <typename Call>
std::string invalid_argument_message(Call&& call) {
  try {
    call();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "no exception";
}

// The pole of `order` nearest to `exact` (by |Δλ|).
const modal::PoleEstimate* nearest(const modal::OrderPoles& order, Cd exact) {
  const modal::PoleEstimate* best = nullptr;
  for (const auto& p : order.poles)
    if (!best || std::abs(p.pole - exact) < std::abs(best->pole - exact)) best = &p;
  return best;
}

const modal::OrderPoles& order_of(const modal::PoleSweep& sweep, int n) {
  for (const auto& o : sweep)
    if (o.order == n) return o;
  throw std::logic_error("order not in sweep");
}

double rel(double a, double b) { return std::abs(a - b) / std::abs(b); }

// Statistical error of modal estimates from a random-response record of length T (s):
// for a mode of natural frequency ω and damping ζ the Cramér-Rao-type lower bounds on the
// standard deviations are about
//   σ_f/f ≈ √(ζ / (ω T)),  σ_ζ/ζ ≈ √(1 / (ζ ω T))
// (second-order AR fit to a white-noise-driven mode, Gersch 1974; the same order as
// Bendat & Piersol's half-power-bandwidth errors). SSI-COV is not an efficient estimator:
// its standard deviations are 2-3 times these bounds (Reynders, Pintelon & De Roeck 2008,
// "Uncertainty bounds on modal parameters obtained from stochastic subspace
// identification", MSSP 22). Tests allow 8 bounds ≈ 3 of SSI's own standard deviations;
// the errors seen with the fixed seeds are up to 6 bounds.
constexpr double kStatSigmas = 8;
double freq_tolerance(Cd pole, double T) {
  const double w = std::abs(pole), z = modal::damping_ratio(pole);
  return kStatSigmas * std::sqrt(z / (w * T));
}
double damping_tolerance(Cd pole, double T) {
  const double w = std::abs(pole), z = modal::damping_ratio(pole);
  return kStatSigmas * std::sqrt(1 / (z * w * T));
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Correlations

TEST(OutputCorrelations, FftEqualsTheDirectSumAndIsUnbiased) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  Eigen::MatrixXd y(5000, 4);
  for (long t = 0; t < y.rows(); ++t)
    for (long c = 0; c < y.cols(); ++c) y(t, c) = g(rng) + (t > 0 ? 0.5 * y(t - 1, c) : 0) + 0.3 * c;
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
    for (long c = 0; c < 3; ++c) y(t, c) = float(g(rng) + (t > 0 ? 0.7 * (y(t - 1, c) - 1e4 * (c + 1)) : 0) + 1e4 * (c + 1));
  modal::CorrelationOptions o;
  o.max_lag = 40;
  o.reference_channels = {1};
  o.fft_length = 256;
  modal::CorrelationAccumulator accumulator(3, o);
  const std::vector<long> cuts{1, 0, 39, 40, 41, 215, 216, 217, 1000, 3};
  long at = 0;
  for (size_t k = 0; at < N; ++k) {
    const long len = std::min(N - at, k < cuts.size() ? cuts[k] : 1777L);
    accumulator.add(std::vector<const float*>{y.col(0).data() + at, y.col(1).data() + at, y.col(2).data() + at}, len);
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
  for (int k = 0; k <= 40; ++k) EXPECT_LT((pieces.lags[size_t(k)] - whole.lags[size_t(k)]).norm(), 1e-10 * whole.lags[0].norm());
  o.remove_mean = false;
  modal::CorrelationAccumulator raw(3, o);
  raw.add(std::vector<const float*>{y.col(0).data(), y.col(1).data(), y.col(2).data()}, 5000);
  raw.add(std::vector<const float*>{y.col(0).data() + 5000, y.col(1).data() + 5000, y.col(2).data() + 5000}, N - 5000);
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
    EXPECT_NE(std::string(e.what()).find("channel 0 sample 103 is not finite"), std::string::npos) << e.what();
  }
  modal::CorrelationAccumulator few(1, {.max_lag = 10});
  few.add(std::vector<const float*>{a.data()}, 10);
  EXPECT_THROW(few.result(), std::invalid_argument);
  EXPECT_THROW(modal::CorrelationAccumulator(1, {.max_lag = 10, .method = modal::CorrelationMethod::kDirect}),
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

// ---------------------------------------------------------------------------------------
// SSI-COV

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
      EXPECT_LT(std::abs(p->pole - exact.poles[m]) / std::abs(exact.poles[m]), 1e-8) << "order " << n << " mode " << m;
      EXPECT_GT(modal::mac(p->shape, exact.shapes[m]), 1 - 1e-10);
    }
  }
  EXPECT_EQ(order_of(r.sweep, 6).poles.size(), 3u);
  // Non-proportional damping: complex modes, and SSI sees the same MPC.
  for (size_t m = 0; m < 3; ++m)
    EXPECT_NEAR(modal::mpc(nearest(order_of(r.sweep, 6), exact.poles[m])->shape), modal::mpc(exact.shapes[m]), 1e-8);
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
    const Eigen::MatrixXd O = svd.matrixU().leftCols(n) * svd.singularValues().head(n).cwiseSqrt().asDiagonal();
    const Eigen::MatrixXd A = O.topRows(p * (i - 1)).colPivHouseholderQr().solve(O.bottomRows(p * (i - 1)));
    const auto separate = modal::discrete_model_poles(A, O.topRows(p), kFs);
    const auto& swept = order_of(r.sweep, n);
    ASSERT_EQ(separate.size(), swept.poles.size()) << "order " << n;
    for (size_t k = 0; k < separate.size(); ++k) {
      EXPECT_LT(std::abs(separate[k].pole - swept.poles[k].pole), 1e-7 * std::abs(separate[k].pole)) << "order " << n;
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
      EXPECT_LT(std::abs(r.sweep[0].poles[k].pole - base.sweep[0].poles[k].pole), 1e-8 * std::abs(base.sweep[0].poles[k].pole));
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
      const double df = rel(modal::natural_frequency_hz(p->pole), modal::natural_frequency_hz(exact.poles[m]));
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
    const double f = modal::natural_frequency_hz(exact.poles[m]), z = modal::damping_ratio(exact.poles[m]);
    EXPECT_LT(rel(mode.frequency_hz, f), std::min(0.005, freq_tolerance(exact.poles[m], T))) << m;
    EXPECT_LT(rel(mode.damping_ratio, z), std::min(0.10, damping_tolerance(exact.poles[m], T))) << m;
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
      invalid_argument_message([&] { modal::ssi_cov(y, kFs, o); }).find("max_order 31 exceeds"),
      std::string::npos);
  o.max_order = 20;
  o.reference_channels = {0};  // limit 10·1 = 10
  EXPECT_NE(invalid_argument_message([&] { modal::ssi_cov(y, kFs, o); }).find("references 1"),
            std::string::npos);
  o.reference_channels = {};
  EXPECT_NE(invalid_argument_message([&] {
              modal::ssi_cov(Eigen::MatrixXd(y.topRows(300)), kFs, o);
            }).find("too few"),
            std::string::npos);
  EXPECT_NE(invalid_argument_message([&] { modal::ssi_cov(y, 0.0, o); }).find("sample rate"),
            std::string::npos);
  y(17, 2) = std::numeric_limits<double>::infinity();
  EXPECT_NE(
      invalid_argument_message([&] { modal::ssi_cov(y, kFs, o); }).find("channel 2 sample 17"),
      std::string::npos);
  o.min_order = 0;
  EXPECT_NE(invalid_argument_message([&] { o.validate(); }).find("min_order"), std::string::npos);
  o.min_order = 10;
  o.max_order = 4;
  EXPECT_NE(invalid_argument_message([&] { o.validate(); }).find("max_order 4"), std::string::npos);
  // Band above Nyquist in the selection that follows.
  modal::StabilizationOptions so;
  so.band_max_hz = 200;
  EXPECT_NE(invalid_argument_message([&] { so.validate(kFs); }).find("Nyquist 128"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------
// ERA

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
    if (is_true) EXPECT_GT(r.quality[hi][k].emac, 0.99);
    else EXPECT_LT(r.quality[hi][k].relative_amplitude, 1e-4);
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
    EXPECT_LT(rel(modal::natural_frequency_hz(p.pole), modal::natural_frequency_hz(exact.poles[m])), 1e-4);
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
      EXPECT_LT(std::abs(separate[k].pole - swept.poles[k].pole), 1e-7 * std::abs(separate[k].pole));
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
  EXPECT_NE(
      invalid_argument_message([&] { modal::era(markov, kFs, o); }).find("max_order 21 exceeds"),
      std::string::npos);
  o.max_order = 10;
  o.block_columns = 45;
  EXPECT_NE(invalid_argument_message([&] { modal::era(markov, kFs, o); }).find("too few"),
            std::string::npos);
  o.block_columns = 10;
  markov[7](1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(invalid_argument_message([&] { modal::era(markov, kFs, o); }).find("parameter 7"),
            std::string::npos);
  markov[7] = Eigen::MatrixXd::Random(2, 2);
  EXPECT_NE(
      invalid_argument_message([&] { modal::era(markov, kFs, o); }).find("parameter 7 is 2×2"),
      std::string::npos);
  EXPECT_NE(invalid_argument_message([&] { modal::free_decay_markov({}); }).find("no records"),
            std::string::npos);
}
