// The identification pipeline (core/modal/fit.h) on simulated tests of the lumped3 chain,
// whose exact modes are the eigenvalues of its state matrix: each method on the data it is
// meant for, the UFF 55 round trip of the result, and the bad requests it must refuse.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/io/sample_source.h"
#include "core/io/uff.h"
#include "core/modal/fit.h"
#include "core/modal/uff_modes.h"
#include "core/sim/rig.h"
#include "tests/support/error_message.h"

namespace modal = modalab::core::modal;
namespace sim = modalab::core::sim;
namespace io = modalab::core::io;

namespace {

io::TimeHistory simulate(const std::string& rig, double seconds, double fs, double noise) {
  sim::RigOptions o;
  o.sample_rate_hz = fs;
  o.noise_percent = noise;
  return sim::record_time_history(*sim::make_rig(rig, o), seconds);
}

struct Exact {
  double f, zeta;
};
std::vector<Exact> exact_modes() {
  Eigen::EigenSolver<Eigen::MatrixXd> eig(sim::lumped_chain(3).state_space().A);
  std::vector<Exact> out;
  for (int k = 0; k < eig.eigenvalues().size(); ++k)
    if (eig.eigenvalues()(k).imag() > 0)
      out.push_back({modal::natural_frequency_hz(eig.eigenvalues()(k)),
                     modal::damping_ratio(eig.eigenvalues()(k))});
  std::sort(out.begin(), out.end(), [](auto& a, auto& b) { return a.f < b.f; });
  return out;
}

// Tolerances: the project's acceptance for noisy data (frequency 0.5 %, damping 10 %), and
// for the noise-free free decay the noise-free acceptance (0.01 %, 0.5 %).
void expect_modes(const modal::FitResult& r, double f_tol, double z_tol) {
  const auto exact = exact_modes();
  ASSERT_EQ(r.model.modes.size(), exact.size());
  for (size_t k = 0; k < exact.size(); ++k) {
    EXPECT_NEAR(r.model.modes[k].frequency_hz, exact[k].f, f_tol * exact[k].f) << "mode " << k + 1;
    EXPECT_NEAR(r.model.modes[k].damping_ratio, exact[k].zeta, z_tol * exact[k].zeta)
        << "mode " << k + 1;
  }
}

TEST(FitModes, EraOnANoiseFreeFreeDecayIsExact) {
  modal::FitOptions o;
  o.method = modal::FitMethod::kEra;
  o.band_hz = {10, 400};
  const auto r = modal::fit_modes(simulate("decay3", 4, 2048, 0), o, "decay");
  expect_modes(r, 1e-4, 5e-3);
  for (const auto& m : r.model.modes) EXPECT_GT(m.mpc, 0.99);
}

TEST(FitModes, PolymaxOnAnImpactTestUsesOneSegmentPerHit) {
  modal::FitOptions o;
  o.band_hz = {10, 400};
  const auto r = modal::fit_modes(simulate("impact3", 20, 2048, 1), o, "hammer");
  EXPECT_EQ(r.averages, 9);  // hits every 2 s from 0.1 s: 10 hits, the last one cut short
  expect_modes(r, 0.005, 0.10);
  ASSERT_TRUE(r.synthesized.has_value());
  EXPECT_LT(r.fit_error_percent, 10);
  // The driving point (force and response at node 3, +Z) scales the shapes to unit modal mass.
  for (const auto& m : r.model.modes) EXPECT_TRUE(m.mass_normalised);
}

TEST(FitModes, SsiOnRandomResponsesAndTheUff55RoundTrip) {
  modal::FitOptions o;
  o.method = modal::FitMethod::kSsiCov;
  o.band_hz = {10, 400};
  const auto r = modal::fit_modes(simulate("lumped3", 60, 1024, 2), o, "ambient");
  expect_modes(r, 0.005, 0.10);
  // Stored as UFF 55 and read back: the same modes.
  const std::string file = ::testing::TempDir() + "/fit_modes.uff";
  io::write_uff(file, modal::uff_from_modal_model(r.model, {}));
  const modal::ModalModel back = modal::modal_model_from_uff(io::read_uff(file), file);
  ASSERT_EQ(back.modes.size(), r.model.modes.size());
  // UFF 55 stores X, Y, Z per node: pick the measured +Z components back out.
  std::vector<Eigen::Index> rows;
  for (const auto& d : r.model.dofs)
    rows.push_back(std::find(back.dofs.begin(), back.dofs.end(), d) - back.dofs.begin());
  for (size_t k = 0; k < back.modes.size(); ++k) {
    EXPECT_NEAR(back.modes[k].frequency_hz, r.model.modes[k].frequency_hz,
                1e-5 * r.model.modes[k].frequency_hz);
    Eigen::VectorXcd z(Eigen::Index(rows.size()));
    for (size_t i = 0; i < rows.size(); ++i) {
      ASSERT_LT(rows[i], Eigen::Index(back.dofs.size()));
      z(Eigen::Index(i)) = back.modes[k].shape(rows[i]);
    }
    EXPECT_GT(modal::mac(z, r.model.modes[k].shape), 0.999);
  }
  const nlohmann::json j = modal::fit_result_json(r);
  EXPECT_EQ(j["method"], "ssi");
  EXPECT_EQ(j["modes"].size(), 3u);
  EXPECT_EQ(j["modes"][0]["shape"].size(), 3u);
}

// A source that counts what a fit reads: the most samples it held at once, and how often
// it read the run (in samples per channel).
class CountingSource : public io::TimeHistorySource {
 public:
  CountingSource(const io::TimeHistory& h, uint64_t piece_bytes)
      : io::TimeHistorySource(h, piece_bytes) {}
  void read(uint64_t first, uint64_t count, std::span<const int> channels,
            std::vector<std::vector<float>>& out) override {
    io::TimeHistorySource::read(first, count, channels, out);
    largest_bytes = std::max(largest_bytes, count * channels.size() * sizeof(float));
    samples_read += count * channels.size();
  }
  uint64_t largest_bytes = 0, samples_read = 0;
};

// Every method fits a run streamed in small pieces as it fits the run in memory (16 MB
// pieces, one here): the estimates do not depend on the cut, and no read holds more than a
// piece, or a free decay's window for ERA (first_sample + 5 × 40 + 2 = 203 samples).
TEST(FitModes, EveryMethodFitsARunStreamedInSmallPiecesAsTheRunInMemory) {
  struct Case {
    std::string rig;
    modal::FitMethod method;
    double seconds, fs, noise;
  };
  for (const Case& c : {Case{"lumped3", modal::FitMethod::kPolymax, 40, 1024, 2},
                        Case{"impact3", modal::FitMethod::kPolymax, 20, 2048, 1},
                        Case{"lumped3", modal::FitMethod::kSsiCov, 60, 1024, 2},
                        Case{"lumped3", modal::FitMethod::kEra, 40, 1024, 2},
                        Case{"decay3", modal::FitMethod::kEra, 4, 2048, 0}}) {
    SCOPED_TRACE(c.rig + " " + modal::to_string(c.method));
    const io::TimeHistory h = simulate(c.rig, c.seconds, c.fs, c.noise);
    modal::FitOptions o;
    o.method = c.method;
    o.band_hz = {10, 400};
    const auto memory = modal::fit_modes(h, o, "r");
    const uint64_t piece_bytes = 4096;  // 256 samples of 4 channels
    CountingSource source(h, piece_bytes);
    const auto streamed = modal::fit_modes(source, o, "r");
    ASSERT_EQ(streamed.model.modes.size(), memory.model.modes.size());
    ASSERT_FALSE(memory.model.modes.empty());
    for (size_t k = 0; k < memory.model.modes.size(); ++k) {
      // SSI's correlations are summed in another order (and its means removed after the
      // sums): rounding of 1e-16 relative moves a pole by far less than 1e-9.
      EXPECT_NEAR(streamed.model.modes[k].frequency_hz, memory.model.modes[k].frequency_hz,
                  1e-9 * memory.model.modes[k].frequency_hz);
      EXPECT_NEAR(streamed.model.modes[k].damping_ratio, memory.model.modes[k].damping_ratio,
                  1e-7 * memory.model.modes[k].damping_ratio);
    }
    EXPECT_EQ(streamed.averages, memory.averages);
    EXPECT_EQ(streamed.segment_length, memory.segment_length);
    EXPECT_LE(source.largest_bytes, std::max<uint64_t>(piece_bytes, 203 * 3 * 4));
    EXPECT_GE(source.samples_read, h.sample_count());  // the run was read, in pieces
  }
}

TEST(FitFrfs, PolymaxOnExactFrfsRecoversTheModesAndRefusesOtherMethods) {
  // The exact accelerance FRFs of the chain, H = C (jωI - A)⁻¹ B + D, 0.25 Hz grid to 250 Hz.
  const auto sys = sim::lumped_chain(3).state_space();
  modalab::core::signal::FrfSet f;
  const int lines = 1001;
  f.frequency_hz = Eigen::VectorXd::LinSpaced(lines, 0, 250);
  for (int o = 0; o < 3; ++o) f.outputs.push_back({o + 1, 3});
  f.inputs.push_back({3, 3});
  f.data.resize(lines, 3);
  const Eigen::Index n = sys.A.rows();
  for (int k = 0; k < lines; ++k) {
    const std::complex<double> jw(0, 2 * std::numbers::pi * f.frequency_hz(k));
    const Eigen::MatrixXcd M =
        jw * Eigen::MatrixXcd::Identity(n, n) - sys.A.cast<std::complex<double>>();
    const Eigen::VectorXcd x = M.partialPivLu().solve(sys.B.col(0).cast<std::complex<double>>());
    for (int o = 0; o < 3; ++o)
      f.data(k, o) = (sys.C.row(o).cast<std::complex<double>>() * x)(0) + sys.D(o, 0);
  }
  modal::FitOptions o;
  o.band_hz = {10, 240};
  const auto r = modal::fit_frfs(f, o, "exact.uff");
  // Noise-free FRFs: the noise-free acceptance (0.01 %, 0.5 %).
  expect_modes(r, 1e-4, 5e-3);
  EXPECT_LT(r.fit_error_percent, 1.0);
  o.method = modal::FitMethod::kSsiCov;
  EXPECT_THROW(modal::fit_frfs(f, o, "exact.uff"), std::invalid_argument);
  o.method = modal::FitMethod::kPolymax;
  o.band_hz = {10, 400};
  try {
    modal::fit_frfs(f, o, "exact.uff");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("outside the FRFs' 0-250 Hz of exact.uff"),
              std::string::npos)
        << e.what();
  }
}

