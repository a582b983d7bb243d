// Request/reply over two DDS topics (DESIGN.md "DDS usage"): a client publishes a Request
// on modalab/<service>/request; the service answers with Progress while it works, bulk
// DataChunks where the operation returns samples, and exactly one Reply, all correlated
// by request_id and addressed by client_id.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/data/run.h"
#include "idl/modalab.h"
#include "services/common/dds.h"
#include "services/common/per_second_budget.h"

namespace modalab::services {

// A reply status with its message, thrown by handlers for a clean error reply.
class RequestError : public std::runtime_error {
 public:
  RequestError(msg::ReplyStatus status, const std::string& message)
      : std::runtime_error(message), status_(status) {}
  msg::ReplyStatus status() const { return status_; }

 private:
  msg::ReplyStatus status_;
};

// No reply (nor progress) within the timeout: CLIs exit 5.
class TimeoutError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct HandlerResult {
  std::string result_json = "{}";
  std::string message = "ok";
};

class RequestContext {
 public:
  virtual ~RequestContext() = default;
  virtual const msg::Request& request() const = 0;
  // fraction in [0, 1], or -1 when unknown.
  virtual void progress(float fraction, const std::string& stage,
                        const std::string& message = "") = 0;
  // Streams one block of the reply's bulk data (in order).
  virtual void data(const core::data::SampleBlock& block) = 0;
  virtual bool stopping() const = 0;
  // The serving instance (RequestServer::instance()), e.g. for a reply that says where.
  virtual const std::string& instance() const = 0;
};

// Handler: throws RequestError for a chosen status, std::invalid_argument for
// REPLY_BAD_REQUEST, anything else for REPLY_FAILED. It runs on the server's worker
// thread, never in a DDS callback, so one slow request does not block discovery.
using RequestHandler = std::function<HandlerResult(RequestContext&)>;

// Who answers a request when several instances of a service share a partition.
enum class ServeMode {
  // Every instance answers (ingestd: each shard lists and serves its own runs).
  kEveryInstance,
  // One instance answers (the analysis services): on each request every instance offers
  // a Claim with its load on modalab/<service>/claims, and after kClaimWindow the least
  // loaded serves it (ties by a hash of request and instance, which spreads them); when the serving
  // instance's
  // participant is lost before it is done, the others elect again among themselves and one
  // takes the request over. An instance alone on its partition serves at once.
  kOneInstance,
};

class RequestServer : public eprosima::fastdds::dds::DataReaderListener {
 public:
  // How long instances collect each other's claims before deciding (a LAN delivers them in
  // milliseconds; a claim later than this may make two instances serve).
  static constexpr std::chrono::milliseconds kClaimWindow{250};

  // `lookups`: request kinds that every instance answers, kOneInstance or not, on a worker
  // of their own (a stored result's lookup: quick, and never queued behind an analysis that
  // may run for minutes). Their handler runs concurrently with the analysis handler.
  RequestServer(Participant& participant, const std::string& service, RequestHandler handler,
                ServeMode mode = ServeMode::kEveryInstance, std::set<std::string> lookups = {});
  ~RequestServer() override;
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override;
  uint64_t served() const { return served_; }
  uint64_t failed() const { return failed_; }
  // Requests another instance served (kOneInstance), and those this one took over.
  uint64_t left_to_others() const { return left_to_others_; }
  uint64_t taken_over() const { return taken_over_; }
  const std::string& instance() const { return instance_; }
  // kOneInstance: the claim writers matched, this instance's own included (a test waits for
  // every instance to see the others before it sends what they elect for).
  int claim_writers_matched() const { return claim_writers_matched_; }
  // Requests waiting (queued or in an election) and running now: the load `modalab status` shows.
  uint32_t queued() const;
  uint32_t running() const { return running_; }
  // The figures a service's status announces: {"requests_served", "requests_queued",
  // "requests_running", "left_to_others", "taken_over", "serve_mode"} as JSON text.
  std::string status_json() const;

 private:
  class Context;
  struct ClaimsListener;
  // One request's election (kOneInstance).
  struct Election {
    msg::Request request;
    std::chrono::steady_clock::time_point deadline, started;
    bool decided = false;
    std::string winner;
    uint32_t offered = 0;  // the load this instance's offer said
  };
  struct ClaimSeen {
    uint32_t load = 0;
    msg::ClaimState state = msg::CLAIM_OFFER;
    eprosima::fastrtps::rtps::InstanceHandle_t writer;
  };
  // The next request of `queue` (queue_ or lookups_), waiting on `cv`; false when stopping.
  // One of queue_ counts as running.
  bool take(std::deque<msg::Request>& queue, std::condition_variable& cv, msg::Request& r);
  void work();
  void work_lookups();  // the lookups' worker
  // Runs the handler for `r` and writes its reply.
  void answer(const msg::Request& r);
  void coordinate();  // the claims thread (kOneInstance)
  uint32_t publish_claim(const std::string& request_id, msg::ClaimState state);  // the load claimed
  // The winner among the live claimants of `request_id` (mutex_ held); `me_load` is this
  // instance's own offer.
  std::string elect(const std::string& request_id, uint32_t me_load) const;
  void enqueue(msg::Request r);  // mutex_ held
  // This instance serves an election's request (mutex_ held): CLAIM_SERVING, then queued.
  void serve(const std::string& request_id, const Election& e);
  // Answers a request that is not queued (too large, or the queue full) at once; counted
  // as failed unless it is a lookup.
  void refuse(const msg::Request& r, msg::ReplyStatus status, const std::string& why);
  // At most 100 refusals answered a second (listener thread only).
  PerSecondBudget refusals_{100};
  // At most 100 lookups answered a second (listener thread only): answered at once and
  // cheap to send, a flood of them must not push analyses' replies out of the reply
  // topic's history either; beyond it they are refused as busy.
  PerSecondBudget lookup_budget_{100};

