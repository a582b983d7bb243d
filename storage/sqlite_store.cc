// SQLite implementation of Store. Schema, pragmas and durability rules: docs/storage.md.
//
// Write paths run in one BEGIN IMMEDIATE transaction each (all or nothing); every SQLite
// error is mapped to a StoreError naming the file and what was being done. Reads run on
// cached prepared statements that are reset right after use, so no read snapshot stays
// open between calls (a held snapshot would stop WAL checkpoints and hide new blocks).
#include "storage/sqlite_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>
#include <unordered_map>
#include <utility>

#include "core/data/block_codec.h"
#include "core/detail/format.h"
#include "storage/sqlite_salvage.h"
#include "storage/sqlite_text.h"

namespace modalab::storage {

PreparedBlock prepare_block(const core::data::SampleBlock& checked) {
  PreparedBlock p;
  p.blob = core::data::encode_block_samples(checked.channel_count, checked.sample_count,
                                            checked.samples);
  p.block.run_id = checked.run_id;
  p.block.source = checked.source;
  p.block.sequence = checked.sequence;
  p.block.first_sample = checked.first_sample;
  p.block.sample_count = checked.sample_count;
  p.block.channel_count = checked.channel_count;
  p.block.sample_rate_hz = checked.sample_rate_hz;
  return p;
}

std::string_view to_string(StoreError::Kind kind) {
  switch (kind) {
    case StoreError::Kind::kCorrupt:
      return "corrupt";
    case StoreError::Kind::kReadOnly:
      return "read_only";
    case StoreError::Kind::kDiskFull:
      return "disk_full";
    case StoreError::Kind::kBusy:
      return "busy";
    case StoreError::Kind::kConflict:
      return "conflict";
    case StoreError::Kind::kNotFound:
      return "not_found";
    case StoreError::Kind::kInvalid:
      return "invalid";
    case StoreError::Kind::kIo:
      return "io";
  }
  return "unknown";
}

namespace {

using core::data::ChannelKind;
using core::data::ChannelSpec;
using core::data::RunSpec;
using core::data::SampleBlock;
using Kind = StoreError::Kind;

constexpr uint64_t kMaxInt64 = uint64_t(std::numeric_limits<int64_t>::max());

// Schema version 4 (version 1 lacked `results`, version 2 `run_identities`, version 3
// `results.request_id`; opening an older store for writing adds what it lacks). Changing it
// means a new version number and a migration in check_or_create_schema.
constexpr const char* kResultsSchema = R"sql(
CREATE TABLE IF NOT EXISTS results(
  kind TEXT NOT NULL,
  number INTEGER NOT NULL,
  source TEXT NOT NULL,
  created_ns INTEGER NOT NULL,
  crc32 INTEGER NOT NULL,
  json TEXT NOT NULL,
  request_id TEXT,
  PRIMARY KEY(kind, number)
);
)sql";
// One result per request: an instance taking over a request whose first server stored its
// result and died before replying stores nothing new (issue 17).
constexpr const char* kResultsByRequestSchema = R"sql(
CREATE UNIQUE INDEX IF NOT EXISTS results_by_request ON results(request_id)
  WHERE request_id IS NOT NULL;
)sql";
constexpr const char* kIdentitiesSchema = R"sql(
CREATE TABLE IF NOT EXISTS run_identities(
  run_id TEXT NOT NULL REFERENCES runs(run_id),
  wrote INTEGER NOT NULL,
  subject TEXT NOT NULL,
  PRIMARY KEY(run_id, wrote, subject)
) WITHOUT ROWID;
)sql";
constexpr const char* kSchema = R"sql(
CREATE TABLE runs(
  run_id TEXT PRIMARY KEY NOT NULL,
  rig TEXT NOT NULL,
  component TEXT NOT NULL,
  test_kind TEXT NOT NULL,
  source TEXT NOT NULL,
  description TEXT NOT NULL,
  start_time_ns INTEGER NOT NULL,
  created_ns INTEGER NOT NULL,
  complete INTEGER NOT NULL DEFAULT 0,
  block_count INTEGER NOT NULL DEFAULT 0,
  contiguous_samples INTEGER NOT NULL DEFAULT 0,
  max_block_samples INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE channels(
  run_id TEXT NOT NULL REFERENCES runs(run_id),
  channel_index INTEGER NOT NULL,
  name TEXT NOT NULL,
  kind INTEGER NOT NULL,
  node INTEGER NOT NULL,
  direction INTEGER NOT NULL,
  unit TEXT NOT NULL,
  sensitivity REAL NOT NULL,
  sample_rate_hz REAL NOT NULL,
  counts_per_rev INTEGER NOT NULL,
  PRIMARY KEY(run_id, channel_index)
) WITHOUT ROWID;
CREATE TABLE streams(
  run_id TEXT NOT NULL REFERENCES runs(run_id),
  source TEXT NOT NULL,
  stored_through INTEGER NOT NULL,
  PRIMARY KEY(run_id, source)
) WITHOUT ROWID;
CREATE TABLE blocks(
  run_id TEXT NOT NULL REFERENCES runs(run_id),
  source TEXT NOT NULL,
  sequence INTEGER NOT NULL,
  first_sample INTEGER NOT NULL,
  sample_count INTEGER NOT NULL,
  blob BLOB NOT NULL,
  PRIMARY KEY(run_id, source, sequence)
);
CREATE INDEX blocks_by_time ON blocks(run_id, first_sample, sample_count);
)sql";

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Kind kind_of(int rc) {
  switch (rc & 0xff) {
    case SQLITE_FULL:
      return Kind::kDiskFull;
    case SQLITE_READONLY:
      return Kind::kReadOnly;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return Kind::kCorrupt;
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return Kind::kBusy;
    case SQLITE_CONSTRAINT:
      return Kind::kConflict;
    case SQLITE_TOOBIG:
    case SQLITE_RANGE:
    case SQLITE_MISMATCH:
      return Kind::kInvalid;
    default:
      return Kind::kIo;
  }
}

// Why the file system refuses writes next to `file` (EROFS, ENOSPC, ...), 0 if it takes
// them: creates and removes a file of its own beside it, named for this process, thread
// and call. Never opens `file` itself: closing a second descriptor of the database would
// drop SQLite's POSIX locks on it.
int probe_write_error(const std::string& file) {
  static std::atomic<uint64_t> calls{0};
  for (int attempt = 0; attempt < 4; ++attempt) {
    const std::string probe =
        file + ".write-probe-" + std::to_string(::getpid()) + "-" +
        std::to_string(std::hash<std::thread::id>{}(std::this_thread::get_id()) % 100000) + "-" +
        std::to_string(calls++);
    const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
    if (fd < 0 && errno == EEXIST) continue;  // a leftover of an earlier process: another name
    if (fd < 0) return errno;
    const int e = ::write(fd, "x", 1) == 1 ? 0 : errno;
    ::close(fd);
    ::unlink(probe.c_str());
    return e;
  }
  return 0;
}

std::string block_name(const std::string& run, const std::string& source, uint64_t sequence) {
  return "run " + run + " block " + std::to_string(sequence) + " from " + source;
}

std::string quoted(const std::string& s) { return "'" + s + "'"; }

template <class T>
std::string num(T v) {
  std::ostringstream o;
  o.precision(17);
  o << v;
  return o.str();
}

