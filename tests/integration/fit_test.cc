// Modal identification as a service: a simulated test streamed through acquire -> ingestd,
// fitted by modalab-modald on request from `modalab fit run:ID`, gives the same modes as the
// offline fit of the same samples (exported as UFF 58b), close to the rig's exact modes; bad
// requests get an error naming the problem and the service keeps serving.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>

#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "core/sim/rig.h"
#include "lab_fixture.h"
#include "storage/sqlite_store.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class FitService : public Lab {
 protected:
  void start_modald() {
    auto a = dds();
    a.insert(a.end(), {"--store", store(), "--log-level", "debug"});
    modald_.emplace(bin("modalab-modald"), a, path("modald.log"));
  }
  void TearDown() override {
    if (modald_) modald_->terminate();
    modald_.reset();
    Lab::TearDown();
  }
  json fit(const std::vector<std::string>& args, int expect_status = 0,
           std::string* text = nullptr) {
    auto a = dds();
    a.insert(a.end(), {"fit"});
    a.insert(a.end(), args.begin(), args.end());
    a.push_back("--json");
    std::string out;
    EXPECT_EQ(run("modalab", a, &out, std::chrono::seconds(240)), expect_status) << out;
    if (text) *text = out;
    const std::string line = last_json_line(out);
    return line.empty() ? json() : json::parse(line);
  }
  std::optional<services::ChildProcess> modald_;
};

