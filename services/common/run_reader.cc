#include "services/common/run_reader.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "core/io/uff.h"
#include "services/common/convert.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
using nlohmann::json;
namespace {

std::chrono::milliseconds ms(double s) { return std::chrono::milliseconds(int64_t(s * 1000)); }

void place(core::io::TimeHistory& th, const core::data::SampleBlock& b, uint64_t first,
           uint64_t count) {
  for (uint32_t c = 0; c < b.channel_count; ++c)
    for (uint32_t i = 0; i < b.sample_count; ++i) {
      const uint64_t k = b.first_sample + i;
      if (k < first || k >= first + count) continue;
      th.samples[c][k - first] = b.at(c, i);
    }
}

}  // namespace

IngestClient::IngestClient(services::Participant& p, double timeout_s)
    : participant_(p), timeout_s_(timeout_s), client_id_(services::instance_id("modalab")) {}

IngestClient::~IngestClient() = default;

namespace {
std::string no_service(std::chrono::milliseconds waited, const std::string& where,
                       const services::Participant& p) {
  char s[32];
  std::snprintf(s, sizeof s, "%.3g", waited.count() / 1000.0);
  return "no ingest service answered within " + std::string(s) + " s" + where + p.unanswered_hint();
}
std::string quoted(const std::string& partition) {
  return partition.empty() ? "the default partition" : "'" + partition + "'";
}
}  // namespace

std::chrono::milliseconds IngestClient::left() const {
  const auto full = ms(timeout_s_);
  if (answered_) return full;
  // A reply already on its way gets a moment even at the deadline.
  return std::max(participant_.options().left(full),
                  std::min(full, std::chrono::milliseconds(250)));
}

RequestClient& IngestClient::client_in(const std::string& partition) {
  auto& c = clients_[partition];
  if (!c) {
    const bool own = partition == participant_.options().partition;
    // An id per client: each one's data reader receives only its own chunks (reader_for_client).
    c = std::make_unique<RequestClient>(
        participant_, "ingest", own ? client_id_ : client_id_ + "/" + partition,
        own ? std::vector<std::string>{} : std::vector<std::string>{partition});
    const auto wait = left();
    if (!c->wait_for_service(wait)) {
      c.reset();
      throw services::TimeoutError(
          no_service(wait, own ? "" : " in partition " + quoted(partition), participant_));
    }
  }
  return *c;
}

std::vector<RequestClient*> IngestClient::lab_clients() {
  if (lab_.empty()) lab_ = RequestClient::for_lab(participant_, "ingest", client_id_);
  std::vector<RequestClient*> out;
  for (auto& c : lab_) out.push_back(c.get());
  return out;
}

namespace {
// The runs of a list_runs reply; with `shard`, also which shard answered, given to each run.
std::vector<RunListing> listings(const msg::Reply& r, Shard* shard = nullptr) {
  if (r.status() != msg::REPLY_OK) throw std::runtime_error("ingest: " + r.message());
  const json result = json::parse(r.result_json());  // keep it alive for the loop
  if (shard) *shard = shard_from_json(result.value("shard", json::object()));
  std::vector<RunListing> out;
  for (const auto& j : result.at("runs")) {
    out.push_back(listing_from_json(j));
    if (shard) out.back().shard = *shard;
  }
  return out;
}
}  // namespace

std::vector<RunListing> IngestClient::list_runs() {
  RequestClient& c = client_in(participant_.options().partition);
  auto out = listings(c.call("list_runs", "{}", left()));
  answered_ = true;
  return out;
}

std::vector<RunListing> IngestClient::list_runs_lab(std::vector<Shard>* shards,
                                                    size_t* unanswered) {
  // The ingest services announced in a partition the lab clients' endpoints reach.
  auto expected = [&] { return participant_.announced_in_lab("ingest"); };
  std::vector<msg::Reply> replies;
  const auto wait = left();
  try {
    replies = RequestClient::call_each(lab_clients(), "list_runs", "{}", wait, ms(kShardSettle),
                                       expected, unanswered);
  } catch (const services::TimeoutError&) {
    throw services::TimeoutError(no_service(wait, " in the lab", participant_));
  }
  answered_ = true;
  std::vector<RunListing> out;
  if (shards) shards->clear();
  for (const auto& r : replies) {
    if (r.status() != msg::REPLY_OK) {
      spdlog::warn("an ingest shard did not list its runs: {}", r.message());
      continue;
    }
    Shard shard;
    auto l = listings(r, &shard);
    if (shards) shards->push_back(shard);
    out.insert(out.end(), std::make_move_iterator(l.begin()), std::make_move_iterator(l.end()));
  }
  return out;
}

