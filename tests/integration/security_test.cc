// DDS Security between real processes (issue 14): a lab keystore made by `modalab security`,
// a secured ingestd, and acquisition clients with and without a valid identity of it.
// Only enrolled identities store anything; the refused ones get the reason, and the
// service keeps serving the authorised clients meanwhile.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/io/time_history.h"
#include "core/sim/rig.h"
#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;
namespace fs = std::filesystem;

class SecuredLab : public Lab {
 protected:
  std::string keystore() const { return path("keystore"); }
  std::vector<std::string> as(const std::string& keystore_dir, const std::string& identity) const {
    auto a = dds();
    a.insert(a.end(), {"--keystore", keystore_dir, "--identity", identity});
    return a;
  }
  void start_secured_ingest(const std::string& log) {
    auto a = as(keystore(), "ingestd");
    a.insert(a.end(), {"--store", store()});
    ingest_.emplace(bin("modalab-ingestd"), a, path(log));
  }
  int acquire(const std::string& keystore_dir, const std::string& identity, const std::string& run, std::string* out,
              int timeout_s = 30) {
    auto a = keystore_dir.empty() ? dds() : as(keystore_dir, identity);
    a.insert(a.end(), {"simulate", "lumped3", "--run", run, "--seconds", "2", "--quiet", "--timeout",
                       std::to_string(timeout_s)});
    return run_("modalab-acquire", a, out);
  }
  int run_(const std::string& program, const std::vector<std::string>& args, std::string* out) {
    return run(program, args, out);
  }
  std::vector<std::string> stored_runs() {
    std::string out;
    auto a = as(keystore(), "operator");
    a.insert(a.end(), {"runs", "--json"});
    EXPECT_EQ(run("modalab", a, &out), 0) << out;
    std::vector<std::string> ids;
    const auto brace = out.find('{');  // `runs --json` prints one indented document
    if (brace == std::string::npos) return ids;
    const json listing = json::parse(out.substr(brace));
    for (const auto& r : listing["runs"]) ids.push_back(r["run_id"].get<std::string>());
    return ids;
  }
};

