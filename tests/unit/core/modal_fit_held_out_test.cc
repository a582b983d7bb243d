// Held-out cases for the identification pipeline (issue 13): records generated here, by a
// modal-superposition generator written for this test (exact zero-order-hold response of
// each mode, closed form; not core/sim), that caught wrong answers once:
//  - ERA on responses only (a free decay from a UFF file, which cannot say test_kind);
//  - pLSCF damping biased by window leakage when the default segment resolves a sharp
//    mode with too few lines;
//  - SSI-COV selecting poles that only orders beyond the numerical rank produce.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "core/io/time_history.h"
#include "core/modal/fit.h"
#include "core/modal/ssi_cov.h"
#include "core/sim/rig.h"

namespace modal = modalab::core::modal;
namespace io = modalab::core::io;
namespace data = modalab::core::data;

namespace {

constexpr double kPi = std::numbers::pi;

struct TrueMode {
  double f_hz, zeta;
  std::vector<double> shape;  // at each response DOF; the force acts at DOF 0's node
};

// One mode x'' + 2ζω x' + ω² x = φ_in f, sampled every T with f held over each sample
// (zero-order hold): x[k+1] = Φ x[k] + Γ f[k], the closed form of e^{AT} for ζ < 1.
struct ModeZoh {
  double p11, p12, p21, p22, g1, g2;
  ModeZoh(double w, double z, double T) {
    const double s = z * w, wd = w * std::sqrt(1 - z * z), e = std::exp(-s * T);
    const double c = std::cos(wd * T), sn = std::sin(wd * T);
    p11 = e * (c + s / wd * sn);
    p12 = e * sn / wd;
    p21 = -e * w * w / wd * sn;
    p22 = e * (c - s / wd * sn);
    // Γ = A⁻¹ (Φ - I) B with A = [0 1; -ω² -2ζω], B = [0; 1].
    g1 = (1 - p11) / (w * w);
    g2 = -p21 / (w * w);
  }
};

io::TimeHistory make_history(double fs, const std::vector<TrueMode>& modes, bool with_force) {
  io::TimeHistory h;
  h.spec.run_id = "held-out";
  h.spec.rig = "modal superposition (test generator)";
  const size_t outputs = modes[0].shape.size();
  for (size_t o = 0; o < outputs + (with_force ? 1 : 0); ++o) {
    data::ChannelSpec c;
    c.index = uint32_t(o);
    const bool force = o == outputs;
    c.name = force ? "force" : "acc" + std::to_string(o + 1);
    c.kind = force ? data::ChannelKind::kForce : data::ChannelKind::kAcceleration;
    c.node = force ? 1 : int(o + 1);
    c.direction = 3;
    c.unit = force ? "N" : "m/s^2";
    c.sample_rate_hz = fs;
    h.spec.channels.push_back(c);
  }
  return h;
}

// What a channel records: the signal plus Gaussian sensor noise of `noise` × its RMS,
// as float32.
std::vector<float> sensor_samples(const std::vector<double>& s, double noise, std::mt19937_64& rng,
                                  std::normal_distribution<double>& g) {
  double rms = 0;
  for (double v : s) rms += v * v;
  rms = std::sqrt(rms / double(s.size()));
  std::vector<float> out(s.size());
  for (size_t i = 0; i < s.size(); ++i) out[i] = float(s[i] + noise * rms * g(rng));
  return out;
}

// Shaker random: white force (held per sample) into DOF 0, accelerations at every DOF,
// `noise` (fraction of RMS) Gaussian sensor noise on every channel, float32 samples.
io::TimeHistory shaker_random(double fs, double seconds, const std::vector<TrueMode>& modes,
                              double noise, unsigned seed) {
  io::TimeHistory h = make_history(fs, modes, true);
  const long n = std::lround(seconds * fs);
  const size_t outputs = modes[0].shape.size();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::vector<double> force(static_cast<size_t>(n));
  for (double& v : force) v = g(rng);
  std::vector<std::vector<double>> acc(outputs, std::vector<double>(size_t(n), 0));
  for (const TrueMode& m : modes) {
    const double w = 2 * kPi * m.f_hz;
    const ModeZoh z(w, m.zeta, 1 / fs);
    double x = 0, v = 0;
    for (long k = 0; k < n; ++k) {
      const double f = m.shape[0] * force[size_t(k)];
      const double a = f - 2 * m.zeta * w * v - w * w * x;  // modal acceleration at sample k
      for (size_t o = 0; o < outputs; ++o) acc[o][size_t(k)] += m.shape[o] * a;
      const double x1 = z.p11 * x + z.p12 * v + z.g1 * f, v1 = z.p21 * x + z.p22 * v + z.g2 * f;
      x = x1, v = v1;
    }
  }
  for (size_t o = 0; o < outputs; ++o) h.samples.push_back(sensor_samples(acc[o], noise, rng, g));
  h.samples.push_back(sensor_samples(force, noise, rng, g));
  return h;
}

// A free decay: each mode released from rest at a displacement, accelerations only.
io::TimeHistory free_decay(double fs, double seconds, const std::vector<TrueMode>& modes,
                           double noise) {
  io::TimeHistory h = make_history(fs, modes, false);
  const long n = std::lround(seconds * fs);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 1);
  for (size_t o = 0; o < modes[0].shape.size(); ++o) {
    std::vector<double> s(size_t(n), 0);
    for (const TrueMode& m : modes) {
      const double w = 2 * kPi * m.f_hz, sg = m.zeta * w, wd = w * std::sqrt(1 - m.zeta * m.zeta);
      for (long k = 0; k < n; ++k) {
        const double t = double(k) / fs;
        // x = e^{-σt}(cos ωd t + σ/ωd sin ωd t) (x(0) = 1, v(0) = 0); a = -2σ v - ω² x.
        const double e = std::exp(-sg * t), c = std::cos(wd * t), sn = std::sin(wd * t);
        const double x = e * (c + sg / wd * sn), v = -e * w * w / wd * sn;
        s[size_t(k)] += m.shape[o] * (-2 * sg * v - w * w * x) * 1e-3 / m.f_hz;
      }
    }
    h.samples.push_back(sensor_samples(s, noise, rng, g));
  }
  return h;
}

