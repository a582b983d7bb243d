// The Store: where runs, their channels and their sample blocks are recorded
// (docs/storage.md). One implementation today: SQLite (storage/sqlite_store.h).
//
// Threading: a Store object is used from one thread at a time. Give every thread (and every
// process) its own Store object on the same file: one writer (ingest) and any number of
// readers (export, analyses) work side by side.
//
// Errors: every method throws StoreError; kind() says what went wrong, what() says it in
// words a test engineer understands, naming the file, run and block concerned.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "core/data/run.h"

namespace modalab::storage {

class StoreError : public std::runtime_error {
 public:
  enum class Kind {
    kCorrupt,   // the file is not a modalab store, or a page/blob in it is damaged (CRC)
    kReadOnly,  // the store was opened read-only, or the file/directory is not writable
    kDiskFull,  // no space left: nothing of the failed batch was stored
    kBusy,      // another connection held the write lock longer than busy_timeout_ms
    kConflict,  // a run or block id is already stored with different content
    kNotFound,  // unknown run, missing file, or requested samples not stored
    kInvalid,   // bad input: invalid run spec, bad block (NaN, wrong channel count), bad range
    kIo,        // any other I/O failure (read/write/fsync error reported by the OS)
  };

  StoreError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

// "corrupt", "read_only", "disk_full", "busy", "conflict", "not_found", "invalid", "io".
std::string_view to_string(StoreError::Kind kind);

struct StoredRun {
  core::data::RunSpec spec;
  uint64_t blocks = 0;     // number of stored blocks (all sources)
  uint64_t samples = 0;    // samples per channel stored contiguously from sample 0
  bool complete = false;   // mark_complete was called
  int64_t created_ns = 0;  // when put_run first stored it (UTC ns since the Unix epoch)
  // Certificate subjects (DDS Security) of the participants that described the run and
  // that wrote its blocks, as the ingest service authenticated them ("CN=stand1,O=lab");
  // empty in an unsecured lab.
  std::vector<std::string> described_by, written_by;
};

struct Gap {
  uint64_t first_sequence = 0;  // inclusive, missing
  uint64_t last_sequence = 0;   // inclusive, missing
  bool operator==(const Gap&) const = default;
};

// A block checked against its run (core::data::check_block) and encoded as the store
// keeps it (core::data::encode_block_samples: the blob with its CRC), so that the thread
// that commits does neither: the ingest service prepares each block on the thread that
// takes it. `block` keeps the header fields; its samples are in `blob` only.
struct PreparedBlock {
  core::data::SampleBlock block;  // samples empty
  std::vector<uint8_t> blob;
};
// Encodes a block that check_block passed against its run (the caller's check: this one
// does not look at the samples' values). Throws core::data::BlockCodecError when the
// samples do not match the declared counts.
PreparedBlock prepare_block(const core::data::SampleBlock& checked);

// What a checkpoint did: frames in the write-ahead log and how many of them are now in the
// main file (equal: the log may start over).
struct CheckpointResult {
  int log_frames = 0, checkpointed_frames = 0;
};

struct PutResult {
  size_t stored = 0;      // blocks newly stored by this call
  size_t duplicates = 0;  // blocks already stored with identical content (skipped)
};

// An analysis result (a fit, a synthesis, a reduction, a servo evaluation) as the
// service that computed it published it: a JSON document, kept with what it came from.
struct StoredResult {
  std::string result_id;   // "<kind>-<n>", assigned by put_result
  std::string kind;        // "fit", "synth", "reduce", "servo", "joint" ([a-z]{1,16})
  std::string source;      // what it was computed from: "run:ID", a file name, a spec
  std::string json;        // the result document (the CONTRACT's JSON for its kind)
  int64_t created_ns = 0;  // UTC ns since the Unix epoch
  std::string request_id;  // the request it answers (empty: none); written, not read back
};

class Store {
 public:
  virtual ~Store() = default;

  // Stores a run and its channels. Throws kInvalid when core::data::validate_run rejects
  // it. Storing the same spec again is a no-op; a different spec under the same run id
  // throws kConflict naming the first differing field.
  virtual void put_run(const core::data::RunSpec& run) = 0;

  // The run with its block/sample counts, or nullopt when it is not stored.
  virtual std::optional<StoredRun> find_run(const std::string& run_id) = 0;
  // Every run, ordered by run id.
  virtual std::vector<StoredRun> list_runs() = 0;
  // Marks the run as complete (idempotent). Throws kNotFound for an unknown run.
  virtual void mark_complete(const std::string& run_id) = 0;
  // Records that the authenticated participant `subject` described the run (`wrote`
  // false) or wrote blocks of it (true); recording it again changes nothing. Throws
  // StoreError: kNotFound for an unknown run, kInvalid for an empty subject.
  virtual void add_run_identity(const std::string& run_id, const std::string& subject,
                                bool wrote) = 0;

