// modalab synth on the paddle case (core::sim::write_paddle_case), in process and through
// modalab-synthd: the same modes, the note's Tables 2/3 agreement with the complete test,
// and a bad spec answered with an error naming the fault while the service keeps serving.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/sim/paddle.h"
#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Synth : public Lab {
 protected:
  void SetUp() override {
    Lab::SetUp();
    spec_ = core::sim::write_paddle_case(dir_ / "case").spec.string();
  }
  // `modalab synth SPEC --json EXTRA...`; the parsed report when `expect` is 0, and the
  // whole output in `out`.
  json report(const std::string& spec, std::vector<std::string> extra, int expect = 0,
              std::string* out = nullptr) {
    auto a = dds();
    a.insert(a.end(), {"synth", spec, "--json"});
    a.insert(a.end(), extra.begin(), extra.end());
    std::string text;
    EXPECT_EQ(run("modalab", a, &text), expect) << text;
    if (out) *out = text;
    return expect == 0 ? json::parse(last_json_line(text)) : json();
  }
  std::string spec_;
};

TEST_F(Synth, PaddleCaseLocallyAndThroughTheService) {
  const std::string plots = path("plots");
  const json local = report(spec_, {"--plot", plots});
  ASSERT_TRUE(local.contains("comparison")) << local.dump().substr(0, 400);
  const json& rows = local["comparison"];
  ASSERT_GE(rows.size(), 7u);
  for (size_t i = 0; i < 7; ++i) {
    const json& c = rows[i];
    ASSERT_FALSE(c["synthesis_hz"].is_null()) << "test mode " << i + 1 << " unpaired";
    EXPECT_LT(std::abs(c["error_percent"].get<double>()), 2.0) << c.dump();
    EXPECT_NEAR(c["error_percent"].get<double>(),
                100 * (c["synthesis_hz"].get<double>() - c["test_hz"].get<double>()) /
                    c["test_hz"].get<double>(),
                1e-9);
    EXPECT_GT(c["mac"].get<double>(), 0.9) << c.dump();
    // The row's synthesis frequency is the paired synthesized mode's.
    const int k = c["synthesis_mode"].get<int>() - 1;
    EXPECT_DOUBLE_EQ(c["synthesis_hz"].get<double>(),
                     local["modes"][k]["frequency_hz"].get<double>());
    // The MAC matrix agrees with the pair's MAC.
    EXPECT_NEAR(local["mac_matrix"]["values"][i][k].get<double>(), c["mac"].get<double>(), 1e-6)
        << i;
  }
  // The geometry has every measured node of the shapes: a 7 x 5 grid per panel, less A's
  // five clamped root nodes (zero in every mode, so not measured).
  EXPECT_EQ(local["geometry"].size(), 3u * 35u - 5u);
  EXPECT_EQ(local["modes"][0]["shape"].size(), 3u * 35u - 5u);
  // The trace lines of the geometry files (UFF 82): per panel 5 rows of 7 nodes and 7
  // columns of 5, split where the pen lifts.
  ASSERT_TRUE(local.contains("trace_lines"));
  EXPECT_EQ(local["trace_lines"].size(), 3u * 12u);
  EXPECT_EQ(local["trace_lines"][0]["points"].size(), 7u);
  for (const char* png :
       {"synth-comparison.png", "synth-mac.png", "synth-modes.png", "synth-geometry.png"})
    EXPECT_GT(std::filesystem::file_size(std::filesystem::path(plots) / png), 10000u) << png;

  services::ChildProcess synthd(bin("modalab-synthd"), dds(), path("synthd.log"));
  // Through the service: the spec travels with its folder (absolute), the files are read there.
  const json remote = report(spec_, {"--remote"});
  ASSERT_EQ(remote["modes"].size(), local["modes"].size());
  for (size_t k = 0; k < local["modes"].size(); ++k)
    EXPECT_DOUBLE_EQ(remote["modes"][k]["frequency_hz"].get<double>(),
                     local["modes"][k]["frequency_hz"].get<double>())
        << k;
  EXPECT_EQ(remote, local) << "the service and the CLI are one code path";

  // A joint naming an unknown component: exit 3 with the name, locally and remotely.
  json spec;
  std::ifstream(spec_) >> spec;
  spec["joints"][0]["b"]["component"] = "Q";
  const std::string bad = (dir_ / "case" / "bad_spec.json").string();
  std::ofstream(bad) << spec.dump(2);
  for (bool remote_run : {false, true}) {
    std::string out;
    report(bad, remote_run ? std::vector<std::string>{"--remote"} : std::vector<std::string>{}, 3,
           &out);
    EXPECT_NE(out.find("'Q'"), std::string::npos) << out;
    EXPECT_NE(out.find("J1"), std::string::npos) << out;
  }
  // The service keeps serving.
  EXPECT_EQ(report(spec_, {"--remote"}), local);
}

