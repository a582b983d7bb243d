#include "services/ingestd/ingest_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <nlohmann/json.hpp>
#include <tuple>

#include "core/data/limits.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/convert.h"
#include "services/common/dds.h"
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
  // Complete descriptions not yet stored because the store writer held the write lock
  // longer than busy_timeout (a long commit): tried again at the next poll, not refused.
  std::set<std::string> retry;
  std::set<std::string> retry_logged;  // runs whose failing store was logged once
  Clock::time_point last_retry{};
  std::map<std::string, Clock::time_point>
      store_error_acked;  // at most one such ack per run per 2 s
  // Secured labs: the certificate subject that described each run, and the (run,
  // subject, wrote) identities already recorded in the store.
  std::map<std::string, std::string> describer;
  std::set<std::tuple<std::string, std::string, bool>> recorded;
};

// Records once that `subject` described or wrote `run` (secured labs; "" does nothing).
// A busy store is tried again with the next description or block.
void IngestService::record_identity(const std::string& run, const std::string& subject,
                                    bool wrote) {
  if (subject.empty() || pending_->recorded.count({run, subject, wrote})) return;
  try {
    store_->add_run_identity(run, subject, wrote);
    pending_->recorded.insert({run, subject, wrote});
  } catch (const storage::StoreError& e) {
    spdlog::warn("run {}: could not record that {} {} it: {}", run, subject,
                 wrote ? "wrote" : "described", e.what());
  }
}

void LatencyStats::add(double ms) {
  std::lock_guard lock(mutex_);
  constexpr size_t kKeep = 1000000;
  if (values_.size() < kKeep)
    values_.push_back(float(ms));
  else
    values_[next_++ % kKeep] = float(ms);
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
  if (batch_max_bytes < (64u << 10))
    throw std::invalid_argument("ingest: batch_max_bytes must be >= 64 KiB");
  if (batch_max_delay_ms < 0 || batch_max_delay_ms > 10000)
    throw std::invalid_argument("ingest: batch_max_delay_ms must be 0..10000");
  if (max_pending_bytes < batch_max_bytes)
    throw std::invalid_argument("ingest: max_pending_bytes must be >= batch_max_bytes");
  if (busy_timeout_ms < 1) throw std::invalid_argument("ingest: busy_timeout_ms must be >= 1");
}

IngestService::IngestService(Participant& p, const IngestOptions& o)
    : participant_(p),
      options_(o),
      id_(instance_id("modalab-ingestd")),
      pending_(std::make_unique<PendingDescriptions>()) {
  options_.validate();
  storage::SqliteStoreOptions so;
  so.fsync_every_commit = o.fsync_every_commit;
  so.vfs_name = o.vfs_name;
  so.busy_timeout_ms = o.busy_timeout_ms;
  // One connection per thread (storage/store.h). Two of them write: the take thread
  // stores run descriptions (rare, and waits for the writer's lock up to busy_timeout),
  // the store writer stores blocks. Reads see every commit of either (WAL).
  store_ = storage::open_sqlite_store(o.store, so);
  serve_store_ = storage::open_sqlite_store(o.store, so);
  checkpoint_store_ = storage::open_sqlite_store(o.store, so);
  // The writer's commits leave checkpoints to the checkpointer thread (its own connection):
  // a checkpoint copies the WAL's 64 MiB into the file, and the commit waiting for it held
  // every acknowledgement back meanwhile.
  so.checkpoint_on_commit = false;
  commit_store_ = storage::open_sqlite_store(o.store, so);
  for (const auto& r : store_->list_runs()) runs_known_[r.spec.run_id] = r.spec;
  acks_ = p.writer(p.topic<msg::IngestAckPubSubType>(kAcksTopic), "state_writer");
  runs_ = p.reader(p.topic<msg::RunSpecPubSubType>(kRunsTopic), "state_reader");
  channels_ = p.reader(p.topic<msg::ChannelSpecPubSubType>(kChannelsTopic), "state_reader");
  samples_ = p.reader(p.topic<msg::SampleBlockPubSubType>(kSamplesTopic), "samples_reader");
  server_ =
      std::make_unique<RequestServer>(p, "ingest", [this](RequestContext& c) { return serve(c); });
  spdlog::info("ingest {} storing into {} ({} runs already there)", id_, o.store.string(),
               runs_known_.size());
}

