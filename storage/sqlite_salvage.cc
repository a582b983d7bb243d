// Check and salvage of a damaged store (storage/sqlite_salvage.h). The scan reads the
// tables by rowid with its own read-only connection, so that a damaged page costs the
// rows on it and not the rest of the table: where SQLite cannot step on, the scan probes
// forward past the damage and goes on. Descriptions are read through the Store itself
// (open_sqlite_store read-only), so a salvaged run is exactly what a reader would see.
#include "storage/sqlite_salvage.h"

#include <sqlite3.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <stdexcept>

#include "core/data/block_codec.h"
#include "core/data/run.h"
#include "storage/sqlite_store.h"
#include "storage/sqlite_text.h"

namespace modalab::storage {
namespace {

using core::data::SampleBlock;
constexpr size_t kProblemsKept = 10;  // per run, and for the store

void note(std::vector<std::string>& problems, std::string what) {
  if (problems.size() < kProblemsKept)
    problems.push_back(std::move(what));
  else if (problems.size() == kProblemsKept)
    problems.push_back("... (more not listed)");
}

// ---- the WAL, frame by frame -------------------------------------------------------

uint32_t le32(const uint8_t* p) {
  return uint32_t(p[3]) << 24 | uint32_t(p[2]) << 16 | uint32_t(p[1]) << 8 | p[0];
}
uint32_t be32(const uint8_t* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3];
}

// SQLite's WAL checksum: over 32-bit words of `n` bytes (n % 8 == 0), continuing s.
void wal_checksum(bool big_endian, const uint8_t* p, size_t n, uint32_t s[2]) {
  for (size_t i = 0; i + 8 <= n; i += 8) {
    uint32_t a, b;
    if (big_endian) {
      a = be32(p + i);
      b = be32(p + i + 4);
    } else {
      a = le32(p + i);
      b = le32(p + i + 4);
    }
    s[0] += a + s[1];
    s[1] += b + s[0];
  }
}

// ---- a raw read-only connection ----------------------------------------------------

class RawDb {
 public:
  explicit RawDb(const std::string& file) {
    if (sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      error_ = db_ ? sqlite3_errmsg(db_) : "cannot open";
    }
    if (db_) sqlite3_extended_result_codes(db_, 1);
  }
  ~RawDb() { sqlite3_close_v2(db_); }
  sqlite3* get() const { return db_; }
  const std::string& error() const { return error_; }

 private:
  sqlite3* db_ = nullptr;
  std::string error_;
};

class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr); }
  ~Stmt() { sqlite3_finalize(s_); }
  bool ok() const { return rc_ == SQLITE_OK; }
  operator sqlite3_stmt*() const { return s_; }

 private:
  sqlite3_stmt* s_ = nullptr;
  int rc_;
};