TEST(FitModes, PolymaxOnShakerRandomWithFivePercentNoiseMeetsTheNoisyAcceptance) {
  // 5 % sensor noise on every channel (force included), 60 s at 1024 Hz: H1 over 29
  // averages of 4096-sample Hann segments (0.25 Hz lines against half-power bands >= 1.4 Hz).
  modal::FitOptions o;
  o.band_hz = {10, 400};
  const auto r = modal::fit_modes(simulate("lumped3", 60, 1024, 5), o, "shaker");
  expect_modes(r, 0.005, 0.10);
  // Shapes against the exact complex mode shapes (displacement part of A's eigenvectors;
  // accelerance shapes are proportional to them).
  Eigen::EigenSolver<Eigen::MatrixXd> eig(sim::lumped_chain(3).state_space().A);
  std::vector<std::pair<double, Eigen::VectorXcd>> exact;
  for (int k = 0; k < eig.eigenvalues().size(); ++k)
    if (eig.eigenvalues()(k).imag() > 0)
      exact.push_back({eig.eigenvalues()(k).imag(), eig.eigenvectors().col(k).head(3)});
  std::sort(exact.begin(), exact.end(), [](auto& a, auto& b) { return a.first < b.first; });
  ASSERT_EQ(r.model.modes.size(), exact.size());
  for (size_t k = 0; k < exact.size(); ++k)
    EXPECT_GT(modal::mac(r.model.modes[k].shape, exact[k].second), 0.98) << "mode " << k + 1;
}

