// Checking and salvaging a damaged SQLite store: what `modalab store check|recover` run
// (docs/storage.md "Damage and recovery").
//
// Damage a lab meets: a block's blob or a b-tree page of the database file overwritten
// (a failing disk, a copy cut short), and a write-ahead log (FILE-wal) damaged in the
// middle. SQLite reads a WAL up to its first bad frame and ignores the rest without a
// word, which is right for a torn last write and silently loses every later commit
// otherwise; check_wal tells the two apart from the frames' own checksums.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace modalab::storage {

// FILE-wal read frame by frame without SQLite (the WAL format of sqlite.org/fileformat2).
struct WalCheck {
  bool present = false;  // FILE-wal exists and holds at least its header
  uint32_t page_size = 0;
  uint64_t frames = 0;        // whole frames in the file (of any generation)
  uint64_t valid_frames = 0;  // frames SQLite reads: up to the first that breaks the chain
  // Commits that are in the file and that SQLite will not read: intact commit frames
  // with this WAL's salts, after the frame where the chain breaks, whose checksum verifies
  // from their predecessor's. The transaction the chain breaks in is lost too and not
  // counted (a crash tears a last transaction the same way). 0 after any ordinary crash.
  uint64_t commits_lost = 0;
  int64_t first_bad_frame = -1;  // where the chain breaks, when commits_lost > 0; else -1
  // The header is not a WAL header (magic, page size) or fails its checksum: SQLite
  // ignores the whole file. A problem only when commits_lost > 0.
  bool header_damaged = false;
  // Empty when SQLite reads every commit in the file; otherwise says what is lost.
  std::string problem;
};

// Checks `store_file`-wal; a missing WAL is fine (present = false). Throws
// std::runtime_error naming the file when it exists but cannot be read. Reliable only
// while nobody writes the store: a writer restarting the WAL while it is read can make
// the old generation's frames look like lost commits. open_sqlite_store calls it holding
// the write lock.
WalCheck check_wal(const std::filesystem::path& store_file);

// One run as a check or a recovery found it.
struct RunSalvage {
  std::string run_id;
  bool spec_readable = false;         // its RunSpec and ChannelSpecs could be read
  bool complete = false;              // marked complete in the store
  uint64_t blocks_intact = 0;         // blocks read whole, CRC verified
  uint64_t blocks_damaged = 0;        // blocks found but unreadable (CRC, size, header)
  uint64_t blocks_missing = 0;        // below a stream's stored_through, not found at all
  uint64_t samples = 0;               // samples per channel intact from sample 0
  std::vector<std::string> problems;  // the first few, each naming the block
  bool whole() const { return spec_readable && blocks_damaged == 0 && blocks_missing == 0; }
};

struct SalvageReport {
  std::string file;
  std::string output;      // recover: the new store; check: empty
  std::string open_error;  // non-empty: the store could not be opened at all
  WalCheck wal;
  std::vector<std::string> integrity;  // PRAGMA integrity_check's findings (empty: ok)
  std::vector<RunSalvage> runs;        // by run id
  uint64_t results_intact = 0, results_damaged = 0;
  std::vector<std::string> problems;  // tables that could not be read in full, rows skipped
  // Nothing damaged, nothing lost: the store (or its copy) holds everything it recorded.
  bool intact() const;
  std::string to_json() const;  // docs/formats.md "modalab store check --json"
};

// Reads every run, block and result of `store_file` (read-only; the file and its WAL are
// left as they are) and reports what is intact and what is not. Never throws for damage:
// an unreadable store gives open_error. `progress(fraction)` is called as blocks are read.
SalvageReport check_sqlite_store(const std::filesystem::path& store_file,
                                 const std::function<void(double)>& progress = {});

// As check_sqlite_store, and copies everything intact into a new store `output`: every
// run whose description is readable with its intact blocks (a damaged block leaves a gap
// that the report names), completion marks, identities, and every result whose CRC
// verifies, under its own id. Throws std::invalid_argument when `output` exists, and
// StoreError when it cannot be written.
SalvageReport recover_sqlite_store(const std::filesystem::path& store_file,
                                   const std::filesystem::path& output,
                                   const std::function<void(double)>& progress = {});

}  // namespace modalab::storage