// The first field in which `b` differs from `a`, as "rig is 'x' in the store, 'y' in this
// spec"; empty when they are the same.
std::string first_difference(const RunSpec& a, const RunSpec& b) {
  auto diff = [](const std::string& field, const std::string& x, const std::string& y) {
    return field + " is " + x + " in the store, " + y + " in this spec";
  };
  if (a.rig != b.rig) return diff("rig", quoted(a.rig), quoted(b.rig));
  if (a.component != b.component)
    return diff("component", quoted(a.component), quoted(b.component));
  if (a.test_kind != b.test_kind)
    return diff("test_kind", quoted(a.test_kind), quoted(b.test_kind));
  if (a.source != b.source) return diff("source", quoted(a.source), quoted(b.source));
  if (a.description != b.description)
    return diff("description", quoted(a.description), quoted(b.description));
  if (a.start_time_ns != b.start_time_ns)
    return diff("start_time_ns", num(a.start_time_ns), num(b.start_time_ns));
  if (a.channels.size() != b.channels.size())
    return diff("the channel count", num(a.channels.size()), num(b.channels.size()));
  for (size_t i = 0; i < a.channels.size(); ++i) {
    const ChannelSpec& x = a.channels[i];
    const ChannelSpec& y = b.channels[i];
    const std::string c = "channel " + std::to_string(i) + " ";
    if (x.name != y.name) return diff(c + "name", quoted(x.name), quoted(y.name));
    if (x.kind != y.kind)
      return diff(c + "kind", std::string(to_string(x.kind)), std::string(to_string(y.kind)));
    if (x.node != y.node) return diff(c + "node", num(x.node), num(y.node));
    if (x.direction != y.direction)
      return diff(c + "direction", core::data::direction_to_string(x.direction),
                  core::data::direction_to_string(y.direction));
    if (x.unit != y.unit) return diff(c + "unit", quoted(x.unit), quoted(y.unit));
    if (x.sensitivity != y.sensitivity)
      return diff(c + "sensitivity", num(x.sensitivity), num(y.sensitivity));
    if (x.sample_rate_hz != y.sample_rate_hz)
      return diff(c + "sample_rate_hz", num(x.sample_rate_hz), num(y.sample_rate_hz));
    if (x.counts_per_rev != y.counts_per_rev)
      return diff(c + "counts_per_rev", num(x.counts_per_rev), num(y.counts_per_rev));
  }
  return {};
}

void bind_text(sqlite3_stmt* s, int i, const std::string& v) {
  sqlite3_bind_text(s, i, v.data(), int(v.size()), SQLITE_STATIC);
}

// Resets a cached statement when the scope that uses it ends.
class Use {
 public:
  explicit Use(sqlite3_stmt* s) : s_(s) {}
  ~Use() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  Use(const Use&) = delete;
  Use& operator=(const Use&) = delete;
  sqlite3_stmt* get() const { return s_; }
  operator sqlite3_stmt*() const { return s_; }

 private:
  sqlite3_stmt* s_;
};

class SqliteStore final : public Store {
 public:
  SqliteStore(const std::filesystem::path& file, const SqliteStoreOptions& options);
  ~SqliteStore() override { close(); }

  void put_run(const RunSpec& run) override;
  std::optional<StoredRun> find_run(const std::string& run_id) override;
  std::vector<StoredRun> list_runs() override;
  void mark_complete(const std::string& run_id) override;
  void delete_run(const std::string& run_id) override;
  void add_run_identity(const std::string& run_id, const std::string& subject, bool wrote) override;
  using Store::put_result;
  std::string put_result(const StoredResult& result, bool& stored_before) override;
  std::optional<StoredResult> find_result(const std::string& result_id) override;
  std::vector<StoredResult> list_results(const std::string& kind) override;
  // Rows of `results`: every kind when kind is empty, else one kind, one number when >= 0.
  std::vector<StoredResult> read_results(const std::string& kind, int64_t number);
  PutResult put_blocks(std::span<const SampleBlock> blocks) override;
  PutResult put_prepared_blocks(std::span<const PreparedBlock> blocks) override;
  CheckpointResult checkpoint() override;
  int64_t stored_through(const std::string& run_id, const std::string& source) override;
  std::vector<Gap> gaps(const std::string& run_id, const std::string& source) override;
  std::vector<std::string> sources(const std::string& run_id) override;
  std::vector<SampleBlock> read_blocks(const std::string& run_id, uint64_t first_sample,
                                       uint64_t count) override;
  std::vector<float> read_channel(const std::string& run_id, uint32_t channel, uint64_t first,
                                  uint64_t count) override;

 private:
  // What the current public call is doing, for error messages ("storing 12 blocks of run
  // r1") and what a failure means for it ("; nothing of this batch was stored").
  class Doing {
   public:
    Doing(SqliteStore* s, std::string what, std::string consequence = {}) : s_(s) {
      s_->doing_ = std::move(what);
      s_->consequence_ = std::move(consequence);
    }
    ~Doing() {
      s_->doing_.clear();
      s_->consequence_.clear();
    }

   private:
    SqliteStore* s_;
  };

  void close();
  void refuse_damaged_wal();
  void check_or_create_schema();
  void apply_pragmas();
  [[noreturn]] void fail(int rc) const;
  [[noreturn]] void fail(Kind kind, const std::string& message) const {
    throw StoreError(kind, message);
  }
  void exec(const char* sql);
  sqlite3_stmt* stmt(const char* sql);
  int step(sqlite3_stmt* s);  // SQLITE_ROW or SQLITE_DONE; throws otherwise
  int64_t query_int(const char* sql);
  void require_writable(const std::string& what) const;

  // Runs `body` in a BEGIN IMMEDIATE transaction; rolls back on any exception.
  template <class F>
  auto write_transaction(F&& body) -> decltype(body()) {
    return transaction("BEGIN IMMEDIATE", std::forward<F>(body));
  }
  // Runs `body` in a read transaction (one snapshot for several statements).
  template <class F>
  auto read_transaction(F&& body) -> decltype(body()) {
    return transaction("BEGIN", std::forward<F>(body));
  }
  // Runs `body` between `begin` (a BEGIN statement, a literal: stmt() caches by address)
  // and COMMIT, and returns what it returns; rolls back on any exception.
  template <class F>
  auto transaction(const char* begin, F&& body) -> decltype(body());

  std::optional<RunSpec> load_run(const std::string& run_id);  // from the file
  const RunSpec* run_spec(const std::string& run_id);          // cached; null if unknown
  const RunSpec& require_run(const std::string& run_id);       // kNotFound if unknown
  std::optional<StoredRun> stored_run(const std::string& run_id);
  int64_t through_of(const std::string& run_id, const std::string& source);
  // Calls f(block) for every block overlapping [first, first + count), in first_sample
  // order; each blob's CRC verified.
  template <class F>
  void for_each_block(const RunSpec& run, uint64_t first, uint64_t count, F&& f);

  std::string file_;
  SqliteStoreOptions options_;
  sqlite3* db_ = nullptr;
  std::unordered_map<const char*, sqlite3_stmt*> stmts_;
  std::map<std::string, RunSpec> runs_;  // run specs are immutable once stored
  std::string doing_;
  std::string consequence_;
  // Set when opening found an empty database read-only: another process may be creating
  // the schema right now, so the open is retried (see the constructor).
  bool schema_pending_ = false;
  bool keep_wal_ = false;  // refused for its WAL: close without a checkpoint
};

