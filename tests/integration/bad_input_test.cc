// What every binary promises at its edges (README "Exit codes"; issue 13): a malformed
// UFF or CSV file is bad input (exit 3, the file named), never "analysis failed" (4); one
// version, from CMake, in every binary and the README's changelog; a free decay in a UFF
// file (which cannot say test_kind) is fitted by era, and replay stores --test-kind.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <complex>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <regex>

#include "core/io/time_history.h"
#include "core/io/uff.h"
#include "core/sim/rig.h"
#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class EdgeOfEveryBinary : public Lab {
 protected:
  // A UFF 58 whose number of points is not a number, and a CSV with a non-numeric sample.
  std::string bad_uff() {
    const std::string f = path("bad.uff");
    std::ofstream(f) << "    -1\n    58\nbad\n";
    return f;
  }
  std::string bad_csv() {
    const std::string f = path("bad.csv");
    std::ofstream(f) << "# run_id: r1\ntime_s,acc1\n0,0.1\n0.001,x\n";
    return f;
  }
  // Runs `program args` and checks the exit status and that the log names `names`.
  void expect_exit(const std::string& program, const std::vector<std::string>& args, int status,
                   const std::string& names) {
    std::string out;
    EXPECT_EQ(run(program, args, &out), status)
        << program << " " << ::testing::PrintToString(args) << "\n"
        << out;
    EXPECT_NE(out.find(names), std::string::npos)
        << program << ": the message does not name '" << names << "'\n"
        << out;
  }
};

TEST_F(EdgeOfEveryBinary, MalformedUffAndCsvFilesAreBadInputInEveryBinary) {
  const std::string uff = bad_uff(), csv = bad_csv();
  // The lab client's offline paths: fit, reduce, and synth through a spec's modes file.
  expect_exit("modalab", {"fit", uff}, 3, "bad.uff");
  expect_exit("modalab", {"fit", csv}, 3, "bad.csv");
  expect_exit("modalab", {"reduce", uff, "--method", "cost", "--order", "4"}, 3, "bad.uff");
  const std::string spec = path("spec.json");
  std::ofstream(spec)
      << R"({"components": [{"name": "A", "boundary": "constrained", "modes": "bad.uff"}],
                            "joints": []})";
  expect_exit("modalab", {"synth", spec}, 3, "bad.uff");
  // The acquisition client, before it joins the domain.
  auto replay = dds();
  replay.insert(replay.end(), {"replay", uff, "--run", "bad1", "--timeout", "5"});
  expect_exit("modalab-acquire", replay, 3, "bad.uff");
  replay[replay.size() - 5] = csv;
  expect_exit("modalab-acquire", replay, 3, "bad.csv");
  // An unknown test kind is a usage error, naming the choices.
  auto kind = dds();
  kind.insert(kind.end(), {"replay", csv, "--run", "bad2", "--test-kind", "hammer"});
  expect_exit("modalab-acquire", kind, 2, "free_decay");
}

// A test in mm (dataset 164 code 5: lengths 1000 times the SI values): bad input in the
// fit, reduce and replay paths, naming the file and its units, never fitted as metres.
TEST_F(EdgeOfEveryBinary, AUniversalFileInOtherUnitsThanSiIsBadInputNamingItsUnits) {
  core::sim::RigOptions o;
  o.sample_rate_hz = 512;
  core::io::UffFile uff = core::io::uff_from_time_history(
      core::sim::record_time_history(*core::sim::make_rig("lumped3", o), 2));
  core::io::UffUnits mm;
  mm.code = 5;
  mm.description = "mm (milli newton)";
  mm.length_factor = 1000;
  mm.force_factor = 1000;
  uff.units = mm;
  const std::string file = path("lumped3-mm.uff");
  core::io::write_uff(file, uff);
  const std::string says = "lumped3-mm.uff: dataset 164 says its units are MM (mm, millinewton)";
  expect_exit("modalab", {"fit", file}, 3, says);
  core::io::UffFile modes =
      core::io::read_uff(std::string(MODALAB_SHARED_DATA) + "/uff/uff55_translation.uff");
  modes.units = mm;
  core::io::write_uff(path("modes-mm.uff"), modes);
  expect_exit("modalab", {"reduce", path("modes-mm.uff"), "--order", "2"}, 3,
              "modes-mm.uff: dataset 164 says its units are MM (mm, millinewton)");
  auto replay = dds();
  replay.insert(replay.end(), {"replay", file, "--run", "mm1", "--timeout", "5"});
  expect_exit("modalab-acquire", replay, 3, says);
}

