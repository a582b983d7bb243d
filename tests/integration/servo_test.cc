// modalab servo against journal note 2, in process and through modalab-servod.
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Servo : public Lab {
 protected:
  std::string spec() const { return std::string(MODALAB_SOURCE_DIR) + "/examples/traction-drive.json"; }
  json report(std::vector<std::string> extra) {
    auto a = dds();
    a.insert(a.end(), {"servo", spec(), "--json"});
    a.insert(a.end(), extra.begin(), extra.end());
    std::string out;
    EXPECT_EQ(run("modalab", a, &out), 0) << out;
    return json::parse(last_json_line(out));
  }
};

TEST_F(Servo, ReproducesTheNotesFindingsLocallyAndThroughTheService) {
  const json local = report({"--plot", path("plots")});
  // Observable with roll and pitch alone; only four of eight states with one of them.
  std::map<std::string, int> obs;
  for (const auto& o : local["observability"]) {
    std::string k;
    for (const auto& n : o["outputs"]) k += (k.empty() ? "" : "+") + n.get<std::string>();
    obs[k] = o["observable_states"];
  }
  EXPECT_EQ(obs["T1+T2+psi+phi"], 8);
  EXPECT_EQ(obs["psi+phi"], 8);
  EXPECT_EQ(obs["psi"], 4);
  EXPECT_EQ(obs["phi"], 4);
  EXPECT_TRUE(local["controllable"].get<bool>());
  // -0.03 ± j677.10 first (sorted by imaginary part).
  EXPECT_NEAR(local["eigenvalues"][0]["im"].get<double>(), 677.10, 0.005);
  EXPECT_NEAR(local["eigenvalues"][0]["re"].get<double>(), -0.03, 0.005);
  ASSERT_TRUE(local.contains("lqr"));
  EXPECT_LE(local["lqr"]["residual"].get<double>(), 1e-12);
  for (const auto& z : local["lqr"]["closed_loop_eigenvalues"]) EXPECT_LT(z["re"].get<double>(), 0);
  EXPECT_TRUE(std::filesystem::exists(path("plots/servo-step-responses.png")));
  EXPECT_TRUE(std::filesystem::exists(path("plots/servo-eigenvalues.png")));

  auto a = dds();
  services::ChildProcess servod(bin("modalab-servod"), a, path("servod.log"));
  const json remote = report({"--remote"});
  EXPECT_EQ(remote, local) << "the service and the CLI are one code path";

  // A bad spec gets an error naming the parameter; the service goes on serving.
  const std::string bad = path("bad.json");
  std::ofstream(bad) << R"({"model": "traction-drive", "parameters": {"J1": 1}})";
  auto b = dds();
  b.insert(b.end(), {"servo", bad, "--remote"});
  std::string out;
  EXPECT_EQ(run("modalab", b, &out), 3);
  EXPECT_NE(out.find("parameter J2 is missing"), std::string::npos) << out;
  EXPECT_EQ(report({"--remote"}), local);
}

}  // namespace
}  // namespace modalab::testing
