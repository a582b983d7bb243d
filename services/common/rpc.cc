#include "services/common/rpc.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <fastdds/dds/core/status/PublicationMatchedStatus.hpp>
#include <fastdds/dds/core/status/SubscriptionMatchedStatus.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <future>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>
#include <tuple>

#include "core/data/limits.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/convert.h"
#include "services/common/process.h"

namespace modalab::services {
namespace dds = eprosima::fastdds::dds;
using namespace std::chrono_literals;

namespace {
// The instance a request body addresses (kToInstanceKey), or "" for any.
std::string addressed_to(const std::string& body) {
  if (body.find(kToInstanceKey) == std::string::npos) return "";
  const nlohmann::json j = nlohmann::json::parse(body, nullptr, false);
  if (!j.is_object()) return "";
  const auto it = j.find(kToInstanceKey);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}
// "modalab-<service>@host:pid", and "/N" for the Nth server of that service in one
// process (tests run several): instances are addressed and elected by it.
std::string unique_instance(const std::string& service) {
  static std::mutex m;
  static std::map<std::string, int> made;
  std::lock_guard lock(m);
  const int n = ++made[service];
  return instance_id("modalab-" + service) + (n > 1 ? "/" + std::to_string(n) : "");
}
}  // namespace

const char* to_string(msg::ReplyStatus s) {
  switch (s) {
    case msg::REPLY_OK:
      return "ok";
    case msg::REPLY_BAD_REQUEST:
      return "bad request";
    case msg::REPLY_FAILED:
      return "failed";
    case msg::REPLY_CANCELLED:
      return "cancelled";
    case msg::REPLY_BUSY:
      return "busy";
  }
  return "unknown";
}

class RequestServer::Context : public RequestContext {
 public:
  Context(RequestServer& s, const msg::Request& r) : s_(s), r_(r) {}
  const msg::Request& request() const override { return r_; }
  void progress(float fraction, const std::string& stage, const std::string& message) override {
    msg::Progress p;
    p.request_id(r_.request_id());
    p.client_id(r_.client_id());
    p.service(s_.service_);
    p.fraction(fraction);
    p.stage(stage);
    p.message(message);
    s_.progress_->write(&p);
  }
  void data(const core::data::SampleBlock& block) override {
    chunk_.request_id(r_.request_id());
    chunk_.client_id(r_.client_id());
    chunk_.chunk(next_++);
    to_msg(block, chunk_.block());
    // KEEP_ALL with resource limits: write blocks (max_blocking_time) while the reader
    // is behind; retry until it takes them or the service stops.
    while (!s_.data_->write(&chunk_)) {  // write() returns bool in Fast DDS 2.9
      if (stopping()) throw RequestError(msg::REPLY_CANCELLED, "service stopping");
    }
  }
  bool stopping() const override { return s_.stop_ || stop_requested(); }
  const std::string& instance() const override { return s_.instance_; }
  uint64_t chunks() const { return next_; }