// Calls row(stmt) for every row of `sql` (rowid first; ?1 the rowid to start after;
// ORDER BY rowid), stepping over rows SQLite cannot read: on an error the scan restarts
// after rowid + 1, + 2, + 4, ... until it reads a row again or the table ends.
template <class F>
void scan_rows(sqlite3* db, const std::string& table, const char* sql,
               std::vector<std::string>& problems, F&& row) {
  int64_t after = 0;
  for (;;) {
    Stmt s(db, sql);
    if (!s.ok()) {
      note(problems, "table " + table + " cannot be read: " + sqlite3_errmsg(db));
      return;
    }
    sqlite3_bind_int64(s, 1, after);
    int rc;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
      after = sqlite3_column_int64(s, 0);
      row(static_cast<sqlite3_stmt*>(s));
    }
    if (rc == SQLITE_DONE) return;
    const std::string why = sqlite3_errmsg(db);
    // The first row readable again: probe after + 1, + 2, + 4, ... until a row comes
    // back (or the table ends), then halve back between the last two probes, so that no
    // intact row just past the damage is skipped.
    auto probe = [&](int64_t from, int64_t& next) {
      Stmt p(db, sql);
      sqlite3_bind_int64(p, 1, from);
      const int prc = sqlite3_step(p);
      if (prc == SQLITE_ROW) next = sqlite3_column_int64(p, 0);
      return prc;
    };
    bool resumed = false;
    int64_t lo = after, next = 0;  // probe(lo) fails; lo + k is the next to try
    for (int64_t k = 1; k < (int64_t(1) << 40) && !resumed; k *= 2) {
      const int prc = probe(after + k, next);
      if (prc == SQLITE_DONE) {
        note(problems, "table " + table + ": rows after rowid " + std::to_string(after) +
                           " cannot be read (" + why + ")");
        return;
      }
      if (prc != SQLITE_ROW) {
        lo = after + k;
        continue;
      }
      for (int64_t hi = after + k; hi - lo > 1;) {
        const int64_t mid = lo + (hi - lo) / 2;
        int64_t at = 0;
        if (probe(mid, at) == SQLITE_ROW) {
          hi = mid;
          next = at;
        } else {
          lo = mid;
        }
      }
      note(problems, "table " + table + ": rows " + std::to_string(after + 1) + ".." +
                         std::to_string(next - 1) + " cannot be read (" + why + ")");
      after = next - 1;
      resumed = true;
    }
    if (!resumed) return;
  }
}

struct BlockRow {
  int64_t rowid;
  std::string run, source;
  uint64_t sequence, first_sample, sample_count;
};

