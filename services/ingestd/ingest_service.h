// modalab-ingestd's work: record runs, channels and sample blocks from DDS into the
// store, acknowledge "stored through sequence N" per (run, source), reject bad blocks
// with a reason, and serve stored runs to remote clients (request kinds in docs/dds.md).
#pragma once

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <vector>
#include <set>
#include <string>

#include "core/data/run.h"
#include "services/common/dds.h"
#include "storage/store.h"

namespace modalab::services {

class RequestServer;
class RequestContext;
struct HandlerResult;

struct IngestOptions {
  std::filesystem::path store;
  size_t batch_max_blocks = 64;   // blocks per store transaction
  // Bytes of samples per store transaction: a batch larger than the SQLite page cache
  // (storage/sqlite_store.cc, cache_size) spills into the WAL before COMMIT and halves
  // the store's throughput (measured at 1024 channels, docs/benchmarks.md).
  size_t batch_max_bytes = 24u << 20;
  int batch_max_delay_ms = 20;    // longest a block waits for its batch
  bool fsync_every_commit = true;

  void validate() const;  // throws std::invalid_argument naming the field
};

struct IngestCounters {
  std::atomic<uint64_t> blocks_stored{0}, duplicates{0}, rejected{0}, unknown_run{0},
      store_errors{0}, batches{0}, bytes{0};
};

// End-to-end block latency: from the client's publication (SampleBlock.sent_time_ns,
// CLOCK_REALTIME) to the commit of its batch. Thread-safe; keeps the last 1e6 values.
class LatencyStats {
 public:
  void add(double ms);
  // {"count", "median_ms", "p99_ms", "max_ms"}
  std::string to_json() const;

 private:
  mutable std::mutex mutex_;
  std::vector<float> values_;
  size_t next_ = 0;
  uint64_t count_ = 0;
};

class IngestService {
 public:
  IngestService(Participant& participant, const IngestOptions& options);
  ~IngestService();
  // Serves until stop_requested(); returns normally after closing the store.
  void run();
  const IngestCounters& counters() const { return counters_; }
  std::string detail_json() const;
  const std::string& id() const { return id_; }

 private:
  struct Key {
    std::string run, source;
    auto operator<=>(const Key&) const = default;
  };
  struct SourceState {
    int64_t rejected_sequence = -1;  // sticky: the gap it leaves stops stored_through
    std::string rejection;
  };
  void poll_descriptions();
  void ingest_batch();
  void publish_ack(const Key& key, int status, const std::string& message, int64_t rejected = -1);
  HandlerResult serve(RequestContext& ctx);

  Participant& participant_;
  IngestOptions options_;
  std::string id_;
  std::unique_ptr<storage::Store> store_;         // writer connection (ingest thread)
  std::unique_ptr<storage::Store> serve_store_;   // reader connection (request thread)
  std::unique_ptr<RequestServer> server_;
  eprosima::fastdds::dds::DataReader* runs_ = nullptr;
  eprosima::fastdds::dds::DataReader* channels_ = nullptr;
  eprosima::fastdds::dds::DataReader* samples_ = nullptr;
  eprosima::fastdds::dds::DataWriter* acks_ = nullptr;
  std::map<std::string, core::data::RunSpec> runs_known_;  // registered in the store
  std::map<Key, SourceState> sources_;
  std::set<std::string> announced_;  // runs logged by this process
  IngestCounters counters_;
  LatencyStats latency_;
  struct PendingDescriptions;
  std::unique_ptr<PendingDescriptions> pending_;
};

}  // namespace modalab::services