// Six well separated modes, ζ 0.6-1.1 %, seen at three DOFs (a shaker test of a panel).
std::vector<TrueMode> six_modes() {
  return {{27.3, 0.006, {1.0, 0.8, 0.5}},   {61.8, 0.008, {0.9, -0.4, -1.0}},
          {104.5, 0.007, {0.7, -0.9, 0.6}}, {158.2, 0.011, {0.8, 0.3, -0.7}},
          {213.7, 0.009, {0.6, -0.8, 0.9}}, {287.4, 0.010, {0.5, 0.7, 0.4}}};
}

// The modes of `r` against the true ones, one for one in frequency order.
void expect_modes(const modal::FitResult& r, const std::vector<TrueMode>& truth, double f_tol,
                  double z_tol, const std::string& what) {
  ASSERT_EQ(r.model.modes.size(), truth.size()) << what;
  for (size_t k = 0; k < truth.size(); ++k) {
    EXPECT_NEAR(r.model.modes[k].frequency_hz, truth[k].f_hz, f_tol * truth[k].f_hz)
        << what << " mode " << k + 1;
    EXPECT_NEAR(r.model.modes[k].damping_ratio, truth[k].zeta, z_tol * truth[k].zeta)
        << what << " mode " << k + 1;
  }
}

// Finding 4. 120 s at 1024 Hz: the default segment (8192 samples, 0.125 Hz lines) puts
// only 2.6 lines across the first mode's half-power band (0.33 Hz) and Hann leakage
// raised every damping by 6.6-9.3 %. The automatic segment must re-estimate on a grid
// fine enough (>= kMinHalfPowerLines), and report the resolution per mode.
// Tolerance: damping within 3 % of the truth: the leakage bias at >= 8 lines is below
// 1 %, and 6 averages of H1 scatter the first mode's ζ by about 0.8 % (measured with this
// generator over 10 seeds: 8192 samples +7.6..10.1 %; automatic, 24832-25344 samples,
// mean +0.4 %, worst +1.9 %); frequency within 0.1 %.
TEST(FitHeldOut, PolymaxDampingIsNotBiasedByLeakageOnShakerRandom) {
  const auto modes = six_modes();
  for (unsigned seed : {1u, 2u}) {
    const io::TimeHistory h = shaker_random(1024, 120, modes, 0.01, seed);
    modal::FitOptions o;
    o.band_hz = {10, 400};
    const modal::FitResult r = modal::fit_modes(h, o, "shaker");
    const std::string what = "seed " + std::to_string(seed);
    expect_modes(r, modes, 1e-3, 0.03, what);
    EXPECT_GT(r.segment_length, 8192) << what << ": " << r.segment_reason;
    EXPECT_NE(r.segment_reason.find("lengthened from 8192"), std::string::npos) << r.segment_reason;
    // The resolution behind every damping figure, in the JSON, and no leakage warning.
    const nlohmann::json j = modal::fit_result_json(r);
    for (const auto& m : j["modes"])
      EXPECT_GE(m["half_power_lines"].get<double>(), modal::kMinHalfPowerLines);
    EXPECT_DOUBLE_EQ(j["segment"]["frequency_resolution_hz"].get<double>(),
                     1024.0 / double(r.segment_length));
    for (const auto& w : r.warnings) EXPECT_EQ(w.find("leakage"), std::string::npos) << w;
  }
}