TEST(FitModes, BadRequestsAreRefusedNamingTheProblem) {
  const auto h = simulate("lumped3", 4, 512, 0);
  auto message = [&](modal::FitOptions o, io::TimeHistory data) {
    return modalab::test::error_message([&] { modal::fit_modes(data, o, "r17"); });
  };
  modal::FitOptions o;
  o.band_hz = {10, 300};
  EXPECT_NE(message(o, h).find("exceeds Nyquist 256 Hz of run r17"), std::string::npos)
      << message(o, h);
  o.band_hz = {0, 0};
  o.segment_length = 1024;  // 2048 samples: fewer than 4 averages
  EXPECT_NE(message(o, h).find("too few"), std::string::npos) << message(o, h);
  o.segment_length = 0;
  io::TimeHistory no_force = h;
  no_force.spec.channels.pop_back();
  no_force.samples.pop_back();
  EXPECT_NE(message(o, no_force).find("needs a force channel"), std::string::npos);
  io::TimeHistory nan = h;
  nan.samples[1][100] = NAN;
  EXPECT_NE(message(o, nan).find("non-finite sample at 100"), std::string::npos);
  o.channels = {7};
  EXPECT_NE(message(o, h).find("channel 7 does not exist"), std::string::npos);
  io::TimeHistory zero_force = h;  // a force channel that never excites: singular G_ff
  std::fill(zero_force.samples.back().begin(), zero_force.samples.back().end(), 0.0f);
  o.channels.clear();
  EXPECT_NE(message(o, zero_force), "no exception");
  EXPECT_THROW(modal::fit_method_from_string("lscf2"), std::invalid_argument);
}

