// DDS Security between real processes (issue 14): a lab keystore made by `modalab security`,
// a secured ingestd, and acquisition clients with and without a valid identity of it.
// Only enrolled identities store anything; the refused ones get the reason, and the
// service keeps serving the authorised clients meanwhile.
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/io/time_history.h"
#include "core/sim/rig.h"
#include "lab_fixture.h"
#include "storage/sqlite_store.h"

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
  // The environment that runs a child `offset` ("+2d") in the future: libfaketime
  // (deploy/install-deps.sh), the monotonic clock left alone so that timers keep time.
  struct FutureClock {
    explicit FutureClock(const std::string& offset) {
      ::setenv("LD_PRELOAD", kLibFaketime, 1);
      ::setenv("FAKETIME", offset.c_str(), 1);
      ::setenv("FAKETIME_DONT_FAKE_MONOTONIC", "1", 1);
    }
    ~FutureClock() {
      for (const char* v : {"LD_PRELOAD", "FAKETIME", "FAKETIME_DONT_FAKE_MONOTONIC"})
        ::unsetenv(v);
    }
  };
  static constexpr const char* kLibFaketime =
      "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1";
  int acquire(const std::string& keystore_dir, const std::string& identity,
              const std::string& run_id, std::string* out, int timeout_s = 30) {
    auto a = keystore_dir.empty() ? dds() : as(keystore_dir, identity);
    a.insert(a.end(), {"simulate", "lumped3", "--run", run_id, "--seconds", "2", "--quiet",
                       "--timeout", std::to_string(timeout_s)});
    return run("modalab-acquire", a, out);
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
  ASSERT_EQ(
      run("modalab", {"security", "init", keystore(), "--lab", "lab-one", "--days", "30"}, &out), 0)
      << out;
  ASSERT_EQ(
      run("modalab",
          {"security", "add", keystore(), "stand1", "--role", "acquire", "--partition", partition_},
          &out),
      0)
      << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand2", "--role", "acquire"}, &out), 0)
      << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "alice", "--role", "viewer"}, &out), 0)
      << out;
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
  const core::io::TimeHistory expected =
      core::sim::record_time_history(*core::sim::make_rig("lumped3", ro), 2);
  const core::io::TimeHistory got = core::io::read_csv_time_history(csv);
  ASSERT_EQ(got.samples.size(), expected.samples.size());
  for (size_t c = 0; c < got.samples.size(); ++c)
    EXPECT_EQ(got.samples[c], expected.samples[c]) << "channel " << c;

  // No identity: the secured lab does not answer; the client says it may need --keystore.
  EXPECT_EQ(acquire("", "", "nobody1", &out, 5), 5) << out;
  EXPECT_NE(out.find("--keystore"), std::string::npos) << out;
  // A viewer may not publish samples (nor describe runs): refused at once, naming the rule.
  EXPECT_EQ(acquire(keystore(), "alice", "viewer1", &out), 3) << out;
  EXPECT_NE(out.find("identity alice (viewer) may not publish modalab/runs"), std::string::npos)
      << out;
  // A stand confined to its partition, elsewhere.
  auto other = as(keystore(), "stand1");
  other[3] = partition_ + "-elsewhere";
  other.insert(other.end(),
               {"simulate", "lumped3", "--run", "elsewhere1", "--seconds", "1", "--quiet"});
  EXPECT_EQ(run("modalab-acquire", other, &out), 3) << out;
  EXPECT_NE(out.find("may not join partition"), std::string::npos) << out;
  // Another lab's keystore: nothing matches, nothing stored.
  const std::string foreign = path("foreign");
  ASSERT_EQ(run("modalab", {"security", "init", foreign, "--lab", "lab-two"}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", foreign, "stand1", "--role", "acquire"}, &out), 0)
      << out;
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
  // The store says who described and wrote each run: the subject the handshake proved.
  auto r = as(keystore(), "alice");
  r.insert(r.end(), {"runs", "--json"});
  ASSERT_EQ(run("modalab", r, &out), 0) << out;
  const json listing = json::parse(out.substr(out.find('{')));
  for (const auto& run_entry : listing["runs"]) {
    EXPECT_EQ(run_entry["described_by"], json::array({"CN=stand1,O=lab-one"})) << run_entry.dump();
    EXPECT_EQ(run_entry["written_by"], json::array({"CN=stand1,O=lab-one"})) << run_entry.dump();
  }
  r.pop_back();
  ASSERT_EQ(run("modalab", r, &out), 0) << out;
  EXPECT_NE(out.find("CN=stand1,O=lab-one / CN=stand1,O=lab-one"), std::string::npos) << out;
  // And `status` says which identity each process authenticated as.
  auto st = as(keystore(), "operator");
  st.insert(st.end(), {"status", "--json"});
  ASSERT_EQ(run("modalab", st, &out), 0) << out;
  const json status = json::parse(out.substr(out.find('{')));
  bool ingest_seen = false;
  for (const auto& process : status["processes"])
    if (process["name"] == "modalab-ingestd") {
      ingest_seen = true;
      EXPECT_EQ(process["identity"], "CN=ingestd,O=lab-one") << process.dump();
    }
  EXPECT_TRUE(ingest_seen) << out;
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
  fs::copy_file(keystore() + "/identities/modald/key.pem",
                keystore() + "/identities/operator/key.pem", fs::copy_options::overwrite_existing);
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

// An eavesdropper on the wire (issue 14): a packet capture (tcpdump, every interface) of a
// run streamed over UDP only (shared memory never reaches a wire) holds the run id and
// the samples' bytes when unsecured, and neither when secured: the capture proves both.
TEST_F(SecuredLab, APacketCaptureOfASecuredRunHoldsNeitherTheSamplesNorTheRunId) {
  const std::string tcpdump =
      fs::exists("/usr/bin/tcpdump") ? "/usr/bin/tcpdump" : "/usr/sbin/tcpdump";
  if (!fs::exists(tcpdump)) GTEST_SKIP() << "no tcpdump (deploy/install-deps.sh installs it)";
  if (::geteuid() != 0) GTEST_SKIP() << "capturing packets needs root";
  std::string out;
  ASSERT_EQ(run("modalab", {"security", "init", keystore(), "--lab", "wire-lab"}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand1", "--role", "acquire"}, &out), 0)
      << out;
  // The lab's profiles with UDPv4 as the only transport.
  std::string qos;
  {
    std::ifstream in(std::string(MODALAB_SOURCE_DIR) + "/deploy/qos/modalab.xml");
    std::stringstream ss;
    ss << in.rdbuf();
    qos = ss.str();
  }
  const std::string shm = "<transport_id>modalab_shm</transport_id>";
  const auto at = qos.find(shm, qos.find("<userTransports>"));
  ASSERT_NE(at, std::string::npos);
  qos.erase(at, shm.size());
  const std::string qos_file = path("udp-only.xml");
  std::ofstream(qos_file) << qos;
  ::setenv("MODALAB_QOS", qos_file.c_str(), 1);
  // What an eavesdropper looks for: 4 consecutive samples of channel 0 in block 10 (50 ms
  // blocks of 102 samples, channel-major, float32 little-endian as CDR writes them).
  core::sim::RigOptions ro;
  ro.sample_rate_hz = 2048;
  const core::io::TimeHistory rig =
      core::sim::record_time_history(*core::sim::make_rig("lumped3", ro), 2);
  std::string sample_bytes(16, '\0');
  std::memcpy(sample_bytes.data(), rig.samples[0].data() + 1021, 16);
  ASSERT_NE(rig.samples[0][1021], 0.0f);
  // The RTPS ports of this test's domain (7400 + 250 d .. + 249).
  const int base = 7400 + 250 * domain_;
  auto capture = [&](bool secured, const std::string& run_id) {
    const std::string pcap = path(run_id + ".pcap");
    services::ChildProcess dump(
        tcpdump,
        {"-i", "any", "--immediate-mode", "-U", "-n", "-w", pcap, "udp", "portrange",
         std::to_string(base) + "-" + std::to_string(base + 249)},
        path(run_id + "-tcpdump.log"));
    for (int i = 0;
         i < 50 && log_text(run_id + "-tcpdump.log").find("listening on") == std::string::npos; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    auto ia = secured ? as(keystore(), "ingestd") : dds();
    ia.insert(ia.end(), {"--store", path(run_id + ".db")});
    ingest_.emplace(bin("modalab-ingestd"), ia, path(run_id + "-ingestd.log"));
    std::string acq;
    EXPECT_EQ(acquire(secured ? keystore() : "", "stand1", run_id, &acq), 0) << acq;
    EXPECT_EQ(stop_ingest(), 0);
    std::this_thread::sleep_for(
        std::chrono::milliseconds(1500));  // let tcpdump write what it holds
    dump.signal(SIGINT);
    EXPECT_TRUE(dump.wait(std::chrono::seconds(10)).has_value());
    std::ifstream in(pcap, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  const std::string clear_id = "wire-clear-" + std::to_string(::getpid());
  const std::string secret_id = "wire-secret-" + std::to_string(::getpid());
  const std::string clear = capture(false, clear_id);
  const std::string secret = capture(true, secret_id);
  ::unsetenv("MODALAB_QOS");
  // The secured capture saw the whole run go by: more than its 64 KiB of samples.
  const size_t sample_total = rig.samples.size() * rig.samples[0].size() * sizeof(float);
  EXPECT_GT(secret.size(), sample_total);
  EXPECT_NE(clear.find(clear_id), std::string::npos) << "the unsecured capture lacks the run id";
  EXPECT_NE(clear.find(sample_bytes), std::string::npos)
      << "the unsecured capture lacks the samples";
  EXPECT_EQ(secret.find(secret_id), std::string::npos) << "the run id is readable on the wire";
  EXPECT_EQ(secret.find(sample_bytes), std::string::npos) << "samples are readable on the wire";
  std::printf(
      "  capture: unsecured %zu bytes (run id and samples found), secured %zu bytes (neither)\n",
      clear.size(), secret.size());
}

// The whole demo secured: its own keystore, every service as its identity, the runs
// streamed by an acquire identity and everything else as the operator; the same steps
// and files as unsecured (20 s tests streamed with 256 blocks in flight once aborted
// Fast DDS 2.9.1 under whole-message protection, see docs/security.md).
TEST_F(SecuredLab, TheDemoRunsSecured) {
  std::string out;
  const std::string dir = path("demo");
  auto a = dds();
  a.insert(a.end(), {"demo", "--secure", "--out", dir, "--seconds", "20"});
  ASSERT_EQ(run("modalab", a, &out, std::chrono::seconds(240)), 0) << out;
  EXPECT_NE(out.find("secured: keystore"), std::string::npos) << out;
  EXPECT_NE(out.find("8. the joint identified"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(dir + "/keystore/identities/stand/key.pem"));
  auto th = core::io::read_uff_time_history(dir + "/demo-lumped3-random.uff");
  EXPECT_EQ(th.samples.size(), 4u);
  EXPECT_EQ(th.samples[0].size(), 40960u);  // 20 s at 2048 Hz
}

// An identity past its validity. The service's plugins refuse its handshake (the service
// runs two days ahead, where stand1's one-day certificate and grant have expired and the
// 30-day ones have not), log who knocked, and keep serving a valid stand meanwhile; the
// client itself, on a clock where it has expired, refuses to start and says when.
TEST_F(SecuredLab, AnExpiredIdentityIsRefusedByTheServiceAndByItsOwnClient) {
  ASSERT_TRUE(fs::exists(kLibFaketime)) << "libfaketime is missing: run deploy/install-deps.sh";
  std::string out;
  ASSERT_EQ(
      run("modalab", {"security", "init", keystore(), "--lab", "lab-one", "--days", "30"}, &out), 0)
      << out;
  ASSERT_EQ(
      run("modalab", {"security", "add", keystore(), "stand1", "--role", "acquire", "--days", "1"},
          &out),
      0)
      << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand2", "--role", "acquire"}, &out), 0)
      << out;
  {
    FutureClock in_two_days("+2d");
    start_secured_ingest("ingestd.log");
  }
  EXPECT_EQ(acquire(keystore(), "stand1", "expired1", &out, 5), 5) << out;
  EXPECT_NE(out.find("refuse this identity"), std::string::npos) << out;
  ASSERT_EQ(acquire(keystore(), "stand2", "valid1", &out), 0) << out;
  EXPECT_EQ(stored_runs(), (std::vector<std::string>{"valid1"}));
  const std::string log = log_text("ingestd.log");
  EXPECT_NE(log.find("failed authentication"), std::string::npos) << log;

  auto a = as(keystore(), "stand1");
  a.insert(a.end(), {"simulate", "lumped3", "--run", "expired2", "--seconds", "1", "--quiet"});
  services::ChildProcess late = [&] {
    FutureClock in_two_days("+2d");
    return services::ChildProcess(bin("modalab-acquire"), a, path("late.log"));
  }();
  const auto st = late.wait(std::chrono::seconds(30));
  ASSERT_TRUE(st);
  EXPECT_EQ(*st, 3) << log_text("late.log");
  EXPECT_NE(log_text("late.log").find("expired on"), std::string::npos) << log_text("late.log");
  EXPECT_EQ(stored_runs(), (std::vector<std::string>{"valid1"}));
}

// kill -9 of a secured ingestd in the middle of a stream: the restarted service
// authenticates the stand again, resumes after the last stored block, and the run is
// whole: every block once, bit-exact against the rig's deterministic generator.
TEST_F(SecuredLab, KillingASecuredIngestMidStreamLosesAndDuplicatesNothing) {
  std::string out;
  ASSERT_EQ(run("modalab", {"security", "init", keystore()}, &out), 0) << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand1", "--role", "acquire"}, &out), 0)
      << out;
  start_secured_ingest("ingestd-1.log");
  const double seconds = 8;
  auto a = as(keystore(), "stand1");
  a.insert(a.end(),
           {"simulate", "lumped3", "--run", "crash1", "--seconds", "8", "--realtime", "--json"});
  services::ChildProcess acquire_process(bin("modalab-acquire"), a, path("acquire.log"));
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ASSERT_TRUE(acquire_process.running()) << log_text("acquire.log");
  kill_ingest();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  start_secured_ingest("ingestd-2.log");
  const auto st = acquire_process.wait(std::chrono::seconds(90));
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  EXPECT_NE(log_text("ingestd-2.log").find("resuming after block"), std::string::npos)
      << log_text("ingestd-2.log");

  core::sim::RigOptions ro;
  ro.sample_rate_hz = 2048;
  const core::io::TimeHistory expected =
      core::sim::record_time_history(*core::sim::make_rig("lumped3", ro), seconds);
  const std::string csv = path("crash1.csv");
  auto e = as(keystore(), "operator");
  e.insert(e.end(), {"export", "crash1", "--format", "csv", "-o", csv});
  ASSERT_EQ(run("modalab", e, &out), 0) << out;
  const core::io::TimeHistory got = core::io::read_csv_time_history(csv);
  ASSERT_EQ(got.samples.size(), expected.samples.size());
  for (size_t c = 0; c < got.samples.size(); ++c)
    EXPECT_EQ(got.samples[c], expected.samples[c]) << "channel " << c;
  storage::SqliteStoreOptions o;
  o.read_only = true;
  auto s = storage::open_sqlite_store(store(), o);
  const auto r = s->find_run("crash1");
  ASSERT_TRUE(r);
  const uint64_t n = expected.samples[0].size(), per_block = 102;  // 50 ms blocks at 2048 Hz
  EXPECT_EQ(r->blocks, (n + per_block - 1) / per_block) << "no block lost, none stored twice";
  EXPECT_EQ(r->samples, n);
  for (const auto& src : s->sources("crash1")) EXPECT_TRUE(s->gaps("crash1", src).empty());
}

// --protection sign: authenticated (GMAC) but readable; runs flow and are stored like
// encrypted ones (payload-level SIGN failed to decode in Fast DDS 2.9.1, so the
// governance signs every submessage instead, which covers the payloads).
TEST_F(SecuredLab, ASignedLabStoresRunsToo) {
  std::string out;
  ASSERT_EQ(run("modalab", {"security", "init", keystore(), "--protection", "sign"}, &out), 0)
      << out;
  ASSERT_EQ(run("modalab", {"security", "add", keystore(), "stand1", "--role", "acquire"}, &out), 0)
      << out;
  start_secured_ingest("ingestd.log");
  ASSERT_EQ(acquire(keystore(), "stand1", "signed1", &out), 0) << out;
  EXPECT_EQ(stored_runs(), (std::vector<std::string>{"signed1"}));
}

}  // namespace
}  // namespace modalab::testing
