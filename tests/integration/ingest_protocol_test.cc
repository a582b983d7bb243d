// modalab-ingestd as a separate process, driven by this test as a DDS peer: bad blocks,
// unknown runs, conflicting descriptions and bad requests get a status that says why,
// nothing stored is touched, and the service keeps serving.
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <nlohmann/json.hpp>
#include <thread>

#include "idl/modalabPubSubTypes.h"
#include "lab_fixture.h"
#include "services/common/convert.h"
#include "services/common/dds.h"
#include "services/common/rpc.h"

namespace modalab::testing {
namespace {
namespace dds = eprosima::fastdds::dds;
using namespace std::chrono_literals;
using nlohmann::json;

class IngestProtocol : public Lab {
 protected:
  void SetUp() override {
    Lab::SetUp();
    start_ingest();
    p_ = std::make_unique<services::Participant>(services::DdsOptions{domain_, partition_, ""});
    runs_ = p_->writer(p_->topic<msg::RunSpecPubSubType>(services::kRunsTopic), "state_writer");
    chans_ = p_->writer(p_->topic<msg::ChannelSpecPubSubType>(services::kChannelsTopic), "state_writer");
    samples_ = p_->writer(p_->topic<msg::SampleBlockPubSubType>(services::kSamplesTopic), "samples_writer");
    acks_ = p_->reader(p_->topic<msg::IngestAckPubSubType>(services::kAcksTopic), "state_reader");
    // The samples topic is VOLATILE: a block written before the ingest's reader matched
    // would never reach it, so wait for the match as the acquisition client's acks do.
    const auto end = std::chrono::steady_clock::now() + 20s;
    dds::PublicationMatchedStatus st;
    while (std::chrono::steady_clock::now() < end) {
      samples_->get_publication_matched_status(st);
      if (st.current_count > 0) break;
      std::this_thread::sleep_for(20ms);
    }
    ASSERT_GT(st.current_count, 0) << "ingestd never matched the samples topic";
  }
  void TearDown() override {
    p_.reset();
    Lab::TearDown();
  }
  core::data::RunSpec spec(const std::string& id, uint32_t channels) {
    core::data::RunSpec r;
    r.run_id = id;
    r.source = "test";
    r.rig = "protocol";
    for (uint32_t i = 0; i < channels; ++i) {
      core::data::ChannelSpec c;
      c.index = i;
      c.name = "c" + std::to_string(i);
      c.sample_rate_hz = 1000;
      r.channels.push_back(c);
    }
    return r;
  }
  void describe(const core::data::RunSpec& r) {
    msg::RunSpec m = services::to_msg(r);
    runs_->write(&m);
    for (const auto& c : r.channels) {
      msg::ChannelSpec cm = services::to_msg(r.run_id, c);
      chans_->write(&cm);
    }
  }
  void send(const std::string& run, uint64_t seq, uint32_t channels, float value = 1.f,
            double fs = 1000) {
    msg::SampleBlock b;
    b.run_id(run);
    b.source("test");
    b.sequence_number(seq);
    b.first_sample(seq * 50);
    b.channel_count(channels);
    b.sample_count(50);
    b.sample_rate_hz(fs);
    b.samples().assign(size_t(channels) * 50, 0.25f);
    b.samples()[7] = value;
    ASSERT_TRUE(samples_->write(&b));
  }
  // Waits for an ack of (run, "test") that satisfies `pred`.
  msg::IngestAck wait_ack(const std::string& run, const std::function<bool(const msg::IngestAck&)>& pred) {
    msg::IngestAck a;
    dds::SampleInfo info;
    const auto end = std::chrono::steady_clock::now() + 20s;
    while (std::chrono::steady_clock::now() < end) {
      while (acks_->take_next_sample(&a, &info) == ReturnCode_t::RETCODE_OK)
        if (info.valid_data && a.run_id() == run && pred(a)) return a;
      acks_->wait_for_unread_message({0, 100000000});
    }
    ADD_FAILURE() << "no matching ack for run " << run;
    return a;
  }

  std::unique_ptr<services::Participant> p_;
  dds::DataWriter *runs_ = nullptr, *chans_ = nullptr, *samples_ = nullptr;
  dds::DataReader* acks_ = nullptr;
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
  services::RequestClient client(*p_, "ingest", "protocol-test");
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
