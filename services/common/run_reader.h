// Reading a stored run back: from the ingest service over DDS (any host) or straight
// from a store file. Shared by the analysis services (modald, ...), `modalab export`,
// `modalab runs` and the demo.
#pragma once

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/io/sample_source.h"
#include "core/io/time_history.h"
#include "services/common/run_json.h"

namespace modalab::storage {
class Store;
struct StoredResult;
}  // namespace modalab::storage

namespace modalab::services {
class Participant;
class RequestClient;

// Progress callback: fraction 0..1.
using ProgressFn = std::function<void(double)>;

// The ingest service's "list_runs" and "read_run" requests (docs/dds.md). A lab has one
// ingest service per stand partition (a shard); a run is read from whichever holds it.
// Methods throw services::TimeoutError when no service answers within timeout_s (and within
// the participant's deadline, DdsOptions::deadline) and std::invalid_argument when the run
// does not exist.
class IngestClient {
 public:
  IngestClient(Participant& participant, double timeout_s);
  ~IngestClient();
  // The runs of the ingest service(s) in this participant's partition.
  std::vector<RunListing> list_runs();
  // The runs of every shard of the lab (Participant::lab_scopes()), each with its
  // Shard; `shards` gets the shards that answered and `unanswered` how many were found but
  // did not answer. Waits until every participant alive when this one was made has been
  // discovered (Participant::discovery_horizon), for the ingest services announced
  // (DdsOptions::service) to match, then kShardSettle for one more.
  std::vector<RunListing> list_runs_lab(std::vector<Shard>* shards = nullptr,
                                        size_t* unanswered = nullptr);
  static constexpr double kShardSettle = 0.1;  // s
  // Run `run_id` from the shard that holds it: the one in this participant's partition
  // when several do. Throws std::invalid_argument when none does, or when shards of
  // several other partitions do (naming them: choose one with --partition).
  core::io::TimeHistory read_run(const std::string& run_id, const ProgressFn& progress = {});
  // The same run as a source read range by range (a "read_run" request with first_sample
  // and sample_count per piece, addressed to the shard found here once): for analyses of
  // runs larger than memory. The source refers to this client, which must outlive it.
  // Throws as read_run.
  std::unique_ptr<core::io::SampleSource> open_run(const std::string& run_id);
  // The listing of `run_id` by the shard read_run reads it from (throws as read_run).
  RunListing locate(const std::string& run_id);
  // Samples [first, first + count) of the run of `listing` (from locate): every block
  // overlapping them, to `on_block` in order as it arrives. Throws as read_run.
  void read_range(const RunListing& listing, uint64_t first, uint64_t count,
                  const std::function<void(const core::data::SampleBlock&)>& on_block);

 private:
  // The client in `partition` (this participant's own when equal), made and connected once.
  RequestClient& client_in(const std::string& partition);
  // What is left of timeout_s for a wait that sees no progress (a match, a listing's reply)
  // until an ingest service first answered: a command's --timeout (the participant's
  // DdsOptions::deadline) bounds finding the service, a secured join's handshake included
  // (at least 250 ms, for a reply on its way). Once one answered, and for a read's silence,
  // timeout_s whatever is left (an export's --timeout is its longest silence).
  std::chrono::milliseconds left() const;
  std::vector<RequestClient*> lab_clients();  // one per Participant::lab_scopes() set
  Participant& participant_;
  double timeout_s_;
  bool answered_ = false;  // an ingest service has answered (left() no longer applies)
  std::string client_id_;
  std::map<std::string, std::unique_ptr<RequestClient>> clients_;  // by partition
  std::vector<std::unique_ptr<RequestClient>> lab_;
};
std::vector<RunListing> list_runs_store(const std::string& store);
// The JSON document of stored result `result_id` ("fit-3") of the store file, read-only.
// Throws std::invalid_argument naming the id and the store when it has no such result.
std::string read_result_store(const std::string& store, const std::string& result_id);
core::io::TimeHistory read_run_store(const std::string& store, const std::string& run_id,
                                     const ProgressFn& progress = {});
// Run `run_id` of an open store as a source read range by range (Store::read_blocks per
// piece). The source refers to `store`, which must outlive it. Throws
// std::invalid_argument naming the run and the store when it has no such run.
std::unique_ptr<core::io::SampleSource> open_run_store(storage::Store& store,
                                                       const std::string& run_id,
                                                       const std::string& store_name);

// Where an analysis service (modald, servod) gets a run: from its own store file when the
// run was recorded there, else from the ingest service over DDS (DESIGN.md, data path step
// 4). Owns the service's store handle, in which it also keeps its results.
// The options of a service built on AnalysisRunSource (modald, servod); run_analysis_service
// fills `store` from --store.
struct AnalysisServiceOptions {
  std::string store;             // the store file: runs are read from it, results stored in it
  double ingest_timeout_s = 30;  // runs not in the local store are read from modalab-ingestd
};

class AnalysisRunSource {
 public:
  // Opens (creating) the store. Throws storage::StoreError naming the file.
  AnalysisRunSource(Participant& participant, const AnalysisServiceOptions& options);
  ~AnalysisRunSource();
  // Throws std::invalid_argument when no store and no ingest service has the run, and
  // services::TimeoutError when the ingest service does not answer.
  core::io::TimeHistory read(const std::string& run_id, const ProgressFn& progress = {});
  // The same run as a source read range by range, for analyses that stream it
  // (core::modal::fit_modes): memory stays a piece whatever the run's length. The source
  // refers to this object, which must outlive it. Throws as read().
  std::unique_ptr<core::io::SampleSource> open(const std::string& run_id);
  storage::Store& store() { return *store_; }
  // Stores `result` (once per request id: storage::Store::put_result) and makes `reply`
  // what is stored, with "result_id": an instance taking over a request whose first server
  // stored its result and died before replying replies with that stored result, not with
  // its own computation of it (the same to rounding). Keys of `reply` the stored document
  // lacks (a fit's FRFs) are kept. Returns the id. Throws as put_result and find_result.
  std::string store_result(const storage::StoredResult& result, nlohmann::json& reply);

 private:
  Participant& participant_;
  std::string store_path_;
  double ingest_timeout_s_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<IngestClient> ingest_;
};

// Writes `th` as "uff58" (ASCII), "uff58b" (binary), "csv" or "png" (a plot of up to 16
// channels against time). Throws std::invalid_argument for another format.
void write_time_history(const core::io::TimeHistory& th, const std::string& format,
                        const std::string& file);

}  // namespace modalab::services