// The same data with a segment given too short: the fit keeps it (the user's choice) but
// warns that the damping rests on too few lines, naming the mode and the record needed.
TEST(FitHeldOut, PolymaxWarnsWhenAGivenSegmentIsTooCoarseForTheDamping) {
  const auto modes = six_modes();
  const io::TimeHistory h = shaker_random(1024, 120, modes, 0.01, 1);
  modal::FitOptions o;
  o.band_hz = {10, 400};
  o.segment_length = 4096;  // 0.25 Hz lines: 1.3 across the first mode's half-power band
  const modal::FitResult r = modal::fit_modes(h, o, "shaker");
  EXPECT_EQ(r.segment_length, 4096);
  EXPECT_EQ(r.segment_reason, "given");
  bool warned = false;
  for (const auto& w : r.warnings)
    warned |= w.find("mode at 27.") != std::string::npos &&
              w.find("window leakage biases it high") != std::string::npos &&
              w.find("--segment") != std::string::npos;
  EXPECT_TRUE(warned) << ::testing::PrintToString(r.warnings);
  // The bias the check is about: the first mode's damping comes out high.
  ASSERT_FALSE(r.model.modes.empty());
  EXPECT_GT(r.model.modes[0].damping_ratio, 1.05 * modes[0].zeta);
}