SalvageReport salvage(const std::filesystem::path& file, Store* out,
                      const std::filesystem::path& output_file,
                      const std::function<void(double)>& progress) {
  SalvageReport rep;
  rep.file = file.string();
  rep.output = output_file.string();
  try {
    rep.wal = check_wal(file);
  } catch (const std::exception& e) {
    note(rep.problems, e.what());
  }
  std::unique_ptr<Store> in;
  try {
    SqliteStoreOptions o;
    o.read_only = true;
    in = open_sqlite_store(file, o);
  } catch (const std::exception& e) {
    rep.open_error = e.what();
    return rep;
  }
  RawDb raw(file.string());
  if (!raw.error().empty()) {
    rep.open_error = rep.file + ": " + raw.error();
    return rep;
  }
  {
    Stmt s(raw.get(), "PRAGMA integrity_check(20)");
    int rc;
    while (s.ok() && (rc = sqlite3_step(s)) == SQLITE_ROW)
      if (column_text(s, 0) != "ok") rep.integrity.push_back(column_text(s, 0));
    if (!s.ok() || rc != SQLITE_DONE)
      rep.integrity.push_back(std::string("integrity check stopped: ") + sqlite3_errmsg(raw.get()));
  }

  // Runs: their ids by rowid, their descriptions through the Store.
  std::map<std::string, RunSalvage> runs;
  std::map<std::string, core::data::RunSpec> specs;
  scan_rows(raw.get(), "runs", "SELECT rowid, run_id FROM runs WHERE rowid > ?1 ORDER BY rowid",
            rep.problems,
            [&](sqlite3_stmt* s) { runs[column_text(s, 1)].run_id = column_text(s, 1); });
  std::map<std::pair<std::string, std::string>, int64_t> through;  // the store's own stored_through
  for (auto& [id, r] : runs) {
    std::optional<StoredRun> stored;
    try {
      stored = in->find_run(id);
      if (!stored) throw std::runtime_error("its description cannot be read");
      for (const auto& src : in->sources(id)) through[{id, src}] = in->stored_through(id, src);
    } catch (const std::exception& e) {
      note(r.problems, "run " + id + ": " + e.what());
      if (!stored) continue;
    }
    specs[id] = stored->spec;
    r.spec_readable = true;
    r.complete = stored->complete;
    if (out) {  // a failure here is the output's: it propagates
      out->put_run(stored->spec);
      for (const auto& who : stored->described_by) out->add_run_identity(id, who, false);
      for (const auto& who : stored->written_by) out->add_run_identity(id, who, true);
    }
  }

  // Blocks: the small columns of every row first (they live on the rows' leaf pages),
  // then each blob by rowid, so that a damaged blob names its block.
  std::vector<BlockRow> rows;
  scan_rows(
      raw.get(), "blocks",
      "SELECT rowid, run_id, source, sequence, first_sample, sample_count FROM blocks "
      "WHERE rowid > ?1 ORDER BY rowid",
      rep.problems, [&](sqlite3_stmt* s) {
        rows.push_back({sqlite3_column_int64(s, 0), column_text(s, 1), column_text(s, 2),
                        uint64_t(sqlite3_column_int64(s, 3)), uint64_t(sqlite3_column_int64(s, 4)),
                        uint64_t(sqlite3_column_int64(s, 5))});
      });
  std::stable_sort(rows.begin(), rows.end(), [](const BlockRow& a, const BlockRow& b) {
    return std::tie(a.run, a.source, a.sequence) < std::tie(b.run, b.source, b.sequence);
  });
  std::map<std::pair<std::string, std::string>, std::set<uint64_t>> seen;  // intact or damaged
  std::map<std::string, std::vector<std::pair<uint64_t, uint64_t>>>
      covered;  // intact sample ranges
  std::vector<SampleBlock> batch;
  size_t batch_bytes = 0;
  auto flush = [&] {
    if (!out || batch.empty()) return;
    out->put_blocks(batch);
    batch.clear();
    batch_bytes = 0;
  };
  Stmt blob(raw.get(), "SELECT blob FROM blocks WHERE rowid = ?1");
  size_t done = 0;
  for (const BlockRow& row : rows) {
    if (progress && ++done % 256 == 0) progress(double(done) / double(rows.size()));
    RunSalvage& r = runs[row.run];
    if (r.run_id.empty()) {
      r.run_id = row.run;
      note(r.problems, "run " + row.run + ": blocks are stored but the run's row cannot be read");
    }
    seen[{row.run, row.source}].insert(row.sequence);
    const std::string name =
        "run " + row.run + " block " + std::to_string(row.sequence) + " from " + row.source;
    auto spec = specs.find(row.run);
    if (spec == specs.end()) {
      ++r.blocks_damaged;
      continue;
    }
    SampleBlock b;
    b.run_id = row.run;
    b.source = row.source;
    b.sequence = row.sequence;
    b.first_sample = row.first_sample;
    b.sample_rate_hz = spec->second.sample_rate_hz();
    std::string why;
    sqlite3_reset(blob);
    sqlite3_bind_int64(blob, 1, row.rowid);
    if (sqlite3_step(blob) != SQLITE_ROW) {
      why = std::string("its blob cannot be read (") + sqlite3_errmsg(raw.get()) + ")";
    } else {
      try {
        const auto* data = static_cast<const uint8_t*>(sqlite3_column_blob(blob, 0));
        core::data::decode_block_samples({data, size_t(sqlite3_column_bytes(blob, 0))}, b, name);
        why = core::data::check_block(spec->second, b);
        if (why.empty() && b.sample_count != row.sample_count)
          why = name + ": the blob holds " + std::to_string(b.sample_count) +
                " samples, the row says " + std::to_string(row.sample_count);
      } catch (const std::exception& e) {
        why = e.what();
      }
    }
    if (!why.empty()) {
      ++r.blocks_damaged;
      note(r.problems, why.rfind("run ", 0) == 0 ? why : name + ": " + why);
      continue;
    }
    ++r.blocks_intact;
    covered[row.run].push_back({b.first_sample, b.first_sample + b.sample_count});
    if (out) {
      batch_bytes += b.samples.size() * sizeof(float);
      batch.push_back(std::move(b));
      if (batch.size() >= 64 || batch_bytes >= (32u << 20)) flush();
    }
  }
  flush();

  // What is missing: sequences below what the store said it held, never found.
  for (const auto& [key, th] : through) {
    const auto& got = seen[key];
    // Only what the store said it held contiguously (0..stored_through) is owed; a gap
    // above it is a stream's own (blocks never received), which gaps() reports.
    const uint64_t top = uint64_t(th + 1);
    const uint64_t missing =
        top - std::min<uint64_t>(top, uint64_t(std::distance(got.begin(), got.lower_bound(top))));
    if (missing) {
      runs[key.first].blocks_missing += missing;
      note(runs[key.first].problems, "run " + key.first + ": " + std::to_string(missing) +
                                         " blocks from " + key.second + " below sequence " +
                                         std::to_string(top) + " are not in the store");
    }
  }
  for (auto& [id, ranges] : covered) {
    std::sort(ranges.begin(), ranges.end());
    uint64_t reach = 0;
    for (const auto& [a, b] : ranges)
      if (a <= reach) reach = std::max(reach, b);
    runs[id].samples = reach;
  }
  if (out)
    for (const auto& [id, r] : runs)
      if (r.complete) out->mark_complete(id);

  // Results, under their own ids: written by the caller's raw connection below.
  struct Result {
    std::string kind, source, json;
    int64_t number, created_ns;
    uint32_t crc;
    std::string request_id;  // empty before schema 4
  };
  std::vector<Result> results;
  // Schema 4 keeps each result's request id: copied, so the recovered store still stores
  // one result per request. An older store (or a schema that cannot be read) has none.
  bool request_ids = false;
  {
    Stmt q(raw.get(), kResultsHaveRequestIdSql);
    request_ids = q.ok() && sqlite3_step(q) == SQLITE_ROW && sqlite3_column_int64(q, 0) == 1;
  }
  scan_rows(raw.get(), "results",
            request_ids ? "SELECT rowid, kind, number, source, created_ns, crc32, json, request_id "
                          "FROM results WHERE rowid > ?1 ORDER BY rowid"
                        : "SELECT rowid, kind, number, source, created_ns, crc32, json, NULL FROM "
                          "results WHERE rowid > ?1 ORDER BY rowid",
            rep.problems, [&](sqlite3_stmt* s) {
              Result x{column_text(s, 1),          column_text(s, 3),
                       column_text(s, 6),          sqlite3_column_int64(s, 2),
                       sqlite3_column_int64(s, 4), uint32_t(sqlite3_column_int64(s, 5)),
                       column_text(s, 7)};
              const auto* p = reinterpret_cast<const uint8_t*>(x.json.data());
              if (core::data::crc32({p, x.json.size()}) != x.crc) {
                ++rep.results_damaged;
                note(rep.problems, "result " + x.kind + "-" + std::to_string(x.number) +
                                       ": CRC mismatch (damaged)");
                return;
              }
              ++rep.results_intact;
              results.push_back(std::move(x));
            });
  for (auto& [id, r] : runs) rep.runs.push_back(std::move(r));
  if (out && !results.empty()) {
    sqlite3* db = nullptr;
    const auto fail = [&](const std::string& what) {
      const std::string m = output_file.string() + ": cannot store the results (" + what + ")";
      sqlite3_close_v2(db);
      throw StoreError(StoreError::Kind::kIo, m);
    };
    if (sqlite3_open_v2(output_file.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK)
      fail(db ? sqlite3_errmsg(db) : "open");
    sqlite3_busy_timeout(db, 5000);
    if (sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK)
      fail(sqlite3_errmsg(db));
    {
      Stmt ins(db,
               "INSERT INTO results(kind, number, source, created_ns, crc32, json, request_id) "
               "VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)");
      if (!ins.ok()) fail(sqlite3_errmsg(db));
      for (const auto& x : results) {
        sqlite3_reset(ins);
        sqlite3_bind_text(ins, 1, x.kind.data(), int(x.kind.size()), SQLITE_STATIC);
        sqlite3_bind_int64(ins, 2, x.number);
        sqlite3_bind_text(ins, 3, x.source.data(), int(x.source.size()), SQLITE_STATIC);
        sqlite3_bind_int64(ins, 4, x.created_ns);
        sqlite3_bind_int64(ins, 5, int64_t(x.crc));
        sqlite3_bind_text(ins, 6, x.json.data(), int(x.json.size()), SQLITE_STATIC);
        if (x.request_id.empty())
          sqlite3_bind_null(ins, 7);
        else
          sqlite3_bind_text(ins, 7, x.request_id.data(), int(x.request_id.size()), SQLITE_STATIC);
        if (sqlite3_step(ins) != SQLITE_DONE) fail(sqlite3_errmsg(db));
      }
    }
    if (sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK)
      fail(sqlite3_errmsg(db));
    sqlite3_close_v2(db);
  }
  if (progress) progress(1.0);
  return rep;
}

}  // namespace