SqliteStore::SqliteStore(const std::filesystem::path& file, const SqliteStoreOptions& options)
    : file_(file.string()), options_(options) {
  if (!options.vfs_name.empty() && sqlite3_vfs_find(options.vfs_name.c_str()) == nullptr)
    fail(Kind::kInvalid, file_ + ": SQLite VFS '" + options.vfs_name + "' is not registered");
  std::error_code ec;
  const bool exists = std::filesystem::exists(file, ec);
  if (!exists && (options.read_only || !options.create))
    fail(Kind::kNotFound, file_ + ": no such store (the file does not exist)");

  int flags = SQLITE_OPEN_NOMUTEX;
  flags |= options.read_only ? SQLITE_OPEN_READONLY
                             : SQLITE_OPEN_READWRITE | (options.create ? SQLITE_OPEN_CREATE : 0);
  const int rc = sqlite3_open_v2(file_.c_str(), &db_, flags,
                                 options.vfs_name.empty() ? nullptr : options.vfs_name.c_str());
  if (rc != SQLITE_OK) {
    const std::string msg = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    close();
    Kind kind = kind_of(rc);
    if ((rc & 0xff) == SQLITE_CANTOPEN) kind = exists ? Kind::kIo : Kind::kNotFound;
    fail(kind, file_ + ": cannot open the store: " + msg);
  }
  try {
    sqlite3_extended_result_codes(db_, 1);
    sqlite3_busy_timeout(db_, options.busy_timeout_ms);
    if (!options.read_only && sqlite3_db_readonly(db_, "main") == 1)
      fail(Kind::kReadOnly, file_ +
                                ": the file is not writable; open the store with read_only=true "
                                "to read it");
    Doing doing(this, "opening the store");
    if (exists) refuse_damaged_wal();
    // Services started together open one new file at the same moment: one creates the
    // schema and switches the file to WAL while the others read it. SQLite answers some of
    // those lock conflicts with SQLITE_BUSY at once instead of waiting in the busy handler
    // (waiting there could deadlock), and a reader may see the file before its schema. Both
    // settle within milliseconds, so the whole open sequence is retried for up to
    // busy_timeout_ms (tests/unit/storage/concurrency_test.cc, ProcessesOpening...).
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(options.busy_timeout_ms);
    for (;;) {
      try {
        schema_pending_ = false;
        check_or_create_schema();
        apply_pragmas();
        break;
      } catch (const StoreError& e) {
        const bool transient = e.kind() == Kind::kBusy || schema_pending_;
        if (!transient || std::chrono::steady_clock::now() >= deadline) throw;
        sqlite3_sleep(5);  // through the VFS, like every other wait of the store
      }
    }
  } catch (...) {
    close();
    throw;
  }
}

// Reads FILE-wal holding the write lock (so that no writer restarts or appends to it
// meanwhile) and refuses a WAL that lost commits (storage/sqlite_salvage.h).
void SqliteStore::refuse_damaged_wal() {
  if (options_.read_only || !options_.refuse_damaged_wal ||
      !std::filesystem::exists(file_ + "-wal"))
    return;
  exec("BEGIN IMMEDIATE");
  WalCheck wal;
  std::string unreadable;
  try {
    wal = check_wal(file_);
  } catch (const std::exception& e) {
    unreadable = e.what();
  }
  sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  if (!unreadable.empty()) fail(Kind::kIo, unreadable);
  if (wal.problem.empty()) return;
  keep_wal_ = true;
  fail(Kind::kCorrupt,
       wal.problem + "; not opened for writing, which would discard them: `modalab store check " +
           file_ + "` says what is intact, `modalab store recover " + file_ +
           " -o NEW.db` copies it into a new store");
}

void SqliteStore::close() {
  for (auto& [sql, s] : stmts_) sqlite3_finalize(s);
  stmts_.clear();
  // The last connection's close checkpoints and deletes the WAL: not one that refused
  // the store for its WAL, whose unread commits must stay where `store recover` sees them.
  if (db_ && keep_wal_) sqlite3_db_config(db_, SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE, 1, nullptr);
  if (db_) sqlite3_close_v2(db_);
  db_ = nullptr;
}

void SqliteStore::fail(int rc) const {
  const std::string sqlite_msg = sqlite3_errmsg(db_);
  Kind kind = kind_of(rc);
  // SQLite reports a write refused by the OS as an I/O error, and its errno may be stale
  // (the rollback after it). A file system turned read-only (ext4's errors=remount-ro, a
  // read-only NFS export) or full is what a lab can act on: unless the errno already says
  // so, a writable connection asks the file system.
  bool read_only_fs = false;
  if (kind == Kind::kIo) {
    int os_error = sqlite3_system_errno(db_);
    if (os_error != EROFS && os_error != ENOSPC && os_error != EDQUOT)
      os_error = options_.read_only ? 0 : probe_write_error(file_);
    if (os_error == EROFS) {
      kind = Kind::kReadOnly;
      read_only_fs = true;
    } else if (os_error == ENOSPC || os_error == EDQUOT) {
      kind = Kind::kDiskFull;
    }
  }
  const std::string doing = doing_.empty() ? std::string("using the store") : doing_;
  std::string msg = file_ + ": ";
  switch (kind) {
    case Kind::kDiskFull:
      msg += "disk full while " + doing;
      break;
    case Kind::kReadOnly:
      msg += read_only_fs ? "the file system is read-only (cannot write) while " + doing
                          : "cannot write (" + sqlite_msg + ") while " + doing;
      break;
    case Kind::kBusy:
      msg += "the store is locked by another connection (waited " +
             std::to_string(options_.busy_timeout_ms) + " ms) while " + doing;
      break;
    case Kind::kCorrupt:
      msg += "the database is damaged (" + sqlite_msg + ") while " + doing;
      break;
    case Kind::kIo: {
      std::string detail;
      switch (rc) {
        case SQLITE_IOERR_WRITE:
          detail = "write failed";
          break;
        case SQLITE_IOERR_FSYNC:
        case SQLITE_IOERR_DIR_FSYNC:
          detail = "fsync failed";
          break;
        case SQLITE_IOERR_READ:
          detail = "read failed";
          break;
        case SQLITE_IOERR_SHORT_READ:
          detail = "short read";
          break;
        case SQLITE_IOERR_TRUNCATE:
          detail = "truncate failed";
          break;
        default:
          detail = "SQLite code " + std::to_string(rc);
          break;
      }
      msg += sqlite_msg + " (" + detail + ") while " + doing;
      break;
    }
    default:
      msg += sqlite_msg + " while " + doing;
      break;
  }
  throw StoreError(kind, msg + consequence_);
}

void SqliteStore::exec(const char* sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
  sqlite3_free(err);
  if (rc != SQLITE_OK) fail(rc);
}

sqlite3_stmt* SqliteStore::stmt(const char* sql) {
  auto it = stmts_.find(sql);
  if (it != stmts_.end()) return it->second;
  sqlite3_stmt* s = nullptr;
  const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
  if (rc != SQLITE_OK) fail(rc);
  stmts_.emplace(sql, s);
  return s;
}