// Finding 2. ERA on accelerations of a free decay without a force channel, as a UFF file
// brings them (test kind unknown, "replay"): fitted as a free decay, with a remark; a
// random test without force is still refused, naming --test-kind. Tolerances: 0.1 % in
// frequency and 3 % in damping (0.5 % noise on a 3 s decay).
TEST(FitHeldOut, EraOnResponsesOnlyIsAFreeDecay) {
  const std::vector<TrueMode> modes{
      {18.4, 0.012, {1.0, 0.6}}, {47.9, 0.009, {0.7, -0.9}}, {83.1, 0.015, {0.5, 0.8}}};
  io::TimeHistory h = free_decay(512, 3, modes, 0.005);
  h.spec.test_kind = "replay";
  modal::FitOptions o;
  o.method = modal::FitMethod::kEra;
  o.band_hz = {5, 200};
  const modal::FitResult r = modal::fit_modes(h, o, "decay");
  expect_modes(r, modes, 1e-3, 0.03, "replay");
  bool remark = false;
  for (const auto& w : r.warnings) remark |= w.find("fitted as a free decay") != std::string::npos;
  EXPECT_TRUE(remark) << ::testing::PrintToString(r.warnings);
  // Said explicitly: the same fit, no remark.
  o.test_kind = "free_decay";
  const modal::FitResult said = modal::fit_modes(h, o, "decay");
  expect_modes(said, modes, 1e-3, 0.03, "free_decay");
  for (const auto& w : said.warnings)
    EXPECT_EQ(w.find("fitted as a free decay"), std::string::npos) << w;
  // A random test has no release: refused, pointing at ssi and --test-kind.
  o.test_kind = "random";
  try {
    modal::fit_modes(h, o, "decay");
    ADD_FAILURE() << "a random test without force was fitted by era";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--test-kind free_decay"), std::string::npos) << e.what();
  }
  o.test_kind = "hammer";
  try {
    modal::fit_modes(h, o, "decay");
    ADD_FAILURE() << "an unknown test kind was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "test kind 'hammer' is not a test kind (random, impact, free_decay"),
              std::string::npos)
        << e.what();
  }
}

// Finding 5. SSI-COV on a record without measurement noise (float32 round-off only): the
// Toeplitz matrix's numerical rank is far below the orders swept, and poles that only
// the orders beyond it produce (MPC >= 0.98, "stable", at 268-758 Hz) were selected as
// modes. Exactly the rig's three modes must come out, the rest shown as rejected by rank.
TEST(FitHeldOut, SsiSelectsNoPoleThatOnlyOrdersBeyondTheNumericalRankProduce) {
  modalab::core::sim::RigOptions ro;
  ro.sample_rate_hz = 2048;
  ro.noise_percent = 0;
  const io::TimeHistory h =
      modalab::core::sim::record_time_history(*modalab::core::sim::make_rig("lumped3", ro), 20);
  modal::FitOptions o;
  o.method = modal::FitMethod::kSsiCov;
  // The trap is there: the same sweep selected without the rank limit keeps 8 "modes".
  {
    std::vector<int> responses;
    for (size_t c = 0; c < h.spec.channels.size(); ++c)
      if (h.spec.channels[c].kind != data::ChannelKind::kForce) responses.push_back(int(c));
    Eigen::MatrixXf y(Eigen::Index(h.sample_count()), Eigen::Index(responses.size()));
    for (size_t j = 0; j < responses.size(); ++j)
      for (size_t i = 0; i < h.sample_count(); ++i)
        y(Eigen::Index(i), Eigen::Index(j)) = h.samples[size_t(responses[j])][i];
    modal::SsiCovOptions so;
    so.block_rows = 40;
    so.max_order = 80;
    const modal::SsiCovResult sr = modal::ssi_cov(y, 2048, so);
    ASSERT_LT(sr.numerical_rank, so.max_order);
    modal::StabilizationOptions st = o.stabilization;
    st.band_max_hz = 0.4 * 2048;
    EXPECT_GT(modal::select_modes(sr.sweep, st, o.selection, 2048).model.modes.size(), 3u);
  }
  const modal::FitResult r = modal::fit_modes(h, o, "clean");
  ASSERT_EQ(r.model.modes.size(), 3u) << nlohmann::json(modal::fit_result_json(r)["modes"]).dump();
  const double exact[3] = {39.5, 121.9, 177.6};  // the chain's modes (issue 13), to 0.1 Hz
  for (int k = 0; k < 3; ++k)
    EXPECT_NEAR(r.model.modes[size_t(k)].frequency_hz, exact[k], 0.1) << k;
  int beyond = 0, rank_rejected = 0;
  for (const auto& p : r.diagram.poles) {
    if (p.rejected_by == "rank") ++rank_rejected;
    if (p.selected && p.rejected_by == "rank") ++beyond;
  }
  EXPECT_EQ(beyond, 0);
  EXPECT_GT(rank_rejected, 0) << "the sweep was expected to go beyond the numerical rank";
}

}  // namespace
