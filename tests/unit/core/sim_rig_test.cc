// The virtual test rigs: exact in time, deterministic, noise at the asked level.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include "core/sim/rig.h"

using namespace modalab::core;

TEST(Rig, BlockingDoesNotChangeTheSamples) {
  sim::RigOptions o;
  o.noise_percent = 3;
  auto a = sim::make_rig("lumped3", o), b = sim::make_rig("lumped3", o);
  std::vector<float> whole, part, joined;
  a->generate(1000, whole);
  const size_t nch = a->spec().channels.size();
  std::vector<std::vector<float>> per(nch);
  for (uint32_t n : {1u, 99u, 400u, 500u}) {
    b->generate(n, part);
    for (size_t c = 0; c < nch; ++c)
      per[c].insert(per[c].end(), part.begin() + c * n, part.begin() + (c + 1) * n);
  }
  for (size_t c = 0; c < nch; ++c)
    for (size_t i = 0; i < 1000; ++i) ASSERT_EQ(whole[c * 1000 + i], per[c][i]);
}

TEST(Rig, SingleDofImpactMatchesTheAnalyticResponse) {
  // 1 DOF: m x'' + c x' + k x = f, with f held constant over each sample (the rig's ZOH
  // contract). Superposing the closed-form step response S(t) of every force increment
  // gives x and v at each sample exactly; the acceleration channel must equal
  // (f - c v - k x) / m to float32 precision.
  const double m = 2, k = 8.0e4, c = 4.0, fs = 4096;
  const std::string file = ::testing::TempDir() + "/one_dof_rig.json";
  std::ofstream(file) << R"({"type": "lumped", "M": [[2]], "C": [[4]], "K": [[80000]],
      "excitation": "impact", "impact_peak": 3, "impact_width_s": 0.003, "impact_period_s": 100})";
  sim::RigOptions o;
  o.sample_rate_hz = fs;
  auto rig = sim::make_rig(file, o);
  ASSERT_EQ(rig->spec().channels.size(), 2u);
  std::vector<float> y;
  const uint32_t n = 2048;
  rig->generate(n, y);
  const double dt = 1 / fs, wn = std::sqrt(k / m), z = c / (2 * std::sqrt(k * m));
  const double wd = wn * std::sqrt(1 - z * z);
  auto S = [&](double t) {
    return (1 - std::exp(-z * wn * t) * (std::cos(wd * t) + z * wn / wd * std::sin(wd * t))) / k;
  };
  auto dS = [&](double t) { return std::exp(-z * wn * t) * wn * wn / wd * std::sin(wd * t) / k; };
  int hits = 0;
  double amax = 0;
  for (uint32_t i = 0; i < n; ++i) amax = std::max(amax, std::abs(double(y[i])));
  for (uint32_t i = 0; i < n; ++i) {
    double x = 0, v = 0, prev = 0;
    for (uint32_t j = 0; j < i; ++j) {
      const double f = y[n + j];  // the force channel, as the rig held it
      if (f != prev) {
        x += (f - prev) * S((i - j) * dt);
        v += (f - prev) * dS((i - j) * dt);
        prev = f;
      }
    }
    const double a = (double(y[n + i]) - c * v - k * x) / m;
    if (y[n + i] != 0) ++hits;
    ASSERT_NEAR(y[i], a, 2e-6 * amax) << "sample " << i;
  }
  EXPECT_GT(hits, 5);  // the hammer did hit, over several samples
  EXPECT_GT(amax, 1e-3);
}

TEST(Rig, FreeDecayIsAtRestUntilReleasedThenStartsFromTheStaticDeflection) {
  sim::RigOptions o;
  o.sample_rate_hz = 2048;
  auto rig = sim::make_rig("decay3", o);
  EXPECT_EQ(rig->spec().test_kind, "free_decay");
  std::vector<float> y;
  rig->generate(2048, y);  // channel-major: acc 1..3, force
  const int release = int(std::ceil(0.1 * 2048));
  // Held: the static deflection is an equilibrium, so the accelerations are zero (to float
  // rounding of the discretised model) and the force is the holding force.
  for (int i = 0; i < release - 1; ++i) {
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(y[c * 2048 + i], 0.0, 1e-6) << "sample " << i;
    ASSERT_FLOAT_EQ(y[3 * 2048 + i], 100.0f);
  }
  // Released: the first acceleration is -M⁻¹ K q0 = -M⁻¹ f (only the loaded mass 3, 1.5 kg).
  EXPECT_NEAR(y[2 * 2048 + release], -100.0 / 1.5, 0.5);
  EXPECT_NEAR(y[0 * 2048 + release], 0.0, 0.5);
  EXPECT_EQ(y[3 * 2048 + release], 0.0f);
  // It decays: the last 0.1 s is far below the first.
  double early = 0, late = 0;
  for (int i = 0; i < 204; ++i) {
    early = std::max(early, std::abs(double(y[2 * 2048 + release + i])));
    late = std::max(late, std::abs(double(y[2 * 2048 + 2047 - i])));
  }
  EXPECT_LT(late, 0.5 * early);
}

