// modalab servo against journal note 2, in process and through modalab-servod.
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/control/traction_drive.h"
#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class Servo : public Lab {
 protected:
  std::string spec() const {
    return std::string(MODALAB_SOURCE_DIR) + "/examples/traction-drive.json";
  }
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
  a.insert(a.end(), {"--store", store()});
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

// Identification from test data (the issue's last analysis): a joint test streamed through
// acquire -> ingestd, identified by modalab-servod on request (`modalab servo run:ID`). The
// rig's joint differs from the note's (softer roller, heavier motor side), so the service
// must move from its start (the note's parameters) to the rig's.
TEST_F(Servo, IdentifiesTheJointFromAStreamedRunAndKeepsServingAfterABadOne) {
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"--store", store()});
  services::ChildProcess servod(bin("modalab-servod"), a, path("servod.log"));
  const std::string rig = path("joint.json");
  std::ofstream(rig) << R"({"type": "traction-drive", "parameters": {"K": 180.0, "J1": 0.32e-3}})";
  auto acq = dds();
  acq.insert(acq.end(),
             {"simulate", rig, "--run", "joint1", "--seconds", "10", "--noise", "1", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", acq), 0);
  auto lump = dds();
  lump.insert(lump.end(),
              {"simulate", "lumped3", "--run", "notajoint", "--seconds", "1", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", lump), 0);

  // A run without the joint's channels: an error naming what is missing, exit 3.
  auto bad = dds();
  bad.insert(bad.end(), {"servo", "run:notajoint", "--json"});
  std::string out;
  EXPECT_EQ(run("modalab", bad, &out), 3) << out;
  EXPECT_NE(out.find("notajoint"), std::string::npos) << out;

  auto good = dds();
  good.insert(good.end(), {"servo", "run:joint1", "--json", "--timeout", "120"});
  ASSERT_EQ(run("modalab", good, &out), 0) << out;
  const json r = json::parse(last_json_line(out));
  core::control::TractionDriveParameters p;
  p.K = 180.0;
  p.J1 = 0.32e-3;
  const core::control::TractionDriveEquivalent truth = core::control::equivalent_parameters(p);
  std::map<std::string, double> expected = {
      {"J1eq", truth.J1eq}, {"Jroll", truth.Jroll}, {"Jpitch", truth.Jpitch}, {"K", truth.K}};
  for (const auto& v : r["parameters"]) {
    const std::string name = v["name"];
    if (!expected.count(name)) continue;
    const double value = v["value"], sd = v["std"];
    // The issue's acceptance: within 2 %; and the truth within 4 σ of the estimate.
    EXPECT_NEAR(value, expected[name], 0.02 * expected[name]) << name;
    EXPECT_LT(std::abs(value - expected[name]), 4 * sd + 1e-12 * expected[name])
        << name << " σ " << sd;
    expected.erase(name);
  }
  EXPECT_TRUE(expected.empty()) << "parameters missing from the report";
  EXPECT_TRUE(r["summary"]["converged"].get<bool>()) << r["summary"].dump();
  EXPECT_EQ(r["result_id"], "joint-1");
  // The flexible pairs moved with K (√(180/210) of the note's 677 and 659 rad/s, roughly).
  double top = 0;
  for (const auto& z : r["eigenvalues"]) top = std::max(top, z["im"].get<double>());
  double start_top = 0;
  for (const auto& z : r["start_eigenvalues"])
    start_top = std::max(start_top, z["im"].get<double>());
  EXPECT_NEAR(start_top, 677.10, 0.01);
  EXPECT_LT(top, 0.97 * start_top);
}

}  // namespace
}  // namespace modalab::testing
