// core/signal: windows, Welch spectra, H1/H2/Hv FRF estimators, coherence, conversions.
// Each routine: a known answer (exact discrete-time FRFs of ZOH-discretised lumped
// structures, sine amplitudes, white-noise levels), the invariant that defines it
// (Parseval, H1 <= Hv <= H2, coherence 1 for noise-free data), and bad inputs.
// Tolerances come from the statistics of the estimates (1/√K for a PSD line, Bendat and
// Piersol's random error of |H| from the coherence) or from float32 rounding of samples.
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/io/sample_source.h"
#include "core/io/time_history.h"
#include "core/signal/frf.h"
#include "core/signal/spectra.h"
#include "core/signal/window.h"
#include "core/sim/rig.h"
#include "tests/support/error_message.h"

// Options are written as designated initialisers that name only what a test sets; the
// rest keep their defaults on purpose.
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"

using namespace modalab::core;
using namespace modalab::core::signal;
using Eigen::Index;

namespace {

constexpr double kPi = std::numbers::pi;

// The lumped3 chain of docs/rigs.md with heavier damping (c per spring), so bursts decay
// within a segment: masses 1, 1.25, 1.5 kg, springs 4e5 (1 + 0.1 i) N/m.
struct Chain {
  Eigen::MatrixXd M, C, K;
};
// sim::lumped_chain(3) (dashpots 8 N·s/m, 20 N·s/m more at the free end) with dashpots `c`
// and `extra_c` instead; scaling by c / 8 is exact, so C is the one built with c.
Chain chain3(double c, double extra_c = 20.0) {
  const sim::LumpedStructure base = sim::lumped_chain(3);
  Chain s{base.M, base.C, base.K};
  s.C(2, 2) -= 20.0;
  s.C *= c / 8.0;
  s.C(2, 2) += extra_c;
  return s;
}

// Continuous model with forces at `force_dofs`, outputs the accelerations of every DOF.
control::StateSpace accelerations(const Chain& s, const std::vector<int>& force_dofs) {
  const Index n = s.M.rows(), m = Index(force_dofs.size());
  const Eigen::MatrixXd Minv = s.M.inverse();
  Eigen::MatrixXd F = Eigen::MatrixXd::Zero(n, m);
  for (Index j = 0; j < m; ++j) F(force_dofs[size_t(j)], j) = 1;
  control::StateSpace c;
  c.A = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  c.A.topRightCorner(n, n).setIdentity();
  c.A.bottomLeftCorner(n, n) = -Minv * s.K;
  c.A.bottomRightCorner(n, n) = -Minv * s.C;
  c.B = Eigen::MatrixXd::Zero(2 * n, m);
  c.B.bottomRows(n) = Minv * F;
  c.C = c.A.bottomRows(n);
  c.D = Minv * F;
  return c;
}

// Exact FRF of a discrete system at f: C (zI - A)⁻¹ B + D, z = e^{j 2π f dt}.
Eigen::MatrixXcd discrete_frf(const control::StateSpace& d, double f) {
  const std::complex<double> z = std::polar(1.0, 2 * kPi * f * d.dt);
  const Index n = d.n();
  const Eigen::MatrixXcd zA =
      z * Eigen::MatrixXcd::Identity(n, n) - d.A.cast<std::complex<double>>();
  return d.C.cast<std::complex<double>>() *
             zA.partialPivLu().solve(d.B.cast<std::complex<double>>()) +
         d.D.cast<std::complex<double>>();
}

// Simulates x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k] from x = 0; u is m × samples.
Eigen::MatrixXd simulate(const control::StateSpace& d, const Eigen::MatrixXd& u) {
  Eigen::VectorXd x = Eigen::VectorXd::Zero(d.n());
  Eigen::MatrixXd y(d.p(), u.cols());
  for (Index k = 0; k < u.cols(); ++k) {
    y.col(k) = d.C * x + d.D * u.col(k);
    x = (d.A * x + d.B * u.col(k)).eval();
  }
  return y;
}

// Slowest decay rate σ = min -Re λ (1/s) and the narrowest half-power bandwidth 2σ/2π (Hz).
double slowest_decay(const control::StateSpace& c) { return -c.A.eigenvalues().real().maxCoeff(); }

std::vector<std::vector<float>> to_channels(const Eigen::MatrixXd& rows) {
  std::vector<std::vector<float>> out(size_t(rows.rows()), std::vector<float>(size_t(rows.cols())));
  for (Index c = 0; c < rows.rows(); ++c)
    for (Index i = 0; i < rows.cols(); ++i) out[size_t(c)][size_t(i)] = float(rows(c, i));
  return out;
}

// Burst random: per segment of n samples, white force for the first `burst` samples, then
// 0 while the response dies away. With a rectangular window each segment then holds the
// whole linear convolution, so DFT(y) = H(e^{jωdt}) DFT(f) exactly (up to the decay left
// at the segment end, checked by the caller, and float32 rounding).
Eigen::MatrixXd burst_forces(Index inputs, Index segments, Index n, Index burst, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(inputs, segments * n);
  for (Index s = 0; s < segments; ++s)
    for (Index i = 0; i < burst; ++i)
      for (Index j = 0; j < inputs; ++j) u(j, s * n + i) = g(rng);
  return u;
}

io::TimeHistory history_of(const Eigen::MatrixXd& responses, const Eigen::MatrixXd& forces,
                           double fs, const std::string& run = "t1") {
  io::TimeHistory h;
  h.spec.run_id = run;
  const auto r = to_channels(responses), f = to_channels(forces);
  for (size_t c = 0; c < r.size(); ++c) {
    data::ChannelSpec ch;
    ch.index = uint32_t(c);
    ch.name = "acc" + std::to_string(c + 1);
    ch.kind = data::ChannelKind::kAcceleration;
    ch.node = int32_t(c + 1);
    ch.direction = 3;
    ch.unit = "m/s^2";
    ch.sample_rate_hz = fs;
    h.spec.channels.push_back(ch);
    h.samples.push_back(r[c]);
  }
  for (size_t c = 0; c < f.size(); ++c) {
    data::ChannelSpec ch;
    ch.index = uint32_t(r.size() + c);
    ch.name = "force" + std::to_string(c + 1);
    ch.kind = data::ChannelKind::kForce;
    ch.node = int32_t(100 + c);
    ch.direction = -3;
    ch.unit = "N";
    ch.sample_rate_hz = fs;
    h.spec.channels.push_back(ch);
    h.samples.push_back(f[c]);
  }
  return h;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Windows

TEST(SignalWindow, PeriodicShapesAndScalingFactors) {
  const Index n = 1024;
  const double fs = 1000;
  const Eigen::VectorXd hann = make_window({.type = WindowType::kHann}, n, fs);
  // Periodic (DFT-even): w[0] = 0, w[N/2] = 1, w[n] = w[N-n].
  EXPECT_NEAR(hann(0), 0, 1e-15);
  EXPECT_NEAR(hann(n / 2), 1, 1e-15);
  for (Index i = 1; i < n; ++i) EXPECT_NEAR(hann(i), hann(n - i), 1e-14);
  const WindowScaling sh = window_scaling(hann);
  EXPECT_NEAR(sh.coherent_gain, 0.5, 1e-14);  // Heinzel et al. Table: Hann CG 0.5, NENBW 1.5
  EXPECT_NEAR(sh.enbw_bins, 1.5, 1e-12);
  EXPECT_NEAR(sh.enbw_hz(fs), 1.5 * fs / double(n), 1e-12);

  const WindowScaling sr = window_scaling(make_window({.type = WindowType::kRectangular}, n, fs));
  EXPECT_DOUBLE_EQ(sr.coherent_gain, 1);
  EXPECT_DOUBLE_EQ(sr.enbw_bins, 1);

  // HFT95: c0 = 1, so the coherent gain is exactly 1 (the cosines sum to 0 over periods);
  // NENBW 3.8112 bins (Heinzel et al. 2002, App. C).
  const WindowScaling sf = window_scaling(make_window({.type = WindowType::kFlatTop}, n, fs));
  EXPECT_NEAR(sf.coherent_gain, 1, 1e-12);
  EXPECT_NEAR(sf.enbw_bins, 3.8112, 5e-4);
}

TEST(SignalWindow, ForceAndExponentialWindows) {
  const double fs = 1000;
  const WindowOptions fw{
      .type = WindowType::kForce, .force_width_s = 0.010, .force_taper_s = 0.004};
  const Eigen::VectorXd w = make_window(fw, 200, fs);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(w(i), 1) << i;          // t < 10 ms
  EXPECT_NEAR(w(12), 0.5, 1e-12);                                // half-way down the taper
  for (int i = 11; i < 14; ++i) EXPECT_LT(w(i), w(i - 1)) << i;  // monotone taper
  for (int i = 14; i < 200; ++i) EXPECT_EQ(w(i), 0) << i;

  const double tau = 0.05;
  const Eigen::VectorXd e =
      make_window({.type = WindowType::kExponential, .exponential_tau_s = tau}, 200, fs);
  EXPECT_EQ(e(0), 1);
  EXPECT_NEAR(e(50), std::exp(-1.0), 1e-15);  // t = τ
  // A force window with the response window's τ is the product of the two.
  WindowOptions fe = fw;
  fe.exponential_tau_s = tau;
  const Eigen::VectorXd we = make_window(fe, 200, fs);
  EXPECT_LT((we - w.cwiseProduct(e)).cwiseAbs().maxCoeff(), 1e-15);
}

// The window turns every discrete pole z = e^{λ dt} into a z: ln(a z) = (λ - 1/τ) dt, so
// the windowed mode has the decay rate ζω + 1/τ. The correction is ζ_added = 1/(τω) to
// first order (the natural frequency |λ - 1/τ| moves by O(ζ_added²)).
TEST(SignalWindow, ExponentialWindowDampingMatchesShiftedPole) {
  const double f = 42.0, zeta = 0.01, tau = 0.5;
  const double w = 2 * kPi * f;
  const std::complex<double> lambda(-zeta * w, w * std::sqrt(1 - zeta * zeta));
  const std::complex<double> windowed = lambda - 1.0 / tau;
  const double zeta_windowed = -windowed.real() / std::abs(windowed);
  const double added = exponential_window_damping(tau, f);
  EXPECT_NEAR(added, 1.0 / (tau * w), 1e-15);
  EXPECT_NEAR(zeta_windowed - zeta, added, 2 * added * added + 1e-12);
  EXPECT_THROW(exponential_window_damping(0, f), std::invalid_argument);
  EXPECT_THROW(exponential_window_damping(tau, -1), std::invalid_argument);
}

TEST(SignalWindow, BadOptionsNameTheField) {
  EXPECT_NE(modalab::test::error_message([] {
              WindowOptions{.type = WindowType::kExponential}.validate();
            }).find("exponential_tau_s = 0"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([] {
              WindowOptions{.type = WindowType::kForce, .force_width_s = -1}.validate();
            }).find("force_width_s = -1"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([] {
              make_window({.type = WindowType::kForce, .force_width_s = 1}, 100, 1000);
            }).find("longer than the segment"),
            std::string::npos);
  EXPECT_THROW(make_window({}, 1, 1000), std::invalid_argument);
  EXPECT_THROW(make_window({}, 16, 0), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------
// Welch spectra

// A sinusoid's amplitude from a flat-top PSD: A = sqrt(2 G_peak ENBW_Hz). HFT95 is flat
// within 0.0044 dB over a bin, so wherever the tone falls between lines the amplitude is
// right within 0.01 dB. Hann, for contrast, loses its 1.42 dB scalloping at half a bin.
TEST(SignalSpectra, FlatTopSineAmplitudeWithinHundredthDecibel) {
  const double fs = 1000, amplitude = 3.0;
  const Index n = 1000;  // 1 Hz lines
  WelchOptions o{.segment_length = n, .overlap = 0, .window = {.type = WindowType::kFlatTop}};
  for (double offset : {0.0, 0.1, 0.2, 0.25, 0.3, 0.4, 0.5}) {
    const double f = 100 + offset;
    std::vector<float> x(size_t(4 * n));
    for (size_t i = 0; i < x.size(); ++i)
      x[i] = float(amplitude * std::sin(2 * kPi * f * double(i) / fs + 0.3));
    const WelchResult r = welch_psd(x, fs, o);
    const double a = std::sqrt(2 * r.auto_spectra.col(0).maxCoeff() * r.enbw_hz);
    EXPECT_LT(std::abs(20 * std::log10(a / amplitude)), 0.01) << "offset " << offset << " bins";
  }
  std::vector<float> x(size_t(4 * n));
  for (size_t i = 0; i < x.size(); ++i)
    x[i] = float(amplitude * std::sin(2 * kPi * 100.5 * double(i) / fs));
  o.window = {.type = WindowType::kHann};
  const WelchResult r = welch_psd(x, fs, o);
  const double hann_db =
      20 * std::log10(std::sqrt(2 * r.auto_spectra.col(0).maxCoeff() * r.enbw_hz) / amplitude);
  EXPECT_NEAR(hann_db, -1.42, 0.03);
}

// Parseval with the S2 normalisation: Σ_f G(f) df = Σ w²x² / Σ w² for one segment, every
// window (an identity up to FFT rounding); cross spectra are Hermitian-consistent.
TEST(SignalSpectra, ParsevalForEveryWindow) {
  const double fs = 512;
  const Index n = 512;
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  std::vector<std::vector<float>> x(2, std::vector<float>(size_t(n)));
  for (auto& c : x)
    for (auto& v : c) v = float(1.7 * g(rng) + 0.4);
  for (WindowOptions w :
       {WindowOptions{.type = WindowType::kRectangular}, WindowOptions{.type = WindowType::kHann},
        WindowOptions{.type = WindowType::kFlatTop},
        WindowOptions{.type = WindowType::kExponential, .exponential_tau_s = 0.3},
        WindowOptions{.type = WindowType::kForce, .force_width_s = 0.5, .force_taper_s = 0.1}}) {
    const WelchResult r =
        welch_spectra(x, fs, {0, 1}, {0, 1}, {.segment_length = n, .overlap = 0, .window = w});
    const Eigen::VectorXd win = make_window(w, n, fs);
    double weighted = 0;
    for (Index i = 0; i < n; ++i)
      weighted += win(i) * win(i) * double(x[0][size_t(i)]) * double(x[0][size_t(i)]);
    weighted /= win.squaredNorm();
    const double integral = r.auto_spectra.col(0).sum() * r.frequency_resolution_hz;
    EXPECT_NEAR(integral / weighted, 1, 1e-12) << to_string(w.type);
    // G_00 and G_11 from the cross matrix equal the auto spectra; G_10 = conj(G_01).
    EXPECT_LT((r.cross.col(0).real() - r.auto_spectra.col(0)).cwiseAbs().maxCoeff(),
              1e-12 * r.auto_spectra.maxCoeff());
    EXPECT_LT((r.cross.col(1) - r.cross.col(2).conjugate()).cwiseAbs().maxCoeff(),
              1e-12 * r.auto_spectra.maxCoeff());
  }
}

// White Gaussian noise of variance σ² at fs has the one-sided PSD 2σ²/fs = σ²/(fs/2) at
// every line between 0 Hz and Nyquist. With K non-overlapping Hann segments each line is
// σ²/(fs/2) · χ²_{2K}/(2K): mean exact, relative standard deviation 1/√K.
TEST(SignalSpectra, WhiteNoiseLevelAndChiSquaredSpread) {
  const double fs = 2000, sigma = 2.0;
  const Index n = 1024;
  const int k = 200;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0, sigma);
  std::vector<float> x(size_t(n * k));
  for (auto& v : x) v = float(g(rng));
  const WelchResult r = welch_psd(x, fs, {.segment_length = n, .overlap = 0});
  ASSERT_EQ(r.averages, k);
  EXPECT_EQ(r.effective_overlap, 0);
  EXPECT_DOUBLE_EQ(r.frequency_resolution_hz, fs / double(n));
  const double level = sigma * sigma / (fs / 2);
  const Eigen::VectorXd interior = r.auto_spectra.col(0).segment(1, n / 2 - 1) / level;
  const double lines = double(interior.size());
  const double mean = interior.mean();
  // Band mean: adjacent Hann lines are correlated, so count at most M/2 independent ones.
  EXPECT_NEAR(mean, 1, 4 / std::sqrt(double(k) * lines / 2));
  const double spread = std::sqrt((interior.array() - mean).square().sum() / (lines - 1));
  // The std of the spread estimate from ≥ M/2 independent lines is ≤ spread/√M: ±4 of it.
  EXPECT_NEAR(spread * std::sqrt(double(k)), 1, 4 / std::sqrt(lines));
  // Each line within 5.5 standard deviations (P < 1e-6 per line for χ²_400).
  EXPECT_LT((interior.array() - 1).abs().maxCoeff(), 5.5 / std::sqrt(double(k)));

  // 66 % overlap: more (correlated) averages, the same level.
  const WelchResult ro = welch_psd(x, fs, {.segment_length = n, .overlap = 0.66});
  EXPECT_EQ(ro.step, n - 676);
  EXPECT_NEAR(ro.effective_overlap, 676.0 / 1024.0, 1e-15);
  EXPECT_EQ(ro.averages, int(1 + (n * k - n) / ro.step));
  EXPECT_NEAR(ro.auto_spectra.col(0).segment(1, n / 2 - 1).mean() / level, 1,
              4 / std::sqrt(double(k) * lines / 2));
}

TEST(SignalSpectra, BadInputNamesFieldOrSample) {
  std::vector<float> x(1000, 1.0f);
  EXPECT_NE(modalab::test::error_message([&] {
              welch_psd(x, 100, {.segment_length = 2048});
            }).find("segment_length = 2048: longer than the data (1000 samples)"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              welch_psd(x, 100, {.segment_length = 100, .overlap = 1});
            }).find("overlap = 1"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              welch_psd(x, 100, {.segment_length = 1});
            }).find("segment_length = 1"),
            std::string::npos);
  EXPECT_THROW(welch_psd(x, 0, {.segment_length = 100}), std::invalid_argument);
  x[777] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(modalab::test::error_message([&] {
              welch_psd(x, 100, {.segment_length = 100, .overlap = 0.5});
            }).find("channel 0: sample 777 is nan"),
            std::string::npos);
  x[777] = 1;
  x[0] = std::numeric_limits<float>::infinity();  // at the Hann zero (0 · Inf = NaN): still found
  EXPECT_NE(modalab::test::error_message([&] {
              welch_psd(x, 100, {.segment_length = 100});
            }).find("sample 0 is inf"),
            std::string::npos);
  std::vector<std::vector<float>> ragged{std::vector<float>(10), std::vector<float>(9)};
  EXPECT_THROW(ChannelSamples{ragged}, std::invalid_argument);
  std::vector<std::vector<float>> two(2, std::vector<float>(100));
  EXPECT_NE(modalab::test::error_message([&] {
              welch_spectra(two, 100, {0}, {2}, {.segment_length = 50});
            }).find("channel index 2"),
            std::string::npos);
}

TEST(SignalSpectra, EigenRowMajorInputMatchesVectors) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  ChannelSamples::RowMajorMatrixXf m(3, 4000);
  for (Index i = 0; i < m.size(); ++i) m.data()[i] = g(rng);
  std::vector<std::vector<float>> v(3, std::vector<float>(4000));
  for (Index c = 0; c < 3; ++c)
    for (Index i = 0; i < 4000; ++i) v[size_t(c)][size_t(i)] = m(c, i);
  const WelchOptions o{.segment_length = 512};
  const WelchResult a = welch_spectra(ChannelSamples(m), 1000, {0, 2}, {1}, o);
  const WelchResult b = welch_spectra(v, 1000, {0, 2}, {1}, o);
  EXPECT_EQ(a.cross, b.cross);
  EXPECT_EQ(a.channels, (std::vector<Index>{0, 2, 1}));
}

// Welch fed piece by piece: the segments are the same whatever the cut, so the sums are
// the same; pieces of 1 sample, of none, shorter and longer than a segment, and one piece
// holding a segment's end and the next one's start.
TEST(SignalSpectra, PiecesOfAnyLengthGiveTheWholeRecordsSpectra) {
  std::mt19937 rng(11);
  std::normal_distribution<float> g;
  const Index n = 20000;
  std::vector<std::vector<float>> x(3, std::vector<float>(size_t(n)));
  for (auto& c : x)
    for (auto& v : c) v = g(rng);
  const WelchOptions o{.segment_length = 1024, .overlap = 0.66};
  std::vector<std::optional<WindowOptions>> windows(3);
  windows[1] = WindowOptions{.type = WindowType::kFlatTop};
  const WelchResult whole = welch_spectra(x, 512, {0, 1}, {2, 0}, o, windows);
  WelchAccumulator accumulator(3, 512, {0, 1}, {2, 0}, o, windows);
  const std::vector<Index> cuts{1, 0, 7, 1023, 1024, 3000, 1, 5000};
  Index at = 0;
  for (size_t k = 0; at < n; ++k) {
    const Index len = std::min(n - at, k < cuts.size() ? cuts[k] : Index(2500));
    accumulator.add(ChannelSamples({x[0].data() + at, x[1].data() + at, x[2].data() + at}, len));
    at += len;
  }
  EXPECT_EQ(accumulator.samples(), n);
  const WelchResult pieces = accumulator.result();
  EXPECT_EQ(pieces.averages, whole.averages);
  EXPECT_EQ(pieces.samples_used, whole.samples_used);
  // The same products summed in the same order: equal to rounding (in practice exactly).
  EXPECT_LE((pieces.cross - whole.cross).cwiseAbs().maxCoeff(),
            1e-15 * whole.cross.cwiseAbs().maxCoeff());
  EXPECT_LE((pieces.auto_spectra - whole.auto_spectra).cwiseAbs().maxCoeff(),
            1e-15 * whole.auto_spectra.maxCoeff());
  // The definition by hand at one line: G_ab = 2/(fs S2 K) Σ_segments conj(X_a) X_b.
  const Eigen::VectorXd w = make_window(o.window, o.segment_length, 512);
  const Eigen::VectorXd w1 = make_window(*windows[1], o.segment_length, 512);  // channel 1's own
  const Index line = 37;
  std::complex<double> sum = 0;
  for (int seg = 0; seg < whole.averages; ++seg) {
    std::complex<double> xa = 0, xb = 0;
    for (Index i = 0; i < o.segment_length; ++i) {
      const std::complex<double> e =
          std::polar(1.0, -2 * std::numbers::pi * double(line * i) / double(o.segment_length));
      xa += w1(i) * double(x[1][size_t(seg * whole.step + i)]) * e;
      xb += w(i) * double(x[0][size_t(seg * whole.step + i)]) * e;
    }
    sum += std::conj(xa) * xb;
  }
  const std::complex<double> g10 =
      2.0 * sum / (512 * whole.window.sum_squares * double(whole.averages));
  // (1, 0): row 1 (channel 1), column 1 (channel 0) of rows {0, 1} × cols {2, 0}.
  EXPECT_LT(std::abs(pieces.cross(line, 1 + 2 * 1) - g10), 1e-9 * std::abs(g10));
  // A NaN in a later piece is named by its sample counted from the first piece.
  WelchAccumulator bad(1, 512, {0}, {0}, o);
  std::vector<float> first(3000, 1.0f), second(3000, 1.0f);
  second[5] = std::numeric_limits<float>::quiet_NaN();
  bad.add(ChannelSamples({first.data()}, 3000));
  EXPECT_NE(modalab::test::error_message([&] {
              bad.add(ChannelSamples({second.data()}, 3000));
            }).find("channel 0: sample 3005 is nan"),
            std::string::npos);
  WelchAccumulator short_one(1, 512, {0}, {0}, o);
  short_one.add(ChannelSamples({first.data()}, 1000));
  EXPECT_NE(modalab::test::error_message([&] {
              short_one.result();
            }).find("longer than the data (1000 samples)"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              short_one.add(ChannelSamples({first.data(), first.data()}, 10));
            }).find("a piece of 2 channels, 1 expected"),
            std::string::npos);
}

// An FRF estimate streamed from a source in small pieces equals the one of the run in memory.
TEST(SignalFrf, AStreamedRunGivesTheFrfsOfTheRunInMemory) {
  sim::RigOptions ro;
  ro.sample_rate_hz = 1024;
  ro.noise_percent = 2;
  const io::TimeHistory h = sim::record_time_history(*sim::make_rig("lumped3", ro), 30);
  FrfOptions o;
  o.welch.segment_length = 2048;
  o.max_frequency_hz = 300;
  const FrfEstimate memory = estimate_frf_run(h, o);
  io::TimeHistorySource source(h, 4 * 4 * 300);  // 300 samples of 4 channels: 7 per segment
  std::vector<double> progress;
  const FrfEstimate streamed =
      estimate_frf_run(source, o, 0, 0, [&](double f) { progress.push_back(f); });
  EXPECT_EQ(streamed.averages, memory.averages);
  EXPECT_LE((streamed.frf.data - memory.frf.data).cwiseAbs().maxCoeff(),
            1e-14 * memory.frf.data.cwiseAbs().maxCoeff());
  EXPECT_EQ(streamed.frf.outputs, memory.frf.outputs);
  EXPECT_GT(progress.size(), 10u);
  EXPECT_DOUBLE_EQ(progress.back(), 1.0);
  // From sample 5000 on: the estimate of the run's tail.
  io::TimeHistory tail = h;
  for (auto& c : tail.samples) c.erase(c.begin(), c.begin() + 5000);
  const FrfEstimate from = estimate_frf_run(source, o, 5000);
  EXPECT_LE((from.frf.data - estimate_frf_run(tail, o).frf.data).cwiseAbs().maxCoeff(),
            1e-14 * memory.frf.data.cwiseAbs().maxCoeff());
  // Messages count samples in the run, wherever the estimate starts.
  io::TimeHistory bad = h;
  bad.samples[1][9000] = std::numeric_limits<float>::quiet_NaN();
  io::TimeHistorySource bad_source(bad, 4 * 4 * 300);
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf_run(bad_source, o, 5000);
            }).find("sample 9000 is nan"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf_run(bad_source, o, h.sample_count() + 1);
            }).find("lie beyond its"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------
// FRF estimators

// Burst random through the ZOH-discretised 3-mass chain, rectangular window: H1, H2 and
// Hv equal the exact discrete FRF C(zI-A)⁻¹B + D at every line, and the coherence is 1.
// Tolerance: float32 rounding of the samples (2⁻²⁴ relative) spread over a segment gives
// |ΔH| ~ 1e-7 rms|H|; 1e-5 |H| + 1e-6 rms|H| is 10× that.
TEST(SignalFrf, BurstRandomSisoEqualsExactDiscreteFrf) {
  const double fs = 1024;
  const Index n = 4096, burst = 1024, segments = 12;
  const control::StateSpace c = accelerations(chain3(50), {2});
  const control::StateSpace d = control::discretize_zoh(c, 1 / fs);
  // The response must have died away when the next burst starts (quiet 3 s).
  ASSERT_LT(std::exp(-slowest_decay(c) * double(n - burst) / fs), 1e-9);
  const Eigen::MatrixXd u = burst_forces(1, segments, n, burst, 7);
  const Eigen::MatrixXd y = simulate(d, u);
  const io::TimeHistory h = history_of(y, u, fs);

  FrfOptions o;
  o.welch = {.segment_length = n, .overlap = 0, .window = {.type = WindowType::kRectangular}};
  o.min_frequency_hz = 1;  // the 0 Hz line of an accelerance is 0
  for (FrfEstimator est : {FrfEstimator::kH1, FrfEstimator::kH2, FrfEstimator::kHv}) {
    o.estimator = est;
    const FrfEstimate e = estimate_frf_run(h, o);
    const FrfSet& f = e.frf;
    ASSERT_EQ(f.outputs.size(), 3u);
    ASSERT_EQ(f.inputs.size(), 1u);
    EXPECT_EQ(f.type, FrfType::kAccelerance);
    EXPECT_EQ(f.outputs[1], (data::Dof{2, 3}));
    EXPECT_EQ(f.inputs[0], (data::Dof{100, -3}));
    EXPECT_EQ(f.averages, segments);
    EXPECT_EQ(e.reference_channels, (std::vector<Index>{3}));
    EXPECT_NEAR(f.frequency_hz(0), 1.0, 1e-12);
    EXPECT_NEAR(f.frequency_hz(f.lines() - 1), fs / 2, 1e-9);
    Eigen::MatrixXcd exact(f.lines(), 3);
    for (Index l = 0; l < f.lines(); ++l)
      exact.row(l) = discrete_frf(d, f.frequency_hz(l)).transpose();
    for (Index o_ = 0; o_ < 3; ++o_) {
      const double rms = std::sqrt(exact.col(o_).cwiseAbs2().mean());
      for (Index l = 0; l < f.lines(); ++l) {
        const std::complex<double> hx = exact(l, o_);
        ASSERT_LT(std::abs(f.data(l, f.column(o_, 0)) - hx), 1e-5 * std::abs(hx) + 1e-6 * rms)
            << to_string(est) << " output " << o_ << " at " << f.frequency_hz(l) << " Hz";
        ASSERT_NEAR(f.coherence(l, f.column(o_, 0)), 1, 1e-6);
        // One reference: the multiple coherence is the ordinary coherence.
        ASSERT_NEAR(f.multiple_coherence(l, o_), f.coherence(l, f.column(o_, 0)), 1e-12);
      }
    }
  }
}

// Two uncorrelated burst forces at masses 1 and 3: H1 (and Hv) recover both columns of
// the exact 3×2 FRF matrix; multiple coherence 1, and no ordinary coherence above it.
TEST(SignalFrf, MimoTwoUncorrelatedForcesRecoverBothColumns) {
  const double fs = 1024;
  const Index n = 4096, burst = 1024, segments = 16;
  const control::StateSpace c = accelerations(chain3(40), {0, 2});
  const control::StateSpace d = control::discretize_zoh(c, 1 / fs);
  const Eigen::MatrixXd u = burst_forces(2, segments, n, burst, 21);
  const Eigen::MatrixXd y = simulate(d, u);
  const io::TimeHistory h = history_of(y, u, fs, "mimo");
  for (FrfEstimator est : {FrfEstimator::kH1, FrfEstimator::kHv}) {
    FrfOptions o;
    o.estimator = est;
    o.welch = {.segment_length = n, .overlap = 0, .window = {.type = WindowType::kRectangular}};
    o.min_frequency_hz = 1;
    const FrfEstimate e = estimate_frf_run(h, o);
    const FrfSet& f = e.frf;
    ASSERT_EQ(f.inputs.size(), 2u);
    EXPECT_GT(e.worst_reciprocal_condition, 0.01);  // uncorrelated forces: well conditioned
    EXPECT_TRUE(e.ill_conditioned_lines.empty());
    // As in the SISO test: float32 rounding of a response is relative to its rms, which
    // both forces drive: the floor is 1e-6 of the rms over lines of the row norm ‖H(o, :)‖.
    Eigen::VectorXd row_rms = Eigen::VectorXd::Zero(3);
    for (Index l = 0; l < f.lines(); ++l)
      row_rms += discrete_frf(d, f.frequency_hz(l)).rowwise().squaredNorm() / double(f.lines());
    row_rms = row_rms.cwiseSqrt();
    for (Index l = 0; l < f.lines(); ++l) {
      const Eigen::MatrixXcd hx = discrete_frf(d, f.frequency_hz(l));
      for (Index i = 0; i < 2; ++i)
        for (Index o_ = 0; o_ < 3; ++o_) {
          ASSERT_LT(std::abs(f.data(l, f.column(o_, i)) - hx(o_, i)),
                    1e-5 * std::abs(hx(o_, i)) + 1e-6 * row_rms(o_))
              << to_string(est) << " H(" << o_ << "," << i << ") at " << f.frequency_hz(l) << " Hz";
        }
      for (Index o_ = 0; o_ < 3; ++o_) {
        ASSERT_NEAR(f.multiple_coherence(l, o_), 1, 1e-6);
        // The multiple coherence bounds every ordinary one (best linear fit of all inputs).
        for (Index i = 0; i < 2; ++i)
          ASSERT_LE(f.coherence(l, f.column(o_, i)), f.multiple_coherence(l, o_) + 1e-9);
      }
    }
  }
}

// Noise bias, SISO burst random (rectangular, exact apart from the noise):
//  - white noise m on the force only: E[H1] = H G_ff / (G_ff + G_mm), a known ratio; H2
//    unbiased;
//  - white noise n on the response only: E[H2] = H (1 + G_nn / (|H|² G_ff)); H1 unbiased;
//  - both: |H1| <= |Hv| <= |H2| at every line (an algebraic identity for one reference).
// The bias is measured as the band average of Re(Ĥ/H) / expected (the complex ratio: the
// mean of |Ĥ| would be pushed up by the random error itself, Re(Ĥ/H) is not, to first
// order; for H1 with output noise E[Ĥ] = H exactly). Band averages over M lines have the
// standard error ε/√M, with ε = √(1-γ²)/(|γ|√(2K)) Bendat and Piersol's random error of
// |H| (rectangular window, no overlap: independent lines and segments); we allow 5 of them.
TEST(SignalFrf, NoiseBiasesH1LowH2HighAndHvBetween) {
  const double fs = 1024;
  const Index n = 4096, burst = 1024, segments = 100;
  const double force_rms = 1.0, input_noise_rms = 0.5;
  const control::StateSpace c = accelerations(chain3(80), {2});
  const control::StateSpace d = control::discretize_zoh(c, 1 / fs);
  ASSERT_LT(std::exp(-slowest_decay(c) * double(n - burst) / fs), 1e-9);
  const Eigen::MatrixXd u = burst_forces(1, segments, n, burst, 99) * force_rms;
  const Eigen::MatrixXd y = simulate(d, u);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  Eigen::MatrixXd m(1, u.cols()), noise_y(y.rows(), y.cols());
  for (Index i = 0; i < u.cols(); ++i) m(0, i) = input_noise_rms * g(rng);
  // Output noise at 30 % of each response's rms.
  for (Index r = 0; r < y.rows(); ++r) {
    const double rms = std::sqrt(y.row(r).squaredNorm() / double(y.cols()));
    for (Index i = 0; i < y.cols(); ++i) noise_y(r, i) = 0.3 * rms * g(rng);
  }
  // Expected one-sided levels: force burst (a fraction burst/n of each segment), white noise.
  const double g_ff = 2 * force_rms * force_rms * double(burst) / double(n) / fs;
  const double g_mm = 2 * input_noise_rms * input_noise_rms / fs;

  FrfOptions o;
  o.welch = {.segment_length = n, .overlap = 0, .window = {.type = WindowType::kRectangular}};
  o.min_frequency_hz = 5;
  o.max_frequency_hz = 300;
  auto exact = [&](const FrfSet& f) {
    Eigen::MatrixXcd e(f.lines(), 3);
    for (Index l = 0; l < f.lines(); ++l) e.row(l) = discrete_frf(d, f.frequency_hz(l)).transpose();
    return e;
  };
  auto run = [&](const Eigen::MatrixXd& yy, const Eigen::MatrixXd& uu, FrfEstimator est) {
    o.estimator = est;
    return estimate_frf(history_of(yy, uu, fs), o);
  };
  // Mean of Re(Ĥ/H) / expected over the lines where `use` holds, and 5 standard errors.
  struct Mean {
    double ratio, tolerance;
    int lines;
  };
  auto mean_ratio = [&](const FrfSet& f, const Eigen::MatrixXcd& hx, Index out,
                        const std::function<double(Index)>& expected,
                        const std::function<bool(Index)>& use) {
    double ratio = 0, eps = 0;
    int lines = 0;
    for (Index l = 0; l < f.lines(); ++l) {
      if (!use(l)) continue;
      ++lines;
      ratio += (f.data(l, out) / hx(l, out)).real() / expected(l);
      const double g2 = f.coherence(l, out);
      eps += std::sqrt((1 - g2) / g2 / (2.0 * segments));
    }
    return Mean{ratio / lines, 5 * (eps / lines) / std::sqrt(double(lines)), lines};
  };
  auto every = [](Index) { return true; };

  {  // input noise only
    const Eigen::MatrixXd un = u + m;
    const FrfSet h1 = run(y, un, FrfEstimator::kH1), h2 = run(y, un, FrfEstimator::kH2);
    const Eigen::MatrixXcd hx = exact(h1);
    for (Index out = 0; out < 3; ++out) {
      const Mean m1 = mean_ratio(
          h1, hx, out, [&](Index) { return g_ff / (g_ff + g_mm); }, every);
      EXPECT_NEAR(m1.ratio, 1, m1.tolerance)
          << "H1 output " << out << " (expected ratio " << g_ff / (g_ff + g_mm) << ")";
      const Mean m2 = mean_ratio(
          h2, hx, out, [](Index) { return 1.0; }, every);
      EXPECT_NEAR(m2.ratio, 1, m2.tolerance) << "H2 output " << out;
    }
  }
  {  // output noise only
    const Eigen::MatrixXd yn = y + noise_y;
    const FrfSet h1 = run(yn, u, FrfEstimator::kH1), h2 = run(yn, u, FrfEstimator::kH2);
    const Eigen::MatrixXcd hx = exact(h1);
    for (Index out = 0; out < 3; ++out) {
      const double rms = std::sqrt(y.row(out).squaredNorm() / double(y.cols()));
      const double g_nn = 2 * (0.09 * rms * rms) / fs;
      const Mean m1 = mean_ratio(
          h1, hx, out, [](Index) { return 1.0; }, every);
      EXPECT_NEAR(m1.ratio, 1, m1.tolerance) << "H1 output " << out;
      // H2 = G_yy / G_yf is a ratio whose denominator is swamped by noise where the
      // signal-to-noise ratio |H|² G_ff / G_nn is low: the first-order expectation holds
      // where it is >= 1 (chosen from the exact H, not from the noisy estimate, so the
      // selection does not bias the mean).
      auto expected_h2 = [&](Index l) { return 1 + g_nn / (std::norm(hx(l, out)) * g_ff); };
      const Mean m2 =
          mean_ratio(h2, hx, out, expected_h2, [&](Index l) { return expected_h2(l) <= 2; });
      ASSERT_GT(m2.lines, 50);
      EXPECT_NEAR(m2.ratio, 1, m2.tolerance)
          << "H2 output " << out << " over " << m2.lines << " lines";
    }
  }
  {  // both: the ordering, line by line
    const Eigen::MatrixXd un = u + m, yn = y + noise_y;
    const FrfSet h1 = run(yn, un, FrfEstimator::kH1), h2 = run(yn, un, FrfEstimator::kH2),
                 hv = run(yn, un, FrfEstimator::kHv);
    for (Index l = 0; l < h1.lines(); ++l)
      for (Index out = 0; out < 3; ++out) {
        const double a1 = std::abs(h1.data(l, out)), av = std::abs(hv.data(l, out)),
                     a2 = std::abs(h2.data(l, out));
        ASSERT_LE(a1, av * (1 + 1e-9)) << l;
        ASSERT_LE(av, a2 * (1 + 1e-9)) << l;
        // |H1| / |H2| is the coherence.
        ASSERT_NEAR(a1 / a2, h1.coherence(l, out), 1e-9);
      }
  }
}

// Continuous white random force through the lumped rig (JSON rig file, the acquisition
// path), Hann window, 66 % overlap, no noise: H1 matches the exact discrete FRF within the
// resolution bias of the window, (B_e/B_r)²/3 with B_r = 2σ/2π the narrowest half-power
// bandwidth (Bendat and Piersol Eq. 9.85), plus 4 random errors √(1-γ²)/(|γ|√(2 n_d)), n_d
// = K/2 to discount the overlap; coherence near 1 (leakage only).
TEST(SignalFrf, RandomExcitationThroughRigMatchesExactFrf) {
  const double fs = 1024;
  const Chain s = chain3(30, 20);
  const std::string file = ::testing::TempDir() + "/signal_chain3.json";
  {
    auto row = [](const Eigen::MatrixXd& a) {
      std::string t = "[";
      for (Index i = 0; i < a.rows(); ++i) {
        t += i ? ",[" : "[";
        for (Index j = 0; j < a.cols(); ++j) t += (j ? "," : "") + std::to_string(a(i, j));
        t += "]";
      }
      return t + "]";
    };
    std::ofstream(file) << "{\"type\": \"lumped\", \"name\": \"chain3\", \"M\": " << row(s.M)
                        << ", \"C\": " << row(s.C) << ", \"K\": " << row(s.K)
                        << ", \"force_dof\": 2, \"excitation\": \"random\", \"force_rms\": 1}";
  }
  sim::RigOptions ro;
  ro.sample_rate_hz = fs;
  auto rig = sim::make_rig(file, ro);
  const Index n = 4096;
  const uint32_t samples = uint32_t(n * 60);
  std::vector<float> block;
  rig->generate(samples, block);
  io::TimeHistory h;
  h.spec = rig->spec();
  h.spec.run_id = "rig1";
  for (size_t ch = 0; ch < h.spec.channels.size(); ++ch)
    h.samples.emplace_back(block.begin() + long(ch * samples),
                           block.begin() + long((ch + 1) * samples));

  FrfOptions o;
  o.welch = {.segment_length = n, .overlap = 0.66};
  o.min_frequency_hz = 2;
  o.max_frequency_hz = 400;
  const FrfEstimate e = estimate_frf_run(h, o);
  const FrfSet& f = e.frf;
  const control::StateSpace c = accelerations(s, {2});
  const control::StateSpace d = control::discretize_zoh(c, 1 / fs);
  const double b_r = 2 * slowest_decay(c) / (2 * kPi);
  const double bias = std::pow(e.enbw_hz / b_r, 2) / 3;
  ASSERT_LT(bias, 0.02);  // the test is meaningful: the window resolves the modes
  const double n_d = e.averages / 2.0;
  for (Index l = 0; l < f.lines(); ++l) {
    const Eigen::MatrixXcd hx = discrete_frf(d, f.frequency_hz(l));
    for (Index out = 0; out < 3; ++out) {
      const double g2 = f.coherence(l, out);
      ASSERT_GT(g2, 0.9) << f.frequency_hz(l) << " Hz";
      const double tol = bias + 4 * std::sqrt((1 - g2) / g2 / (2 * n_d)) + 1e-4;
      ASSERT_LT(std::abs(f.data(l, out) - hx(out, 0)) / std::abs(hx(out, 0)), tol)
          << "output " << out << " at " << f.frequency_hz(l) << " Hz, coherence " << g2;
    }
  }
}

// Impact test, triggered records: a hammer pulse at the start of each record, noise on
// the force channel after it, a force window (with the response window's exponential) on
// the force and exp(-t/τ) on the responses. The windowed FRF is then exactly the FRF of
// the system with every pole moved by -1/τ: h[k] a^k, a = e^{-dt/τ}, i.e.
// D + C(zI - aA)⁻¹(aB) for the discrete model (the force window removes the noise, and is
// 1 where the pulse is).
TEST(SignalFrf, ImpactWithForceAndExponentialWindowsIsExactForShiftedPoles) {
  const double fs = 1024;
  const Index n = 2048, records = 5;
  const double tau = 0.2, width = 0.004;
  const control::StateSpace c = accelerations(chain3(8, 0), {2});  // lightly damped
  const control::StateSpace d = control::discretize_zoh(c, 1 / fs);
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g;
  Eigen::MatrixXd u = Eigen::MatrixXd::Zero(1, n * records), y(3, n * records);
  for (Index r = 0; r < records; ++r) {
    Eigen::MatrixXd ur = Eigen::MatrixXd::Zero(1, n);
    const double peak = 50 + 10 * double(r);
    for (Index i = 0; double(i) / fs < width; ++i)
      ur(0, i + 3) = peak * std::sin(kPi * double(i) / fs / width);
    y.middleCols(r * n, n) = simulate(d, ur);                 // each record from rest (triggered)
    for (Index i = 20; i < n; ++i) ur(0, i) += 0.5 * g(rng);  // hammer channel noise after the hit
    u.middleCols(r * n, n) = ur;
  }
  FrfOptions o;
  o.welch = {.segment_length = n,
             .overlap = 0,
             .window = {.type = WindowType::kExponential, .exponential_tau_s = tau}};
  o.reference_window = WindowOptions{.type = WindowType::kForce,
                                     .force_width_s = 0.010,
                                     .force_taper_s = 0.002,
                                     .exponential_tau_s = tau};
  o.min_frequency_hz = 1;
  o.max_frequency_hz = 300;
  const FrfSet f = estimate_frf(history_of(y, u, fs, "impact"), o);
  control::StateSpace shifted = d;
  const double a = std::exp(-1 / (fs * tau));
  shifted.A *= a;
  shifted.B *= a;
  // What is left of the windowed response at the record end: e^{-T/τ} (T = 2 s): 5e-5 of
  // the start; the tolerance allows 4× that relative to the largest FRF value.
  double peak = 0;
  for (Index l = 0; l < f.lines(); ++l)
    peak = std::max(peak, discrete_frf(shifted, f.frequency_hz(l)).norm());
  for (Index l = 0; l < f.lines(); ++l) {
    const Eigen::MatrixXcd hx = discrete_frf(shifted, f.frequency_hz(l));
    for (Index out = 0; out < 3; ++out)
      ASSERT_LT(std::abs(f.data(l, out) - hx(out, 0)), 1e-4 * std::abs(hx(out, 0)) + 2e-4 * peak)
          << "output " << out << " at " << f.frequency_hz(l) << " Hz";
  }
}

TEST(SignalFrf, ConversionsRoundTripAndZeroHertz) {
  FrfSet f;
  f.frequency_hz = Eigen::VectorXd::LinSpaced(5, 0, 40);
  f.outputs = {{1, 3}};
  f.inputs = {{2, 3}};
  f.type = FrfType::kReceptance;
  f.data = Eigen::MatrixXcd::Constant(5, 1, std::complex<double>(1e-6, -2e-6));
  const FrfSet acc = convert_frf(f, FrfType::kAccelerance);
  const FrfSet mob = convert_frf(f, FrfType::kMobility);
  const FrfSet back = convert_frf(acc, FrfType::kReceptance);
  for (Index l = 1; l < 5; ++l) {
    const double w = 2 * kPi * f.frequency_hz(l);
    EXPECT_LT(std::abs(acc.data(l, 0) - (-w * w) * f.data(l, 0)), 1e-15 * w * w);
    EXPECT_LT(std::abs(mob.data(l, 0) - std::complex<double>(0, w) * f.data(l, 0)), 1e-15 * w);
    EXPECT_LT(std::abs(back.data(l, 0) - f.data(l, 0)), 1e-18);
    EXPECT_LT(std::abs(convert_frf(mob, FrfType::kAccelerance).data(l, 0) - acc.data(l, 0)),
              1e-15 * w * w);
  }
  // 0 Hz: multiplication gives 0, division is defined as 0: nothing infinite or NaN.
  EXPECT_EQ(acc.data(0, 0), std::complex<double>(0));
  EXPECT_EQ(back.data(0, 0), std::complex<double>(0));
  EXPECT_TRUE(back.data.allFinite());
  EXPECT_EQ(back.type, FrfType::kReceptance);
  EXPECT_EQ(frf_conversion_factor(FrfType::kMobility, FrfType::kMobility, 0),
            std::complex<double>(1));
}

// A run estimated straight into receptance equals the accelerance estimate divided by -ω².
TEST(SignalFrf, RequestedTypeConvertsPerResponseKind) {
  const double fs = 512;
  const Index n = 1024;
  const control::StateSpace d = control::discretize_zoh(accelerations(chain3(40), {2}), 1 / fs);
  const Eigen::MatrixXd u = burst_forces(1, 4, n, 256, 3);
  io::TimeHistory h = history_of(simulate(d, u), u, fs);
  FrfOptions o;
  o.welch = {.segment_length = n, .overlap = 0, .window = {.type = WindowType::kRectangular}};
  const FrfSet acc = estimate_frf(h, o);
  o.frf_type = FrfType::kReceptance;
  const FrfSet rec = estimate_frf(h, o);
  EXPECT_EQ(rec.type, FrfType::kReceptance);
  const FrfSet back = convert_frf(rec, FrfType::kAccelerance);
  for (Index l = 1; l < acc.lines(); ++l)
    for (Index k = 0; k < 3; ++k)
      ASSERT_LT(std::abs(back.data(l, k) - acc.data(l, k)),
                1e-12 * std::abs(acc.data(l, k)) + 1e-15);
  // A velocity channel measures mobility; asking for accelerance multiplies it by jω.
  h.spec.channels[1].kind = data::ChannelKind::kVelocity;
  o.frf_type = FrfType::kAccelerance;
  const FrfSet mixed = estimate_frf(h, o);
  const Index l = 100;
  const double w = 2 * kPi * acc.frequency_hz(l);
  EXPECT_LT(std::abs(mixed.data(l, 1) - std::complex<double>(0, w) * acc.data(l, 1)),
            1e-9 * w * std::abs(acc.data(l, 1)));
  EXPECT_EQ(mixed.data(l, 0), acc.data(l, 0));
}

TEST(SignalFrf, BadInputIsNamed) {
  const double fs = 512;
  const Index n = 1024;
  const control::StateSpace d = control::discretize_zoh(accelerations(chain3(40), {2}), 1 / fs);
  const Eigen::MatrixXd u = burst_forces(1, 4, n, 256, 3);
  const Eigen::MatrixXd y = simulate(d, u);
  FrfOptions o;
  o.welch = {.segment_length = n, .overlap = 0, .window = {.type = WindowType::kRectangular}};

  // Two force channels carrying the same signal: S_ff is singular at every line.
  {
    Eigen::MatrixXd uu(2, u.cols());
    uu << u, u;
    const io::TimeHistory h = history_of(y, uu, fs, "r17");
    const std::string msg = modalab::test::error_message([&] { estimate_frf(h, o); });
    EXPECT_NE(msg.find("run r17"), std::string::npos) << msg;
    EXPECT_NE(msg.find("S_ff of reference channels 3, 4 is"), std::string::npos) << msg;
    EXPECT_NE(msg.find("at line 0 (0 Hz)"), std::string::npos) << msg;
    FrfOptions lenient = o;
    lenient.throw_if_ill_conditioned = false;
    const FrfEstimate e = estimate_frf_run(h, lenient);
    EXPECT_EQ(Index(e.ill_conditioned_lines.size()), e.frf.lines());
    EXPECT_LT(e.worst_reciprocal_condition, 1e-10);
    EXPECT_TRUE(e.frf.data.allFinite());
    // The pseudo-inverse splits the response between the two identical forces.
    const Eigen::MatrixXcd hx = discrete_frf(d, e.frf.frequency_hz(50));
    EXPECT_LT(std::abs(e.frf.data(50, e.frf.column(0, 0)) - 0.5 * hx(0, 0)),
              1e-4 * std::abs(hx(0, 0)));
    lenient.estimator = FrfEstimator::kH2;
    EXPECT_NE(modalab::test::error_message([&] { estimate_frf(h, lenient); }).find("square set"),
              std::string::npos);
  }
  const io::TimeHistory h = history_of(y, u, fs, "r17");
  // Too short.
  FrfOptions longer = o;
  longer.welch.segment_length = 8192;
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf(h, longer);
            }).find("run r17: WelchOptions::segment_length = 8192"),
            std::string::npos);
  // Band beyond Nyquist.
  FrfOptions band = o;
  band.max_frequency_hz = 900;
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf(h, band);
            }).find("FRF band 0-900 Hz exceeds Nyquist 256 Hz of run r17"),
            std::string::npos);
  band.max_frequency_hz = 10;
  band.min_frequency_hz = 20;
  EXPECT_NE(
      modalab::test::error_message([&] { estimate_frf(h, band); }).find("max_frequency_hz = 10"),
      std::string::npos);
  // NaN sample.
  io::TimeHistory bad = h;
  bad.samples[1][2000] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf(bad, o);
            }).find("channel 1: sample 2000 is nan"),
            std::string::npos);
  // No force channel.
  io::TimeHistory no_force = h;
  no_force.spec.channels[3].kind = data::ChannelKind::kAcceleration;
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf(no_force, o);
            }).find("run r17: no force channel"),
            std::string::npos);
  // A response that is not a motion.
  FrfOptions torque = o;
  torque.response_channels = {0, 3};
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf(h, torque);
            }).find("response channel 3 'force1' is a force channel"),
            std::string::npos);
  FrfOptions twice = o;
  twice.response_channels = {1, 1};
  EXPECT_NE(
      modalab::test::error_message([&] { estimate_frf(h, twice); }).find("lists channel 1 twice"),
      std::string::npos);
  FrfOptions cond = o;
  cond.min_reciprocal_condition = 0;
  EXPECT_NE(
      modalab::test::error_message([&] { cond.validate(); }).find("min_reciprocal_condition = 0"),
      std::string::npos);
  // Raw channels need both lists.
  EXPECT_NE(modalab::test::error_message([&] {
              estimate_frf_from_channels(h.samples, fs, o);
            }).find("reference_channels is empty"),
            std::string::npos);
}
