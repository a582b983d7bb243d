// Analysis services scaled out (issue 17): several modalab-modald instances on one
// partition serve each request exactly once (one reply, one stored result), share the
// requests, and when the serving instance is killed with SIGKILL mid-request another takes
// the request over and the client still gets exactly one reply.
#include <csignal>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "lab_fixture.h"
#include "services/common/dds.h"
#include "services/common/rpc.h"
#include "storage/sqlite_store.h"

namespace modalab::testing {
namespace {
using nlohmann::json;

class ScaleOut : public Lab {
 protected:
  void start_modald(int count) {
    for (int i = 0; i < count; ++i) {
      auto a = dds();
      a.insert(a.end(), {"--store", store(), "--log-level", "debug"});
      modald_.emplace_back(bin("modalab-modald"), a, path("modald" + std::to_string(i) + ".log"));
    }
  }
  void TearDown() override {
    for (auto& m : modald_) m.terminate();
    modald_.clear();
    Lab::TearDown();
  }
  // The lab of both tests: ingestd, three modald on its store, and run `run_id` of `rig`.
  void start_lab_with_run(const std::string& rig, const std::string& run_id,
                          const std::string& seconds, const std::string& fs) {
    start_ingest();
    start_modald(3);
    auto acq = dds();
    acq.insert(acq.end(),
               {"simulate", rig, "--run", run_id, "--seconds", seconds, "--fs", fs, "--quiet"});
    ASSERT_EQ(run("modalab-acquire", acq), 0);
  }
  std::size_t stored_fits() {
    storage::SqliteStoreOptions o;
    o.read_only = true;
    o.create = false;
    return storage::open_sqlite_store(store(), o)->list_results("fit").size();
  }
  // The first instance whose log shows `what` within `limit`, or -1.
  int instance_whose_log_shows(const std::string& what, std::chrono::seconds limit) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < until) {
      for (int i = 0; i < int(modald_.size()); ++i)
        if (log_text(modald_log(i)).find(what) != std::string::npos) return i;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  void kill_instance(int i) {
    modald_[static_cast<std::size_t>(i)].signal(SIGKILL);
    modald_[static_cast<std::size_t>(i)].wait(std::chrono::seconds(10));
  }
  // The client's one reply (its last JSON line) once it exited 0: the result id it names.
  std::string result_id_replied(services::ChildProcess& client) {
    const auto st = client.wait(std::chrono::seconds(180));
    const std::string text = log_text("client.log");
    EXPECT_EQ(st.value_or(-1), 0) << text;
    const std::string line = last_json_line(text);
    EXPECT_FALSE(line.empty()) << text;
    return line.empty() ? "" : json::parse(line).value("result_id", "");
  }
  // Instances other than `killed` that said they took a request over.
  int instances_taking_over(int killed) {
    int n = 0;
    for (int i = 0; i < int(modald_.size()); ++i)
      if (i != killed && log_text(modald_log(i)).find("taking over request") != std::string::npos)
        ++n;
    return n;
  }
  static std::string modald_log(int i) { return "modald" + std::to_string(i) + ".log"; }
  std::vector<services::ChildProcess> modald_;
};

TEST_F(ScaleOut, ThreeInstancesServeThirtyRequestsFromThreeClientsEachOnce) {
  ASSERT_NO_FATAL_FAILURE(start_lab_with_run("lumped3", "r1", "10", "1024"));
  // Three clients, each one DDS participant sending ten requests one after the other.
  std::mutex m;
  std::vector<std::string> ids;
  std::vector<std::thread> clients;
  for (int c = 0; c < 3; ++c)
    clients.emplace_back([&, c] {
      services::DdsOptions o;
      o.domain = domain_;
      o.partition = partition_;
      services::Participant p(o);
      services::RequestClient client(p, "modal", "scale-out-client-" + std::to_string(c));
      if (!client.wait_for_service(std::chrono::seconds(30))) {
        std::lock_guard lock(m);
        ADD_FAILURE() << "client " << c << ": " << client.matching_state();
        return;
      }
      const json body{{"run_id", "r1"}, {"method", "ssi"}, {"band_hz", {10, 400}}};
      for (int k = 0; k < 10; ++k) {
        msg::Reply r;
        try {
          r = client.call("fit", body.dump(), std::chrono::seconds(120));
        } catch (const std::exception& e) {
          std::lock_guard lock(m);
          ADD_FAILURE() << "client " << c << " request " << k << ": " << e.what();
          ids.push_back("");
          continue;
        }
        std::lock_guard lock(m);
        EXPECT_EQ(r.status(), msg::REPLY_OK) << r.message();
        ids.push_back(
            r.status() == msg::REPLY_OK ? json::parse(r.result_json()).value("result_id", "") : "");
      }
    });
  for (auto& t : clients) t.join();
  // One reply per request, each naming its own stored result; nothing stored twice.
  const std::set<std::string> distinct(ids.begin(), ids.end());
  EXPECT_EQ(ids.size(), 30u);
  EXPECT_EQ(distinct.size(), 30u);
  EXPECT_EQ(distinct.count(""), 0u);
  EXPECT_EQ(stored_fits(), 30u);
  // The requests were shared: every instance served some (its log may still hold the last
  // lines in its buffer, so the count is the store's, above).
  for (int i = 0; i < 3; ++i)
    EXPECT_NE(log_text(modald_log(i)).find("stored as fit-"), std::string::npos)
        << "instance " << i << " served none";
}

TEST_F(ScaleOut, AKilledServingInstanceIsTakenOverAndTheClientGetsOneReply) {
  ASSERT_NO_FATAL_FAILURE(start_lab_with_run("synthetic:48", "wide", "60", "2048"));
  // A fit that takes several seconds: SSI over 48 channels, 100 block rows, orders to 240.
  auto a = dds();
  a.insert(a.end(), {"fit", "run:wide", "--method", "ssi", "--order", "2:240", "--block-rows",
                     "100", "--band", "10:400", "--json", "--timeout", "120"});
  services::ChildProcess client(bin("modalab"), a, path("client.log"));
  // Whoever serves it says so; kill that one.
  const int serving = instance_whose_log_shows("serving request", std::chrono::seconds(30));
  ASSERT_GE(serving, 0) << "no instance said it serves the request";
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  kill_instance(serving);
  EXPECT_EQ(result_id_replied(client), "fit-1");
  EXPECT_EQ(stored_fits(), 1u);
  EXPECT_EQ(instances_taking_over(serving), 1);
}

// The one window the takeover above does not reach: the serving instance stored the
// result and was killed before its reply went out. Every instance here holds its replies
// 4 s (MODALAB_FAULT_HOLD_REPLY_S, fault injection), so the kill lands in that window; the
// instance taking over computes the fit again, finds the request's result stored (the
// store keeps one result per request id) and replies with its id: one reply, one result.
TEST_F(ScaleOut, AnInstanceKilledAfterStoringBeforeReplyingLeavesOneStoredResult) {
  start_ingest();
  ::setenv("MODALAB_FAULT_HOLD_REPLY_S", "4", 1);  // for the modald instances only
  start_modald(3);
  ::unsetenv("MODALAB_FAULT_HOLD_REPLY_S");
  auto acq = dds();
  acq.insert(acq.end(),
             {"simulate", "lumped3", "--run", "r1", "--seconds", "10", "--fs", "1024", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", acq), 0);
  auto a = dds();
  a.insert(a.end(),
           {"fit", "run:r1", "--method", "ssi", "--band", "10:400", "--json", "--timeout", "60"});
  services::ChildProcess client(bin("modalab"), a, path("client.log"));
  const int stored = instance_whose_log_shows("stored as fit-1", std::chrono::seconds(60));
  ASSERT_GE(stored, 0) << "no instance stored the fit";
  ASSERT_EQ(stored_fits(), 1u);
  kill_instance(stored);
  EXPECT_EQ(result_id_replied(client), "fit-1");
  EXPECT_EQ(stored_fits(), 1u) << "the instance taking over stored the fit again";
  EXPECT_EQ(instances_taking_over(stored), 1);
}

}  // namespace
}  // namespace modalab::testing