WalCheck check_wal(const std::filesystem::path& store_file) {
  WalCheck w;
  const std::filesystem::path wal = store_file.string() + "-wal";
  std::ifstream f(wal, std::ios::binary);
  if (!f) {
    if (std::filesystem::exists(wal)) throw std::runtime_error(wal.string() + ": cannot be read");
    return w;
  }
  uint8_t hdr[32];
  if (!f.read(reinterpret_cast<char*>(hdr), sizeof hdr))
    return w;  // empty or torn header: nothing in it
  w.present = true;
  const uint32_t magic = be32(hdr);
  w.page_size = be32(hdr + 8);  // stored as is (65536 too), unlike the database header
  if ((magic != 0x377f0682 && magic != 0x377f0683) || w.page_size < 512 || w.page_size > 65536 ||
      (w.page_size & (w.page_size - 1))) {
    // SQLite ignores such a WAL. Nothing tells a damaged header from a foreign file here,
    // and a store whose WAL was never read is consistent: said, not refused.
    w.header_damaged = true;
    return w;
  }
  const bool big = magic & 1;
  uint32_t s[2] = {0, 0};
  wal_checksum(big, hdr, 24, s);
  const uint32_t salt1 = be32(hdr + 16), salt2 = be32(hdr + 20);
  const uint64_t frame_bytes = 24 + uint64_t(w.page_size);
  w.frames = (std::filesystem::file_size(wal) - 32) / frame_bytes;
  // SQLite reads frames while each carries the header's salts and its checksum continues
  // the chain; it stops at the first that does not. What follows is either the rest of
  // a torn last transaction, frames of an earlier WAL generation (other salts), or, when
  // the WAL was damaged, later commits: intact commit frames with this WAL's salts whose
  // checksum verifies from their predecessor's stored one. Only those are counted. The
  // transaction the chain ends in is lost as well, but is not counted: a crash tears the
  // last transaction the same way, and it was never acknowledged (synchronous=FULL).
  // A header whose own checksum fails ends the chain before frame 0 (a reset after a
  // full checkpoint torn by a crash leaves the old generation's salts behind it).
  w.header_damaged = s[0] != be32(hdr + 24) || s[1] != be32(hdr + 28);
  std::vector<uint8_t> frame(frame_bytes);
  uint32_t prev[2] = {be32(hdr + 24), be32(hdr + 28)};  // the previous stored checksum
  bool chain_ok = !w.header_damaged;
  int64_t chain_end = w.header_damaged ? 0 : -1;
  for (uint64_t k = 0; k < w.frames; ++k) {
    if (!f.read(reinterpret_cast<char*>(frame.data()), std::streamsize(frame_bytes))) break;
    uint32_t c[2] = {prev[0], prev[1]};
    wal_checksum(big, frame.data(), 8, c);
    wal_checksum(big, frame.data() + 24, w.page_size, c);
    const bool salts = be32(frame.data() + 8) == salt1 && be32(frame.data() + 12) == salt2;
    const bool sums = c[0] == be32(frame.data() + 16) && c[1] == be32(frame.data() + 20);
    const bool commit = be32(frame.data() + 4) != 0 && be32(frame.data()) != 0;
    if (chain_ok && salts && sums) {
      ++w.valid_frames;
    } else if (chain_ok) {
      chain_ok = false;
      chain_end = int64_t(k);
    } else if (salts && sums && commit) {
      ++w.commits_lost;
    }
    prev[0] = be32(frame.data() + 16);
    prev[1] = be32(frame.data() + 20);
  }
  if (w.commits_lost) w.first_bad_frame = chain_end;
  if (w.commits_lost && w.header_damaged)
    w.problem = wal.string() + ": its header is damaged, so SQLite ignores it: the " +
                std::to_string(w.commits_lost) +
                " commits in it (the store's last writes) cannot be read";
  else if (w.commits_lost)
    w.problem = wal.string() + ": frame " + std::to_string(w.first_bad_frame) + " of " +
                std::to_string(w.frames) + " is damaged, and SQLite reads no further: the " +
                std::to_string(w.commits_lost) +
                " commits after it (the store's last writes) are in the file but cannot be read";
  return w;
}