IngestService::~IngestService() {
  stop_writer();  // run() left by an exception: commit what was handed over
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
         {"blocks_taken", counters_.blocks_taken.load()},
         {"pending_bytes", counters_.pending_bytes.load()},
         {"max_pending_bytes", counters_.max_pending_bytes.load()},
         {"requests_served", server_ ? server_->served() : 0},
         {"latency", json::parse(latency_.to_json())},
         {"receive_latency", json::parse(receive_latency_.to_json())}};
  return j.dump();
}

void IngestService::publish_ack(storage::Store* store, const Key& key, int status,
                                const std::string& message, int64_t rejected) {
  msg::IngestAck a;
  a.run_id(key.run);
  a.source(key.source);
  a.ingest_id(id_);
  // Both threads acknowledge. stored_through is read from the store (what is committed,
  // never what is merely taken), and read and written under one lock, so that the acks
  // of a (run, source) leave in the order of their reads and never go backwards.
  std::lock_guard lock(ack_mutex_);
  int64_t through = -1;
  try {
    if (store) through = store->stored_through(key.run, key.source);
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
  if (a.message().empty())
    a.message(status == msg::ACK_REJECTED && message.empty() ? st.rejection : message);
  a.blocks_stored(counters_.blocks_stored);
  a.duplicates(counters_.duplicates);
  acks_->write(&a);
}

void IngestService::poll_descriptions() {
  msg::RunSpec r;
  msg::ChannelSpec c;
  dds::SampleInfo info;
  std::set<std::string> touched;
  // Descriptions waiting for the store are tried again at most every 100 ms: this runs
  // for every block of an unknown run too.
  if (const auto now = Clock::now(); now - pending_->last_retry >= std::chrono::milliseconds(100)) {
    touched.swap(pending_->retry);
    pending_->last_retry = now;
  }
  while (runs_->take_next_sample(&r, &info) == ReturnCode_t::RETCODE_OK)
    if (info.valid_data) {
      pending_->describer[r.run_id()] = participant_.subject_of(info.publication_handle);
      pending_->runs[r.run_id()] = r;
      pending_->failed.erase(r.run_id());
      touched.insert(r.run_id());
    }
  while (channels_->take_next_sample(&c, &info) == ReturnCode_t::RETCODE_OK)
    if (info.valid_data) {
      // A channel no run may have is not kept (core/data/limits.h), nor one beyond its
      // run's declared count.
      if (c.index() >= core::data::kMaxChannels) continue;
      if (auto r = pending_->runs.find(c.run_id());
          r != pending_->runs.end() && c.index() >= r->second.channel_count())
        continue;
      pending_->channels[c.run_id()][c.index()] = c;
      touched.insert(c.run_id());
    }
  for (const auto& id : touched) {
    auto rit = pending_->runs.find(id);
    if (rit == pending_->runs.end()) continue;
    const msg::RunSpec& rm = rit->second;
    const Key key{id, rm.source()};
    auto refuse = [&](const std::exception& e) {
      if (pending_->failed.insert(id).second) spdlog::warn("run {} refused: {}", id, e.what());
      publish_ack(runs_known_.count(id) ? store_.get() : nullptr, key, msg::ACK_REJECTED,
                  std::string("run refused: ") + e.what(), -1);
    };
    // A declared count beyond the limit is refused now, not waited for.
    try {
      check_declared_channels(rm);
    } catch (const std::invalid_argument& e) {
      refuse(e);
      pending_->runs.erase(rit);
      pending_->channels.erase(id);
      continue;
    }
    auto& chans = pending_->channels[id];
    if (chans.size() < rm.channel_count()) continue;  // the rest is on its way
    std::vector<msg::ChannelSpec> list;
    for (auto& [i, ch] : chans) list.push_back(ch);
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
      if (pending_->retry_logged.erase(id))
        spdlog::info("run {}: description stored after all", id);
      pending_->store_error_acked.erase(id);
      record_identity(id, pending_->describer[id], false);
      if (announced_.insert(id).second) {
        const int64_t through = store_->stored_through(id, rm.source());
        spdlog::info("run {} from {}: {} channels at {} Hz ({}, {}){}", id, rm.source(),
                     spec.channels.size(), spec.sample_rate_hz(), spec.component, spec.test_kind,
                     through >= 0 ? fmt::format(", resuming after block {}", through) : "");
      }
      publish_ack(store_.get(), key, msg::ACK_OK, "run registered");
    } catch (const storage::StoreError& e) {
      using Kind = storage::StoreError::Kind;
      if (e.kind() == Kind::kInvalid || e.kind() == Kind::kConflict || e.kind() == Kind::kCorrupt) {
        refuse(e);
        continue;
      }
      // Not the description's fault: the store writer's commit holds the lock, or the
      // disk is full or read-only. Its blocks wait (unknown run) and are re-sent by the
      // client; the run is stored at a later poll. The client hears why meanwhile.
      if (e.kind() == Kind::kBusy) {
        spdlog::info("run {}: store busy, registering it at the next poll", id);
      } else {
        if (pending_->retry_logged.insert(id).second)
          spdlog::error("run {}: cannot store its description, trying again every 100 ms: {}", id,
                        e.what());
        auto& acked = pending_->store_error_acked[id];
        if (Clock::now() - acked >= std::chrono::seconds(2)) {
          acked = Clock::now();
          publish_ack(runs_known_.count(id) ? store_.get() : nullptr, key, msg::ACK_STORE_ERROR,
                      e.what());
        }
      }
      pending_->retry.insert(id);
    } catch (const std::exception& e) {
      refuse(e);
    }
  }
}

