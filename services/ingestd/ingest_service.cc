#include "services/ingestd/ingest_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <nlohmann/json.hpp>

#include "idl/modalabPubSubTypes.h"
#include "services/common/convert.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "services/common/run_json.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
namespace dds = eprosima::fastdds::dds;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

struct IngestService::PendingDescriptions {
  std::map<std::string, msg::RunSpec> runs;
  std::map<std::string, std::map<uint32_t, msg::ChannelSpec>> channels;
  std::set<std::string> failed;  // runs refused, with the reason already published
};

void LatencyStats::add(double ms) {
  std::lock_guard lock(mutex_);
  constexpr size_t kKeep = 1000000;
  if (values_.size() < kKeep) values_.push_back(float(ms));
  else values_[next_++ % kKeep] = float(ms);
  ++count_;
}

std::string LatencyStats::to_json() const {
  std::vector<float> v;
  uint64_t n;
  {
    std::lock_guard lock(mutex_);
    v = values_;
    n = count_;
  }
  if (v.empty()) return json::object({{"count", 0}}).dump();
  auto at = [&](double q) {
    const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + long(k), v.end());
    return double(v[k]);
  };
  const double med = at(0.5), p99 = at(0.99), mx = at(1.0);
  return json{{"count", n}, {"median_ms", med}, {"p99_ms", p99}, {"max_ms", mx}}.dump();
}

void IngestOptions::validate() const {
  if (store.empty()) throw std::invalid_argument("ingest: --store is empty");
  if (batch_max_blocks == 0 || batch_max_blocks > 4096)
    throw std::invalid_argument("ingest: batch_max_blocks must be 1..4096");
  if (batch_max_bytes < (64u << 10)) throw std::invalid_argument("ingest: batch_max_bytes must be >= 64 KiB");
  if (batch_max_delay_ms < 0 || batch_max_delay_ms > 10000)
    throw std::invalid_argument("ingest: batch_max_delay_ms must be 0..10000");
}

IngestService::IngestService(Participant& p, const IngestOptions& o)
    : participant_(p), options_(o), id_(instance_id("modalab-ingestd")),
      pending_(std::make_unique<PendingDescriptions>()) {
  options_.validate();
  storage::SqliteStoreOptions so;
  so.fsync_every_commit = o.fsync_every_commit;
  store_ = storage::open_sqlite_store(o.store, so);
  serve_store_ = storage::open_sqlite_store(o.store, so);
  for (const auto& r : store_->list_runs()) runs_known_[r.spec.run_id] = r.spec;
  acks_ = p.writer(p.topic<msg::IngestAckPubSubType>(kAcksTopic), "state_writer");
  runs_ = p.reader(p.topic<msg::RunSpecPubSubType>(kRunsTopic), "state_reader");
  channels_ = p.reader(p.topic<msg::ChannelSpecPubSubType>(kChannelsTopic), "state_reader");
  samples_ = p.reader(p.topic<msg::SampleBlockPubSubType>(kSamplesTopic), "samples_reader");
  server_ = std::make_unique<RequestServer>(p, "ingest",
                                            [this](RequestContext& c) { return serve(c); });
  spdlog::info("ingest {} storing into {} ({} runs already there)", id_, o.store.string(),
               runs_known_.size());
}

IngestService::~IngestService() {
  server_.reset();
  participant_.remove(samples_);
  participant_.remove(channels_);
  participant_.remove(runs_);
  participant_.remove(acks_);
}

std::string IngestService::detail_json() const {
  json j{{"store", options_.store.string()},
         {"blocks_stored", counters_.blocks_stored.load()},
         {"duplicates", counters_.duplicates.load()},
         {"rejected", counters_.rejected.load()},
         {"unknown_run", counters_.unknown_run.load()},
         {"store_errors", counters_.store_errors.load()},
         {"batches", counters_.batches.load()},
         {"bytes", counters_.bytes.load()},
         {"requests_served", server_ ? server_->served() : 0},
         {"latency", json::parse(latency_.to_json())}};
  return j.dump();
}