TEST(Rig, NoiseLevelIsThePercentAsked) {
  // Same seed with and without noise: the difference is the noise alone. Its RMS over
  // 200 s must be 10 % of the signal's RMS. The signal RMS of a lightly damped structure
  // estimated over T = 200 s has a relative error of about 1/sqrt(B T) with B the
  // half-power bandwidth of its modes (a few Hz here): ~3 %, hence the tolerance.
  sim::RigOptions clean, noisy;
  noisy.noise_percent = 10;
  auto a = sim::make_rig("lumped3", clean), b = sim::make_rig("lumped3", noisy);
  std::vector<float> ya, yb;
  const uint32_t n = 2048 * 200;
  a->generate(n, ya);
  b->generate(n, yb);
  for (size_t c = 0; c < a->spec().channels.size(); ++c) {
    double s2 = 0, e2 = 0;
    for (uint32_t i = 0; i < n; ++i) {
      s2 += double(ya[c * n + i]) * ya[c * n + i];
      const double e = double(yb[c * n + i]) - ya[c * n + i];
      e2 += e * e;
    }
    EXPECT_NEAR(std::sqrt(e2 / s2), 0.10, 0.004) << "channel " << c;
  }
}

TEST(Rig, TractionDriveEncodersAreQuantised) {
  sim::RigOptions o;
  o.sample_rate_hz = 5000;
  auto rig = sim::make_rig("traction-drive", o);
  const auto& spec = rig->spec();
  ASSERT_EQ(spec.channels.size(), 10u);
  std::vector<float> y;
  rig->generate(5000, y);
  for (const auto& ch : spec.channels) {
    if (ch.kind != data::ChannelKind::kEncoderAngle) continue;
    EXPECT_EQ(ch.counts_per_rev, 4096u);
    const double q = 2 * std::numbers::pi / ch.counts_per_rev;
    for (uint32_t i = 0; i < 5000; i += 97) {
      const double counts = y[ch.index * 5000 + i] / q;
      EXPECT_NEAR(counts, std::round(counts), 1e-3) << ch.name;
    }
  }
}

// The throughput rig's channels are what its help says: channel c is sin(2π(10 + c)t)
// + 0.5 sin(2π(100 + 3c)t) plus uniform noise within ±1e-3, the phase exact at every
// block's start (generated in blocks of any length, the same samples), for hours of run.
TEST(Rig, SyntheticChannelsAreTheirTwoSinesWithinTheNoise) {
  sim::RigOptions o;
  o.sample_rate_hz = 51200;
  auto rig = sim::make_rig("synthetic:8", o);
  std::vector<float> block;
  uint64_t k = 0;
  double worst = 0;
  for (uint32_t n : {1u, 511u, 51200u, 7u, 102400u}) {
    rig->generate(n, block);
    ASSERT_EQ(block.size(), 8u * n);
    for (uint32_t c = 0; c < 8; ++c)
      for (uint32_t i = 0; i < n; ++i) {
        const double t = double(k + i) / o.sample_rate_hz;
        const double exact = std::sin(2 * std::numbers::pi * (10.0 + c) * t) +
                             0.5 * std::sin(2 * std::numbers::pi * (100.0 + 3 * c) * t);
        worst = std::max(worst, std::abs(double(block[size_t(c) * n + i]) - exact));
      }
    k += n;
  }
  // The noise (1e-3), float rounding of values up to 1.5 (1e-7) and the rotation's
  // rounding over a block of 102 400 steps (~1e-11).
  EXPECT_LT(worst, 1e-3 + 1e-6);
  EXPECT_GT(worst, 0.5e-3);  // the noise is there
}

TEST(Rig, BadRigsAreNamed) {
  sim::RigOptions o;
  try {
    sim::make_rig("no-such-rig", o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no-such-rig"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("lumped3"), std::string::npos);  // lists the built-ins
  }
  const std::string file = ::testing::TempDir() + "/bad_rig.json";
  std::ofstream(file)
      << R"({"type": "lumped", "M": [[1, 0], [0, -1]], "C": [[0,0],[0,0]], "K": [[1,0],[0,1]]})";
  try {
    sim::make_rig(file, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("positive definite"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos);
  }
  o.sample_rate_hz = -1;
  EXPECT_THROW(sim::make_rig("lumped3", o), std::invalid_argument);
}