// The take thread: takes blocks, checks them and answers bad ones at once; good ones go
// into a batch that is handed to the store writer (hand_over), which acknowledges them
// after their commit. Meanwhile this thread takes the next batch.
void IngestService::take_batch() {
  Batch batch;
  msg::SampleBlock m;
  dds::SampleInfo info;
  const auto until = Clock::now() + std::chrono::milliseconds(options_.batch_max_delay_ms);
  // Past its delay a batch goes to an idle writer. While the writer commits, the batch
  // keeps filling up to its limits instead: sealed earlier it would only wait in the
  // queue, and few large transactions cost less than many small ones.
  auto due = [&] {
    return Clock::now() >= until && (batch.blocks.empty() || counters_.pending_bytes.load() == 0);
  };
  bool took = false;
  while (batch.blocks.size() < options_.batch_max_blocks &&
         batch.bytes < options_.batch_max_bytes) {
    // The delay ends a batch also while the reader never runs dry: under a flood of bad
    // blocks that outruns this thread, good blocks taken meanwhile would otherwise wait
    // for the flood to pause or their batch to fill (30 s in the ASan build's rogue test),
    // and neither stopping nor the descriptions would be looked at. (Not before the first
    // take: with a delay of 0 an empty call would return without taking anything.)
    if (took && due()) break;
    if (samples_->take_next_sample(&m, &info) != ReturnCode_t::RETCODE_OK) {
      if (stopping() || due()) break;
      samples_->wait_for_unread_message({0, 5000000});
      continue;
    }
    took = true;
    if (!info.valid_data) continue;
    const auto taken = Clock::now();
    core::data::SampleBlock b = take_from_msg(m);
    // Its samples go back to `m` when this block is done with (encoded or refused): the
    // next take deserialises into a buffer of the right size instead of a new one, which
    // it would zero-fill first.
    struct GiveBack {
      std::vector<float>& to;
      std::vector<float>& from;
      ~GiveBack() { to.swap(from); }
    } give_back{m.samples(), b.samples};
    const Key key{b.run_id, b.source};
    auto run = runs_known_.find(b.run_id);
    if (run == runs_known_.end()) {
      poll_descriptions();  // its description may have just arrived
      run = runs_known_.find(b.run_id);
    }
    if (run == runs_known_.end()) {
      ++counters_.unknown_run;
      publish_ack(nullptr, key, msg::ACK_UNKNOWN_RUN,
                  "block " + std::to_string(b.sequence) + " of unknown run " + b.run_id +
                      ": its RunSpec and ChannelSpecs have not arrived");
      continue;
    }
    std::string why = core::data::check_block(run->second, b);
    if (!why.empty()) {
      ++counters_.rejected;
      log_rejection(key, why);
      publish_ack(store_.get(), key, msg::ACK_REJECTED, why, int64_t(b.sequence));
      continue;
    }
    {
      std::lock_guard lock(ack_mutex_);
      auto st = sources_.find(key);
      if (st != sources_.end() && st->second.rejected_sequence == int64_t(b.sequence))
        st->second = {};  // re-sent valid
    }
    record_identity(b.run_id, participant_.subject_of(info.publication_handle),
                    true);  // "" unsecured: nothing
    batch.keys.insert(key);
    batch.sent_ns.push_back(m.sent_time_ns());
    batch.taken.push_back(taken);
    batch.bytes += b.samples.size() * sizeof(float);
    // Encoded (and its CRC computed) here, not on the store writer's thread, which then
    // only inserts and commits.
    batch.blocks.push_back(storage::prepare_block(b));
  }
  if (batch.blocks.empty()) return;
  const size_t n = batch.blocks.size();
  hand_over(std::move(batch));
  counters_.blocks_taken += n;
}