bool SalvageReport::intact() const {
  if (!open_error.empty() || !wal.problem.empty() || !integrity.empty() || results_damaged ||
      !problems.empty())
    return false;
  for (const auto& r : runs)
    if (!r.whole()) return false;
  return true;
}

std::string SalvageReport::to_json() const {
  nlohmann::json j{{"file", file}, {"intact", intact()}};
  if (!output.empty()) j["output"] = output;
  if (!open_error.empty()) j["open_error"] = open_error;
  j["wal"] = {{"present", wal.present},
              {"frames", wal.frames},
              {"valid_frames", wal.valid_frames},
              {"first_bad_frame", wal.first_bad_frame},
              {"commits_lost", wal.commits_lost},
              {"header_damaged", wal.header_damaged},
              {"problem", wal.problem}};
  j["integrity"] = integrity;
  j["runs"] = nlohmann::json::array();
  for (const auto& r : runs)
    j["runs"].push_back({{"run_id", r.run_id},
                         {"whole", r.whole()},
                         {"description_readable", r.spec_readable},
                         {"complete", r.complete},
                         {"blocks_intact", r.blocks_intact},
                         {"blocks_damaged", r.blocks_damaged},
                         {"blocks_missing", r.blocks_missing},
                         {"samples", r.samples},
                         {"problems", r.problems}});
  j["results_intact"] = results_intact;
  j["results_damaged"] = results_damaged;
  j["problems"] = problems;
  return j.dump();
}