  Participant& participant_;
  std::string service_;
  RequestHandler handler_;
  eprosima::fastdds::dds::DataReader* requests_ = nullptr;
  eprosima::fastdds::dds::DataWriter* progress_ = nullptr;
  eprosima::fastdds::dds::DataWriter* replies_ = nullptr;
  eprosima::fastdds::dds::DataWriter* data_ = nullptr;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<msg::Request> queue_;
  std::set<std::string> lookup_kinds_;
  std::deque<msg::Request> lookups_;  // requests of lookup_kinds_, for lookup_worker_
  std::condition_variable lookup_cv_;
  std::thread lookup_worker_;
  // Request ids taken, so a re-delivered request runs once; the oldest are forgotten
  // beyond kSeenRequests, so a flood of ids does not grow the set without bound.
  static constexpr size_t kSeenRequests = 4096;
  std::set<std::string> seen_;
  std::deque<std::string> seen_order_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> served_{0}, failed_{0}, left_to_others_{0}, taken_over_{0};
  std::thread worker_;

  // kOneInstance: the claims topic, elections by request id, the claims seen, the claim
  // writers whose participant was lost.
  ServeMode mode_;
  std::string instance_;
  std::chrono::milliseconds reply_hold_{0};  // MODALAB_FAULT_HOLD_REPLY_S (tests only)
  eprosima::fastdds::dds::DataWriter* claims_writer_ = nullptr;
  eprosima::fastdds::dds::DataReader* claims_reader_ = nullptr;
  std::unique_ptr<ClaimsListener> claims_listener_;
  std::map<std::string, Election> elections_;
  std::map<std::string, std::map<std::string, ClaimSeen>> claims_;
  std::set<eprosima::fastrtps::rtps::InstanceHandle_t> lost_writers_;
  std::mutex lost_mutex_;  // newly_lost_ only: the claims listener's, taken briefly
  std::vector<eprosima::fastrtps::rtps::InstanceHandle_t> newly_lost_;
  std::atomic<int> claim_writers_matched_{0};
  std::atomic<uint32_t> running_{0};
  std::thread coordinator_;
};

// The body key that addresses a request to one instance (RequestServer::instance()): the
// others leave it unanswered, and the addressed one serves it without an election.
inline constexpr const char* kToInstanceKey = "to_instance";

class RequestClient {
 public:
  // The client's endpoints are in the participant's partition, or in `partitions` when
  // given (Participant::lab_scopes() for every shard of the lab).
  RequestClient(Participant& participant, const std::string& service, const std::string& client_id,
                const std::vector<std::string>& partitions = {});
  // One client per Participant::lab_scopes() set ("<client_id>/lab<k>"): together they
  // reach every instance of `service` in the lab, for call_each.
  static std::vector<std::unique_ptr<RequestClient>> for_lab(Participant& participant,
                                                             const std::string& service,
                                                             const std::string& client_id);
  ~RequestClient();

  // Waits until the service's request reader and reply writer are matched.
  bool wait_for_service(std::chrono::milliseconds timeout);
  // After a wait that failed: which of the three endpoints found no match, e.g. "the
  // request writer matched 1 reader, the reply reader 0 writers, the data reader 0".
  std::string matching_state() const;

  struct Callbacks {
    std::function<void(const msg::Progress&)> on_progress;
    std::function<void(const msg::DataChunk&)> on_data;
  };
  // Sends one request and returns its Reply. `timeout` is the longest silence accepted
  // (progress and data reset it). Throws TimeoutError naming the service.
  msg::Reply call(const std::string& kind, const std::string& body_json,
                  std::chrono::milliseconds timeout, const Callbacks& callbacks = {});
  // One request answered by every instance the clients reach (ingest shards; several
  // clients when their partitions must be reached by separate endpoints, see
  // Participant::lab_scopes): waits until the participant's discovery horizon, until the
  // clients together have matched at least max(1, expected()) instances (those known from
  // the participants' announcements; re-read as discovery goes on) and none more for
  // `settle`, at most `timeout`; sends through each client that matched any; and returns
  // one reply per instance, in arrival order. `unanswered` gets the number of matched
  // instances that did not reply within `timeout` of silence. Nothing waits past `until`
  // (a bound on the whole call: the matches and every client's exchange). Throws
  // TimeoutError when no instance replied.
  static std::vector<msg::Reply> call_each(
      const std::vector<RequestClient*>& clients, const std::string& kind,
      const std::string& body_json, std::chrono::milliseconds timeout,
      std::chrono::milliseconds settle, const std::function<size_t()>& expected,
      size_t* unanswered = nullptr,
      std::chrono::steady_clock::time_point until = std::chrono::steady_clock::time_point::max());

 private:
  // Sends `kind` and gathers replies: the first (each = false) or one per matched replier.
  std::vector<msg::Reply> exchange(const std::string& kind, const std::string& body_json,
                                   std::chrono::milliseconds timeout, const Callbacks& callbacks,
                                   bool each, size_t* unanswered);
  // What the three endpoints have matched now (wait_for_service, matching_state).
  struct Matched {
    int32_t requests, replies, data;
    bool operator==(const Matched&) const = default;
  };
  Matched matched() const;

  Participant& participant_;
  std::string service_, client_id_;
  uint64_t counter_ = 0;
  eprosima::fastdds::dds::DataWriter* requests_ = nullptr;
  eprosima::fastdds::dds::DataReader* progress_ = nullptr;
  eprosima::fastdds::dds::DataReader* replies_ = nullptr;
  eprosima::fastdds::dds::DataReader* data_ = nullptr;
};

const char* to_string(msg::ReplyStatus status);

}  // namespace modalab::services