void IngestService::log_rejection(const Key& key, const std::string& why) {
  constexpr auto kEvery = std::chrono::seconds(10);
  const auto now = Clock::now();
  if (const uint64_t dropped = rejection_lines_.roll(now))
    spdlog::warn("{} more blocks rejected in the last second (log lines capped at {} a second)",
                 dropped, rejection_lines_.per_second());
  if (rejection_log_.size() > 4096 && !rejection_log_.count(key))
    rejection_log_.clear();  // many rogue keys
  RejectionLog& l = rejection_log_[key];
  if ((l.last != Clock::time_point{} && now - l.last < kEvery) || !rejection_lines_.take()) {
    ++l.suppressed;
    return;
  }
  if (l.suppressed)
    spdlog::warn("rejected {} (and {} more blocks of run {} from {} in the last {:.0f} s)", why,
                 l.suppressed, key.run, key.source,
                 std::chrono::duration<double>(now - l.last).count());
  else
    spdlog::warn("rejected {}", why);
  l = {now, 0};
}

void IngestService::log_store_failure(const std::string& what) {
  constexpr auto kEvery = std::chrono::seconds(10);
  auto& f = store_failures_;
  const auto now = Clock::now();
  if (f.failed++ == 0) {
    f.since = f.last = now;
    spdlog::error("store: {} (the clients keep their blocks and re-send them)", what);
    return;
  }
  ++f.unlogged;
  if (now - f.last < kEvery) return;
  spdlog::error("store still failing for {:.0f} s, {} batches not stored in the last {:.0f} s: {}",
                std::chrono::duration<double>(now - f.since).count(), f.unlogged,
                std::chrono::duration<double>(now - f.last).count(), what);
  f.last = now;
  f.unlogged = 0;
}

void IngestService::log_store_recovered() {
  auto& f = store_failures_;
  spdlog::info("store writes again after {:.1f} s and {} failed batches",
               std::chrono::duration<double>(Clock::now() - f.since).count(), f.failed);
  f = {};
}