void IngestService::publish_ack(const Key& key, int status, const std::string& message,
                                int64_t rejected) {
  msg::IngestAck a;
  a.run_id(key.run);
  a.source(key.source);
  a.ingest_id(id_);
  int64_t through = -1;
  try {
    if (runs_known_.count(key.run)) through = store_->stored_through(key.run, key.source);
  } catch (const std::exception& e) {
    status = msg::ACK_STORE_ERROR;
    a.message(e.what());
  }
  a.stored_through(through);
  auto& st = sources_[key];
  if (status == msg::ACK_REJECTED) {
    st.rejected_sequence = rejected;
    st.rejection = message;
  }
  if (st.rejected_sequence >= 0 && status == msg::ACK_OK) {
    status = msg::ACK_REJECTED;  // sticky until the block is re-sent valid
  }
  a.status(static_cast<msg::AckStatus>(status));
  a.rejected_sequence(st.rejected_sequence);
  if (a.message().empty()) a.message(status == msg::ACK_REJECTED && message.empty() ? st.rejection : message);
  a.blocks_stored(counters_.blocks_stored);
  a.duplicates(counters_.duplicates);
  acks_->write(&a);
}

void IngestService::poll_descriptions() {
  msg::RunSpec r;
  msg::ChannelSpec c;
  dds::SampleInfo info;
  std::set<std::string> touched;
  while (runs_->take_next_sample(&r, &info) == ReturnCode_t::RETCODE_OK)
    if (info.valid_data) {
      pending_->runs[r.run_id()] = r;
      pending_->failed.erase(r.run_id());
      touched.insert(r.run_id());
    }
  while (channels_->take_next_sample(&c, &info) == ReturnCode_t::RETCODE_OK)
    if (info.valid_data) {
      pending_->channels[c.run_id()][c.index()] = c;
      touched.insert(c.run_id());
    }
  for (const auto& id : touched) {
    auto rit = pending_->runs.find(id);
    if (rit == pending_->runs.end()) continue;
    const msg::RunSpec& rm = rit->second;
    auto& chans = pending_->channels[id];
    if (chans.size() < rm.channel_count()) continue;  // the rest is on its way
    std::vector<msg::ChannelSpec> list;
    for (auto& [i, ch] : chans) list.push_back(ch);
    const Key key{id, rm.source()};
    try {
      core::data::RunSpec spec = from_msg(rm, list);
      // A restarted acquisition client describes its run again with a new start time:
      // the run is the one already stored, so its recorded start time stands.
      if (auto stored = store_->find_run(id)) {
        core::data::RunSpec again = spec;
        again.start_time_ns = stored->spec.start_time_ns;
        if (again == stored->spec) spec = again;
      }
      store_->put_run(spec);
      runs_known_[id] = spec;
      if (announced_.insert(id).second) {
        const int64_t through = store_->stored_through(id, rm.source());
        spdlog::info("run {} from {}: {} channels at {} Hz ({}, {}){}", id, rm.source(),
                     spec.channels.size(), spec.sample_rate_hz(), spec.component, spec.test_kind,
                     through >= 0 ? fmt::format(", resuming after block {}", through) : "");
      }
      publish_ack(key, msg::ACK_OK, "run registered");
    } catch (const std::exception& e) {
      if (pending_->failed.insert(id).second) spdlog::warn("run {} refused: {}", id, e.what());
      publish_ack(key, msg::ACK_REJECTED, std::string("run refused: ") + e.what(), -1);
    }
  }
}

