// RequestServer under untrusted requests (issue 15), two participants in one process on a
// domain and partition of the test's own: a body above the limit and a flood beyond the
// queue are answered at once (bad request, busy) naming the limit, and the server keeps
// serving what it queued.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <map>
#include <thread>

#include "core/data/limits.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"
#include "services/common/rpc.h"

using namespace modalab;
using namespace modalab::services;
using namespace std::chrono_literals;
namespace fdds = eprosima::fastdds::dds;

namespace {

DdsOptions test_dds() {
  DdsOptions o;
  o.domain = 160 + int(::getpid() % 40);
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  o.partition = std::string("rpc-") + std::to_string(::getpid()) + "-" + info->name();
  return o;
}

// Raw requests and replies: what a client on another host may publish, unchecked.
struct RawClient {
  explicit RawClient(Participant& p, const std::string& service) : p(p) {
    requests = p.writer(p.topic<msg::RequestPubSubType>(request_topic(service)), "request_writer");
    // KEEP_ALL (the samples profile, 1024 deep): this reader is not the one under test, and
    // must not lose a reply while the test process is descheduled.
    replies = p.reader(p.topic<msg::ReplyPubSubType>(reply_topic(service)), "samples_reader");
  }
  ~RawClient() {
    p.remove(requests);
    p.remove(replies);
  }
  bool matched(std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      fdds::PublicationMatchedStatus pub;
      fdds::SubscriptionMatchedStatus sub;
      requests->get_publication_matched_status(pub);
      replies->get_subscription_matched_status(sub);
      if (pub.current_count > 0 && sub.current_count > 0) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  void send(const std::string& id, const std::string& body) {
    msg::Request r;
    r.request_id(id);
    r.client_id("raw");
    r.kind("work");
    r.body_json(body);
    ASSERT_TRUE(requests->write(&r));
  }
  // Takes replies until `count` distinct request ids are answered or `timeout` passes.
  void collect(size_t count, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    msg::Reply m;
    fdds::SampleInfo info;
    while (replies_by_id.size() < count && std::chrono::steady_clock::now() < end) {
      while (replies->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK)
        if (info.valid_data) {
          ++answers[m.request_id()];
          replies_by_id[m.request_id()] = m;
        }
      std::this_thread::sleep_for(5ms);
    }
  }
  Participant& p;
  fdds::DataWriter* requests = nullptr;
  fdds::DataReader* replies = nullptr;
  std::map<std::string, msg::Reply> replies_by_id;
  std::map<std::string, int> answers;
};

TEST(RequestServerLimits, AnOversizedBodyAndAFloodBeyondTheQueueAreAnsweredAndTheQueuedServed) {
  const DdsOptions o = test_dds();
  Participant server_side(o), client_side(o);
  std::atomic<bool> release{false};
  std::atomic<int> handled{0};
  RequestServer server(server_side, "limits", [&](RequestContext&) {
    while (!release) std::this_thread::sleep_for(2ms);  // the worker is busy until released
    std::this_thread::sleep_for(2ms);  // work takes time: replies within what the topic keeps (64)
    ++handled;
    return HandlerResult{};
  });
  RawClient client(client_side, "limits");
  ASSERT_TRUE(client.matched(20s));

  // A body one byte over the limit: refused at once, naming it, never queued.
  client.send("big", std::string(core::data::kMaxRequestBytes + 1, ' '));
  client.collect(1, 30s);
  ASSERT_EQ(client.replies_by_id.count("big"), 1u);
  EXPECT_EQ(client.replies_by_id["big"].status(), msg::REPLY_BAD_REQUEST);
  EXPECT_NE(client.replies_by_id["big"].message().find("more than the limit of 67108864"), std::string::npos)
      << client.replies_by_id["big"].message();

  // One request in the worker, kMaxQueuedRequests queued, the rest answered busy.
  const size_t flood = core::data::kMaxQueuedRequests + 1 + 40;
  for (size_t i = 0; i < flood; ++i) {
    client.send("r" + std::to_string(i), "{}");
    std::this_thread::sleep_for(1ms);  // paced: the topics keep the last 64 per writer
    if (i == 0) std::this_thread::sleep_for(100ms);  // the first reaches the worker
  }
  client.collect(1 + 40, 20s);
  size_t busy = 0;
  for (const auto& [id, reply] : client.replies_by_id)
    if (reply.status() == msg::REPLY_BUSY) {
      ++busy;
      EXPECT_NE(reply.message().find("256 requests queued"), std::string::npos) << reply.message();
    }
  EXPECT_EQ(busy, 40u);
  release = true;
  client.collect(flood + 1, 30s);
  EXPECT_EQ(client.replies_by_id.size(), flood + 1) << "every request answered";
  EXPECT_EQ(handled.load(), int(flood - 40)) << "every queued request served";
  for (const auto& [id, n] : client.answers) EXPECT_EQ(n, 1) << id << " answered " << n << " times";
}

}  // namespace
