// modalab-ingestd as a separate process, driven by this test as a DDS peer: bad blocks,
// unknown runs, conflicting descriptions and bad requests get a status that says why,
// nothing stored is touched, and the service keeps serving.
#include <limits>
#include <nlohmann/json.hpp>

#include "lab_fixture.h"
#include "services/common/rpc.h"
#include "tests/support/ingest_peer.h"

namespace modalab::testing {
namespace {
using namespace std::chrono_literals;
using nlohmann::json;

class IngestProtocol : public Lab {
 protected:
  void SetUp() override {
    Lab::SetUp();
    start_ingest();
    services::DdsOptions o;
    o.domain = domain_;
    o.partition = partition_;
    peer_ = std::make_unique<IngestPeer>(o);
    ASSERT_TRUE(peer_->wait_matched()) << "ingestd never matched the samples topic";
  }
  void TearDown() override {
    peer_.reset();
    Lab::TearDown();
  }
  static core::data::RunSpec spec(const std::string& id, uint32_t channels) {
    return IngestPeer::spec(id, channels, "protocol");
  }
  void describe(const core::data::RunSpec& r) { peer_->describe(r); }
  void send(const std::string& run, uint64_t seq, uint32_t channels, float value = 1.f,
            double fs = 1000) {
    peer_->send(run, seq, channels, value, fs);
  }
  // Waits for an ack of (run, "test") that satisfies `pred`.
  msg::IngestAck wait_ack(const std::string& run, const IngestPeer::AckPredicate& pred) {
    auto a = peer_->wait_ack(run, pred);
    if (!a) ADD_FAILURE() << "no matching ack for run " << run;
    return a.value_or(msg::IngestAck{});
  }

  std::unique_ptr<IngestPeer> peer_;
};

TEST_F(IngestProtocol, BadBlocksAreRejectedWithTheReasonAndNothingElseIsLost) {
  describe(spec("p1", 2));
  wait_ack("p1", [](auto& a) { return a.status() == msg::ACK_OK; });
  send("p1", 0, 2);
  auto a = wait_ack("p1", [](auto& a) { return a.stored_through() == 0; });
  EXPECT_EQ(a.status(), msg::ACK_OK);

  send("p1", 1, 2, std::numeric_limits<float>::quiet_NaN());
  a = wait_ack("p1", [](auto& a) { return a.status() == msg::ACK_REJECTED; });
  EXPECT_EQ(a.rejected_sequence(), 1);
  EXPECT_NE(a.message().find("nan"), std::string::npos) << a.message();
  EXPECT_NE(a.message().find("sample 57"), std::string::npos) << a.message();  // 50 + 7
  EXPECT_EQ(a.stored_through(), 0);

  send("p1", 2, 3);  // wrong channel count
  a = wait_ack("p1", [](auto& a) { return a.message().find("3 channels") != std::string::npos; });
  EXPECT_EQ(a.status(), msg::ACK_REJECTED);
  send("p1", 3, 2, 1.f, 2000);  // sample-rate mismatch
  a = wait_ack("p1", [](auto& a) { return a.message().find("sample rate") != std::string::npos; });

  // Re-sent valid, the gaps close and the store holds exactly the good blocks.
  send("p1", 1, 2);
  send("p1", 2, 2);
  send("p1", 3, 2);
  a = wait_ack("p1", [](auto& a) { return a.stored_through() == 3; });
  EXPECT_EQ(a.status(), msg::ACK_OK) << a.message();
}

TEST_F(IngestProtocol, UnknownRunsAndConflictingDescriptionsAreRefused) {
  send("ghost", 0, 2);
  auto a = wait_ack("ghost", [](auto& a) { return a.status() == msg::ACK_UNKNOWN_RUN; });
  EXPECT_NE(a.message().find("unknown run ghost"), std::string::npos) << a.message();

  describe(spec("p2", 2));
  wait_ack("p2", [](auto& a) { return a.status() == msg::ACK_OK; });
  send("p2", 0, 2);
  wait_ack("p2", [](auto& a) { return a.stored_through() == 0; });
  auto changed = spec("p2", 2);
  changed.channels[1].sample_rate_hz = 2000;
  changed.channels[0].sample_rate_hz = 2000;
  describe(changed);
  a = wait_ack("p2", [](auto& a) { return a.status() == msg::ACK_REJECTED; });
  EXPECT_NE(a.message().find("run refused"), std::string::npos) << a.message();
  EXPECT_EQ(a.stored_through(), 0);  // what was stored is untouched
}

TEST_F(IngestProtocol, BadRequestsGetAnErrorReplyAndTheServiceKeepsServing) {
  services::RequestClient client(peer_->participant(), "ingest", "protocol-test");
  ASSERT_TRUE(client.wait_for_service(20s));
  auto r = client.call("read_run", R"({"run_id": "missing"})", 20s);
  EXPECT_EQ(r.status(), msg::REPLY_BAD_REQUEST);
  EXPECT_NE(r.message().find("missing"), std::string::npos);
  r = client.call("fly", "{}", 20s);
  EXPECT_EQ(r.status(), msg::REPLY_BAD_REQUEST);
  EXPECT_NE(r.message().find("fly"), std::string::npos);
  r = client.call("list_runs", "{not json", 20s);
  EXPECT_EQ(r.status(), msg::REPLY_BAD_REQUEST);
  r = client.call("list_runs", "{}", 20s);
  EXPECT_EQ(r.status(), msg::REPLY_OK);
  EXPECT_TRUE(json::parse(r.result_json()).contains("runs"));
}

}  // namespace
}  // namespace modalab::testing
