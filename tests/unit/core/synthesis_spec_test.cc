// core/synthesis/spec: synthesis specs read from files, and their errors (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

TEST(SynthesisSpec, DemoCaseFromFilesMatchesTheInMemorySynthesis) {
  const auto dir = scratch("case");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  const SynthesisSpec spec = read_synthesis_spec(files.spec);
  ASSERT_EQ(spec.components.size(), 3u);
  ASSERT_EQ(spec.joints.size(), 4u);
  ASSERT_TRUE(spec.test.has_value());
  SynthesisResult r = synthesize(spec.components, spec.joints);
  r.comparison = compare_with_test(r, *spec.test, {}, &r.warnings);
  for (int k = 0; k < 7; ++k) {
    EXPECT_LT(std::abs(r.comparison[k].error_percent), 2.0) << r.comparison[k].name;
    EXPECT_GT(r.comparison[k].mac, 0.9);
  }
  const nlohmann::json j = synthesis_result_to_json(r);
  ASSERT_TRUE(j.contains("modes") && j.contains("comparison"));
  EXPECT_TRUE(j["modes"][0].contains("frequency_hz"));
  EXPECT_TRUE(j["modes"][0]["shape"][0].contains("node"));
  for (const char* key : {"synthesis_hz", "test_hz", "error_percent", "mac", "name"})
    EXPECT_TRUE(j["comparison"][0].contains(key)) << key;
  EXPECT_EQ(j["components"][1]["rigid_modes"], 6);
  EXPECT_EQ(j["components"][0]["fits"][0]["order"], 4);
  // The two-component spec reads too.
  EXPECT_EQ(read_synthesis_spec(files.spec_ab).joints.size(), 2u);
}

TEST(SynthesisSpec, BadSpecsNameTheComponentJointOrMode) {
  const auto dir = scratch("bad");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  auto parse_and_prepare = [&](const std::function<void(nlohmann::json&)>& edit) {
    const SynthesisSpec s = parse_synthesis_spec(edited_spec(files.spec, edit), dir, "spec.json");
    prepare_synthesis(s.components, s.joints);
  };
  using ::testing::ThrowsMessage;
  // A free component without rigid_body.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][1].erase("rigid_body"); }); },
              ThrowsMessage<std::invalid_argument>(
                  ::testing::AllOf(HasSubstr("component B"), HasSubstr("rigid_body"))));
  // A joint point far outside its component's nodes.
  EXPECT_THAT(
      [&] { parse_and_prepare([](auto& j) {
              j["joints"][2]["b"]["point"] = {9.0, 0.3, 0.0};
            }); },
      ThrowsMessage<std::invalid_argument>(
          ::testing::AllOf(HasSubstr("joint J3"), HasSubstr("component C"), HasSubstr("outside"))));
  // A joint naming an unknown component.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["joints"][0]["a"]["component"] = "Z"; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("joint J1")));
  // Beam and springs both given.
  EXPECT_THAT(
      [&] { parse_and_prepare([](auto& j) {
              j["joints"][1]["springs"] = {{"kx", 1.0}};
            }); },
      ThrowsMessage<std::invalid_argument>(HasSubstr("joint J2")));
  // A bad boundary keyword, a bad polynomial order.
  EXPECT_THAT(
      [&] { parse_and_prepare([](auto& j) { j["components"][0]["boundary"] = "clamped"; }); },
      ThrowsMessage<std::invalid_argument>(HasSubstr("component A")));
  EXPECT_THAT(
      [&] { parse_and_prepare([](auto& j) { j["components"][2]["polynomial_order"] = 0; }); },
      ThrowsMessage<std::invalid_argument>(HasSubstr("component C")));

  // Modes without modal mass: a modes file written with modal mass 0.
  {
    modal::ModalModel m = sim::paddle_modes(kPaddle, {2}, {1000, 0, 1});
    m.modes[1].modal_mass.reset();
    io::write_uff(dir / "C_nomass.uff",
                  modal::uff_from_modal_model(m, sim::paddle_measurement_nodes(kPaddle, 2)));
    EXPECT_THAT(
        [&] { parse_and_prepare([](auto& j) { j["components"][2]["modes"] = "C_nomass.uff"; }); },
        ThrowsMessage<std::invalid_argument>(::testing::AllOf(
            HasSubstr("component C"), HasSubstr("mode 2"), HasSubstr("modal mass"))));
  }
  // Too few measuring points: a component measured at two nodes only.
  {
    modal::ModalModel m = sim::paddle_modes(kPaddle, {0}, {1000, 0, 1});
    const auto nodes = sim::paddle_measurement_nodes(kPaddle, 0);
    m.dofs.resize(2);
    for (auto& mode : m.modes) mode.shape.conservativeResize(2);
    io::write_uff(dir / "A_two.uff", modal::uff_from_modal_model(m, {nodes[0], nodes[1]}));
    EXPECT_THAT(
        [&] { parse_and_prepare([](auto& j) { j["components"][0]["modes"] = "A_two.uff"; }); },
        ThrowsMessage<std::invalid_argument>(
            ::testing::AllOf(HasSubstr("component A"), HasSubstr("too few measuring points"))));
  }
  // A missing modes file names the component; broken JSON names the file.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][1]["modes"] = "nope.uff"; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("component B")));
  EXPECT_THAT([&] { parse_synthesis_spec("{\"components\": [", dir, "spec.json"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("spec.json")));
  // A boundary that is not a string is named, not nlohmann's type_error.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][0]["boundary"] = 3; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("\"boundary\" must be")));
  // A number beyond double's range is not JSON a double can hold (a fuzz finding: it
  // escaped as nlohmann's out_of_range).
  EXPECT_THAT(
      [&] { parse_synthesis_spec("{\"components\": [{\"x\": 0.7e999999999}]}", dir, "spec.json"); },
      ThrowsMessage<std::invalid_argument>(HasSubstr("spec.json: not JSON")));
  // "identify": an unknown joint, an unknown quantity, no test to identify from.
  auto with_identify = [](const nlohmann::json& entry) {
    return [entry](nlohmann::json& j) { j["identify"] = nlohmann::json::array({entry}); };
  };
  EXPECT_THAT(
      [&] {
        parse_and_prepare(with_identify({{"joints", {"J1", "J9"}}, {"quantity", "EIy"}}));
      },
      ThrowsMessage<std::invalid_argument>(
          ::testing::AllOf(HasSubstr("identify[0]"), HasSubstr("J9"))));
  EXPECT_THAT(
      [&] {
        parse_and_prepare(with_identify({{"joints", {"J1"}}, {"quantity", "stiffness"}}));
      },
      ThrowsMessage<std::invalid_argument>(
          ::testing::AllOf(HasSubstr("identify[0]"), HasSubstr("stiffness"))));
  EXPECT_THAT(
      [&] {
        parse_and_prepare([&](nlohmann::json& j) {
          with_identify({{"joints", {"J1"}}, {"quantity", "EIy"}})(j);
          j.erase("test");
        });
      },
      ThrowsMessage<std::invalid_argument>(HasSubstr("needs a \"test\"")));
}