 private:
  RequestServer& s_;
  const msg::Request& r_;
  msg::DataChunk chunk_;
  uint64_t next_ = 0;
};

// The claims reader's matches: a claim writer lost (its participant gone) frees the
// requests it was serving for another instance.
struct RequestServer::ClaimsListener : public dds::DataReaderListener {
  explicit ClaimsListener(RequestServer& s) : server(s) {}
  // DDS's discovery thread: it must not wait for the server's mutex_, which the
  // coordinator holds while it calls into the same reader; the lost handles go through a
  // lock of their own that nobody holds while calling DDS.
  void on_subscription_matched(dds::DataReader*,
                               const dds::SubscriptionMatchedStatus& st) override {
    server.claim_writers_matched_ = st.current_count;
    if (st.current_count_change < 0) {
      std::lock_guard lock(server.lost_mutex_);
      server.newly_lost_.push_back(st.last_publication_handle);
    }
  }
  RequestServer& server;
};

namespace {
// Fault injection for the scale-out test (tests/integration/scale_out_test.cc): with
// MODALAB_FAULT_HOLD_REPLY_S=N a request's reply is held N seconds after its handler
// returned (its result stored), so a test can kill -9 the instance in the one window
// where a result is stored and its reply not sent. Unset (every real deployment): 0.
std::chrono::milliseconds reply_hold_from_environment(const std::string& service) {
  const char* v = std::getenv("MODALAB_FAULT_HOLD_REPLY_S");
  if (!v || !*v) return {};
  char* end = nullptr;
  const double seconds = std::strtod(v, &end);
  if (*end || !(seconds >= 0 && seconds <= 600))
    throw std::invalid_argument("MODALAB_FAULT_HOLD_REPLY_S: '" + std::string(v) +
                                "' is not a number of seconds in [0, 600]");
  spdlog::warn(
      "{}: fault injection: every reply held {} s after its handler "
      "(MODALAB_FAULT_HOLD_REPLY_S)",
      service, seconds);
  return std::chrono::milliseconds(int64_t(seconds * 1000));
}
}  // namespace

RequestServer::RequestServer(Participant& p, const std::string& service, RequestHandler handler,
                             ServeMode mode, std::set<std::string> lookups)
    : participant_(p),
      service_(service),
      handler_(std::move(handler)),
      lookup_kinds_(std::move(lookups)),
      mode_(mode),
      instance_(unique_instance(service)),
      reply_hold_(reply_hold_from_environment(service)) {
  progress_ = p.writer(p.topic<msg::ProgressPubSubType>(progress_topic(service)), "request_writer");
  replies_ = p.writer(p.topic<msg::ReplyPubSubType>(reply_topic(service)), "request_writer");
  data_ = p.writer(p.topic<msg::DataChunkPubSubType>(data_topic(service)), "bulk_writer");
  if (mode_ == ServeMode::kOneInstance) {
    try {
      claims_listener_ = std::make_unique<ClaimsListener>(*this);
      auto* topic = p.topic<msg::ClaimPubSubType>(claims_topic(service));
      claims_writer_ = p.writer(topic, "state_writer");
      claims_reader_ = p.reader(topic, "state_reader", claims_listener_.get());
    } catch (const std::exception& e) {
      // A lab secured before 0.10.0 grants no claims topic: every instance answers, as before.
      spdlog::warn(
          "{}: no claims topic ({}): every instance on this partition answers every request; "
          "re-issue the identities (modalab security add) to serve each request once",
          service, e.what());
      if (claims_writer_) participant_.remove(claims_writer_);
      claims_writer_ = nullptr;
      claims_reader_ = nullptr;
      mode_ = ServeMode::kEveryInstance;
    }
  }
  worker_ = std::thread([this] { work(); });
  if (!lookup_kinds_.empty()) lookup_worker_ = std::thread([this] { work_lookups(); });
  if (mode_ == ServeMode::kOneInstance) coordinator_ = std::thread([this] { coordinate(); });
  requests_ =
      p.reader(p.topic<msg::RequestPubSubType>(request_topic(service)), "request_reader", this);
}

RequestServer::~RequestServer() {
  participant_.remove(requests_);  // no more callbacks after this
  {
    // Under the lock: a worker between its predicate and its wait would miss the notify.
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  lookup_cv_.notify_all();
  if (worker_.joinable()) worker_.join();
  if (lookup_worker_.joinable()) lookup_worker_.join();
  if (coordinator_.joinable()) coordinator_.join();
  if (claims_reader_) participant_.remove(claims_reader_);
  if (claims_writer_) participant_.remove(claims_writer_);
  participant_.remove(progress_);
  participant_.remove(replies_);
  participant_.remove(data_);
}

uint32_t RequestServer::queued() const {
  std::lock_guard lock(mutex_);
  std::size_t undecided = 0;
  for (const auto& [id, e] : elections_) undecided += !e.decided;
  return static_cast<uint32_t>(queue_.size() + undecided);
}

std::string RequestServer::status_json() const {
  return "{\"requests_served\": " + std::to_string(served_) +
         ", \"requests_queued\": " + std::to_string(queued()) +
         ", \"requests_running\": " + std::to_string(running_) +
         ", \"left_to_others\": " + std::to_string(left_to_others_) +
         ", \"taken_over\": " + std::to_string(taken_over_) + ", \"serve_mode\": \"" +
         (mode_ == ServeMode::kOneInstance ? "one-instance" : "every-instance") + "\"}";
}

uint32_t RequestServer::publish_claim(const std::string& request_id, msg::ClaimState state) {
  msg::Claim c;
  c.request_id(request_id);
  c.instance(instance_);
  c.load(static_cast<uint32_t>(queue_.size()) + running_);
  c.state(state);
  claims_writer_->write(&c);
  return c.load();
}

void RequestServer::enqueue(msg::Request r) {
  queue_.push_back(std::move(r));
  cv_.notify_one();
}

void RequestServer::serve(const std::string& request_id, const Election& e) {
  publish_claim(request_id, msg::CLAIM_SERVING);
  enqueue(e.request);
}

namespace {
// Ties between equally loaded instances go by a hash of (request, instance), the same in
// every process (FNV-1a), so requests arriving together spread over the instances.
uint64_t tie_break(const std::string& request_id, const std::string& instance) {
  uint64_t h = 1469598103934665603ull;
  for (const std::string* s : {&request_id, &instance})
    for (unsigned char ch : *s) h = (h ^ ch) * 1099511628211ull;
  h ^= h >> 33;  // splitmix64's finaliser: ids that differ in their last digits spread too
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ull;
  return h ^ (h >> 33);
}
}  // namespace

std::string RequestServer::elect(const std::string& request_id, uint32_t me_load) const {
  std::tuple<uint32_t, uint64_t, std::string> best{me_load, tie_break(request_id, instance_),
                                                   instance_};
  const auto it = claims_.find(request_id);
  if (it == claims_.end()) return instance_;
  for (const auto& [instance, c] : it->second) {
    if (instance == instance_ || lost_writers_.count(c.writer)) continue;
    // Someone already serving (or done) keeps it.
    if (c.state != msg::CLAIM_OFFER) return instance;
    best = std::min(best, std::tuple{c.load, tie_break(request_id, instance), instance});
  }
  return std::get<2>(best);
}

void RequestServer::coordinate() {
  using Clock = std::chrono::steady_clock;
  msg::Claim c;
  dds::SampleInfo info;
  std::deque<std::pair<Clock::time_point, std::string>> forget;  // claims to drop after a while
  while (!stop_) {
    {
      std::lock_guard lock(mutex_);
      {
        std::lock_guard lost(lost_mutex_);
        lost_writers_.insert(newly_lost_.begin(), newly_lost_.end());
        newly_lost_.clear();
      }
      while (claims_reader_->take_next_sample(&c, &info) == ReturnCode_t::RETCODE_OK) {
        if (!info.valid_data) continue;
        ClaimSeen& seen = claims_[c.request_id()][c.instance()];
        seen.load = c.load();
        seen.state = c.state();
        seen.writer = info.publication_handle;
        if (c.state() == msg::CLAIM_DONE)
          forget.emplace_back(Clock::now() + std::chrono::seconds(60), c.request_id());
      }
      const auto now = Clock::now();
      const bool alone = claim_writers_matched_ <= 1;  // our own writer only
      for (auto it = elections_.begin(); it != elections_.end();) {
        Election& e = it->second;
        const std::string& id = it->first;
        if (!e.decided) {
          if (now < e.deadline && !alone) {
            ++it;
            continue;
          }
          e.decided = true;
          e.winner = elect(id, e.offered);
          const std::size_t offers = claims_.count(id) ? claims_[id].size() : 0;
          if (e.winner == instance_) {
            if (!alone)
              spdlog::info("{}: serving request {} ({} instances offered)", service_, id, offers);
            serve(id, e);
          } else {
            spdlog::debug("{}: request {} is served by {}", service_, id, e.winner);
            ++left_to_others_;
          }
        } else if (e.winner != instance_) {
          const auto& claims = claims_[id];
          const auto w = claims.find(e.winner);
          if (w != claims.end() && w->second.state == msg::CLAIM_DONE) {
            it = elections_.erase(it);
            continue;
          }
          if (w != claims.end() && lost_writers_.count(w->second.writer)) {
            // The serving instance is gone before it was done: elect again among the rest.
            const std::string lost = e.winner;
            e.winner = elect(id, e.offered);
            if (e.winner == instance_) {
              spdlog::warn("{}: taking over request {} from {} (its participant was lost)",
                           service_, id, lost);
              ++taken_over_;
              serve(id, e);
            }
          } else if (w == claims.end() || w->second.state == msg::CLAIM_OFFER) {
            // Nobody serves it yet: offers still arriving may change the winner. Elect again
            // with what is known now, until someone says it serves: with every offer in, all
            // instances agree, so no request is left unserved.
            const std::string now_winner = elect(id, e.offered);
            if (now_winner != e.winner) {
              e.winner = now_winner;
              if (e.winner == instance_) {
                spdlog::info("{}: serving request {} (elected again as offers arrived)", service_,
                             id);
                serve(id, e);
              }
            }
          }
        }
        // An election nobody finishes (a client gone, claims lost) is dropped after an hour.
        if (now - e.started > std::chrono::hours(1)) {
          it = elections_.erase(it);
          continue;
        }
        ++it;
      }
      while (!forget.empty() && forget.front().first < now) {
        claims_.erase(forget.front().second);
        forget.pop_front();
      }
    }
    std::this_thread::sleep_for(10ms);
  }
}

void RequestServer::on_data_available(dds::DataReader* reader) {
  using core::data::kMaxNameBytes;
  msg::Request r;
  dds::SampleInfo info;
  while (reader->take_next_sample(&r, &info) == ReturnCode_t::RETCODE_OK) {
    if (!info.valid_data) continue;
    // Untrusted: sizes first (core/data/limits.h), then the queue's room.
    std::string too_large;
    for (const auto& [field, text] :
         {std::pair{"request_id", &r.request_id()}, std::pair{"client_id", &r.client_id()},
          std::pair{"kind", &r.kind()}})
      if (text->size() > kMaxNameBytes)
        too_large = std::string(field) + " is " +
                    core::data::over_limit(text->size(), kMaxNameBytes, "bytes");
    if (too_large.empty() && r.body_json().size() > core::data::kMaxRequestBytes)
      too_large =
          "the request body is " +
          core::data::over_limit(r.body_json().size(), core::data::kMaxRequestBytes, "bytes");
    if (!too_large.empty()) {
      refuse(r, msg::REPLY_BAD_REQUEST, too_large);
      continue;
    }
    // Addressed to one instance: the others leave it to that one.
    const std::string to = addressed_to(r.body_json());
    if (!to.empty() && to != instance_) {
      ++left_to_others_;
      continue;
    }
    const bool lookup = lookup_kinds_.count(r.kind()) > 0;
    if (lookup) {
      lookup_budget_.roll(std::chrono::steady_clock::now());
      if (!lookup_budget_.take()) {
        refuse(r, msg::REPLY_BUSY,
               service_ + " answers at most " + std::to_string(lookup_budget_.per_second()) + " " +
                   r.kind() + " lookups a second; try again");
        continue;
      }
    }
    std::unique_lock lock(mutex_);
    if (seen_.count(r.request_id())) continue;
    if ((lookup ? lookups_ : queue_).size() >= core::data::kMaxQueuedRequests) {
      lock.unlock();
      refuse(r, msg::REPLY_BUSY,
             service_ + " has " + std::to_string(core::data::kMaxQueuedRequests) +
                 (lookup ? " lookups" : " requests") +
                 " queued (its limit); try again when it has answered some");
      continue;
    }
    seen_.insert(r.request_id());
    seen_order_.push_back(r.request_id());
    if (seen_order_.size() > kSeenRequests) {
      seen_.erase(seen_order_.front());
      seen_order_.pop_front();
    }
    if (lookup) {
      // Every instance answers for its own store, at once.
      lookups_.push_back(std::move(r));
      lookup_cv_.notify_one();
      continue;
    }
    if (mode_ == ServeMode::kOneInstance && to.empty()) {
      // Offer to serve it; the coordinator decides after the claim window.
      const auto now = std::chrono::steady_clock::now();
      const std::string id = r.request_id();
      // The election compares the load exactly as offered: others see that figure.
      const uint32_t offered = publish_claim(id, msg::CLAIM_OFFER);
      elections_[id] = Election{std::move(r), now + kClaimWindow, now, false, "", offered};
      continue;
    }
    enqueue(std::move(r));
  }
}

void RequestServer::refuse(const msg::Request& r, msg::ReplyStatus status, const std::string& why) {
  if (!lookup_kinds_.count(r.kind())) ++failed_;
  // Within a budget: a flood of bad requests must not push the real replies out of the
  // reply topic's history (it keeps the last 64); the rest get none.
  refusals_.roll(std::chrono::steady_clock::now());
  if (!refusals_.take()) return;
  msg::Reply reply;
  reply.request_id(r.request_id().substr(0, core::data::kMaxNameBytes));
  reply.client_id(r.client_id().substr(0, core::data::kMaxNameBytes));
  reply.service(service_);
  reply.status(status);
  reply.message(why);
  reply.result_json("{}");
  replies_->write(&reply);
}

void RequestServer::answer(const msg::Request& r) {
  msg::Reply reply;
  reply.request_id(r.request_id());
  reply.client_id(r.client_id());
  reply.service(service_);
  try {
    Context ctx(*this, r);
    HandlerResult result = handler_(ctx);
    reply.data_chunks(ctx.chunks());
    reply.status(msg::REPLY_OK);
    reply.message(result.message);
    reply.result_json(result.result_json);
  } catch (const RequestError& e) {
    reply.status(e.status());
    reply.message(e.what());
  } catch (const std::invalid_argument& e) {
    reply.status(msg::REPLY_BAD_REQUEST);
    reply.message(e.what());
  } catch (const std::exception& e) {
    reply.status(msg::REPLY_FAILED);
    reply.message(e.what());
  }
  if (reply.result_json().empty()) reply.result_json("{}");
  // A lookup is not an analysis: the served/failed figures and the fault hold leave it out.
  const bool lookup = lookup_kinds_.count(r.kind()) > 0;
  if (!lookup) ++(reply.status() == msg::REPLY_OK ? served_ : failed_);
  if (!lookup && reply_hold_.count() && reply.status() == msg::REPLY_OK) {
    std::unique_lock lock(mutex_);  // released while waiting; a stop ends the hold
    cv_.wait_for(lock, reply_hold_, [&] { return stop_.load(); });
  }
  replies_->write(&reply);
}

bool RequestServer::take(std::deque<msg::Request>& queue, std::condition_variable& cv,
                         msg::Request& r) {
  std::unique_lock lock(mutex_);
  cv.wait(lock, [&] { return stop_ || !queue.empty(); });
  if (stop_) return false;
  r = std::move(queue.front());
  queue.pop_front();
  if (&queue == &queue_) ++running_;
  return true;
}

void RequestServer::work() {
  msg::Request r;
  while (take(queue_, cv_, r)) {
    answer(r);
    std::lock_guard lock(mutex_);
    --running_;
    if (mode_ == ServeMode::kOneInstance) {
      publish_claim(r.request_id(), msg::CLAIM_DONE);
      elections_.erase(r.request_id());
    }
  }
}

void RequestServer::work_lookups() {
  msg::Request r;
  while (take(lookups_, lookup_cv_, r)) answer(r);
}

RequestClient::RequestClient(Participant& p, const std::string& service,
                             const std::string& client_id,
                             const std::vector<std::string>& partitions)
    : participant_(p), service_(service), client_id_(client_id) {
  progress_ = p.reader(p.topic<msg::ProgressPubSubType>(progress_topic(service)), "request_reader",
                       nullptr, partitions);
  replies_ = p.reader(p.topic<msg::ReplyPubSubType>(reply_topic(service)), "request_reader",
                      nullptr, partitions);
  // Only this client's chunks: another client's long reply must not fill this reader.
  data_ = p.reader_for_client(p.topic<msg::DataChunkPubSubType>(data_topic(service)), "bulk_reader",
                              client_id, partitions);
  requests_ = p.writer(p.topic<msg::RequestPubSubType>(request_topic(service)), "request_writer",
                       nullptr, partitions);
}

std::vector<std::unique_ptr<RequestClient>> RequestClient::for_lab(Participant& p,
                                                                   const std::string& service,
                                                                   const std::string& client_id) {
  std::vector<std::unique_ptr<RequestClient>> out;
  for (const auto& scope : p.lab_scopes())
    out.push_back(std::make_unique<RequestClient>(
        p, service, client_id + "/lab" + std::to_string(out.size()), scope));
  return out;
}

RequestClient::~RequestClient() {
  participant_.remove(requests_);
  participant_.remove(progress_);
  participant_.remove(replies_);
  participant_.remove(data_);
}

RequestClient::Matched RequestClient::matched() const {
  dds::PublicationMatchedStatus pub;
  dds::SubscriptionMatchedStatus sub, dat;
  requests_->get_publication_matched_status(pub);
  replies_->get_subscription_matched_status(sub);
  data_->get_subscription_matched_status(dat);
  return {pub.current_count, sub.current_count, dat.current_count};
}

bool RequestClient::wait_for_service(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {  // looks once even with no time left: the match may be there already
    const Matched m = matched();
    if (m.requests > 0 && m.replies > 0 && m.data > 0) return true;
    if (stop_requested() || std::chrono::steady_clock::now() >= end) return false;
    std::this_thread::sleep_for(20ms);
  }
}

std::string RequestClient::matching_state() const {
  const Matched m = matched();
  return "the request writer matched " + std::to_string(m.requests) +
         " reader(s), the reply reader " + std::to_string(m.replies) +
         " writer(s), the data reader " + std::to_string(m.data);
}

msg::Reply RequestClient::call(const std::string& kind, const std::string& body_json,
                               std::chrono::milliseconds timeout, const Callbacks& cb) {
  return exchange(kind, body_json, timeout, cb, false, nullptr).front();
}

std::vector<msg::Reply> RequestClient::call_each(
    const std::vector<RequestClient*>& clients, const std::string& kind,
    const std::string& body_json, std::chrono::milliseconds timeout,
    std::chrono::milliseconds settle, const std::function<size_t()>& expected, size_t* unanswered,
    std::chrono::steady_clock::time_point until) {
  if (unanswered) *unanswered = 0;
  if (clients.empty()) return {};
  // Shards are discovered one by one: a participant that misses the others' first
  // announcements finds them at their next one (a second later, measured), and their
  // endpoints match after that. So: until the participant's discovery horizon, until
  // the instances announced have matched, and until no new one turns up for `settle`.
  const auto horizon = clients.front()->participant_.discovery_horizon();
  const auto end = std::min(until, std::chrono::steady_clock::now() + timeout);
  auto matched_now = [&] {
    std::vector<Matched> m;
    for (auto* c : clients) m.push_back(c->matched());
    return m;
  };
  auto instances = [](const std::vector<Matched>& m) {
    size_t n = 0;
    for (const auto& x : m) n += size_t(std::max(0, std::min(x.requests, x.replies)));
    return n;
  };
  std::vector<Matched> last = matched_now();
  auto stable_since = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() < end && !stop_requested()) {
    const std::vector<Matched> m = matched_now();
    if (m != last) stable_since = std::chrono::steady_clock::now();
    last = m;
    const size_t want = std::max<size_t>(1, expected ? expected() : 0);
    const auto now = std::chrono::steady_clock::now();
    if (instances(m) >= want && now - stable_since >= settle && now >= horizon) break;
    std::this_thread::sleep_for(20ms);
  }
  // The clients' exchanges run side by side, so one silent scope does not eat into the
  // others' time; each gets its silence, but never past `until`.
  auto wait = timeout;
  if (until != std::chrono::steady_clock::time_point::max())
    wait = std::clamp(std::chrono::duration_cast<std::chrono::milliseconds>(
                          until - std::chrono::steady_clock::now()),
                      std::chrono::milliseconds(1), timeout);
  struct Outcome {
    std::vector<msg::Reply> replies;
    size_t missed = 0;
  };
  std::vector<std::future<Outcome>> exchanges(clients.size());
  for (size_t k = 0; k < clients.size(); ++k) {
    if (last[k].requests <= 0 || last[k].replies <= 0) continue;
    const size_t reached = size_t(std::max(0, std::min(last[k].requests, last[k].replies)));
    exchanges[k] = std::async(std::launch::async, [&, k, reached] {
      Outcome o;
      try {
        o.replies = clients[k]->exchange(kind, body_json, wait, {}, true, &o.missed);
      } catch (const TimeoutError&) {
        o.missed = reached;  // nobody this client reached answered; the others' replies stay
      }
      return o;
    });
  }
  std::vector<msg::Reply> replies;
  for (auto& e : exchanges) {
    if (!e.valid()) continue;
    Outcome o = e.get();  // rethrows what is not a timeout
    for (auto& r : o.replies) replies.push_back(std::move(r));
    if (unanswered) *unanswered += o.missed;
  }
  if (replies.empty())
    throw TimeoutError("no answer from " + clients.front()->service_ + " within " +
                       std::to_string(timeout.count() / 1000.0) + " s");
  return replies;
}

std::vector<msg::Reply> RequestClient::exchange(const std::string& kind,
                                                const std::string& body_json,
                                                std::chrono::milliseconds timeout,
                                                const Callbacks& cb, bool each,
                                                size_t* unanswered) {
  msg::Request r;
  r.request_id(client_id_ + "#" + std::to_string(++counter_) + "@" + std::to_string(now_ns()));
  r.client_id(client_id_);
  r.kind(kind);
  r.body_json(body_json);
  if (!requests_->write(&r))
    throw std::runtime_error("could not publish the request to " + service_);
  auto deadline = std::chrono::steady_clock::now() + timeout;
  msg::Progress p;
  msg::Reply got;
  msg::DataChunk chunk;
  dds::SampleInfo info;
  std::vector<msg::Reply> replies;
  std::set<dds::InstanceHandle_t> repliers;
  uint64_t chunks = 0, chunks_announced = 0;
  // The reply writers matched now: the instances a `each` exchange waits for.
  auto matched_repliers = [&] {
    dds::SubscriptionMatchedStatus st;
    replies_->get_subscription_matched_status(st);
    return size_t(std::max(0, st.current_count));
  };
  for (;;) {
    bool any = false;
    while (data_->take_next_sample(&chunk, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || chunk.request_id() != r.request_id()) continue;
      any = true;
      ++chunks;
      if (cb.on_data) cb.on_data(chunk);
    }
    while (progress_->take_next_sample(&p, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || p.request_id() != r.request_id()) continue;
      any = true;
      if (cb.on_progress) cb.on_progress(p);
    }
    while ((each || replies.empty()) &&
           replies_->take_next_sample(&got, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || got.request_id() != r.request_id()) continue;
      if (!repliers.insert(info.publication_handle).second) continue;  // one reply per instance
      chunks_announced += got.data_chunks();
      replies.push_back(got);
      any = true;
    }
    // Data is written before the reply but travels on its own topic: the replies say how
    // many chunks to expect.
    const bool data_complete = !replies.empty() && chunks >= chunks_announced;
    if (data_complete && (!each || replies.size() >= matched_repliers())) {
      if (unanswered) *unanswered = 0;
      return replies;
    }
    if (any) deadline = std::chrono::steady_clock::now() + timeout;
    if (std::chrono::steady_clock::now() > deadline) {
      if (each && data_complete) {  // the instances that did answer
        if (unanswered)
          *unanswered = matched_repliers() - std::min(replies.size(), matched_repliers());
        return replies;
      }
      if (!replies.empty())
        throw TimeoutError(service_ + " replied after " + std::to_string(chunks_announced) +
                           " data chunks but only " + std::to_string(chunks) + " arrived");
      throw TimeoutError("no answer from " + service_ + " within " +
                         std::to_string(timeout.count() / 1000.0) + " s");
    }
    if (stop_requested()) throw RequestError(msg::REPLY_CANCELLED, "interrupted");
    if (!any) data_->wait_for_unread_message({0, 5000000});
  }
}

}  // namespace modalab::services
