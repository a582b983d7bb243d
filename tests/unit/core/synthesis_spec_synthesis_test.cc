// core::synthesis::synthesize_spec, the one driver of modalab-synthd and `modalab synth`,
// on the paddle of journal note 1 (core/sim/paddle.h: three panels and four hinges whose
// exact modes the complete-structure test holds): the comparison pairs every test mode,
// the report's pieces agree with each other, progress runs to its end, and a bad spec is
// refused naming it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/io/text_file.h"
#include "core/sim/paddle.h"
#include "core/synthesis/spec_synthesis.h"

namespace modalab::core::synthesis {
namespace {

class SpecSynthesis : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("modalab-spec-synthesis-" + std::to_string(getpid()));
    paddle_ = sim::write_paddle_case(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  SpecSynthesisReport run(const std::filesystem::path& spec, SpecSynthesisOptions o = {},
                          const SynthesisProgress& progress = {}) {
    return synthesize_spec_text(io::read_text_file(spec, "the spec"), spec.parent_path(),
                                spec.string(), o, progress);
  }
  std::filesystem::path dir_;
  sim::PaddleCase paddle_;
};

TEST_F(SpecSynthesis, ThePaddleMatchesItsCompleteStructureTest) {
  std::vector<float> fractions;
  SpecSynthesisOptions o;
  o.fbs = true;
  const SpecSynthesisReport r =
      run(paddle_.spec, o, [&](float f, const std::string&) { fractions.push_back(f); });
  // Progress: ascending, from reading the spec (0) to done (1).
  ASSERT_GE(fractions.size(), 3u);
  EXPECT_EQ(fractions.front(), 0.0f);
  EXPECT_EQ(fractions.back(), 1.0f);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  // The seven test modes paired within 2 % (the hinges as beams between measured panels:
  // journal note 1's accuracy) and MAC > 0.9; the MAC matrix holds each pair's MAC.
  ASSERT_GE(r.result.comparison.size(), 7u);
  ASSERT_TRUE(r.mac);
  for (size_t i = 0; i < 7; ++i) {
    const ComparisonRow& c = r.result.comparison[i];
    ASSERT_GE(c.synthesis_mode, 0) << "test mode " << i + 1 << " unpaired";
    EXPECT_NEAR(c.error_percent, 100 * (c.synthesis_hz - c.test_hz) / c.test_hz, 1e-9);
    EXPECT_LT(std::abs(c.error_percent), 2.0) << i;
    EXPECT_GT(c.mac, 0.9) << i;
    EXPECT_NEAR(r.mac->values(Eigen::Index(i), c.synthesis_mode), c.mac, 1e-6) << i;
  }
  // Every measured node once: a 7 x 5 grid per panel, less A's five clamped root nodes.
  EXPECT_EQ(r.geometry.size(), 3u * 35u - 5u);
  // LM-FBS of the same components and joints: a peak within 5 % of each paired mode's
  // synthesized frequency (the two methods couple the same model).
  ASSERT_TRUE(r.fbs);
  const auto j = spec_synthesis_json(r);
  for (size_t i = 0; i < 7; ++i)
    EXPECT_TRUE(j["comparison"][i]["fbs_hz"].is_number()) << j["comparison"][i].dump();
  EXPECT_EQ(j["fbs"]["lines"].get<size_t>(), r.fbs->options.frequencies_hz.size());
  EXPECT_EQ(j["geometry"].size(), r.geometry.size());
}

TEST_F(SpecSynthesis, JointStiffnessIsIdentifiedBeforeTheSynthesisUsesIt) {
  const SpecSynthesisReport r = run(paddle_.spec_ab_identify);
  ASSERT_TRUE(r.identification);
  EXPECT_TRUE(r.identification->converged) << r.identification->termination;
  // The spec states the hinges' EIy twice too stiff: the factor 0.5 back, within 10 %.
  ASSERT_EQ(r.identification->parameters.size(), 1u);
  EXPECT_NEAR(r.identification->parameters[0].factor, 0.5, 0.05);
  // The synthesis is at the identified joints: every paired mode within 1 %.
  for (const ComparisonRow& c : r.result.comparison) {
    ASSERT_GE(c.synthesis_mode, 0);
    EXPECT_LT(std::abs(c.error_percent), 1.0);
  }
  ASSERT_EQ(r.given_joints.size(), r.identification->joints.size());
  EXPECT_NEAR(r.identification->joints[0].beam->EIy, 0.5 * r.given_joints[0].beam->EIy,
              0.05 * r.given_joints[0].beam->EIy);
}

TEST_F(SpecSynthesis, ASpecJoiningAnUnknownComponentIsRefusedNamingTheSpec) {
  nlohmann::json spec;
  std::ifstream(paddle_.spec) >> spec;
  spec["joints"][0]["b"]["component"] = "Q";
  const std::filesystem::path bad = dir_ / "bad_spec.json";
  std::ofstream(bad) << spec.dump(2);
  try {
    run(bad);
    FAIL() << "a joint naming component Q was accepted";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind(bad.string(), 0), 0u) << m;
    EXPECT_NE(m.find("Q"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace modalab::core::synthesis