int SqliteStore::step(sqlite3_stmt* s) {
  const int rc = sqlite3_step(s);
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) fail(rc);
  return rc;
}

int64_t SqliteStore::query_int(const char* sql) {
  Use s(stmt(sql));
  return step(s) == SQLITE_ROW ? sqlite3_column_int64(s, 0) : 0;
}

void SqliteStore::require_writable(const std::string& what) const {
  if (options_.read_only)
    fail(Kind::kReadOnly, file_ + ": the store is opened read-only; cannot " + what);
}

template <class F>
auto SqliteStore::transaction(const char* begin, F&& body) -> decltype(body()) {
  step(Use(stmt(begin)));
  try {
    if constexpr (std::is_void_v<decltype(body())>) {
      body();
      step(Use(stmt("COMMIT")));
    } else {
      auto result = body();
      step(Use(stmt("COMMIT")));
      return result;
    }
  } catch (...) {
    // After SQLITE_FULL/IOERR SQLite may already have rolled back; roll back otherwise.
    if (!sqlite3_get_autocommit(db_)) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

void SqliteStore::check_or_create_schema() {
  const std::string not_ours = file_ + " is not a modalab store: ";
  auto describe_tables = [&] {
    std::string names;
    Use s(stmt("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name"));
    int n = 0;
    while (step(s) == SQLITE_ROW) {
      if (n < 5) names += (n ? ", " : "") + column_text(s, 0);
      ++n;
    }
    if (n > 5) names += ", ...";
    return std::pair(n, names);
  };
  // One snapshot for the header and the table list: another process creating the schema
  // commits all of it at once, so a reader never sees half of it.
  int64_t app_id = 0, version = 0;
  std::pair<int, std::string> table_list;
  try {
    read_transaction([&] {
      app_id = query_int("PRAGMA application_id");
      version = query_int("PRAGMA user_version");
      table_list = describe_tables();
    });
  } catch (const StoreError& e) {
    if (e.kind() == Kind::kCorrupt) fail(Kind::kCorrupt, not_ours + sqlite3_errmsg(db_));
    throw;
  }
  if (app_id == kSqliteApplicationId) {
    if (version == kSqliteSchemaVersion) return;
    if (version >= 1 && version < kSqliteSchemaVersion && !options_.read_only) {
      // Migrations 1 -> 2 (the results table), 2 -> 3 (run_identities) and 3 -> 4
      // (results.request_id): older stores are otherwise identical.
      write_transaction([&] {
        const int64_t v = query_int("PRAGMA user_version");
        if (v < 1 || v >= kSqliteSchemaVersion) return;
        exec(kResultsSchema);
        if (query_int(kResultsHaveRequestIdSql) == 0)
          exec("ALTER TABLE results ADD COLUMN request_id TEXT");
        exec(kResultsByRequestSchema);
        exec(kIdentitiesSchema);
        exec(("PRAGMA user_version = " + std::to_string(kSqliteSchemaVersion)).c_str());
      });
      return;
    }
    // Read-only: runs read as before; what the version lacks reads as none.
    if (version >= 1 && version < kSqliteSchemaVersion) return;
    if (version > kSqliteSchemaVersion)
      fail(Kind::kCorrupt, not_ours + "schema version " + std::to_string(version) +
                               " is newer than this build's " +
                               std::to_string(kSqliteSchemaVersion) + " (use a newer modalab)");
    fail(Kind::kCorrupt, not_ours + "schema version " + std::to_string(version) + ", expected " +
                             std::to_string(kSqliteSchemaVersion));
  }
  const auto& [tables, names] = table_list;
  if (app_id != 0 || version != 0 || tables != 0) {
    std::ostringstream msg;
    msg << not_ours << "application_id 0x" << std::hex << app_id << std::dec << " (expected 0x"
        << std::hex << kSqliteApplicationId << std::dec << " 'MLAB'), "
        << "user_version " << version << ", " << tables << " tables of another schema";
    if (tables) msg << " (" << names << ")";
    fail(Kind::kCorrupt, msg.str());
  }
  // An empty database: ours to create.
  if (options_.read_only) {
    schema_pending_ = true;
    fail(Kind::kCorrupt, not_ours + "it is an empty database");
  }
  // 64 KiB pages: a 655 KiB blob (64 channels x 2560 samples) spans 11 pages instead of
  // 161, which makes storing it about 1.5x faster (docs/storage.md). Only takes effect
  // before the first write.
  exec("PRAGMA page_size = 65536");
  exec("PRAGMA journal_mode = WAL");
  write_transaction([&] {
    // Another process may have created it meanwhile.
    if (query_int("PRAGMA application_id") == kSqliteApplicationId) return;
    exec(kSchema);
    exec(kResultsSchema);
    exec(kResultsByRequestSchema);
    exec(kIdentitiesSchema);
    exec(("PRAGMA application_id = " + std::to_string(kSqliteApplicationId)).c_str());
    exec(("PRAGMA user_version = " + std::to_string(kSqliteSchemaVersion)).c_str());
  });
}

void SqliteStore::apply_pragmas() {
  exec("PRAGMA foreign_keys = ON");
  if (!options_.read_only) {
    // Persistent in the file; a no-op when it is WAL already.
    Use s(stmt("PRAGMA journal_mode = WAL"));
    if (step(s) == SQLITE_ROW && column_text(s, 0) != "wal")
      fail(Kind::kIo, file_ + ": cannot switch the store to WAL mode (journal_mode is " +
                          column_text(s, 0) + ")");
  }
  exec(options_.fsync_every_commit ? "PRAGMA synchronous = FULL" : "PRAGMA synchronous = NORMAL");
  // A batch of 20 blocks of 64 x 2560 samples is 13 MB: keep it in the page cache until
  // COMMIT instead of spilling it into the WAL halfway.
  exec("PRAGMA cache_size = -32768");
  // Truncate the WAL back to 64 MiB after checkpoints so it does not keep its peak size.
  exec("PRAGMA journal_size_limit = 67108864");
  if (!options_.read_only && !options_.checkpoint_on_commit)
    sqlite3_wal_autocheckpoint(db_, kCommitCheckpointBacklogPages);
}

std::optional<RunSpec> SqliteStore::load_run(const std::string& run_id) {
  RunSpec run;
  {
    Use s(
        stmt("SELECT rig, component, test_kind, source, description, start_time_ns "
             "FROM runs WHERE run_id = ?1"));
    bind_text(s, 1, run_id);
    if (step(s) != SQLITE_ROW) return std::nullopt;
    run.run_id = run_id;
    run.rig = column_text(s, 0);
    run.component = column_text(s, 1);
    run.test_kind = column_text(s, 2);
    run.source = column_text(s, 3);
    run.description = column_text(s, 4);
    run.start_time_ns = sqlite3_column_int64(s, 5);
  }
  Use s(
      stmt("SELECT channel_index, name, kind, node, direction, unit, sensitivity, "
           "sample_rate_hz, counts_per_rev FROM channels WHERE run_id = ?1 "
           "ORDER BY channel_index"));
  bind_text(s, 1, run_id);
  while (step(s) == SQLITE_ROW) {
    ChannelSpec ch;
    ch.index = uint32_t(sqlite3_column_int64(s, 0));
    ch.name = column_text(s, 1);
    ch.kind = static_cast<ChannelKind>(sqlite3_column_int(s, 2));
    ch.node = sqlite3_column_int(s, 3);
    ch.direction = sqlite3_column_int(s, 4);
    ch.unit = column_text(s, 5);
    ch.sensitivity = sqlite3_column_double(s, 6);
    ch.sample_rate_hz = sqlite3_column_double(s, 7);
    ch.counts_per_rev = uint32_t(sqlite3_column_int64(s, 8));
    run.channels.push_back(std::move(ch));
  }
  return run;
}

const RunSpec* SqliteStore::run_spec(const std::string& run_id) {
  auto it = runs_.find(run_id);
  if (it != runs_.end()) return &it->second;
  auto run = load_run(run_id);
  if (!run) return nullptr;
  return &runs_.emplace(run_id, std::move(*run)).first->second;
}

const RunSpec& SqliteStore::require_run(const std::string& run_id) {
  const RunSpec* run = run_spec(run_id);
  if (!run) fail(Kind::kNotFound, file_ + ": unknown run " + run_id);
  return *run;
}

void SqliteStore::put_run(const RunSpec& run) {
  Doing doing(this, "storing run " + run.run_id, "; the run was not stored");
  try {
    core::data::validate_run(run);
  } catch (const std::invalid_argument& e) {
    fail(Kind::kInvalid, e.what());
  }
  require_writable("store run " + run.run_id);
  write_transaction([&] {
    if (auto existing = load_run(run.run_id)) {
      const std::string diff = first_difference(*existing, run);
      if (!diff.empty())
        fail(Kind::kConflict,
             file_ + ": run " + run.run_id + " is already stored with a different spec: " + diff);
      return;
    }
    {
      Use s(
          stmt("INSERT INTO runs(run_id, rig, component, test_kind, source, description, "
               "start_time_ns, created_ns) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
      bind_text(s, 1, run.run_id);
      bind_text(s, 2, run.rig);
      bind_text(s, 3, run.component);
      bind_text(s, 4, run.test_kind);
      bind_text(s, 5, run.source);
      bind_text(s, 6, run.description);
      sqlite3_bind_int64(s, 7, run.start_time_ns);
      sqlite3_bind_int64(s, 8, now_ns());
      step(s);
    }
    Use s(
        stmt("INSERT INTO channels(run_id, channel_index, name, kind, node, direction, unit, "
             "sensitivity, sample_rate_hz, counts_per_rev) "
             "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"));
    for (const ChannelSpec& ch : run.channels) {
      sqlite3_reset(s);
      bind_text(s, 1, run.run_id);
      sqlite3_bind_int64(s, 2, ch.index);
      bind_text(s, 3, ch.name);
      sqlite3_bind_int(s, 4, static_cast<int>(ch.kind));
      sqlite3_bind_int(s, 5, ch.node);
      sqlite3_bind_int(s, 6, ch.direction);
      bind_text(s, 7, ch.unit);
      sqlite3_bind_double(s, 8, ch.sensitivity);
      sqlite3_bind_double(s, 9, ch.sample_rate_hz);
      sqlite3_bind_int64(s, 10, ch.counts_per_rev);
      step(s);
    }
  });
  runs_.erase(run.run_id);
}

std::optional<StoredRun> SqliteStore::stored_run(const std::string& run_id) {
  const RunSpec* spec = run_spec(run_id);
  if (!spec) return std::nullopt;
  Use s(
      stmt("SELECT block_count, contiguous_samples, complete, created_ns FROM runs "
           "WHERE run_id = ?1"));
  bind_text(s, 1, run_id);
  if (step(s) != SQLITE_ROW) return std::nullopt;
  StoredRun r;
  r.spec = *spec;
  r.blocks = uint64_t(sqlite3_column_int64(s, 0));
  r.samples = uint64_t(sqlite3_column_int64(s, 1));
  r.complete = sqlite3_column_int(s, 2) != 0;
  r.created_ns = sqlite3_column_int64(s, 3);
  if (query_int("PRAGMA user_version") >= 3) {
    Use q(stmt(
        "SELECT wrote, subject FROM run_identities WHERE run_id = ?1 ORDER BY wrote, subject"));
    bind_text(q, 1, run_id);
    while (step(q) == SQLITE_ROW)
      (sqlite3_column_int(q, 0) ? r.written_by : r.described_by).push_back(column_text(q, 1));
  }
  return r;
}

void SqliteStore::add_run_identity(const std::string& run_id, const std::string& subject,
                                   bool wrote) {
  Doing doing(this,
              "recording who " + std::string(wrote ? "wrote" : "described") + " run " + run_id);
  if (subject.empty())
    fail(Kind::kInvalid, file_ + ": an empty certificate subject for run " + run_id);
  require_writable("record an identity of run " + run_id);
  write_transaction([&] {
    require_run(run_id);
    Use s(stmt("INSERT OR IGNORE INTO run_identities(run_id, wrote, subject) VALUES(?1, ?2, ?3)"));
    bind_text(s, 1, run_id);
    sqlite3_bind_int(s, 2, wrote ? 1 : 0);
    bind_text(s, 3, subject);
    step(s);
  });
}

std::optional<StoredRun> SqliteStore::find_run(const std::string& run_id) {
  Doing doing(this, "reading run " + run_id);
  return read_transaction([&] { return stored_run(run_id); });
}

std::vector<StoredRun> SqliteStore::list_runs() {
  Doing doing(this, "listing runs");
  return read_transaction([&] {
    std::vector<std::string> ids;
    {
      Use s(stmt("SELECT run_id FROM runs ORDER BY run_id"));
      while (step(s) == SQLITE_ROW) ids.push_back(column_text(s, 0));
    }
    std::vector<StoredRun> out;
    for (const auto& id : ids)
      if (auto r = stored_run(id)) out.push_back(std::move(*r));
    return out;
  });
}

void SqliteStore::mark_complete(const std::string& run_id) {
  Doing doing(this, "marking run " + run_id + " complete");
  require_writable("mark run " + run_id + " complete");
  write_transaction([&] {
    Use s(stmt("UPDATE runs SET complete = 1 WHERE run_id = ?1"));
    bind_text(s, 1, run_id);
    step(s);
    if (sqlite3_changes(db_) == 0) fail(Kind::kNotFound, file_ + ": unknown run " + run_id);
  });
}

void SqliteStore::delete_run(const std::string& run_id) {
  Doing doing(this, "deleting run " + run_id);
  require_writable("delete run " + run_id);
  require_run(run_id);
  for (;;) {
    const int deleted = write_transaction([&] {
      Use s(
          stmt("DELETE FROM blocks WHERE rowid IN (SELECT rowid FROM blocks WHERE run_id = ?1 "
               "LIMIT 256)"));
      bind_text(s, 1, run_id);
      step(s);
      return sqlite3_changes(db_);
    });
    if (deleted == 0) break;
  }
  write_transaction([&] {
    for (const char* sql :
         {"DELETE FROM streams WHERE run_id = ?1", "DELETE FROM run_identities WHERE run_id = ?1",
          "DELETE FROM channels WHERE run_id = ?1", "DELETE FROM runs WHERE run_id = ?1"}) {
      Use s(stmt(sql));
      bind_text(s, 1, run_id);
      step(s);
    }
  });
  runs_.erase(run_id);
}

namespace {
uint32_t text_crc(const std::string& text) {
  return core::data::crc32(std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
}
bool valid_result_kind(const std::string& kind) {
  if (kind.empty() || kind.size() > 16) return false;
  for (char c : kind)
    if (c < 'a' || c > 'z') return false;
  return true;
}
}  // namespace

std::string SqliteStore::put_result(const StoredResult& result, bool& stored_before) {
  stored_before = false;
  Doing doing(this, "storing a " + result.kind + " result of " + result.source,
              "; the result was not stored");
  if (!valid_result_kind(result.kind))
    fail(Kind::kInvalid, file_ + ": result kind '" + result.kind + "' is not [a-z]{1,16}");
  if (result.json.empty())
    fail(Kind::kInvalid, file_ + ": the " + result.kind + " result is empty");
  require_writable("store a " + result.kind + " result");
  return write_transaction([&] {
    if (!result.request_id.empty()) {
      Use s(stmt("SELECT kind, number, source FROM results WHERE request_id = ?1"));
      bind_text(s, 1, result.request_id);
      if (step(s) == SQLITE_ROW) {
        const std::string kind = column_text(s, 0), source = column_text(s, 2);
        const std::string id = kind + "-" + std::to_string(sqlite3_column_int64(s, 1));
        // The same request computed again has the same kind and source; anything else is
        // another request under a reused id, not to be answered with this result.
        if (kind != result.kind || source != result.source)
          fail(Kind::kConflict, file_ + ": request " + result.request_id + " already stored " + id +
                                    " (" + kind + " of " + source + "), not a " + result.kind +
                                    " result of " + result.source);
        stored_before = true;  // a request's result is stored once
        return id;
      }
    }
    int64_t number = 1;
    {
      Use s(stmt("SELECT COALESCE(MAX(number), 0) + 1 FROM results WHERE kind = ?1"));
      bind_text(s, 1, result.kind);
      if (step(s) == SQLITE_ROW) number = sqlite3_column_int64(s, 0);
    }
    Use s(
        stmt("INSERT INTO results(kind, number, source, created_ns, crc32, json, request_id) "
             "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
    bind_text(s, 1, result.kind);
    sqlite3_bind_int64(s, 2, number);
    bind_text(s, 3, result.source);
    sqlite3_bind_int64(s, 4, now_ns());
    sqlite3_bind_int64(s, 5, text_crc(result.json));
    bind_text(s, 6, result.json);
    if (result.request_id.empty())
      sqlite3_bind_null(s, 7);
    else
      bind_text(s, 7, result.request_id);
    step(s);
    return result.kind + "-" + std::to_string(number);
  });
}

namespace {
// "fit-12" -> ("fit", 12); nullopt when it is not of that shape.
std::optional<std::pair<std::string, int64_t>> split_result_id(const std::string& id) {
  const auto dash = id.rfind('-');
  if (dash == std::string::npos || dash == 0 || dash + 1 == id.size()) return std::nullopt;
  int64_t n = 0;
  for (size_t i = dash + 1; i < id.size(); ++i) {
    if (id[i] < '0' || id[i] > '9' || n > (int64_t(1) << 50)) return std::nullopt;
    n = n * 10 + (id[i] - '0');
  }
  return std::pair(id.substr(0, dash), n);
}
}  // namespace

std::vector<StoredResult> SqliteStore::read_results(const std::string& kind, int64_t number) {
  if (query_int("PRAGMA user_version") < 2) return {};  // a read-only version-1 store
  return read_transaction([&] {
    std::vector<StoredResult> out;
    Use s(stmt(kind.empty() ? "SELECT kind, number, source, created_ns, crc32, json FROM results "
                              "ORDER BY created_ns, kind, number"
               : number < 0 ? "SELECT kind, number, source, created_ns, crc32, json FROM results "
                              "WHERE kind = ?1 ORDER BY number"
                            : "SELECT kind, number, source, created_ns, crc32, json FROM results "
                              "WHERE kind = ?1 AND number = ?2"));
    if (!kind.empty()) bind_text(s, 1, kind);
    if (number >= 0) sqlite3_bind_int64(s, 2, number);
    while (step(s) == SQLITE_ROW) {
      StoredResult r;
      r.kind = column_text(s, 0);
      r.result_id = r.kind + "-" + std::to_string(sqlite3_column_int64(s, 1));
      r.source = column_text(s, 2);
      r.created_ns = sqlite3_column_int64(s, 3);
      r.json = column_text(s, 5);
      if (uint32_t(sqlite3_column_int64(s, 4)) != text_crc(r.json))
        fail(Kind::kCorrupt, file_ + ": result " + r.result_id + " is damaged (CRC mismatch)");
      out.push_back(std::move(r));
    }
    return out;
  });
}

CheckpointResult SqliteStore::checkpoint() {
  Doing doing(this, "checkpointing the write-ahead log");
  require_writable("checkpoint");
  CheckpointResult r;
  const int rc = sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &r.log_frames,
                                           &r.checkpointed_frames);
  if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) return {};  // another connection checkpoints
  if (rc != SQLITE_OK) fail(rc);
  return r;
}

std::vector<StoredResult> SqliteStore::list_results(const std::string& kind) {
  Doing doing(this, "listing " + (kind.empty() ? std::string("the") : kind) + " results");
  return read_results(kind, -1);
}

std::optional<StoredResult> SqliteStore::find_result(const std::string& result_id) {
  Doing doing(this, "reading result " + result_id);
  const auto key = split_result_id(result_id);
  if (!key) return std::nullopt;
  auto found = read_results(key->first, key->second);
  if (found.empty()) return std::nullopt;
  return std::move(found.front());
}

PutResult SqliteStore::put_blocks(std::span<const SampleBlock> blocks) {
  if (blocks.empty()) return {};
  // Check everything before taking the write lock; then store as prepared blocks.
  std::vector<PreparedBlock> prepared;
  prepared.reserve(blocks.size());
  for (const SampleBlock& b : blocks) {
    const RunSpec* run = run_spec(b.run_id);
    if (!run)
      fail(Kind::kNotFound, file_ + ": " + block_name(b.run_id, b.source, b.sequence) +
                                ": unknown run " + b.run_id +
                                " (store the run first); nothing of this batch was stored");
    const std::string why = core::data::check_block(*run, b);
    if (!why.empty())
      fail(Kind::kInvalid, file_ + ": " + why + "; nothing of this batch was stored");
    prepared.push_back(prepare_block(b));
  }
  return put_prepared_blocks(prepared);
}

PutResult SqliteStore::put_prepared_blocks(std::span<const PreparedBlock> prepared) {
  if (prepared.empty()) return {};
  std::set<std::string> run_ids;
  for (const PreparedBlock& p : prepared) run_ids.insert(p.block.run_id);
  std::string of_runs = "run " + *run_ids.begin();
  if (run_ids.size() > 1) of_runs = std::to_string(run_ids.size()) + " runs (" + of_runs + ", ...)";
  const std::string what = "storing " + std::to_string(prepared.size()) + " block" +
                           (prepared.size() == 1 ? "" : "s") + " of " + of_runs;
  const std::string nothing = "; nothing of this batch was stored";
  Doing doing(this, what, nothing);
  require_writable("store " + std::to_string(prepared.size()) + " blocks of " + of_runs);

  // Check the headers before taking the write lock (the samples were checked when prepared).
  std::map<std::string, uint32_t> max_samples;  // per run
  for (const PreparedBlock& p : prepared) {
    const SampleBlock& b = p.block;
    const RunSpec* run = run_spec(b.run_id);
    if (!run)
      fail(Kind::kNotFound, file_ + ": " + block_name(b.run_id, b.source, b.sequence) +
                                ": unknown run " + b.run_id + " (store the run first)" + nothing);
    std::string why;
    if (b.channel_count != run->channels.size() || b.sample_rate_hz != run->sample_rate_hz() ||
        b.sample_count == 0)
      why = block_name(b.run_id, b.source, b.sequence) + ": " + std::to_string(b.channel_count) +
            " channels of " + std::to_string(b.sample_count) + " samples at " +
            core::detail::precise(b.sample_rate_hz) + " Hz do not fit the run (" +
            std::to_string(run->channels.size()) + " channels at " +
            core::detail::precise(run->sample_rate_hz()) + " Hz)";
    if (why.empty() && b.sequence > kMaxInt64)
      why = block_name(b.run_id, b.source, b.sequence) + ": sequence exceeds 2^63-1";
    if (why.empty() && b.first_sample > kMaxInt64 - b.sample_count)
      why = block_name(b.run_id, b.source, b.sequence) + ": first_sample " +
            std::to_string(b.first_sample) + " exceeds 2^63-1";
    if (!why.empty()) fail(Kind::kInvalid, file_ + ": " + why + nothing);
    uint32_t& m = max_samples[b.run_id];
    m = std::max(m, b.sample_count);
  }

  return write_transaction([&] {
    PutResult result;
    std::set<std::pair<std::string, std::string>> streams;
    std::map<std::string, uint64_t> stored_per_run;
    sqlite3_stmt* find = stmt(
        "SELECT first_sample, sample_count, blob FROM blocks "
        "WHERE run_id = ?1 AND source = ?2 AND sequence = ?3");
    sqlite3_stmt* insert = stmt(
        "INSERT INTO blocks(run_id, source, sequence, first_sample, sample_count, blob) "
        "VALUES(?1, ?2, ?3, ?4, ?5, ?6)");
    for (size_t i = 0; i < prepared.size(); ++i) {
      const SampleBlock& b = prepared[i].block;
      const std::vector<uint8_t>& blob = prepared[i].blob;
      {
        Use s(find);
        bind_text(s, 1, b.run_id);
        bind_text(s, 2, b.source);
        sqlite3_bind_int64(s, 3, int64_t(b.sequence));
        if (step(s) == SQLITE_ROW) {
          const uint64_t first = uint64_t(sqlite3_column_int64(s, 0));
          const uint64_t count = uint64_t(sqlite3_column_int64(s, 1));
          const auto* data = static_cast<const uint8_t*>(sqlite3_column_blob(s, 2));
          const size_t size = size_t(sqlite3_column_bytes(s, 2));
          if (first == b.first_sample && count == b.sample_count && size == blob.size() &&
              std::memcmp(data, blob.data(), size) == 0) {
            ++result.duplicates;
            continue;
          }
          std::string how = "different samples";
          if (first != b.first_sample || count != b.sample_count)
            how = "samples " + std::to_string(first) + "+" + std::to_string(count) +
                  " stored, this block has " + std::to_string(b.first_sample) + "+" +
                  std::to_string(b.sample_count);
          fail(Kind::kConflict, file_ + ": " + block_name(b.run_id, b.source, b.sequence) +
                                    " is already stored with different content (" + how + ")" +
                                    nothing);
        }
      }
      Use s(insert);
      bind_text(s, 1, b.run_id);
      bind_text(s, 2, b.source);
      sqlite3_bind_int64(s, 3, int64_t(b.sequence));
      sqlite3_bind_int64(s, 4, int64_t(b.first_sample));
      sqlite3_bind_int64(s, 5, b.sample_count);
      sqlite3_bind_blob(s, 6, blob.data(), int(blob.size()), SQLITE_STATIC);
      step(s);
      ++result.stored;
      ++stored_per_run[b.run_id];
      streams.emplace(b.run_id, b.source);
    }

    // Advance stored_through of every (run, source) this batch touched.
    for (const auto& [run_id, source] : streams) {
      int64_t through = through_of(run_id, source);
      Use has(stmt("SELECT 1 FROM blocks WHERE run_id = ?1 AND source = ?2 AND sequence = ?3"));
      for (;;) {
        sqlite3_reset(has);
        bind_text(has, 1, run_id);
        bind_text(has, 2, source);
        sqlite3_bind_int64(has, 3, through + 1);
        if (step(has) != SQLITE_ROW) break;
        ++through;
      }
      Use up(stmt(
          "INSERT INTO streams(run_id, source, stored_through) VALUES(?1, ?2, ?3) "
          "ON CONFLICT(run_id, source) DO UPDATE SET stored_through = excluded.stored_through"));
      bind_text(up, 1, run_id);
      bind_text(up, 2, source);
      sqlite3_bind_int64(up, 3, through);
      step(up);
    }

    // Per run: block count, longest block, samples stored contiguously from 0.
    for (const auto& [run_id, stored] : stored_per_run) {
      int64_t contiguous = 0, longest = 0;
      {
        Use s(
            stmt("UPDATE runs SET block_count = block_count + ?2, "
                 "max_block_samples = max(max_block_samples, ?3) WHERE run_id = ?1 "
                 "RETURNING contiguous_samples, max_block_samples"));
        bind_text(s, 1, run_id);
        sqlite3_bind_int64(s, 2, int64_t(stored));
        sqlite3_bind_int64(s, 3, max_samples[run_id]);
        if (step(s) == SQLITE_ROW) {
          contiguous = sqlite3_column_int64(s, 0);
          longest = sqlite3_column_int64(s, 1);
        }
      }
      // A block starting at or before `contiguous` extends it; blocks start at most
      // `longest` samples before the end they reach, which bounds the index range.
      Use reach(
          stmt("SELECT max(first_sample + sample_count) FROM blocks "
               "WHERE run_id = ?1 AND first_sample >= ?2 AND first_sample <= ?3"));
      for (;;) {
        sqlite3_reset(reach);
        bind_text(reach, 1, run_id);
        sqlite3_bind_int64(reach, 2, std::max<int64_t>(0, contiguous - longest));
        sqlite3_bind_int64(reach, 3, contiguous);
        if (step(reach) != SQLITE_ROW || sqlite3_column_type(reach, 0) == SQLITE_NULL) break;
        const int64_t end = sqlite3_column_int64(reach, 0);
        if (end <= contiguous) break;
        contiguous = end;
      }
      Use s(stmt("UPDATE runs SET contiguous_samples = ?2 WHERE run_id = ?1"));
      bind_text(s, 1, run_id);
      sqlite3_bind_int64(s, 2, contiguous);
      step(s);
    }
    return result;
  });
}

int64_t SqliteStore::through_of(const std::string& run_id, const std::string& source) {
  Use s(stmt("SELECT stored_through FROM streams WHERE run_id = ?1 AND source = ?2"));
  bind_text(s, 1, run_id);
  bind_text(s, 2, source);
  return step(s) == SQLITE_ROW ? sqlite3_column_int64(s, 0) : -1;
}

int64_t SqliteStore::stored_through(const std::string& run_id, const std::string& source) {
  Doing doing(this, "reading stored_through of run " + run_id + " from " + source);
  require_run(run_id);
  return through_of(run_id, source);
}

std::vector<Gap> SqliteStore::gaps(const std::string& run_id, const std::string& source) {
  Doing doing(this, "reading the gaps of run " + run_id + " from " + source);
  require_run(run_id);
  return read_transaction([&] {
    std::vector<Gap> out;
    int64_t expected = through_of(run_id, source) + 1;
    Use s(
        stmt("SELECT sequence FROM blocks WHERE run_id = ?1 AND source = ?2 AND sequence > ?3 "
             "ORDER BY sequence"));
    bind_text(s, 1, run_id);
    bind_text(s, 2, source);
    sqlite3_bind_int64(s, 3, expected - 1);
    while (step(s) == SQLITE_ROW) {
      const int64_t seq = sqlite3_column_int64(s, 0);
      if (seq > expected) out.push_back({uint64_t(expected), uint64_t(seq - 1)});
      expected = seq + 1;
    }
    return out;
  });
}

std::vector<std::string> SqliteStore::sources(const std::string& run_id) {
  Doing doing(this, "reading the sources of run " + run_id);
  require_run(run_id);
  std::vector<std::string> out;
  Use s(stmt("SELECT source FROM streams WHERE run_id = ?1 ORDER BY source"));
  bind_text(s, 1, run_id);
  while (step(s) == SQLITE_ROW) out.push_back(column_text(s, 0));
  return out;
}

template <class F>
void SqliteStore::for_each_block(const RunSpec& run, uint64_t first, uint64_t count, F&& f) {
  if (count == 0) return;
  const uint64_t end = first > kMaxInt64 || count > kMaxInt64 - first ? kMaxInt64 : first + count;
  if (first >= end) return;
  const int64_t longest = [&] {
    Use s(stmt("SELECT max_block_samples FROM runs WHERE run_id = ?1"));
    bind_text(s, 1, run.run_id);
    return step(s) == SQLITE_ROW ? sqlite3_column_int64(s, 0) : 0;
  }();
  // Rows come in first_sample order from the (run_id, first_sample, sample_count) index;
  // only blocks starting at most `longest` samples before `first` can overlap the range.
  Use s(
      stmt("SELECT source, sequence, first_sample, sample_count, blob FROM blocks "
           "WHERE run_id = ?1 AND first_sample >= ?2 AND first_sample < ?3 "
           "AND first_sample + sample_count > ?4 ORDER BY first_sample"));
  bind_text(s, 1, run.run_id);
  sqlite3_bind_int64(s, 2, std::max<int64_t>(0, int64_t(first) - longest));
  sqlite3_bind_int64(s, 3, int64_t(end));
  sqlite3_bind_int64(s, 4, int64_t(first));
  SampleBlock b;
  while (step(s) == SQLITE_ROW) {
    b.run_id = run.run_id;
    b.source = column_text(s, 0);
    b.sequence = uint64_t(sqlite3_column_int64(s, 1));
    b.first_sample = uint64_t(sqlite3_column_int64(s, 2));
    const uint64_t sample_count = uint64_t(sqlite3_column_int64(s, 3));
    b.sample_rate_hz = run.sample_rate_hz();
    const auto* data = static_cast<const uint8_t*>(sqlite3_column_blob(s, 4));
    const size_t size = size_t(sqlite3_column_bytes(s, 4));
    const std::string name = block_name(run.run_id, b.source, b.sequence);
    try {
      core::data::decode_block_samples({data, size}, b, name);
    } catch (const core::data::BlockCodecError& e) {
      fail(Kind::kCorrupt, file_ + ": " + e.what());
    }
    if (b.channel_count != run.channels.size() || b.sample_count != sample_count)
      fail(Kind::kCorrupt, file_ + ": " + name + ": blob holds " + std::to_string(b.channel_count) +
                               " channels x " + std::to_string(b.sample_count) +
                               " samples, the row says " + std::to_string(run.channels.size()) +
                               " x " + std::to_string(sample_count));
    f(b);
  }
}

std::vector<SampleBlock> SqliteStore::read_blocks(const std::string& run_id, uint64_t first_sample,
                                                  uint64_t count) {
  Doing doing(this, "reading samples " + std::to_string(first_sample) + "+" +
                        std::to_string(count) + " of run " + run_id);
  const RunSpec& run = require_run(run_id);
  std::vector<SampleBlock> out;
  read_transaction([&] {
    for_each_block(run, first_sample, count, [&](SampleBlock& b) { out.push_back(std::move(b)); });
  });
  std::stable_sort(out.begin(), out.end(), [](const SampleBlock& a, const SampleBlock& b) {
    return std::tie(a.first_sample, a.source, a.sequence) <
           std::tie(b.first_sample, b.source, b.sequence);
  });
  return out;
}

std::vector<float> SqliteStore::read_channel(const std::string& run_id, uint32_t channel,
                                             uint64_t first, uint64_t count) {
  Doing doing(this, "reading channel " + std::to_string(channel) + " samples " +
                        std::to_string(first) + "+" + std::to_string(count) + " of run " + run_id);
  const RunSpec& run = require_run(run_id);
  if (channel >= run.channels.size())
    fail(Kind::kInvalid, file_ + ": run " + run_id + " has " + std::to_string(run.channels.size()) +
                             " channels; there is no channel " + std::to_string(channel));
  if (count > kMaxInt64 || first > kMaxInt64 - count)
    fail(Kind::kInvalid, file_ + ": sample range " + std::to_string(first) + "+" +
                             std::to_string(count) + " of run " + run_id + " exceeds 2^63-1");
  const uint64_t end = first + count;
  std::vector<float> out;
  out.reserve(size_t(count));
  uint64_t next = first;  // the next sample to fill
  auto missing = [&](uint64_t upto) {
    fail(Kind::kNotFound, file_ + ": run " + run_id + " channel " + std::to_string(channel) +
                              ": samples " + std::to_string(next) + ".." +
                              std::to_string(upto - 1) + " are not stored (asked for " +
                              std::to_string(first) + ".." + std::to_string(end - 1) + ")");
  };
  read_transaction([&] {
    for_each_block(run, first, count, [&](const SampleBlock& b) {
      const uint64_t b_end = b.first_sample + b.sample_count;
      if (b_end <= next) return;  // covered already (an overlapping block)
      if (b.first_sample > next) missing(b.first_sample);
      const uint64_t stop = std::min(b_end, end);
      const float* src = b.samples.data() + size_t(channel) * b.sample_count;
      out.insert(out.end(), src + (next - b.first_sample), src + (stop - b.first_sample));
      next = stop;
    });
  });
  if (next < end) missing(end);
  return out;
}

}  // namespace

std::unique_ptr<Store> open_sqlite_store(const std::filesystem::path& file,
                                         const SqliteStoreOptions& options) {
  return std::make_unique<SqliteStore>(file, options);
}

std::unique_ptr<Store> open_sqlite_store_read_only(const std::filesystem::path& file) {
  SqliteStoreOptions o;
  o.read_only = true;
  o.create = false;
  return open_sqlite_store(file, o);
}

}  // namespace modalab::storage
