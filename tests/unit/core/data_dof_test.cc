// DOFs as the CLI writes them ("12:+Z") and as JSON ({"node", "direction"}): every
// direction name, sign and number parses to UFF's convention, writing and reading back is
// the identity, and bad text names the option and the text.
#include <gtest/gtest.h>

#include <cctype>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "core/data/dof.h"
#include "tests/support/error_message.h"

namespace modalab::core::data {
namespace {

std::string error_of(const std::string& text) {
  return modalab::test::error_message([&] { parse_dof(text, "--sensor"); });
}

TEST(Dof, EveryDirectionNameNumberAndSignParsesToUffsCode) {
  const char* names[] = {"X", "Y", "Z", "RX", "RY", "RZ"};
  for (int k = 1; k <= 6; ++k) {
    const std::string name = names[k - 1];
    std::string lower = name;
    for (char& c : lower) c = char(std::tolower(static_cast<unsigned char>(c)));
    EXPECT_EQ(parse_dof("12:" + name, "--a"), (Dof{12, k}));
    EXPECT_EQ(parse_dof("12:+" + lower, "--a"), (Dof{12, k}));
    EXPECT_EQ(parse_dof("12:-" + name, "--a"), (Dof{12, -k}));
    EXPECT_EQ(parse_dof("12:" + std::to_string(k), "--a"), (Dof{12, k}));
    EXPECT_EQ(parse_dof("12:-" + std::to_string(k), "--a"), (Dof{12, -k}));
  }
}

TEST(Dof, WritingAndReadingBackIsTheIdentity) {
  for (int32_t node : {0, 1, 12, 2147483647})
    for (int dir = -6; dir <= 6; ++dir) {
      if (dir == 0) continue;
      const Dof d{node, dir};
      EXPECT_EQ(parse_dof(dof_string(d), "--a"), d) << dof_string(d);
      EXPECT_EQ(dof_from_json(dof_to_json(d), "x"), d);
    }
  EXPECT_EQ(dof_string({12, 3}), "12:+Z");
  EXPECT_EQ(dof_string({7, -4}), "7:-RX");
  EXPECT_EQ(dof_string({7, 0}), "7:0");  // a scalar DOF, outside the names
}

TEST(DofBadInput, ErrorsNameTheOptionTheTextAndWhatIsWrong) {
  EXPECT_NE(error_of("12").find("--sensor '12' is not NODE:DIR (no ':'"), std::string::npos)
      << error_of("12");
  EXPECT_NE(error_of("12:W").find("bad direction"), std::string::npos);
  EXPECT_NE(error_of("12:7").find("bad direction"), std::string::npos);
  EXPECT_NE(error_of("12:").find("bad direction"), std::string::npos);
  EXPECT_NE(error_of("x:Z").find("bad node number"), std::string::npos);
  EXPECT_NE(error_of("-1:Z").find("bad node number"), std::string::npos);
  EXPECT_NE(error_of("12a:Z").find("bad node number"), std::string::npos);
  EXPECT_NE(error_of("2147483648:Z").find("bad node number"), std::string::npos);
  const auto json_error = [](const nlohmann::json& j) {
    return modalab::test::error_message([&] { dof_from_json(j, "shape[3]"); });
  };
  EXPECT_EQ(json_error({{"node", 1}}), "shape[3]: 'direction' is missing");
  EXPECT_EQ(json_error(nlohmann::json::array()), "shape[3]: 'node' is missing");
  EXPECT_EQ(json_error({{"node", 1.5}, {"direction", 3}}),
            "shape[3]: 'node' and 'direction' must be integers");
}

}  // namespace
}  // namespace modalab::core::data