  // Deletes a run and everything of it (channels, streams, blocks, identities); its
  // results stay (they name it only as their source). The blocks go in transactions of
  // 256, so that a concurrent writer (the ingest service) waits at most one of them, and
  // the run's rows last: an interrupted delete leaves the run with fewer blocks, and
  // deleting it again finishes. Freed pages are reused by later writes; the file does not
  // shrink. Throws kNotFound for an unknown run, and the write-path kinds of put_blocks.
  virtual void delete_run(const std::string& run_id) = 0;

  // Stores a batch of blocks in one transaction: all of it or nothing of it.
  // Every block is checked with core::data::check_block against its run first: kNotFound
  // for an unknown run, kInvalid for a bad block (message says why); nothing of the batch
  // is stored then. A block whose (run, source, sequence) is already stored with identical
  // content is a duplicate: skipped and counted. With different content it is kConflict
  // (and nothing of the batch is stored). kDiskFull / kIo / kBusy / kReadOnly: nothing of
  // the batch was stored, what was committed before is intact, and the store stays usable.
  virtual PutResult put_blocks(std::span<const core::data::SampleBlock> blocks) = 0;
  // The same for prepared blocks (prepare_block): the run must be stored and each block
  // belong to it with its channel count and sample rate, but neither the samples' values
  // nor the encoding are looked at again. Throws as put_blocks.
  virtual PutResult put_prepared_blocks(std::span<const PreparedBlock> blocks) = 0;

  // Moves committed writes from a write-ahead log into the main file without waiting for
  // readers or the writer (SQLite: wal_checkpoint(PASSIVE)); for a writer whose own
  // commits leave it to a background thread (SqliteStoreOptions::checkpoint_on_commit).
  // Another connection holding the checkpoint is not an error. Throws kReadOnly on a
  // read-only store, and kIo/kCorrupt when the file cannot be written.
  virtual CheckpointResult checkpoint() = 0;

  // Highest N such that sequences 0..N of (run, source) are all stored; -1 if none
  // (also for a source that never sent anything). Throws kNotFound for an unknown run.
  virtual int64_t stored_through(const std::string& run_id, const std::string& source) = 0;
  // Missing sequence ranges below the highest stored sequence of (run, source), ascending.
  // Throws kNotFound for an unknown run.
  virtual std::vector<Gap> gaps(const std::string& run_id, const std::string& source) = 0;
  // Sources that stored blocks of the run, sorted. Throws kNotFound for an unknown run.
  virtual std::vector<std::string> sources(const std::string& run_id) = 0;

  // Blocks overlapping samples [first_sample, first_sample + count), ordered by
  // first_sample (then source, sequence). Every blob's CRC is verified: a damaged one
  // throws kCorrupt naming run and block. Throws kNotFound for an unknown run.
  virtual std::vector<core::data::SampleBlock> read_blocks(const std::string& run_id,
                                                           uint64_t first_sample,
                                                           uint64_t count) = 0;

  // Stores a result in one transaction and returns its id ("<kind>-<n>", n = 1, 2, ... per
  // kind). `result_id` and `created_ns` of the argument are ignored. A result with a
  // `request_id` already stored under that request stores nothing and returns the stored
  // one's id, `stored_before` true (an instance taking over a request its first server
  // stored the result of and died before replying: one stored result, issue 17); under
  // another kind or source it throws kConflict. Throws kInvalid when kind is not
  // [a-z]{1,16} or json is empty, and the write-path kinds of put_blocks (nothing is stored
  // then).
  virtual std::string put_result(const StoredResult& result, bool& stored_before) = 0;
  std::string put_result(const StoredResult& result) {
    bool stored_before = false;
    return put_result(result, stored_before);
  }
  // The result, or nullopt when no result has that id. Its CRC is verified: a damaged one
  // throws kCorrupt naming the result.
  virtual std::optional<StoredResult> find_result(const std::string& result_id) = 0;
  // Results of one kind (every kind when empty), oldest first, with their JSON.
  virtual std::vector<StoredResult> list_results(const std::string& kind = {}) = 0;

  // One channel's samples [first, first + count) stitched across blocks (in the channel's
  // unit). Throws kNotFound for an unknown run or when part of the range is not stored
  // (naming the first missing sample), kInvalid for a channel index out of range, kCorrupt
  // for a damaged blob.
  virtual std::vector<float> read_channel(const std::string& run_id, uint32_t channel,
                                          uint64_t first, uint64_t count) = 0;
};

}  // namespace modalab::storage
