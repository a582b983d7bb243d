// modalab reduce on journal note 3's example, in process and through modalab-reduced.
#include <fstream>
#include <nlohmann/json.hpp>

#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Reduce : public Lab {
 protected:
  json report(std::vector<std::string> extra, int expect = 0) {
    auto a = dds();
    a.insert(a.end(), {"reduce", std::string(MODALAB_SOURCE_DIR) + "/examples/flexible-structure-42.json",
                       "--order", "20", "--json"});
    a.insert(a.end(), extra.begin(), extra.end());
    std::string out;
    EXPECT_EQ(run("modalab", a, &out), expect) << out;
    return expect == 0 ? json::parse(last_json_line(out)) : json();
  }
};

TEST_F(Reduce, NotesExampleLocallyAndThroughTheService) {
  const json local = report({});
  ASSERT_EQ(local["hankel_singular_values"].size(), 42u);
  ASSERT_EQ(local["hankel_singular_values_from_resonances"].size(), 21u);
  // Every exact HSV is about 1 by construction; the note's indices agree for low modes.
  for (int i = 0; i < 16; ++i)
    EXPECT_NEAR(local["hankel_singular_values_from_resonances"][i].get<double>(), 1.0, 0.01) << i;
  EXPECT_EQ(local["order"], 20);
  const double err = local["hinf_error"], bound = local["error_bound"];
  EXPECT_GE(err, local["hankel_singular_values"][20].get<double>() * (1 - 1e-6));  // sigma_{r+1} <= error
  EXPECT_LE(err, bound);
  EXPECT_EQ(local["model"]["A"].size(), 20u);

  services::ChildProcess reduced(bin("modalab-reduced"), dds(), path("reduced.log"));
  EXPECT_EQ(report({"--remote"}), local) << "the service and the CLI are one code path";
  // A bad model gets an error that says what is wrong; the service keeps serving.
  const std::string bad = path("bad.json");
  std::ofstream(bad) << R"({"A": [[0, 1, 2], [1, 0, 0]], "B": [[1], [0]], "C": [[1, 0]]})";
  auto b = dds();
  b.insert(b.end(), {"reduce", bad, "--order", "1", "--remote"});
  std::string out;
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("must be square"), std::string::npos) << out;
  EXPECT_EQ(report({"--remote"}), local);
}

}  // namespace
}  // namespace modalab::testing
