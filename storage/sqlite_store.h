// The SQLite implementation of Store (docs/storage.md: schema, pragmas, durability).
#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "storage/store.h"

namespace modalab::storage {

struct SqliteStoreOptions {
  // Open with SQLITE_OPEN_READONLY: every write throws kReadOnly. Readers (export,
  // analyses) use this while the ingest service writes.
  bool read_only = false;
  // How long a connection waits for a lock held by another connection before kBusy.
  int busy_timeout_ms = 5000;
  // SQLite VFS to open the file with; empty = the default VFS. Tests pass the fault VFS
  // (storage/fault_vfs.h).
  std::string vfs_name;
  // true: synchronous=FULL, every committed batch survives power loss.
  // false: synchronous=NORMAL, committed batches survive a crash of the process but the
  // last ones may be lost on power loss or an OS crash (the store stays consistent).
  bool fsync_every_commit = true;
  // Who moves committed pages from FILE-wal into the file. true: this connection's own
  // commits, once the WAL holds 1000 pages (64 MiB; SQLite's default), the committing
  // thread waiting for it. false: another connection's Store::checkpoint() on a thread of
  // its own; this connection's commits checkpoint only once the WAL has reached
  // kCommitCheckpointBacklogPages, so the WAL stays bounded when the background falls behind.
  bool checkpoint_on_commit = true;
  // Create the file (and the schema) when it does not exist; false: kNotFound instead.
  bool create = true;
  // Writable opens first read FILE-wal's frames (storage/sqlite_salvage.h, check_wal) and
  // refuse, kCorrupt, a WAL damaged in the middle: SQLite would skip every commit after
  // the damage without a word, and writing would then discard them for good. Read-only
  // opens do not check (a writer may be appending while they look).
  bool refuse_damaged_wal = true;
};

// Opens (and, if allowed, creates) a store. Throws StoreError:
//   kCorrupt  "<file> is not a modalab store: ..." (not SQLite, another schema, damaged),
//             or its WAL lost commits (refuse_damaged_wal; the message says what to run)
//   kNotFound the file does not exist and create is false or read_only is true
//   kReadOnly the file is not writable and read_only is false
//   kBusy     another process held the file locked for longer than busy_timeout_ms
//   kInvalid  the named VFS is not registered
//   kIo       the file cannot be opened for another reason
std::unique_ptr<Store> open_sqlite_store(const std::filesystem::path& file,
                                         const SqliteStoreOptions& options = {});
// An existing store, read-only (a reader beside the process that writes it): the options
// read_only and not create. Throws StoreError as above (kNotFound when the file is absent).
std::unique_ptr<Store> open_sqlite_store_read_only(const std::filesystem::path& file);

// With checkpoint_on_commit false: the WAL size (64 KiB pages, 256 MiB) at which a commit
// checkpoints after all.
inline constexpr int kCommitCheckpointBacklogPages = 4096;

// The schema version this build writes and reads (PRAGMA user_version).
inline constexpr int kSqliteSchemaVersion = 4;
// PRAGMA application_id of a modalab store: "MLAB".
inline constexpr int kSqliteApplicationId = 0x4D4C4142;

}  // namespace modalab::storage
