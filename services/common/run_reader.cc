#include "services/common/run_reader.h"

#include <chrono>
#include <optional>
#include <nlohmann/json.hpp>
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
    : participant_(p),
      timeout_s_(timeout_s),
      client_(std::make_unique<services::RequestClient>(p, "ingest", services::instance_id("modalab"))) {}

IngestClient::~IngestClient() = default;

void IngestClient::connect() {
  if (connected_) return;
  if (!client_->wait_for_service(ms(timeout_s_)))
    throw services::TimeoutError("no ingest service answered within " +
                                 std::to_string(int(timeout_s_)) + " s" + participant_.unanswered_hint());
  connected_ = true;
}

std::vector<RunListing> IngestClient::list_runs() {
  connect();
  msg::Reply r = client_->call("list_runs", "{}", ms(timeout_s_));
  if (r.status() != msg::REPLY_OK) throw std::runtime_error("ingest: " + r.message());
  std::vector<RunListing> out;
  const json result = json::parse(r.result_json());  // keep it alive for the loop
  for (const auto& j : result.at("runs"))
    out.push_back({services::run_from_json(j), j.value("samples", uint64_t(0)), j.value("blocks", uint64_t(0)),
                   j.value("described_by", std::vector<std::string>{}),
                   j.value("written_by", std::vector<std::string>{})});
  return out;
}

core::io::TimeHistory IngestClient::read_run(const std::string& run_id, const ProgressFn& progress) {
  // The run's size first, so the samples can be placed as they stream in.
  std::optional<RunListing> listing;
  for (auto& l : list_runs())
    if (l.spec.run_id == run_id) listing = l;
  if (!listing) throw std::invalid_argument("no run '" + run_id + "' in the ingest service's store");
  core::io::TimeHistory th;
  th.spec = listing->spec;
  th.samples.assign(th.spec.channels.size(), std::vector<float>(listing->samples));
  uint64_t received = 0;
  services::RequestClient::Callbacks cb;
  cb.on_data = [&](const msg::DataChunk& c) {
    core::data::SampleBlock b = services::from_msg(c.block());
    if (b.channel_count != th.samples.size())
      throw std::runtime_error("run " + run_id + ": block with " + std::to_string(b.channel_count) +
                               " channels, the run has " + std::to_string(th.samples.size()));
    place(th, b, 0, listing->samples);
    received += b.sample_count;
    if (progress) progress(double(received) / double(std::max<uint64_t>(1, listing->samples)));
  };
  msg::Reply r = client_->call("read_run", json{{"run_id", run_id}}.dump(), ms(timeout_s_), cb);
  if (r.status() == msg::REPLY_BAD_REQUEST) throw std::invalid_argument(r.message());
  if (r.status() != msg::REPLY_OK) throw std::runtime_error("ingest: " + r.message());
  if (received < listing->samples)
    throw std::runtime_error("run " + run_id + ": received " + std::to_string(received) +
                             " of " + std::to_string(listing->samples) + " samples");
  return th;
}

std::vector<RunListing> list_runs_store(const std::string& store) {
  storage::SqliteStoreOptions o;
  o.read_only = true;
  o.create = false;
  auto s = storage::open_sqlite_store(store, o);
  std::vector<RunListing> out;
  for (auto& r : s->list_runs()) out.push_back({r.spec, r.samples, r.blocks, r.described_by, r.written_by});
  return out;
}

AnalysisRunSource::AnalysisRunSource(Participant& participant, const AnalysisServiceOptions& o)
    : participant_(participant), store_path_(o.store), ingest_timeout_s_(o.ingest_timeout_s) {
  if (o.store.empty()) throw std::invalid_argument("the --store path is empty");
  store_ = storage::open_sqlite_store(o.store, {});
}

AnalysisRunSource::~AnalysisRunSource() = default;

core::io::TimeHistory AnalysisRunSource::read(const std::string& run_id, const ProgressFn& progress) {
  if (store_->find_run(run_id)) return read_run_store(store_path_, run_id, progress);
  if (!ingest_) ingest_ = std::make_unique<IngestClient>(participant_, ingest_timeout_s_);
  return ingest_->read_run(run_id, progress);
}

core::io::TimeHistory read_run_store(const std::string& store, const std::string& run_id,
                                     const ProgressFn& progress) {
  storage::SqliteStoreOptions o;
  o.read_only = true;
  o.create = false;
  auto s = storage::open_sqlite_store(store, o);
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
  storage::SqliteStoreOptions o;
  o.read_only = true;
  o.create = false;
  auto s = storage::open_sqlite_store(store, o);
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

}  // namespace modalab::services
