// Tests' side of the ingest protocol (docs/dds.md): a DDS participant that describes runs,
// publishes sample blocks and reads acks the way modalab-acquire does, with none of its
// retry logic, so a test decides exactly what the ingest sees. Used by the in-process
// pipeline tests (tests/unit/services) and the separate-process protocol tests
// (tests/integration).
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "core/data/run.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/convert.h"
#include "services/common/dds.h"

namespace modalab::testing {

class IngestPeer {
 public:
  using AckPredicate = std::function<bool(const msg::IngestAck&)>;

  explicit IngestPeer(const services::DdsOptions& dds)
      : p_(std::make_unique<services::Participant>(dds)) {
    runs_ = p_->writer(p_->topic<msg::RunSpecPubSubType>(services::kRunsTopic), "state_writer");
    chans_ =
        p_->writer(p_->topic<msg::ChannelSpecPubSubType>(services::kChannelsTopic), "state_writer");
    samples_ = p_->writer(p_->topic<msg::SampleBlockPubSubType>(services::kSamplesTopic),
                          "samples_writer");
    acks_ = p_->reader(p_->topic<msg::IngestAckPubSubType>(services::kAcksTopic), "state_reader");
  }

  services::Participant& participant() { return *p_; }

  // The samples topic is VOLATILE: a block written before the ingest's reader matched
  // never reaches it. True once an ingest matched, false after `timeout`.
  bool wait_matched(std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    eprosima::fastdds::dds::PublicationMatchedStatus st;
    for (auto end = std::chrono::steady_clock::now() + timeout;
         std::chrono::steady_clock::now() < end;
         std::this_thread::sleep_for(std::chrono::milliseconds(20))) {
      samples_->get_publication_matched_status(st);
      if (st.current_count > 0) return true;
    }
    return false;
  }

  // A run of `channels` channels c0, c1, ... at 1000 Hz from source "test".
  static core::data::RunSpec spec(const std::string& id, uint32_t channels,
                                  const std::string& rig = "test") {
    core::data::RunSpec r;
    r.run_id = id;
    r.source = "test";
    r.rig = rig;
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

  // A RunSpec as given, unchecked (what a faulty or hostile peer may publish).
  void describe_raw(const msg::RunSpec& m) { runs_->write(const_cast<msg::RunSpec*>(&m)); }

  // Block `seq` of `run` (source "test"): 50 samples per channel, all 0.25 except the 8th
  // value, which is `value` (NaN makes a bad block).
  void send(const std::string& run, uint64_t seq, uint32_t channels, float value = 1.f,
            double sample_rate_hz = 1000) {
    msg::SampleBlock b;
    b.run_id(run);
    b.source("test");
    b.sequence_number(seq);
    b.first_sample(seq * 50);
    b.channel_count(channels);
    b.sample_count(50);
    b.sample_rate_hz(sample_rate_hz);
    b.samples().assign(size_t(channels) * 50, 0.25f);
    b.samples()[7] = value;
    ASSERT_TRUE(samples_->write(&b));
  }

  // The first ack of `run` satisfying `pred` within `timeout`, or nullopt. `each` sees
  // every ack of `run` received on the way (tests check invariants with it).
  std::optional<msg::IngestAck> wait_ack(
      const std::string& run, const AckPredicate& pred,
      std::chrono::milliseconds timeout = std::chrono::seconds(20),
      const std::function<void(const msg::IngestAck&)>& each = {}) {
    msg::IngestAck a;
    eprosima::fastdds::dds::SampleInfo info;
    for (auto end = std::chrono::steady_clock::now() + timeout;
         std::chrono::steady_clock::now() < end;) {
      while (acks_->take_next_sample(&a, &info) == ReturnCode_t::RETCODE_OK) {
        if (!info.valid_data || a.run_id() != run) continue;
        if (each) each(a);
        if (pred(a)) return a;
      }
      acks_->wait_for_unread_message({0, 20000000});
    }
    return std::nullopt;
  }

 private:
  std::unique_ptr<services::Participant> p_;
  eprosima::fastdds::dds::DataWriter *runs_ = nullptr, *chans_ = nullptr, *samples_ = nullptr;
  eprosima::fastdds::dds::DataReader* acks_ = nullptr;
};

}  // namespace modalab::testing