// The fit request body as modalab-modald reads it and `modalab fit` writes it: every key
// lands in its field, an absent key leaves the default, and a bad one is named.
TEST(FitOptionsFromJson, EveryKeyLandsInItsFieldAndAbsentKeysKeepTheDefaults) {
  const nlohmann::json body = {
      {"run_id", "r17"},  // not an option: ignored here
      {"method", "era"},        {"band_hz", {5, 180}}, {"orders", {4, 60}},
      {"channels", {0, 2}},     {"start_s", 0.5},      {"duration_s", 3},
      {"segment_length", 2048}, {"block_rows", 30},    {"frequencies_hz", {12.5, 40}},
      {"test_kind", "impact"}};
  const modal::FitOptions o = modal::fit_options_from_json(body);
  EXPECT_EQ(o.method, modal::FitMethod::kEra);
  EXPECT_EQ(o.band_hz[0], 5);
  EXPECT_EQ(o.band_hz[1], 180);
  EXPECT_EQ(o.min_order, 4);
  EXPECT_EQ(o.max_order, 60);
  EXPECT_EQ(o.channels, (std::vector<int>{0, 2}));
  EXPECT_EQ(o.start_s, 0.5);
  EXPECT_EQ(o.duration_s, 3);
  EXPECT_EQ(o.segment_length, 2048);
  EXPECT_EQ(o.block_rows, 30);
  EXPECT_EQ(o.frequencies_hz, (std::vector<double>{12.5, 40}));
  EXPECT_EQ(o.test_kind, "impact");

  const modal::FitOptions defaults;
  const modal::FitOptions empty = modal::fit_options_from_json(nlohmann::json::object());
  EXPECT_EQ(empty.method, modal::FitMethod::kPolymax);
  EXPECT_EQ(empty.band_hz, defaults.band_hz);
  EXPECT_EQ(empty.min_order, defaults.min_order);
  EXPECT_EQ(empty.max_order, defaults.max_order);
  EXPECT_TRUE(empty.channels.empty());
  EXPECT_EQ(empty.segment_length, defaults.segment_length);
  EXPECT_EQ(empty.test_kind, "");
  // null is "not given" (a client that writes every key).
  EXPECT_EQ(modal::fit_options_from_json({{"block_rows", nullptr}}).block_rows, 0);
}

TEST(FitOptionsFromJson, BadBodiesAreRefusedNamingTheKeyAndValue) {
  auto error = [](const nlohmann::json& body) {
    return modalab::test::error_message([&] { modal::fit_options_from_json(body); });
  };
  EXPECT_EQ(error({{"segment_length", "big"}}),
            "fit request: 'segment_length' has the wrong type (\"big\")");
  EXPECT_EQ(error({{"band_hz", {1, 2, 3}}}), "fit request: 'band_hz' must be [F1, F2]");
  EXPECT_EQ(error({{"orders", {10}}}), "fit request: 'orders' must be [N1, N2]");
  EXPECT_NE(error({{"method", "lscf2"}}).find("lscf2"), std::string::npos)
      << error({{"method", "lscf2"}});
  EXPECT_NE(error({{"test_kind", "earthquake"}}).find("earthquake"), std::string::npos)
      << error({{"test_kind", "earthquake"}});
  EXPECT_EQ(error(nlohmann::json::array()), "fit request: the body is not a JSON object");
}

TEST(FitResultJson, NamesTheRunWhenGivenOne) {
  const modal::FitResult r =
      modal::fit_modes(simulate("lumped3", 8, 512, 0), modal::FitOptions{}, "r17");
  EXPECT_EQ(modal::fit_result_json(r, false, "r17")["run_id"], "r17");
  EXPECT_FALSE(modal::fit_result_json(r).contains("run_id"));
}

}  // namespace