RunListing IngestClient::locate(const std::string& run_id) {
  // Which shard holds it, and the run's size, so the samples can be placed as they stream in.
  std::vector<Shard> shards;
  size_t unanswered = 0;
  std::vector<RunListing> holders;
  for (auto& l : list_runs_lab(&shards, &unanswered))
    if (l.spec.run_id == run_id) holders.push_back(std::move(l));
  const std::string own = participant_.options().partition;
  if (holders.empty()) {
    std::string where;
    for (const auto& s : shards)
      where += (where.empty() ? "" : ", ") + quoted(s.partition) + " on " + s.host;
    throw std::invalid_argument(
        "no run '" + run_id + "' in the store of any ingest shard (" +
        std::to_string(shards.size()) + " answered: " + where + ")" +
        (unanswered ? "; " + std::to_string(unanswered) + " found did not answer" : ""));
  }
  // Replicas in one partition hold the same samples; shards of other partitions may hold
  // another stand's run of that name.
  std::set<std::string> partitions;
  for (const auto& h : holders) partitions.insert(h.shard.partition);
  const auto chosen = std::find_if(holders.begin(), holders.end(),
                                   [&](const RunListing& h) { return h.shard.partition == own; });
  if (chosen == holders.end() && partitions.size() > 1) {
    std::string names;
    for (const auto& p : partitions) names += (names.empty() ? "" : ", ") + quoted(p);
    throw std::invalid_argument("run '" + run_id + "' is stored in " +
                                std::to_string(partitions.size()) + " partitions (" + names +
                                "): choose one with --partition");
  }
  return chosen != holders.end() ? *chosen : holders.front();
}

void IngestClient::read_range(const RunListing& listing, uint64_t first, uint64_t count,
                              const std::function<void(const core::data::SampleBlock&)>& on_block) {
  const std::string& run_id = listing.spec.run_id;
  services::RequestClient::Callbacks cb;
  cb.on_data = [&](const msg::DataChunk& c) {
    core::data::SampleBlock b = services::from_msg(c.block());
    if (b.channel_count != listing.spec.channels.size())
      throw std::runtime_error("run " + run_id + ": block with " + std::to_string(b.channel_count) +
                               " channels, the run has " +
                               std::to_string(listing.spec.channels.size()));
    on_block(b);
  };
  const json body{{"run_id", run_id},
                  {"first_sample", first},
                  {"sample_count", count},
                  {services::kToInstanceKey, listing.shard.instance}};
  msg::Reply r =
      client_in(listing.shard.partition).call("read_run", body.dump(), ms(timeout_s_), cb);
  if (r.status() == msg::REPLY_BAD_REQUEST) throw std::invalid_argument(r.message());
  if (r.status() != msg::REPLY_OK) throw std::runtime_error("ingest: " + r.message());
}

core::io::TimeHistory IngestClient::read_run(const std::string& run_id,
                                             const ProgressFn& progress) {
  const RunListing listing = locate(run_id);
  core::io::TimeHistory th;
  th.spec = listing.spec;
  th.samples.assign(th.spec.channels.size(), std::vector<float>(listing.samples));
  uint64_t received = 0;
  read_range(listing, 0, listing.samples, [&](const core::data::SampleBlock& b) {
    place(th, b, 0, listing.samples);
    received += b.sample_count;
    if (progress) progress(double(received) / double(std::max<uint64_t>(1, listing.samples)));
  });
  if (received < listing.samples)
    throw std::runtime_error("run " + run_id + ": received " + std::to_string(received) + " of " +
                             std::to_string(listing.samples) + " samples");
  return th;
}