void IngestService::hand_over(Batch&& batch) {
  std::unique_lock lock(queue_mutex_);
  // Back-pressure: while the batch would not fit under max_pending_bytes this thread
  // takes nothing, so the DDS reader's history fills and holds the client back; an empty
  // pipeline accepts any batch (a batch may exceed batch_max_bytes by one block).
  queue_cv_.wait(lock, [&] {
    return pending_bytes_ == 0 || pending_bytes_ + batch.bytes <= options_.max_pending_bytes;
  });
  pending_bytes_ += batch.bytes;
  counters_.pending_bytes = pending_bytes_;
  if (pending_bytes_ > counters_.max_pending_bytes) counters_.max_pending_bytes = pending_bytes_;
  queue_.push_back(std::move(batch));
  lock.unlock();
  queue_cv_.notify_all();
}

// The store-writer thread: commits the batches in the order they were taken (one FIFO,
// one writer: per source the order of the stream), then acknowledges them.
void IngestService::store_writer() {
  for (;;) {
    size_t bytes = 0;
    {
      Batch batch;
      {
        std::unique_lock lock(queue_mutex_);
        queue_cv_.wait(lock, [&] { return !queue_.empty() || writer_stop_; });
        if (queue_.empty()) return;  // stopping, and everything handed over is committed
        batch = std::move(queue_.front());
        queue_.pop_front();
      }
      bytes = batch.bytes;
      try {
        commit(batch);
      } catch (const std::exception& e) {  // an ack that could not be written
        spdlog::error("store writer: {}", e.what());
      }
    }  // the batch's samples are freed before they stop counting as pending
    {
      std::lock_guard lock(queue_mutex_);
      pending_bytes_ -= bytes;
      counters_.pending_bytes = pending_bytes_;
    }
    queue_cv_.notify_all();
  }
}

void IngestService::commit(Batch& batch) {
  storage::PutResult r;
  try {
    r = commit_store_->put_prepared_blocks(batch.blocks);
  } catch (const std::exception& e) {
    // Nothing of this batch is stored; the client keeps its blocks and re-sends them.
    // Batches already queued behind it are still tried: each stands or falls alone, and
    // a gap it leaves holds stored_through back until the re-sent blocks fill it.
    ++counters_.store_errors;
    log_store_failure(e.what());
    for (const Key& key : batch.keys)
      publish_ack(commit_store_.get(), key, msg::ACK_STORE_ERROR, e.what());
    return;
  }
  if (store_failures_.failed) log_store_recovered();
  counters_.blocks_stored += r.stored;
  counters_.duplicates += r.duplicates;
  ++counters_.batches;
  counters_.bytes += batch.bytes;
  // Latencies end here, after put_blocks returned (committed, fsynced), and not at the
  // handover: the time a block waits in the queue behind the previous commit is part of
  // what the client waits for its ack, and leaving it out would make a lagging pipeline
  // look fast. "latency" starts at the client's publication, "receive_latency" at our
  // take (the part ingestd is responsible for).
  const int64_t now = now_ns();
  const auto now_steady = Clock::now();
  for (int64_t t : batch.sent_ns)
    if (t > 0) latency_.add(double(now - t) / 1e6);
  for (auto t : batch.taken)
    receive_latency_.add(std::chrono::duration<double, std::milli>(now_steady - t).count());
  // Only now: an ack promises that its blocks survive a kill -9 (docs/storage.md).
  for (const Key& key : batch.keys) publish_ack(commit_store_.get(), key, msg::ACK_OK, "");
  {
    std::lock_guard lock(checkpoint_mutex_);
    ++commits_since_checkpoint_;
  }
  checkpoint_cv_.notify_one();
}

