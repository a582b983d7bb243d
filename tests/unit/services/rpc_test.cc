// RequestServer under untrusted requests (issue 15), two participants in one process on a
// domain and partition of the test's own: a body above the limit and a flood beyond the
// queue are answered at once (bad request, busy) naming the limit, and the server keeps
// serving what it queued.
#include "services/common/rpc.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <set>
#include <thread>

#include "../../support/test_domain.h"
#include "core/data/limits.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/dds.h"

using namespace modalab;
using namespace modalab::services;
using namespace std::chrono_literals;
namespace fdds = eprosima::fastdds::dds;

namespace {

DdsOptions test_dds() {
  DdsOptions o;
  // 160..199, one no other test process holds (held until this process ends).
  static const modalab::testing::TestDomain domain(160, 40, unsigned(::getpid()));
  o.domain = domain.id();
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
  void send(const std::string& id, const std::string& body, const std::string& kind = "work") {
    msg::Request r;
    r.request_id(id);
    r.client_id("raw");
    r.kind(kind);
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
  EXPECT_NE(client.replies_by_id["big"].message().find("more than the limit of 67108864"),
            std::string::npos)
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

// Lookups (RequestServer's `lookups` kinds, e.g. a stored result's read_result): answered by
// every instance of a one-instance service, at once while an analysis runs, and left out of
// the served figures. The analysis itself is still served once.
TEST(RequestLookups, EveryInstanceAnswersALookupAtOnceWhileItsAnalysisRuns) {
  const DdsOptions o = test_dds();
  Participant side_a(o), side_b(o), client_side(o);
  std::atomic<bool> release{false};
  std::atomic<int> analyses{0};
  auto handler = [&](RequestContext& ctx) {
    if (ctx.request().kind() == "lookup") return HandlerResult{"{\"lookup\": true}", "ok"};
    ++analyses;
    while (!release && !ctx.stopping()) std::this_thread::sleep_for(5ms);
    return HandlerResult{"{\"analysis\": true}", "ok"};
  };
  RequestServer a(side_a, "lookups", handler, ServeMode::kOneInstance, {"lookup"});
  RequestServer b(side_b, "lookups", handler, ServeMode::kOneInstance, {"lookup"});
  RawClient raw(client_side, "lookups");
  ASSERT_TRUE(raw.matched(20s));
  RequestClient client(client_side, "lookups", "lookup-client");
  ASSERT_TRUE(client.wait_for_service(20s)) << client.matching_state();
  // Each instance must see the other's claims before the analysis is elected.
  const auto seen_by_both = std::chrono::steady_clock::now() + 20s;
  while ((a.claim_writers_matched() < 2 || b.claim_writers_matched() < 2) &&
         std::chrono::steady_clock::now() < seen_by_both)
    std::this_thread::sleep_for(10ms);
  ASSERT_GE(a.claim_writers_matched(), 2);
  ASSERT_GE(b.claim_writers_matched(), 2);
  raw.send("analysis-1", "{}");
  const auto until = std::chrono::steady_clock::now() + 10s;
  while (analyses == 0 && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(10ms);
  ASSERT_EQ(analyses.load(), 1) << "the analysis did not start";

  const auto t0 = std::chrono::steady_clock::now();
  size_t unanswered = 99;
  const auto replies = RequestClient::call_each(
      {&client}, "lookup", "{}", 10s, 100ms, [] { return size_t(2); }, &unanswered);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(replies.size(), 2u) << "unanswered " << unanswered;
  for (const auto& r : replies) {
    EXPECT_EQ(r.status(), msg::REPLY_OK) << r.message();
    EXPECT_EQ(r.result_json(), "{\"lookup\": true}");
  }
  EXPECT_EQ(unanswered, 0u);
  EXPECT_LT(took, 5.0) << "a lookup waited behind the analysis";
  EXPECT_EQ(analyses.load(), 1);  // still running: nobody answered it yet
  EXPECT_EQ(a.served() + b.served(), 0u);

  release = true;
  // The raw reader sees every reply on the topic, the lookups' too.
  const auto wait_until = std::chrono::steady_clock::now() + 10s;
  while (!raw.replies_by_id.count("analysis-1") && std::chrono::steady_clock::now() < wait_until)
    raw.collect(raw.replies_by_id.size() + 1, 100ms);
  ASSERT_EQ(raw.replies_by_id.count("analysis-1"), 1u);
  std::this_thread::sleep_for(300ms);  // a second server of it would have answered by now
  raw.collect(raw.replies_by_id.size() + 1, 100ms);
  EXPECT_EQ(raw.answers["analysis-1"], 1);
  EXPECT_EQ(analyses.load(), 1);
  EXPECT_EQ(a.served() + b.served(), 1u);
}

// Shards (issue 17): one service in three partitions, a client whose endpoints are in all
// three by a pattern. call_each gathers one reply from each; a request addressed to one
// instance (kToInstanceKey) is served by that one alone and left by the others.
TEST(RequestAddressing, CallEachGathersEveryShardAndAnAddressedRequestIsServedByItsInstanceAlone) {
  const DdsOptions base = test_dds();
  std::vector<std::unique_ptr<Participant>> sides;
  std::vector<std::unique_ptr<RequestServer>> servers;
  std::atomic<int> served[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    DdsOptions o = base;
    o.partition = base.partition + "-" + char('a' + k);
    sides.push_back(std::make_unique<Participant>(o));
    servers.push_back(
        std::make_unique<RequestServer>(*sides.back(), "shards", [&served, k](RequestContext&) {
          ++served[k];
          return HandlerResult{"{\"shard\": " + std::to_string(k) + "}", "ok"};
        }));
  }
  DdsOptions co = base;
  co.partition = base.partition + "-client";  // in none of the three
  Participant client_side(co);
  RequestClient client(client_side, "shards", "addressing-client", {base.partition + "-?"});
  ASSERT_TRUE(client.wait_for_service(20s)) << client.matching_state();

  size_t unanswered = 99;
  const auto replies = RequestClient::call_each(
      {&client}, "work", "{}", 20s, 100ms, [] { return size_t(3); }, &unanswered);
  std::set<std::string> from;
  for (const auto& r : replies) {
    EXPECT_EQ(r.status(), msg::REPLY_OK) << r.message();
    from.insert(r.result_json());
  }
  EXPECT_EQ(from, (std::set<std::string>{"{\"shard\": 0}", "{\"shard\": 1}", "{\"shard\": 2}"}));
  EXPECT_EQ(unanswered, 0u);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(served[k].load(), 1) << "shard " << k;

  // Addressed to the instance of partition -b: one reply, from it; the others leave it.
  const std::string body =
      std::string("{\"") + kToInstanceKey + "\": \"" + servers[1]->instance() + "\"}";
  const msg::Reply r = client.call("work", body, 20s);
  EXPECT_EQ(r.status(), msg::REPLY_OK) << r.message();
  EXPECT_EQ(r.result_json(), "{\"shard\": 1}");
  std::this_thread::sleep_for(300ms);  // had another served it, it would have by now
  EXPECT_EQ(served[0].load(), 1);
  EXPECT_EQ(served[1].load(), 2);
  EXPECT_EQ(served[2].load(), 1);
  EXPECT_EQ(servers[0]->left_to_others(), 1u);
  EXPECT_EQ(servers[2]->left_to_others(), 1u);
  EXPECT_EQ(servers[1]->left_to_others(), 0u);
}

// call_each with a bound on the whole call (`until`): an instance that never answers costs
// no more than that bound, counts as unanswered, and the others' replies are kept (before,
// one silent client made the whole call throw after its own silence timeout).
TEST(RequestAddressing, CallEachKeepsToItsBoundAndKeepsTheRepliesBesideASilentInstance) {
  const DdsOptions base = test_dds();
  DdsOptions oa = base, ob = base;
  oa.partition = base.partition + "-silent";
  ob.partition = base.partition + "-answers";
  Participant silent_side(oa), answering_side(ob), client_side(base);
  RequestServer silent(silent_side, "bounded", [](RequestContext& ctx) {
    while (!ctx.stopping()) std::this_thread::sleep_for(5ms);
    return HandlerResult{};
  });
  RequestServer answering(answering_side, "bounded", [](RequestContext&) {
    return HandlerResult{"{\"answered\": true}", "ok"};
  });
  RequestClient to_silent(client_side, "bounded", "bounded-a", {oa.partition});
  RequestClient to_answering(client_side, "bounded", "bounded-b", {ob.partition});
  ASSERT_TRUE(to_silent.wait_for_service(20s)) << to_silent.matching_state();
  ASSERT_TRUE(to_answering.wait_for_service(20s)) << to_answering.matching_state();
  const auto t0 = std::chrono::steady_clock::now();
  size_t unanswered = 99;
  const auto replies = RequestClient::call_each(
      {&to_silent, &to_answering}, "work", "{}", 20s, 100ms, [] { return size_t(2); }, &unanswered,
      t0 + 3s);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies.front().result_json(), "{\"answered\": true}");
  EXPECT_EQ(unanswered, 1u);
  EXPECT_GE(took, 2.9);  // the silent one was waited for, up to the bound
  EXPECT_LT(took, 4.5);  // and not for its 20 s of silence
}

// A client in the participant's own partition does not reach a shard of another one:
// the partition scope is what separates stands, not only a label in the replies.
TEST(RequestAddressing, AClientInItsOwnPartitionDoesNotMatchAnotherPartitionsService) {
  const DdsOptions base = test_dds();
  DdsOptions so = base;
  so.partition = base.partition + "-stand";
  Participant server_side(so), client_side(base);
  RequestServer server(server_side, "shards", [](RequestContext&) { return HandlerResult{}; });
  RequestClient own(client_side, "shards", "own-client");
  EXPECT_FALSE(own.wait_for_service(1500ms)) << own.matching_state();
  RequestClient other(client_side, "shards", "other-client", {so.partition});
  EXPECT_TRUE(other.wait_for_service(20s)) << other.matching_state();
}

// A reply's bulk data goes to the client that asked only (Participant::reader_for_client).
// Before, every client's KEEP_ALL data reader (1024 deep) received every chunk, so an idle
// client in some other process (a modald after its first remote read) filled up during
// a longer reply and the reliable writer stalled for everyone: a 60 s, 48-channel run
// (1205 chunks) could not be exported while such a client existed (measured).
TEST(RequestBulkData, AReplyLongerThanAReadersHistoryReachesItsClientWhileAnotherClientIdles) {
  const DdsOptions o = test_dds();
  Participant server_side(o), client_side(o), idle_side(o);
  constexpr int kChunks = 1500;  // beyond the bulk reader's 1024 samples
  RequestServer server(server_side, "bulk", [](RequestContext& ctx) {
    core::data::SampleBlock b;
    b.run_id = "r";
    b.channel_count = 1;
    b.sample_count = 1;
    b.sample_rate_hz = 1;
    for (int i = 0; i < kChunks; ++i) {
      b.first_sample = uint64_t(i);
      b.samples = {float(i)};
      ctx.data(b);
    }
    return HandlerResult{};
  });
  RequestClient idle(idle_side, "bulk", "idle-client");
  RequestClient reader(client_side, "bulk", "reading-client");
  ASSERT_TRUE(idle.wait_for_service(20s)) << idle.matching_state();
  ASSERT_TRUE(reader.wait_for_service(20s)) << reader.matching_state();
  int received = 0;
  bool in_order = true;
  RequestClient::Callbacks cb;
  cb.on_data = [&](const msg::DataChunk& c) {
    in_order = in_order && c.chunk() == uint64_t(received);
    ++received;
  };
  const msg::Reply r = reader.call("read", "{}", 20s, cb);
  EXPECT_EQ(r.status(), msg::REPLY_OK) << r.message();
  EXPECT_EQ(r.data_chunks(), uint64_t(kChunks));
  EXPECT_EQ(received, kChunks);
  EXPECT_TRUE(in_order);
  // The idle client was sent none of them: a request of its own gets exactly its own.
  int idle_received = 0;
  RequestClient::Callbacks idle_cb;
  idle_cb.on_data = [&](const msg::DataChunk& c) {
    EXPECT_EQ(c.client_id(), "idle-client");
    ++idle_received;
  };
  EXPECT_EQ(idle.call("read", "{}", 20s, idle_cb).status(), msg::REPLY_OK);
  EXPECT_EQ(idle_received, kChunks);
}

}  // namespace