namespace {

// Fills samples [first, first + count) of `channels` (out[j] of channels[j]) from the
// blocks overlapping them, given in order of first_sample as the store and the ingest
// service give them: a block of another source holding samples already filled is skipped,
// a hole between blocks is an error naming the run and the sample.
class RangeFiller {
 public:
  RangeFiller(const std::string& run_id, uint64_t first, uint64_t count,
              std::span<const int> channels, std::vector<std::vector<float>>& out)
      : run_id_(run_id),
        first_(first),
        end_(first + count),
        next_(first),
        channels_(channels),
        out_(out) {
    out.resize(channels.size());
    for (auto& o : out) o.resize(count);
  }
  void add(const core::data::SampleBlock& b) {
    const uint64_t block_end = b.first_sample + b.sample_count;
    if (block_end <= next_ || next_ >= end_) return;
    if (b.first_sample > next_) hole(b.first_sample);
    const uint64_t to = std::min(block_end, end_);
    for (size_t j = 0; j < channels_.size(); ++j) {
      float* o = out_[j].data() + (next_ - first_);
      const auto c = uint32_t(channels_[j]);
      for (uint64_t k = next_; k < to; ++k) *o++ = b.at(c, uint32_t(k - b.first_sample));
    }
    next_ = to;
  }
  void finish() const {
    if (next_ < end_) hole(end_);
  }

 private:
  [[noreturn]] void hole(uint64_t until) const {
    throw std::runtime_error("run " + run_id_ + ": samples " + std::to_string(next_) + " to " +
                             std::to_string(until - 1) + " did not arrive");
  }
  const std::string& run_id_;
  uint64_t first_, end_, next_;
  std::span<const int> channels_;
  std::vector<std::vector<float>>& out_;
};

// A stored run read as the blocks overlapping each range: a store's or an ingest shard's.
class BlockRunSource : public core::io::SampleSource {
 public:
  BlockRunSource(core::data::RunSpec spec, uint64_t samples)
      : spec_(std::move(spec)), samples_(samples) {}
  const core::data::RunSpec& spec() const final { return spec_; }
  uint64_t sample_count() const final { return samples_; }
  void read(uint64_t first, uint64_t count, std::span<const int> channels,
            std::vector<std::vector<float>>& out) final {
    check_read(first, count, channels);
    RangeFiller fill(spec_.run_id, first, count, channels, out);
    if (count == 0) return;
    blocks(first, count, [&](const core::data::SampleBlock& b) { fill.add(b); });
    fill.finish();
  }

 protected:
  // Every block overlapping samples [first, first + count), in order of first_sample.
  virtual void blocks(uint64_t first, uint64_t count,
                      const std::function<void(const core::data::SampleBlock&)>& each) = 0;

 private:
  core::data::RunSpec spec_;
  uint64_t samples_;
};

class StoreRunSource : public BlockRunSource {
 public:
  StoreRunSource(storage::Store& store, const storage::StoredRun& run)
      : BlockRunSource(run.spec, run.samples), store_(store) {}

 private:
  void blocks(uint64_t first, uint64_t count,
              const std::function<void(const core::data::SampleBlock&)>& each) override {
    for (const auto& b : store_.read_blocks(spec().run_id, first, count)) each(b);
  }
  storage::Store& store_;
};

// The ingest service's run, one "read_run" request per piece.
class IngestRunSource : public BlockRunSource {
 public:
  IngestRunSource(IngestClient& client, RunListing listing)
      : BlockRunSource(listing.spec, listing.samples),
        client_(client),
        listing_(std::move(listing)) {}

 private:
  void blocks(uint64_t first, uint64_t count,
              const std::function<void(const core::data::SampleBlock&)>& each) override {
    client_.read_range(listing_, first, count, each);
  }
  IngestClient& client_;
  RunListing listing_;
};

}  // namespace

std::unique_ptr<core::io::SampleSource> IngestClient::open_run(const std::string& run_id) {
  return std::make_unique<IngestRunSource>(*this, locate(run_id));
}

std::unique_ptr<core::io::SampleSource> open_run_store(storage::Store& store,
                                                       const std::string& run_id,
                                                       const std::string& store_name) {
  auto run = store.find_run(run_id);
  if (!run) throw std::invalid_argument("no run '" + run_id + "' in " + store_name);
  return std::make_unique<StoreRunSource>(store, *run);
}

std::vector<RunListing> list_runs_store(const std::string& store) {
  auto s = storage::open_sqlite_store_read_only(store);
  std::vector<RunListing> out;
  for (auto& r : s->list_runs())
    out.push_back({r.spec, r.samples, r.blocks, r.described_by, r.written_by, {}});
  return out;
}

AnalysisRunSource::AnalysisRunSource(Participant& participant, const AnalysisServiceOptions& o)
    : participant_(participant), store_path_(o.store), ingest_timeout_s_(o.ingest_timeout_s) {
  if (o.store.empty()) throw std::invalid_argument("the --store path is empty");
  store_ = storage::open_sqlite_store(o.store, {});
}

AnalysisRunSource::~AnalysisRunSource() = default;

