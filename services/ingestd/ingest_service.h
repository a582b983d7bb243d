// modalab-ingestd's work: record runs, channels and sample blocks from DDS into the
// store, acknowledge "stored through sequence N" per (run, source), reject bad blocks
// with a reason, and serve stored runs to remote clients (request kinds in docs/dds.md).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/data/run.h"
#include "services/common/per_second_budget.h"
#include "services/common/process.h"
#include "storage/store.h"

namespace eprosima::fastdds::dds {
class DataReader;
class DataWriter;
}  // namespace eprosima::fastdds::dds

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)
class RequestServer;
class RequestContext;
struct HandlerResult;

struct IngestOptions {
  std::filesystem::path store;
  size_t batch_max_blocks = 64;  // blocks per store transaction
  // Bytes of samples per store transaction: a batch larger than the SQLite page cache
  // (storage/sqlite_store.cc, cache_size) spills into the WAL before COMMIT and halves
  // the store's throughput (measured at 1024 channels, docs/benchmarks.md).
  size_t batch_max_bytes = 24u << 20;
  // Longest a block waits for its batch while the store writer is idle; while it commits,
  // the next batch fills up to the limits above instead (it could not go sooner anyway).
  int batch_max_delay_ms = 20;
  // Bytes of samples handed to the store writer and not yet committed (the batch being
  // committed included): two batches of batch_max_bytes plus the block by which each may
  // exceed it. When a batch would not fit, the take thread waits instead of taking, so
  // the DDS reader's history (and then the client's window) applies back-pressure
  // rather than ingestd's memory growing. At least batch_max_bytes.
  size_t max_pending_bytes = 64u << 20;
  bool fsync_every_commit = true;
  std::string vfs_name;  // SQLite VFS of the store; empty: the default (tests)
  // How long a store connection waits for another's write lock before the operation
  // fails as busy (SqliteStoreOptions::busy_timeout_ms). A run description that meets a
  // longer commit is registered at a later poll, not refused.
  int busy_timeout_ms = 5000;

  void validate() const;  // throws std::invalid_argument naming the field
};

struct IngestCounters {
  std::atomic<uint64_t> blocks_stored{0}, duplicates{0}, rejected{0}, unknown_run{0},
      store_errors{0}, batches{0}, bytes{0};
  std::atomic<uint64_t> blocks_taken{0};       // checked and handed to the store writer
  std::atomic<uint64_t> pending_bytes{0};      // handed over, not yet committed
  std::atomic<uint64_t> max_pending_bytes{0};  // the most pending_bytes has been
};

// Block latency statistics, thread-safe, keeping the last 1e6 values. IngestService keeps
// two: from the client's publication (SampleBlock.sent_time_ns, CLOCK_REALTIME) and from
// ingestd's take of the block, both to the commit of the batch holding it.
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

// Threads: run()'s thread takes descriptions and blocks from DDS, checks them and
// publishes rejections at once; a store-writer thread commits the checked batches in the
// order they were taken and acknowledges each block only after the commit of its batch;
// the request server has a thread and a store connection of its own.
class IngestService {
 public:
  IngestService(Participant& participant, const IngestOptions& options);
  ~IngestService();
  // Serves until stop_requested() or stop(); then commits what was already taken and
  // returns.
  void run();
  void stop() { stop_ = true; }  // asks run() to return, from any thread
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
  // Checked blocks on their way to one store transaction.
  struct Batch {
    std::vector<storage::PreparedBlock> blocks;  // checked and encoded on the take thread
    std::vector<int64_t> sent_ns;                // publication times (client, CLOCK_REALTIME)
    std::vector<std::chrono::steady_clock::time_point> taken;  // take times
    std::set<Key> keys;  // (run, source) pairs to acknowledge after the commit
    size_t bytes = 0;    // samples' bytes
  };
  bool stopping() const { return stop_ || stop_requested(); }
  void poll_descriptions();
  void take_batch();
  void hand_over(Batch&& batch);
  void store_writer();
  void commit(Batch& batch);
  void stop_writer();
  // `store`: the calling thread's connection; null when the run is not in the store.
  void publish_ack(storage::Store* store, const Key& key, int status, const std::string& message,
                   int64_t rejected = -1);
  HandlerResult serve(RequestContext& ctx);

  Participant& participant_;
  IngestOptions options_;
  std::string id_;
  std::atomic<bool> stop_{false};
  std::unique_ptr<storage::Store> store_;             // take thread: descriptions, rejections
  std::unique_ptr<storage::Store> commit_store_;      // store-writer thread: blocks, their acks
  std::unique_ptr<storage::Store> serve_store_;       // reader connection (request thread)
  std::unique_ptr<storage::Store> checkpoint_store_;  // checkpointer thread
  std::unique_ptr<RequestServer> server_;
  eprosima::fastdds::dds::DataReader* runs_ = nullptr;
  eprosima::fastdds::dds::DataReader* channels_ = nullptr;
  eprosima::fastdds::dds::DataReader* samples_ = nullptr;
  eprosima::fastdds::dds::DataWriter* acks_ = nullptr;
  std::map<std::string, core::data::RunSpec> runs_known_;  // take thread: in the store
  std::mutex ack_mutex_;  // sources_, and each ack's stored_through read + write together
  std::map<Key, SourceState> sources_;
  std::set<std::string> announced_;  // runs logged by this process (take thread)
  // Rejections are logged once per (run, source) and 10 s with the count since: a flood of
  // bad blocks must not become a flood of log lines (take thread).
  struct RejectionLog {
    std::chrono::steady_clock::time_point last{};
    uint64_t suppressed = 0;
  };
  std::map<Key, RejectionLog> rejection_log_;
  PerSecondBudget rejection_lines_{20};  // over all keys: a rogue varying its source
  void log_rejection(const Key& key, const std::string& why);
  // A store failing batch after batch (a full disk, a read-only file system) is logged at
  // the first failure, then every 10 s with the count, and once when it writes again
  // (store-writer thread).
  struct StoreFailureLog {
    std::chrono::steady_clock::time_point since{}, last{};
    uint64_t failed = 0, unlogged = 0;
  } store_failures_;
  void log_store_failure(const std::string& what);
  void log_store_recovered();
  IngestCounters counters_;
  LatencyStats latency_;          // publication -> commit
  LatencyStats receive_latency_;  // take -> commit
  // Handover take thread -> store writer: batches in take order, one mutex + condition
  // variable for both directions (work for the writer, room for the take thread).
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<Batch> queue_;
  size_t pending_bytes_ = 0;  // queue_ + the batch being committed
  bool writer_stop_ = false;  // commit what is queued, then end
  std::thread writer_;
  // The checkpointer: moves committed pages from the WAL into the store file on its own
  // connection after each commit, so the writer's commits never wait for it (docs/storage.md).
  void checkpointer();
  std::mutex checkpoint_mutex_;
  std::condition_variable checkpoint_cv_;
  uint64_t commits_since_checkpoint_ = 0;
  bool checkpointer_stop_ = false;
  std::thread checkpointer_;
  struct PendingDescriptions;
  std::unique_ptr<PendingDescriptions> pending_;
  void record_identity(const std::string& run, const std::string& subject, bool wrote);
};

}  // namespace modalab::services