SalvageReport check_sqlite_store(const std::filesystem::path& store_file,
                                 const std::function<void(double)>& progress) {
  return salvage(store_file, nullptr, {}, progress);
}

SalvageReport recover_sqlite_store(const std::filesystem::path& store_file,
                                   const std::filesystem::path& output,
                                   const std::function<void(double)>& progress) {
  if (std::filesystem::exists(output))
    throw std::invalid_argument(output.string() +
                                " exists: recover writes a new store and never overwrites one");
  const auto dir = std::filesystem::absolute(output).parent_path();
  if (!std::filesystem::is_directory(dir))
    throw std::invalid_argument(output.string() + ": no directory " + dir.string() +
                                " to write the new store in");
  if (std::filesystem::exists(store_file) &&
      std::filesystem::equivalent(std::filesystem::absolute(store_file).parent_path(), dir) &&
      store_file.filename() == output.filename())
    throw std::invalid_argument(output.string() + " is the damaged store itself");
  SqliteStoreOptions o;
  o.create = true;
  auto out = open_sqlite_store(output, o);
  // Nothing could be read, or the output failed midway: leave no store behind.
  auto remove_output = [&] {
    out.reset();
    std::error_code ec;
    for (const char* tail : {"", "-wal", "-shm"})
      std::filesystem::remove(output.string() + tail, ec);
  };
  SalvageReport rep;
  try {
    rep = salvage(store_file, out.get(), output, progress);
  } catch (...) {
    remove_output();
    throw;
  }
  if (!rep.open_error.empty()) {
    remove_output();
    rep.output.clear();
  }
  return rep;
}

}  // namespace modalab::storage