// Natural frequencies (Hz) and damping ratios of the lumped3 chain, exact.
std::vector<std::pair<double, double>> exact_modes() {
  const auto sys = core::sim::lumped_chain(3).state_space();
  Eigen::EigenSolver<Eigen::MatrixXd> eig(sys.A);
  std::vector<std::pair<double, double>> out;
  for (int k = 0; k < eig.eigenvalues().size(); ++k) {
    const auto l = eig.eigenvalues()(k);
    if (l.imag() > 0)
      out.push_back({std::abs(l) / (2 * std::numbers::pi), -l.real() / std::abs(l)});
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST_F(FitService, RemoteFitOfAStreamedRunEqualsTheOfflineFitAndFindsTheRigsModes) {
  start_ingest();
  start_modald();
  auto acq = dds();
  acq.insert(acq.end(), {"simulate", "lumped3", "--run", "shaker1", "--seconds", "40", "--fs",
                         "1024", "--noise", "2", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", acq), 0);
  const json remote = fit({"run:shaker1", "--method", "polymax", "--band", "10:400"});
  ASSERT_TRUE(remote.contains("modes")) << remote.dump();
  EXPECT_EQ(remote["method"], "polymax");
  EXPECT_EQ(remote["run_id"], "shaker1");
  EXPECT_EQ(remote["result_id"], "fit-1");

  // The same samples, exported and fitted in this process.
  auto ex = dds();
  ex.insert(ex.end(), {"export", "shaker1", "--format", "uff58b", "-o", path("shaker1.uff")});
  ASSERT_EQ(run("modalab", ex), 0);
  const json offline = fit({path("shaker1.uff"), "--method", "polymax", "--band", "10:400",
                            "--uff55", path("shaker1-modes.uff")});
  ASSERT_EQ(offline["modes"].size(), remote["modes"].size());
  // --uff55 wrote the fitted modes as UFF 55: the same frequencies (E13.5: 6 digits), a
  // shape value for every fitted DOF (three per node in the file).
  {
    const auto written = core::modal::modal_model_from_uff(
        core::io::read_uff(path("shaker1-modes.uff")), path("shaker1-modes.uff"));
    ASSERT_EQ(written.modes.size(), offline["modes"].size());
    for (size_t k = 0; k < written.modes.size(); ++k) {
      const double f = offline["modes"][k]["frequency_hz"];
      EXPECT_NEAR(written.modes[k].frequency_hz, f, 1e-5 * f) << "mode " << k + 1;
      EXPECT_GE(written.modes[k].shape.size(),
                static_cast<Eigen::Index>(offline["modes"][k]["shape"].size()));
    }
  }
  for (size_t k = 0; k < offline["modes"].size(); ++k) {
    // Bit-identical samples and one algorithm: the same numbers to rounding. Not to the
    // last bit: FFTW_MEASURE picks the fastest FFT plan per process, and plans differ in
    // rounding (measured: 1e-13 relative in the damping ratio).
    const double f_off = offline["modes"][k]["frequency_hz"],
                 f_rem = remote["modes"][k]["frequency_hz"];
    const double z_off = offline["modes"][k]["damping_ratio"],
                 z_rem = remote["modes"][k]["damping_ratio"];
    EXPECT_NEAR(f_off, f_rem, 1e-9 * f_rem);
    EXPECT_NEAR(z_off, z_rem, 1e-9 * z_rem);
  }
  // Every mode of the rig in the band, and no other. With 2 % sensor noise, 40 s and the
  // Welch averages of H1, the frequencies are within 0.5 % and the damping within 10 %
  // (the project's acceptance for noisy data).
  const auto exact = exact_modes();
  ASSERT_EQ(remote["modes"].size(), exact.size()) << remote["modes"].dump();
  for (size_t k = 0; k < exact.size(); ++k) {
    const double f = remote["modes"][k]["frequency_hz"], z = remote["modes"][k]["damping_ratio"];
    EXPECT_NEAR(f, exact[k].first, 0.005 * exact[k].first) << "mode " << k + 1;
    EXPECT_NEAR(z, exact[k].second, 0.10 * exact[k].second) << "mode " << k + 1;
    EXPECT_GT(remote["modes"][k]["mpc"].get<double>(), 0.9);
  }
  // The service stored what it published (without the plot data).
  auto st = storage::open_sqlite_store(store(), {});
  const auto stored = st->find_result("fit-1");
  ASSERT_TRUE(stored.has_value());
  EXPECT_EQ(stored->source, "run:shaker1");
  EXPECT_EQ(json::parse(stored->json)["modes"].size(), exact.size());
}

// The peak resident memory (bytes) of a running process, VmHWM of /proc/PID/status.
uint64_t peak_rss_bytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  return 0;
}

// A run fitted by a modald that does not hold it (a store of its own): the samples come
// from the shard over DDS, one "read_run" range per piece, and every estimate streams, so
// what the fit adds to the service's memory is a piece (16 MB), the reader's history of
// chunks and the estimates, whatever the run's length. (Before, modald held the whole run,
// then the fit's copy of its window: twice the run.) The modes are the chain's.
TEST_F(FitService, ARunFarLargerThanTheServicesMemoryIsFittedPieceByPiece) {
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"--store", path("modald.db"), "--log-level", "debug"});
  modald_.emplace(bin("modalab-modald"), a, path("modald.log"));
  // lumped3 at 4096 Hz for 6400 s: 4 channels × 26.2 M samples × 4 bytes = 419 MB.
  const double seconds = 6400, fs = 4096;
  const uint64_t run_bytes = uint64_t(seconds * fs) * 4 * 4;
  auto acq = dds();
  acq.insert(acq.end(), {"simulate", "lumped3", "--run", "long", "--seconds", "6400", "--fs",
                         "4096", "--noise", "2", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", acq, nullptr, std::chrono::seconds(300)), 0);
  const uint64_t idle = peak_rss_bytes(modald_->pid());  // started seconds ago, idle since
  ASSERT_GT(idle, 0u);
  // A given segment (0.0625 Hz lines: 10 or more per half-power band of the chain's modes)
  // keeps it to two passes: the force's crest factor, then the FRFs.
  std::string text;
  const json r = fit({"run:long", "--method", "polymax", "--band", "10:400", "--segment", "65536",
                      "--timeout", "300"},
                     0, &text);
  ASSERT_TRUE(r.contains("modes")) << text;
  EXPECT_EQ(r["samples_used"].get<uint64_t>(), uint64_t(seconds * fs));
  const uint64_t peak = peak_rss_bytes(modald_->pid());
  std::printf("modald peak RSS: %.0f MB idle, %.0f MB after fitting a run of %.0f MB\n", idle / 1e6,
              peak / 1e6, run_bytes / 1e6);
  // Measured: +45 MB for runs of 118 MB and more (a 16 MB piece, up to 20 MB of chunks in
  // the reader's history, ~10 MB of spectra); a quarter of this run is twice that.
  EXPECT_LT(peak - idle, run_bytes / 4)
      << "modald's peak RSS grew from " << idle / 1e6 << " to " << peak / 1e6
      << " MB fitting a run of " << run_bytes / 1e6 << " MB";
  const auto exact = exact_modes();
  ASSERT_EQ(r["modes"].size(), exact.size()) << r["modes"].dump();
  for (size_t k = 0; k < exact.size(); ++k) {
    const double f = r["modes"][k]["frequency_hz"], z = r["modes"][k]["damping_ratio"];
    EXPECT_NEAR(f, exact[k].first, 0.005 * exact[k].first) << "mode " << k + 1;
    EXPECT_NEAR(z, exact[k].second, 0.10 * exact[k].second) << "mode " << k + 1;
  }
  // The samples crossed over DDS: the run is not in modald's store, its result is.
  auto st = storage::open_sqlite_store(path("modald.db"), {});
  EXPECT_FALSE(st->find_run("long").has_value());
  EXPECT_TRUE(st->find_result(r["result_id"].get<std::string>()).has_value());
}

TEST_F(FitService, BadRequestsNameTheProblemAndTheServiceKeepsServing) {
  start_ingest();
  start_modald();
  auto acq = dds();
  acq.insert(acq.end(),
             {"simulate", "lumped3", "--run", "amb1", "--seconds", "20", "--fs", "512", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", acq), 0);
  std::string text;
  // Above Nyquist: refused in the client already, exit 3, naming the limit.
  fit({"run:amb1", "--band", "10:300"}, 3, &text);
  EXPECT_NE(text.find("Nyquist 256"), std::string::npos) << text;
  // Unknown run: the service answers with an error naming it.
  fit({"run:nosuchrun", "--method", "ssi"}, 3, &text);
  EXPECT_NE(text.find("nosuchrun"), std::string::npos) << text;
  // Orders beyond what the data supports (40 block rows x 3 responses = 120 states).
  fit({"run:amb1", "--method", "ssi", "--order", "2:500"}, 3, &text);
  EXPECT_NE(text.find("500"), std::string::npos) << text;
  // Still serving: an output-only fit of the same run finds the three modes.
  const json ok = fit({"run:amb1", "--method", "ssi", "--band", "10:200"});
  ASSERT_TRUE(ok.contains("modes")) << ok.dump();
  EXPECT_EQ(ok["modes"].size(), 3u) << ok["modes"].dump();
}

}  // namespace
}  // namespace modalab::testing