void IngestService::checkpointer() {
  auto last_failure = Clock::now() - std::chrono::seconds(60);
  for (;;) {
    {
      std::unique_lock lock(checkpoint_mutex_);
      checkpoint_cv_.wait(lock,
                          [&] { return commits_since_checkpoint_ > 0 || checkpointer_stop_; });
      if (checkpointer_stop_) return;
      commits_since_checkpoint_ = 0;
    }
    try {
      checkpoint_store_->checkpoint();
    } catch (const std::exception& e) {
      // The commits go on (the WAL grows until a commit checkpoints, docs/storage.md);
      // a store that cannot be written fails them, and says so, anyway.
      if (Clock::now() - last_failure > std::chrono::seconds(10)) {
        spdlog::warn("checkpoint: {}", e.what());
        last_failure = Clock::now();
      }
    }
  }
}

void IngestService::stop_writer() {
  if (writer_.joinable()) {
    {
      std::lock_guard lock(queue_mutex_);
      writer_stop_ = true;
    }
    queue_cv_.notify_all();
    writer_.join();
  }
  if (checkpointer_.joinable()) {
    {
      std::lock_guard lock(checkpoint_mutex_);
      checkpointer_stop_ = true;
    }
    checkpoint_cv_.notify_all();
    checkpointer_.join();
  }
}

void IngestService::run() {
  {
    std::lock_guard lock(queue_mutex_);
    writer_stop_ = false;
  }
  writer_ = std::thread([this] { store_writer(); });
  {
    std::lock_guard lock(checkpoint_mutex_);
    checkpointer_stop_ = false;
  }
  checkpointer_ = std::thread([this] { checkpointer(); });
  auto last_desc = Clock::now() - std::chrono::seconds(1);
  while (!stopping()) {
    if (Clock::now() - last_desc > std::chrono::milliseconds(100)) {
      poll_descriptions();
      last_desc = Clock::now();
    }
    take_batch();
  }
  // Store whatever DDS already delivered before closing: it may be acknowledged by DDS
  // to the writer, and the acquisition client waits for our ack anyway. Then the writer
  // commits and acknowledges everything handed over (at most max_pending_bytes plus this
  // batch) and ends; nothing is acknowledged that is not committed, and what DDS still
  // holds untaken is neither: the client re-sends it to the next ingest.
  take_batch();
  stop_writer();
  spdlog::info("ingest stopping: {} blocks stored, {} duplicates, {} rejected",
               counters_.blocks_stored.load(), counters_.duplicates.load(),
               counters_.rejected.load());
  spdlog::info("ingest figures: {}", detail_json());
}

namespace {
json run_json(const storage::StoredRun& r) {
  return listing_to_json({r.spec, r.samples, r.blocks, r.described_by, r.written_by, {}});
}
}  // namespace

HandlerResult IngestService::serve(RequestContext& ctx) {
  const msg::Request& req = ctx.request();
  json body =
      req.body_json().empty() ? json::object() : json::parse(req.body_json(), nullptr, false);
  if (body.is_discarded()) throw std::invalid_argument("request body is not JSON");
  if (req.kind() == "list_runs") {
    json runs = json::array();
    for (const auto& r : serve_store_->list_runs()) runs.push_back(run_json(r));
    // Which shard this is, for a lab-wide listing (`modalab runs --all`).
    const Shard shard{participant_.options().partition, server_->instance(), host_name(),
                      options_.store.string()};
    return {json{{"runs", runs}, {"shard", shard_to_json(shard)}}.dump(), "ok"};
  }
  if (req.kind() == "read_run") {
    const std::string id = body.value("run_id", "");
    auto run = serve_store_->find_run(id);
    if (!run) throw RequestError(msg::REPLY_BAD_REQUEST, "no run '" + id + "' in this store");
    const uint64_t first = body.value("first_sample", uint64_t(0));
    const uint64_t count = body.value("sample_count", run->samples - std::min(first, run->samples));
    // Stream in pieces of about 64 blocks so memory stays flat for long runs.
    uint64_t pos = first, end = first + count;
    const uint64_t step =
        std::max<uint64_t>(1, run->samples / std::max<uint64_t>(1, run->blocks)) * 64;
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
