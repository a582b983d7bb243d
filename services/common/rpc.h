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
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>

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
  virtual void progress(float fraction, const std::string& stage, const std::string& message = "") = 0;
  // Streams one block of the reply's bulk data (in order).
  virtual void data(const core::data::SampleBlock& block) = 0;
  virtual bool stopping() const = 0;
};

// Handler: throws RequestError for a chosen status, std::invalid_argument for
// REPLY_BAD_REQUEST, anything else for REPLY_FAILED. It runs on the server's worker
// thread, never in a DDS callback, so one slow request does not block discovery.
using RequestHandler = std::function<HandlerResult(RequestContext&)>;

class RequestServer : public eprosima::fastdds::dds::DataReaderListener {
 public:
  RequestServer(Participant& participant, const std::string& service, RequestHandler handler);
  ~RequestServer() override;
  void on_data_available(eprosima::fastdds::dds::DataReader* reader) override;
  uint64_t served() const { return served_; }
  uint64_t failed() const { return failed_; }

 private:
  class Context;
  void work();
  // Answers a request that is not queued (too large, or the queue full) at once.
  void refuse(const msg::Request& r, msg::ReplyStatus status, const std::string& why);
  // At most 100 refusals answered a second (listener thread only).
  PerSecondBudget refusals_{100};

  Participant& participant_;
  std::string service_;
  RequestHandler handler_;
  eprosima::fastdds::dds::DataReader* requests_ = nullptr;
  eprosima::fastdds::dds::DataWriter* progress_ = nullptr;
  eprosima::fastdds::dds::DataWriter* replies_ = nullptr;
  eprosima::fastdds::dds::DataWriter* data_ = nullptr;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<msg::Request> queue_;
  // Request ids taken, so a re-delivered request runs once; the oldest are forgotten
  // beyond kSeenRequests, so a flood of ids does not grow the set without bound.
  static constexpr size_t kSeenRequests = 4096;
  std::set<std::string> seen_;
  std::deque<std::string> seen_order_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> served_{0}, failed_{0};
  std::thread worker_;
};

class RequestClient {
 public:
  RequestClient(Participant& participant, const std::string& service, const std::string& client_id);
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

 private:
  // What the three endpoints have matched now (wait_for_service, matching_state).
  struct Matched {
    int32_t requests, replies, data;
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