TEST_F(SecuredLab, OnlyEnrolledIdentitiesStoreAndTheRefusedAreToldWhy) {
  std::string out;
  ASSERT_EQ(run("modalab", {"security", "init", keystore(), "--lab", "lab-one", "--days", "30"}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand1", "--role", "acquire", "--partition", partition_}, &out),
            0)
      << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand2", "--role", "acquire"}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "alice", "--role", "viewer"}, &out), 0) << out;
  // Private keys are the owner's only.
  EXPECT_EQ(fs::status(keystore() + "/identities/stand1/key.pem").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write);
  start_secured_ingest("ingestd.log");

  // An enrolled stand: stored, and exported (by the operator) bit-exact against the rig's
  // deterministic generator.
  ASSERT_EQ(acquire(keystore(), "stand1", "sec1", &out), 0) << out;
  const std::string csv = path("sec1.csv");
  auto e = as(keystore(), "operator");
  e.insert(e.end(), {"export", "sec1", "--format", "csv", "-o", csv});
  ASSERT_EQ(run("modalab", e, &out), 0) << out;
  core::sim::RigOptions ro;
  ro.sample_rate_hz = 2048;
  const core::io::TimeHistory expected = core::sim::record_time_history(*core::sim::make_rig("lumped3", ro), 2);
  const core::io::TimeHistory got = core::io::read_csv_time_history(csv);
  ASSERT_EQ(got.samples.size(), expected.samples.size());
  for (size_t c = 0; c < got.samples.size(); ++c) EXPECT_EQ(got.samples[c], expected.samples[c]) << "channel " << c;

  // No identity: the secured lab does not answer; the client says it may need --keystore.
  EXPECT_EQ(acquire("", "", "nobody1", &out, 5), 5) << out;
  EXPECT_NE(out.find("--keystore"), std::string::npos) << out;
  // A viewer may not publish samples (nor describe runs): refused at once, naming the rule.
  EXPECT_EQ(acquire(keystore(), "alice", "viewer1", &out), 3) << out;
  EXPECT_NE(out.find("identity alice (viewer) may not publish modalab/runs"), std::string::npos) << out;
  // A stand confined to its partition, elsewhere.
  auto other = as(keystore(), "stand1");
  other[3] = partition_ + "-elsewhere";
  other.insert(other.end(), {"simulate", "lumped3", "--run", "elsewhere1", "--seconds", "1", "--quiet"});
  EXPECT_EQ(run("modalab-acquire", other, &out), 3) << out;
  EXPECT_NE(out.find("may not join partition"), std::string::npos) << out;
  // Another lab's keystore: nothing matches, nothing stored.
  const std::string foreign = path("foreign");
  ASSERT_EQ(run("modalab", {"security", "init", foreign, "--lab", "lab-two"}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", foreign, "stand1", "--role", "acquire"}, &out), 0) << out;
  EXPECT_EQ(acquire(foreign, "stand1", "foreign1", &out, 5), 5) << out;

  // Revoked: a copy of the keystore from before the revocation still holds a valid-looking
  // stand2; the restarted ingest service reads the new CRL and refuses it.
  const std::string stale = path("stale-keystore");
  fs::copy(keystore(), stale, fs::copy_options::recursive);
  ASSERT_EQ(run("modalab", {"security", "revoke", keystore(), "stand2"}, &out), 0) << out;
  EXPECT_EQ(stop_ingest(), 0);
  start_secured_ingest("ingestd-2.log");
  EXPECT_EQ(acquire(stale, "stand2", "revoked1", &out, 5), 5) << out;
  EXPECT_EQ(acquire(keystore(), "stand2", "revoked2", &out), 3) << out;
  EXPECT_NE(out.find("revoked"), std::string::npos) << out;
  std::string list;
  ASSERT_EQ(run("modalab", {"security", "list", keystore(), "--json"}, &list), 0) << list;
  bool stand2_revoked = false;
  const json identities = json::parse(last_json_line(list));
  for (const auto& i : identities["identities"])
    if (i["name"].get<std::string>() == "stand2") stand2_revoked = i["revoked"].get<bool>();
  EXPECT_TRUE(stand2_revoked) << list;

  // Meanwhile the service kept serving the enrolled: one more run, and only theirs stored.
  ASSERT_EQ(acquire(keystore(), "stand1", "sec2", &out), 0) << out;
  auto ids = stored_runs();
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(ids, (std::vector<std::string>{"sec1", "sec2"}));
}

TEST_F(SecuredLab, BadKeystoresAreRefusedNamingTheFileAndTheRule) {
  std::string out;
  // No keystore there.
  EXPECT_EQ(acquire(path("none"), "stand1", "x", &out), 3) << out;
  EXPECT_NE(out.find("is not a modalab keystore"), std::string::npos) << out;
  ASSERT_EQ(run("modalab", {"security", "init", keystore()}, &out), 0) << out;
  // An identity it does not hold.
  EXPECT_EQ(acquire(keystore(), "mallory", "x", &out), 3) << out;
  EXPECT_NE(out.find("no identity 'mallory'"), std::string::npos) << out;
  // A key that is not the certificate's.
  fs::copy_file(keystore() + "/identities/modald/key.pem", keystore() + "/identities/operator/key.pem",
                fs::copy_options::overwrite_existing);
  auto r = as(keystore(), "operator");
  r.insert(r.end(), {"runs", "--timeout", "5"});
  EXPECT_EQ(run("modalab", r, &out), 3) << out;
  EXPECT_NE(out.find("the key does not match the certificate"), std::string::npos) << out;
  // Permissions tampered with: the signature no longer verifies.
  {
    std::ofstream f(keystore() + "/identities/servod/permissions.p7s", std::ios::app);
    f << "tampered\n";
  }
  const std::string p7 = keystore() + "/identities/servod/permissions.p7s";
  std::string text;
  {
    std::ifstream in(p7);
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  const auto at = text.find("<topic>");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, 7, "<topic>x");
  std::ofstream(p7) << text;
  auto s = as(keystore(), "servod");
  EXPECT_EQ(run("modalab-servod", s, &out, std::chrono::seconds(30)), 3) << out;
  EXPECT_NE(out.find("signature does not verify"), std::string::npos) << out;
  // Without --identity.
  auto k = dds();
  k.insert(k.end(), {"--keystore", keystore(), "runs", "--timeout", "5"});
  EXPECT_EQ(run("modalab", k, &out), 3) << out;
  EXPECT_NE(out.find("needs --identity"), std::string::npos) << out;
}

}  // namespace
}  // namespace modalab::testing
