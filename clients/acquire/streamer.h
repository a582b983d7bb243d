// The acquisition client's streaming loop: publish a run's description, then its sample
// blocks, keep every block until the ingest service acknowledges it as stored, re-send
// after a restart of either side (DESIGN.md "The data path", step 2).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/data/run.h"

namespace modalab::services {
class Participant;
}

namespace modalab::clients {

// Where the samples come from: a file read into memory or a simulated rig. Sequential:
// next() returns the following samples of every channel.
class BlockSource {
 public:
  virtual ~BlockSource() = default;
  virtual const core::data::RunSpec& spec() const = 0;
  virtual uint64_t total_samples() const = 0;  // per channel
  // Channel-major out[c * n + i] for the next n samples.
  virtual void next(uint32_t n, std::vector<float>& out) = 0;
};

struct StreamerOptions {
  std::string run_id;
  std::string source_id;  // stable across restarts of this client: resume key
  double block_ms = 50;   // 10..100 ms per block (DESIGN.md)
  bool realtime = false;  // pace blocks at the sample rate
  double timeout_s = 30;  // longest wait without any acknowledgement: exit 5
  // Re-send unacknowledged blocks after this long without progress; doubled after each
  // such re-send (a slow ingest is not a lost one), back to this after progress resumes
  // for as long again; capped at timeout_s / 2.
  double resend_after_s = 3;
  size_t window_blocks = 256;  // unacknowledged blocks kept in memory at most
  bool progress = true;        // a progress line on stderr once a second
  // Called from every pass of the streaming loops (a services::Watchdog's kick).
  std::function<void()> heartbeat;
  void validate() const;  // throws std::invalid_argument naming the field
};

struct StreamSummary {
  int exit_code = 0;  // services::ExitCode
  std::string message;
  uint64_t blocks = 0, samples = 0, resent = 0, skipped_on_resume = 0;
  uint64_t duplicates_at_ingest = 0;
  double seconds = 0, megabytes = 0;
  int64_t stored_through = -1;
  size_t max_pending = 0;    // most unacknowledged blocks held at once
  double max_lag_s = 0;      // --realtime: worst delay of a block behind its due time
  bool window_full = false;  // the window filled: a real DAQ would have lost data
};

StreamSummary stream_run(services::Participant& participant, BlockSource& source,
                         const StreamerOptions& options);

// A UFF 58/58b or CSV time-history file as run `run_id`. test_kind (one of
// core::data::known_test_kinds(), "" for the file's own or "replay") is stored with the run.
// Throws std::invalid_argument (UffError, CsvError) naming the file and the field.
std::unique_ptr<BlockSource> open_file_source(const std::string& file, const std::string& run_id,
                                              const std::string& test_kind = "");
std::unique_ptr<BlockSource> open_rig_source(const std::string& rig, double seconds, double fs,
                                             double noise_percent, uint64_t seed);

}  // namespace modalab::clients