void IngestService::ingest_batch() {
  std::vector<core::data::SampleBlock> batch;
  std::vector<int64_t> sent_ns;
  std::map<Key, int> keys;
  msg::SampleBlock m;
  dds::SampleInfo info;
  const auto until = Clock::now() + std::chrono::milliseconds(options_.batch_max_delay_ms);
  size_t batch_bytes = 0;
  while (batch.size() < options_.batch_max_blocks && batch_bytes < options_.batch_max_bytes) {
    if (samples_->take_next_sample(&m, &info) != ReturnCode_t::RETCODE_OK) {
      if (Clock::now() >= until || stop_requested()) break;
      samples_->wait_for_unread_message({0, 5000000});
      continue;
    }
    if (!info.valid_data) continue;
    core::data::SampleBlock b = take_from_msg(m);
    const Key key{b.run_id, b.source};
    auto run = runs_known_.find(b.run_id);
    if (run == runs_known_.end()) {
      poll_descriptions();  // its description may have just arrived
      run = runs_known_.find(b.run_id);
    }
    if (run == runs_known_.end()) {
      ++counters_.unknown_run;
      publish_ack(key, msg::ACK_UNKNOWN_RUN,
                  "block " + std::to_string(b.sequence) + " of unknown run " + b.run_id +
                      ": its RunSpec and ChannelSpecs have not arrived");
      continue;
    }
    std::string why = core::data::check_block(run->second, b);
    if (!why.empty()) {
      ++counters_.rejected;
      spdlog::warn("rejected {}", why);
      publish_ack(key, msg::ACK_REJECTED, why, int64_t(b.sequence));
      continue;
    }
    auto& st = sources_[key];
    if (st.rejected_sequence == int64_t(b.sequence)) st = {};  // re-sent valid
    keys[key]++;
    sent_ns.push_back(m.sent_time_ns());
    batch_bytes += b.samples.size() * sizeof(float);
    batch.push_back(std::move(b));
  }
  if (batch.empty()) return;
  try {
    storage::PutResult r = store_->put_blocks(batch);
    counters_.blocks_stored += r.stored;
    counters_.duplicates += r.duplicates;
    ++counters_.batches;
    for (const auto& b : batch) counters_.bytes += b.samples.size() * sizeof(float);
    const int64_t now = now_ns();
    for (int64_t t : sent_ns)
      if (t > 0) latency_.add(double(now - t) / 1e6);
    for (const auto& [key, n] : keys) publish_ack(key, msg::ACK_OK, "");
  } catch (const std::exception& e) {
    ++counters_.store_errors;
    spdlog::error("store: {}", e.what());
    for (const auto& [key, n] : keys) publish_ack(key, msg::ACK_STORE_ERROR, e.what());
  }
}

void IngestService::run() {
  auto last_desc = Clock::now() - std::chrono::seconds(1);
  while (!stop_requested()) {
    if (Clock::now() - last_desc > std::chrono::milliseconds(100)) {
      poll_descriptions();
      last_desc = Clock::now();
    }
    ingest_batch();
  }
  // Store whatever DDS already delivered before closing: it may be acknowledged by DDS
  // to the writer, and the acquisition client waits for our ack anyway.
  ingest_batch();
  spdlog::info("ingest stopping: {} blocks stored, {} duplicates, {} rejected",
               counters_.blocks_stored.load(), counters_.duplicates.load(),
               counters_.rejected.load());
  spdlog::info("ingest figures: {}", detail_json());
}

namespace {
json run_json(const storage::StoredRun& r) {
  json j = run_to_json(r.spec);
  j["samples"] = r.samples;
  j["blocks"] = r.blocks;
  return j;
}
}  // namespace

HandlerResult IngestService::serve(RequestContext& ctx) {
  const msg::Request& req = ctx.request();
  json body = req.body_json().empty() ? json::object() : json::parse(req.body_json(), nullptr, false);
  if (body.is_discarded()) throw std::invalid_argument("request body is not JSON");
  if (req.kind() == "list_runs") {
    json runs = json::array();
    for (const auto& r : serve_store_->list_runs()) runs.push_back(run_json(r));
    return {json{{"runs", runs}}.dump(), "ok"};
  }
  if (req.kind() == "read_run") {
    const std::string id = body.value("run_id", "");
    auto run = serve_store_->find_run(id);
    if (!run) throw RequestError(msg::REPLY_BAD_REQUEST, "no run '" + id + "' in this store");
    const uint64_t first = body.value("first_sample", uint64_t(0));
    const uint64_t count = body.value("sample_count", run->samples - std::min(first, run->samples));
    // Stream in pieces of about 64 blocks so memory stays flat for long runs.
    uint64_t pos = first, end = first + count;
    const uint64_t step = std::max<uint64_t>(1, run->samples / std::max<uint64_t>(1, run->blocks)) * 64;
    while (pos < end) {
      if (ctx.stopping()) throw RequestError(msg::REPLY_CANCELLED, "service stopping");
      auto blocks = serve_store_->read_blocks(id, pos, std::min(step, end - pos));
      if (blocks.empty()) break;
      for (const auto& b : blocks) {
        if (b.first_sample + b.sample_count <= pos) continue;
        ctx.data(b);
        pos = b.first_sample + b.sample_count;
      }
      ctx.progress(float(pos - first) / float(std::max<uint64_t>(1, count)), "reading");
    }
    return {json{{"run", run_json(*run)}}.dump(), "ok"};
  }
  throw std::invalid_argument("ingest: unknown request kind '" + req.kind() +
                              "' (list_runs, read_run)");
}

}  // namespace modalab::services