TEST_F(EdgeOfEveryBinary, EveryBinaryPrintsTheOneVersionTheReadmeNames) {
  const std::string version = MODALAB_VERSION;
  for (const char* b : {"modalab", "modalab-acquire", "modalab-ingestd", "modalab-modald",
                        "modalab-synthd", "modalab-reduced", "modalab-servod"}) {
    std::string out;
    ASSERT_EQ(run(b, {"--version"}, &out), 0) << b;
    EXPECT_NE(out.find(version), std::string::npos) << b << " prints " << out;
  }
  // The README's latest changelog entry is this version.
  std::ifstream readme(std::string(MODALAB_SOURCE_DIR) + "/README.md");
  std::stringstream ss;
  ss << readme.rdbuf();
  const std::string text = ss.str();
  const auto changelog = text.find("## Changelog");
  ASSERT_NE(changelog, std::string::npos);
  std::smatch m;
  const std::string tail = text.substr(changelog);
  ASSERT_TRUE(std::regex_search(tail, m, std::regex(R"(\n- ([0-9]+\.[0-9]+\.[0-9]+):)")));
  EXPECT_EQ(m[1].str(), version) << "README's changelog starts at " << m[1].str();
}

// A free decay written as UFF 58 accelerations (no force channel, no test kind): `fit
// --method era` fits it as a free decay; replayed with --test-kind, the run stores it.
TEST_F(EdgeOfEveryBinary, FreeDecayInAUffFileIsFittedByEraAndReplayStoresItsTestKind) {
  core::sim::RigOptions ro;
  ro.sample_rate_hz = 2048;
  ro.noise_percent = 0.5;
  core::io::TimeHistory h = core::sim::record_time_history(*core::sim::make_rig("decay3", ro), 4);
  // The force that held the chain is not in the file: accelerations only.
  for (size_t c = h.spec.channels.size(); c-- > 0;)
    if (h.spec.channels[c].kind == core::data::ChannelKind::kForce) {
      h.spec.channels.erase(h.spec.channels.begin() + long(c));
      h.samples.erase(h.samples.begin() + long(c));
    }
  for (size_t c = 0; c < h.spec.channels.size(); ++c) h.spec.channels[c].index = uint32_t(c);
  const std::string uff = path("decay.uff");
  core::io::write_uff_time_history(uff, h);
  std::string out;
  ASSERT_EQ(run("modalab", {"fit", uff, "--method", "era", "--band", "10:400", "--json"}, &out), 0)
      << out;
  const json fit = json::parse(last_json_line(out));
  ASSERT_EQ(fit["modes"].size(), 3u) << out;
  // Against the chain's exact modes (eigenvalues of its state matrix), within the suite's
  // acceptance for noisy data: 0.5 % in frequency, 10 % in damping.
  Eigen::EigenSolver<Eigen::MatrixXd> eig(core::sim::lumped_chain(3).state_space().A);
  std::vector<std::complex<double>> poles;
  for (Eigen::Index k = 0; k < eig.eigenvalues().size(); ++k)
    if (eig.eigenvalues()(k).imag() > 0) poles.push_back(eig.eigenvalues()(k));
  std::sort(poles.begin(), poles.end(), [](auto a, auto b) { return std::abs(a) < std::abs(b); });
  ASSERT_EQ(poles.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const double f = std::abs(poles[size_t(k)]) / (2 * std::numbers::pi),
                 z = -poles[size_t(k)].real() / std::abs(poles[size_t(k)]);
    EXPECT_NEAR(fit["modes"][k]["frequency_hz"].get<double>(), f, 0.005 * f) << k;
    EXPECT_NEAR(fit["modes"][k]["damping_ratio"].get<double>(), z, 0.1 * z) << k;
  }
  bool remark = false;
  for (const auto& w : fit["warnings"])
    remark |= w.get<std::string>().find("fitted as a free decay") != std::string::npos;
  EXPECT_TRUE(remark) << fit["warnings"].dump();

  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"replay", uff, "--run", "decay1", "--test-kind", "free_decay", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", a), 0);
  auto r = dds();
  r.insert(r.end(), {"runs", "--json"});
  ASSERT_EQ(run("modalab", r, &out), 0) << out;
  const json runs = json::parse(out.substr(out.find('{')))["runs"];
  ASSERT_EQ(runs.size(), 1u) << out;
  EXPECT_EQ(runs[0]["test_kind"], "free_decay") << out;
}

}  // namespace
}  // namespace modalab::testing