std::unique_ptr<core::io::SampleSource> AnalysisRunSource::open(const std::string& run_id) {
  if (store_->find_run(run_id)) return open_run_store(*store_, run_id, store_path_);
  if (!ingest_) ingest_ = std::make_unique<IngestClient>(participant_, ingest_timeout_s_);
  return ingest_->open_run(run_id);
}

core::io::TimeHistory AnalysisRunSource::read(const std::string& run_id,
                                              const ProgressFn& progress) {
  if (store_->find_run(run_id)) return read_run_store(store_path_, run_id, progress);
  if (!ingest_) ingest_ = std::make_unique<IngestClient>(participant_, ingest_timeout_s_);
  return ingest_->read_run(run_id, progress);
}

core::io::TimeHistory read_run_store(const std::string& store, const std::string& run_id,
                                     const ProgressFn& progress) {
  auto s = storage::open_sqlite_store_read_only(store);
  auto run = s->find_run(run_id);
  if (!run) throw std::invalid_argument("no run '" + run_id + "' in " + store);
  core::io::TimeHistory th;
  th.spec = run->spec;
  th.samples.assign(th.spec.channels.size(), std::vector<float>(run->samples));
  const uint64_t step = 1 << 16;
  for (uint64_t pos = 0; pos < run->samples; pos += step) {
    const uint64_t n = std::min(step, run->samples - pos);
    for (const auto& b : s->read_blocks(run_id, pos, n)) place(th, b, 0, run->samples);
    if (progress) progress(double(pos + n) / double(run->samples));
  }
  return th;
}

std::string read_result_store(const std::string& store, const std::string& result_id) {
  auto s = storage::open_sqlite_store_read_only(store);
  const auto r = s->find_result(result_id);
  if (!r) throw std::invalid_argument("no result '" + result_id + "' in " + store);
  return r->json;
}

void write_time_history_png(const core::io::TimeHistory& th, const std::string& file) {
  std::vector<services::Panel> panels;
  const double fs = th.spec.sample_rate_hz();
  for (size_t c = 0; c < th.samples.size() && c < 16; ++c) {
    const auto& ch = th.spec.channels[c];
    services::Panel p;
    p.title = ch.name + "  (" + std::string(core::data::to_string(ch.kind)) + ", node " +
              std::to_string(ch.node) + " " + core::data::direction_to_string(ch.direction) + ")";
    p.ylabel = ch.unit;
    if (c + 1 == th.samples.size() || c + 1 == 16) p.xlabel = "time, s";
    services::Series s;
    s.x.resize(th.samples[c].size());
    s.y.assign(th.samples[c].begin(), th.samples[c].end());
    for (size_t i = 0; i < s.x.size(); ++i) s.x[i] = double(i) / fs;
    s.color = int(c);
    p.series.push_back(std::move(s));
    panels.push_back(std::move(p));
  }
  services::FigureOptions o;
  o.panel_height = 170;
  o.title = "run " + th.spec.run_id + ": " + th.spec.rig + ", " + th.spec.test_kind + ", " +
            std::to_string(th.samples.size()) + " channels at " + std::to_string(int(fs)) + " Hz" +
            (th.samples.size() > 16 ? " (first 16 shown)" : "");
  services::write_png(file, panels, o);
}

void write_time_history(const core::io::TimeHistory& th, const std::string& format,
                        const std::string& file) {
  if (format == "png") {
    write_time_history_png(th, file);
  } else if (format == "csv") {
    core::io::write_csv_time_history(file, th);
  } else if (format == "uff58" || format == "uff58b") {
    core::io::UffWriteOptions o;
    o.binary58 = format == "uff58b";
    core::io::write_uff(file, core::io::uff_from_time_history(th), o);
  } else {
    throw std::invalid_argument("format '" + format + "' is not uff58, uff58b, csv or png");
  }
}

std::string AnalysisRunSource::store_result(const storage::StoredResult& result,
                                            nlohmann::json& reply) {
  bool stored_before = false;
  const std::string id = store_->put_result(result, stored_before);
  if (stored_before)  // a takeover: the first server's result is the one the lab has
    if (const auto stored = store_->find_result(id)) {
      const nlohmann::json kept = nlohmann::json::parse(stored->json);  // outlives the loop
      for (auto it = kept.begin(); it != kept.end(); ++it) reply[it.key()] = it.value();
    }
  reply["result_id"] = id;
  return id;
}

}  // namespace modalab::services