TEST_F(Synth, ResidualFlexibilityColumnsAndLmFbsPeaks) {
  // Components measured to 200 Hz with their exact residual flexibility in the spec
  // (docs/formats.md): the comparison rows say what the correction did, and --fbs adds the
  // LM-FBS peaks of the same data, which agree with the modal synthesis (docs/synthesis.md:
  // the same algebra; 0.1 % = the line spacing plus the damping shift).
  core::sim::PaddleCaseOptions co;
  co.component_test.max_frequency_hz = 200;
  co.residual_flexibility = true;
  const std::string spec = core::sim::write_paddle_case(dir_ / "case200", {}, co).spec.string();
  const json r = report(spec, {"--fbs"});
  ASSERT_TRUE(r.contains("comparison") && r.contains("fbs")) << r.dump().substr(0, 400);
  EXPECT_TRUE(r["residual_flexibility_applied"].get<bool>());
  EXPECT_EQ(r["components"][1]["residual_flexibility"]["source"], "spec");
  double worst = 0, worst_uncorrected = 0;
  for (size_t i = 0; i < 7; ++i) {
    const json& c = r["comparison"][i];
    ASSERT_FALSE(c["synthesis_hz"].is_null()) << c.dump();
    ASSERT_FALSE(c["uncorrected_error_percent"].is_null()) << c.dump();
    worst = std::max(worst, std::abs(c["error_percent"].get<double>()));
    worst_uncorrected =
        std::max(worst_uncorrected, std::abs(c["uncorrected_error_percent"].get<double>()));
    ASSERT_FALSE(c["fbs_hz"].is_null()) << c.dump();
    EXPECT_NEAR(c["fbs_hz"].get<double>(), c["synthesis_hz"].get<double>(),
                1e-3 * c["synthesis_hz"].get<double>())
        << c.dump();
  }
  EXPECT_GT(worst_uncorrected, 5.0);
  EXPECT_LT(worst, 0.25 * worst_uncorrected);
  // Through the service: the same report, residual columns and FBS peaks included.
  {
    services::ChildProcess synthd(bin("modalab-synthd"), dds(), path("synthd.log"));
    EXPECT_EQ(report(spec, {"--remote", "--fbs"}), r)
        << "the service and the CLI are one code path";
  }
  // The table shows both.
  std::string text;
  auto a = dds();
  a.insert(a.end(), {"synth", spec, "--fbs"});
  EXPECT_EQ(run("modalab", a, &text), 0) << text;
  EXPECT_NE(text.find("WITHOUT RESIDUAL"), std::string::npos) << text;
  EXPECT_NE(text.find("LM-FBS"), std::string::npos) << text;
  // A residual matrix that is not positive semi-definite: exit 3 naming the component.
  json bad;
  std::ifstream(spec) >> bad;
  bad["components"][2]["residual_flexibility"]["matrix"][2][2] = -1.0;
  const std::string bad_file = (dir_ / "case200" / "bad_residual.json").string();
  std::ofstream(bad_file) << bad.dump(2);
  std::string out;
  report(bad_file, {}, 3, &out);
  EXPECT_NE(out.find("component C"), std::string::npos) << out;
  EXPECT_NE(out.find("semi-definite"), std::string::npos) << out;
}

TEST_F(Synth, JointStiffnessIdentifiedFromTheTwoComponentTest) {
  // spec_ab_identify.json states the hinges' EIy twice too stiff and asks for the factor
  // back from the A + B test: within the 10 % of the hinges as built (20 N·m²),
  // with its uncertainty, the same locally and through the service.
  const std::string spec = core::sim::write_paddle_case(dir_ / "case_id").spec_ab_identify.string();
  const json r = report(spec, {});
  ASSERT_TRUE(r.contains("identification")) << r.dump().substr(0, 400);
  const json& id = r["identification"];
  EXPECT_TRUE(id["converged"].get<bool>()) << id["termination"];
  ASSERT_EQ(id["parameters"].size(), 1u);
  EXPECT_EQ(id["parameters"][0]["label"], "hinge EIy");
  EXPECT_NEAR(id["parameters"][0]["factor"].get<double>(), 0.5, 0.05);
  EXPECT_GT(id["parameters"][0]["factor_std"].get<double>(), 0);
  for (const json& j : id["joints"]) {
    EXPECT_DOUBLE_EQ(j["given"]["EIy"].get<double>(), 40.0) << j.dump();
    EXPECT_NEAR(j["identified"]["EIy"].get<double>(), 20.0, 2.0) << j.dump();
    EXPECT_DOUBLE_EQ(j["identified"]["GJ"].get<double>(), j["given"]["GJ"].get<double>())
        << j.dump();
  }
  // The comparison is at the identified joints: every paired mode within 1 %, where the
  // stated hinges were off by more than 10 %.
  double before = 0;
  for (const json& c : id["initial_comparison"])
    if (c["error_percent"].is_number())
      before = std::max(before, std::abs(c["error_percent"].get<double>()));
  EXPECT_GT(before, 10.0);
  for (const json& c : r["comparison"]) {
    ASSERT_FALSE(c["synthesis_hz"].is_null()) << c.dump();
    EXPECT_LT(std::abs(c["error_percent"].get<double>()), 1.0) << c.dump();
  }
  {
    services::ChildProcess synthd(bin("modalab-synthd"), dds(), path("synthd.log"));
    EXPECT_EQ(report(spec, {"--remote"}), r) << "the service and the CLI are one code path";
  }
  // The table says what was identified.
  std::string text;
  auto a = dds();
  a.insert(a.end(), {"synth", spec});
  EXPECT_EQ(run("modalab", a, &text), 0) << text;
  EXPECT_NE(text.find("Joint stiffness identified from the test (converged"), std::string::npos)
      << text;
  EXPECT_NE(text.find("hinge EIy"), std::string::npos) << text;
  // An unknown joint in "identify": exit 3 naming it.
  json bad;
  std::ifstream(spec) >> bad;
  bad["identify"][0]["joints"][1] = "J7";
  const std::string bad_file = (dir_ / "case_id" / "bad_identify.json").string();
  std::ofstream(bad_file) << bad.dump(2);
  std::string out;
  report(bad_file, {}, 3, &out);
  EXPECT_NE(out.find("J7"), std::string::npos) << out;
}

}  // namespace
}  // namespace modalab::testing
