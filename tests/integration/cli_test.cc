// The lab client's subcommands against real processes: up, status, echo, runs, demo, and
// replay of UFF files written by other tools.
#include <signal.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/io/time_history.h"
#include "lab_fixture.h"

namespace modalab::testing {
namespace {
using nlohmann::json;
using namespace std::chrono_literals;

class Cli : public Lab {};

// `modalab up` starts the services; `status` lists them with version and host; Ctrl-C
// (SIGINT) stops them cleanly.
class CliUp : public Cli {
 protected:
  // `modalab status --json` until modalab-ingestd reports ready (at most 10 tries): the
  // processes it lists; none (and a failure) if `status` fails.
  json processes_once_ingest_is_ready() {
    std::string out;
    json procs;
    for (int attempt = 0; attempt < 10; ++attempt) {
      auto s = dds();
      s.insert(s.end(), {"status", "--json", "--wait", "2"});
      if (const int rc = run("modalab", s, &out); rc != 0) {
        ADD_FAILURE() << "modalab status exited " << rc << ": " << out;
        return json::array();
      }
      procs = json::parse(out.substr(out.find('{')))["processes"];
      bool ingest = false;
      for (auto& p : procs) ingest |= p["name"] == "modalab-ingestd" && p["state"] == "ready";
      if (ingest) break;
    }
    return procs;
  }
};

TEST_F(CliUp, UpStartsServicesThatStatusListsAndSigintStops) {
  auto a = dds();
  a.insert(a.end(), {"up", "--store", store()});
  services::ChildProcess up(bin("modalab"), a, path("up.log"));
  const json procs = processes_once_ingest_is_ready();
  const std::string out = procs.dump();
  bool found = false;
  for (auto& p : procs)
    if (p["name"] == "modalab-ingestd") {
      found = true;
      EXPECT_EQ(p["version"], MODALAB_VERSION);
      EXPECT_EQ(p["role"], "service");
      EXPECT_FALSE(p["host"].get<std::string>().empty());
      EXPECT_TRUE(p["detail"].contains("blocks_stored"));
    }
  ASSERT_TRUE(found) << out;
  up.signal(SIGINT);
  auto st = up.wait(20s);
  ASSERT_TRUE(st);
  EXPECT_EQ(*st, 0) << log_text("up.log");
  EXPECT_NE(log_text("up.log").find("modalab-ingestd stopped (status 0)"), std::string::npos)
      << log_text("up.log");
}

// `modalab up` killed with SIGKILL (no destructor runs): its services stop by themselves
// (the kernel's parent-death signal), instead of serving on as orphans nobody stops.
TEST_F(CliUp, UpKilledLeavesNoServiceRunning) {
  auto a = dds();
  a.insert(a.end(), {"up", "--store", store()});
  services::ChildProcess up(bin("modalab"), a, path("up.log"));
  processes_once_ingest_is_ready();
  std::vector<pid_t> services;  // from the lines "started modalab-X (pid N)"
  std::istringstream in(log_text("up.log"));
  for (std::string line; std::getline(in, line);)
    if (auto at = line.find("(pid ");
        at != std::string::npos && line.find("started modalab-") != std::string::npos)
      services.push_back(pid_t(std::stol(line.substr(at + 5))));
  ASSERT_EQ(services.size(), 5u) << log_text("up.log");  // ingestd, modald, synthd, servod, reduced
  up.signal(SIGKILL);
  ASSERT_TRUE(up.wait(10s));
  // Gone: no such process, or a zombie waiting for its new parent to reap it.
  auto alive = [](pid_t pid) {
    std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
    std::string text;
    if (!std::getline(stat, text)) return false;
    const auto paren = text.rfind(')');
    return paren != std::string::npos && paren + 2 < text.size() && text[paren + 2] != 'Z';
  };
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  for (pid_t pid : services) {
    while (alive(pid) && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(50ms);
    EXPECT_FALSE(alive(pid)) << "service pid " << pid << " still runs after modalab up was killed";
    if (alive(pid)) ::kill(pid, SIGKILL);
  }
}

TEST_F(Cli, EchoPrintsAcksAsJsonLinesAndAsReadableLines) {
  start_ingest();
  auto e = dds();
  e.insert(e.end(), {"echo", "acks", "--json", "--count", "3", "--seconds", "60"});
  services::ChildProcess echo_json(bin("modalab"), e, path("echo-json.log"));
  auto r = dds();
  r.insert(r.end(), {"echo", "modalab/runs", "--count", "1", "--seconds", "60"});
  services::ChildProcess echo_runs(bin("modalab"), r, path("echo-runs.log"));
  std::this_thread::sleep_for(1500ms);  // let both subscribers match
  auto a = dds();
  // Real time, so acks (KEEP_LAST 1 per run and source) are not coalesced before echo reads.
  a.insert(a.end(),
           {"simulate", "lumped3", "--run", "echo1", "--seconds", "2", "--realtime", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", a), 0);
  ASSERT_EQ(echo_json.wait(30s).value_or(-1), 0);
  ASSERT_EQ(echo_runs.wait(30s).value_or(-1), 0);
  int lines = 0;
  std::istringstream in(log_text("echo-json.log"));
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] != '{') continue;
    json j = json::parse(line);
    EXPECT_EQ(j["run_id"], "echo1");
    EXPECT_TRUE(j.contains("stored_through"));
    ++lines;
  }
  EXPECT_EQ(lines, 3);
  const std::string runs = log_text("echo-runs.log");
  EXPECT_NE(runs.find("modalab/runs: run_id=echo1"), std::string::npos) << runs;
  EXPECT_NE(runs.find("channel_count=4"), std::string::npos) << runs;
  std::string out;
  auto bad = dds();
  bad.insert(bad.end(), {"echo", "nonsense", "--seconds", "1"});
  EXPECT_EQ(run("modalab", bad, &out), 3);
  EXPECT_NE(out.find("unknown topic 'nonsense'"), std::string::npos) << out;
}

TEST_F(Cli, DemoRunsWithoutAnySetUp) {
  std::string out;
  const std::string dir = path("demo");
  auto a = dds();
  a.insert(a.end(), {"demo", "--out", dir, "--seconds", "2"});
  ASSERT_EQ(run("modalab", a, &out, std::chrono::seconds(180)), 0) << out;
  for (const char* f :
       {"demo-lumped3-random.uff", "demo-impact3-hammer.csv", "demo-traction-drive.uff"})
    EXPECT_TRUE(std::filesystem::exists(dir + "/" + f)) << f << "\n" << out;
  auto th = core::io::read_uff_time_history(dir + "/demo-lumped3-random.uff");
  EXPECT_EQ(th.samples.size(), 4u);
  EXPECT_EQ(th.samples[0].size(), 4096u);  // 2 s at 2048 Hz
}

// Files written by Siemens Test.Lab and others (../shared/data/uff) replay as runs.
TEST_F(Cli, ForeignUffTimeHistoriesReplayAndExportIdentically) {
  start_ingest();
  const std::string shared = std::string(MODALAB_SHARED_DATA) + "/uff/";
  for (const char* f : {"Sample_UFF58b_bin.uff", "binary8byte.uff"}) {
    const std::string id = std::string("foreign-") + (f[0] == 'S' ? "58b" : "8byte");
    auto a = dds();
    a.insert(a.end(), {"replay", shared + f, "--run", id, "--quiet"});
    ASSERT_EQ(run("modalab-acquire", a), 0) << f;
    auto e = dds();
    const std::string out = path(id + ".uff");
    e.insert(e.end(), {"export", id, "--format", "uff58b", "-o", out});
    ASSERT_EQ(run("modalab", e), 0);
    auto in = core::io::time_history_from_uff(core::io::read_uff(shared + f), shared + f);
    auto back = core::io::read_uff_time_history(out);
    ASSERT_EQ(back.samples.size(), in.samples.size());
    EXPECT_EQ(back.spec.channels[0].sample_rate_hz, in.spec.channels[0].sample_rate_hz);
    EXPECT_EQ(back.samples[0], in.samples[0]) << f;
  }
}

}  // namespace
}  // namespace modalab::testing
