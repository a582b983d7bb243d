// storage/sqlite_salvage: check and recovery of stores damaged as disks damage them: a
// block's bytes overwritten, a whole page of the file lost, a write-ahead log damaged in
// the middle or torn at its end. Every test states what must hold after the damage: every
// block is counted once as intact, damaged or missing, everything called intact reads
// back bit-exact, and nothing is called intact that is not.
#include "storage/sqlite_salvage.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "storage/sqlite_store.h"
#include "storage_test_util.h"

namespace modalab::storage::test {
namespace {

std::vector<uint8_t> read_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
void write_file(const std::filesystem::path& p, const std::vector<uint8_t>& bytes) {
  std::ofstream(p, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}
// Offset of the blob of the block whose first sample is `first_sample` in the test
// pattern (its first value is sample_value(0, first_sample)), or npos.
size_t blob_offset(const std::vector<uint8_t>& file, uint64_t first_sample) {
  const float first = sample_value(0, first_sample);
  for (size_t at = 0; at + 20 <= file.size(); ++at)
    if (std::memcmp(&file[at], "MLB1", 4) == 0 && std::memcmp(&file[at + 16], &first, 4) == 0)
      return at;
  return std::string::npos;
}

class Salvage : public TempDirTest {
 protected:
  // A store with runs r1 (n1 blocks, complete, a result) and r2 (n2 blocks), closed.
  void make_store(size_t n1, size_t n2) {
    auto s = open_sqlite_store(path());
    r1_ = make_run("r1");
    r2_ = make_run("r2", 2, 1024);
    s->put_run(r1_);
    s->put_run(r2_);
    s->add_run_identity("r1", "CN=stand1,O=lab", true);
    for (size_t k = 0; k < n1; ++k) s->put_blocks(make_blocks(r1_, k, 1));
    s->put_blocks(make_blocks(r2_, 0, n2));
    s->mark_complete("r1");
    result_id_ =
        s->put_result({"", "fit", "run:r1", R"({"modes":[{"frequency_hz":12.5}]})", 0, "cli#1@7"});
  }
  // Every block of `run` in the store `file` except those in `lost` reads back exactly as
  // written; those in `lost` are not there.
  void expect_blocks(const std::filesystem::path& file, const core::data::RunSpec& run, size_t n,
                     const std::set<uint64_t>& lost) {
    SqliteStoreOptions o;
    o.read_only = true;
    auto s = open_sqlite_store(file, o);
    for (uint64_t k = 0; k < n; ++k) {
      auto got = s->read_blocks(run.run_id, k * 256, 256);
      if (lost.count(k)) {
        for (const auto& b : got) EXPECT_NE(b.sequence, k) << "block " << k << " should be lost";
        continue;
      }
      ASSERT_FALSE(got.empty()) << "block " << k;
      const auto want = make_block(run, k);
      bool found = false;
      for (const auto& b : got)
        if (b.sequence == k) {
          found = true;
          EXPECT_EQ(b.samples, want.samples) << "block " << k;
        }
      EXPECT_TRUE(found) << "block " << k;
    }
  }
  const RunSalvage& run_of(const SalvageReport& r, const std::string& id) {
    for (const auto& x : r.runs)
      if (x.run_id == id) return x;
    ADD_FAILURE() << "no run " << id << " in the report";
    static RunSalvage none;
    return none;
  }

  core::data::RunSpec r1_, r2_;
  std::string result_id_;
};

TEST_F(Salvage, AnIntactStoreChecksIntactAndRecoversWhole) {
  make_store(20, 7);
  const SalvageReport c = check_sqlite_store(path());
  EXPECT_TRUE(c.intact()) << c.to_json();
  EXPECT_TRUE(c.integrity.empty());
  ASSERT_EQ(c.runs.size(), 2u);
  EXPECT_EQ(run_of(c, "r1").blocks_intact, 20u);
  EXPECT_EQ(run_of(c, "r1").samples, 20u * 256);
  EXPECT_TRUE(run_of(c, "r1").complete);
  EXPECT_EQ(run_of(c, "r2").blocks_intact, 7u);
  EXPECT_EQ(c.results_intact, 1u);

  const SalvageReport r = recover_sqlite_store(path(), path("copy.db"));
  EXPECT_TRUE(r.intact()) << r.to_json();
  expect_blocks(path("copy.db"), r1_, 20, {});
  expect_blocks(path("copy.db"), r2_, 7, {});
  SqliteStoreOptions o;
  o.read_only = true;
  auto copy = open_sqlite_store(path("copy.db"), o);
  EXPECT_EQ(copy->find_run("r1")->spec, r1_);
  EXPECT_TRUE(copy->find_run("r1")->complete);
  EXPECT_EQ(copy->find_run("r1")->written_by, std::vector<std::string>{"CN=stand1,O=lab"});
  auto res = copy->find_result(result_id_);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->json, R"({"modes":[{"frequency_hz":12.5}]})");
  EXPECT_TRUE(check_sqlite_store(path("copy.db")).intact());
  // The request id came along: the same request stored again is the recovered result.
  copy.reset();
  EXPECT_EQ(open_sqlite_store(path("copy.db"))
                ->put_result({"", "fit", "run:r1", R"({"modes":[]})", 0, "cli#1@7"}),
            result_id_);
}

TEST_F(Salvage, ADamagedBlockIsNamedAndEverythingElseIsRecovered) {
  make_store(20, 7);
  auto bytes = read_file(path());
  const size_t at = blob_offset(bytes, 12 * 256);  // r1's block 12
  ASSERT_NE(at, std::string::npos);
  bytes[at + 16 + 40] ^= 0x5a;  // one byte of its samples
  write_file(path(), bytes);

  const SalvageReport c = check_sqlite_store(path());
  EXPECT_FALSE(c.intact());
  EXPECT_TRUE(c.integrity.empty()) << "SQLite's pages are fine; only the block's CRC knows";
  const RunSalvage& r1 = run_of(c, "r1");
  EXPECT_EQ(r1.blocks_damaged, 1u);
  EXPECT_EQ(r1.blocks_intact + r1.blocks_damaged + r1.blocks_missing, 20u);
  EXPECT_EQ(r1.samples, 12u * 256) << "intact from sample 0 up to the damaged block";
  ASSERT_FALSE(r1.problems.empty());
  EXPECT_NE(r1.problems[0].find("run r1 block 12 from acq-1"), std::string::npos) << r1.problems[0];
  EXPECT_NE(r1.problems[0].find("CRC"), std::string::npos) << r1.problems[0];
  EXPECT_TRUE(run_of(c, "r2").whole());

  const SalvageReport r = recover_sqlite_store(path(), path("copy.db"));
  EXPECT_FALSE(r.intact());
  expect_blocks(path("copy.db"), r1_, 20, {12});
  SqliteStoreOptions o;
  o.read_only = true;
  auto copy = open_sqlite_store(path("copy.db"), o);
  EXPECT_EQ(copy->stored_through("r1", "acq-1"), 11);
  EXPECT_EQ(copy->gaps("r1", "acq-1"), (std::vector<Gap>{{12, 12}}));
  // The copy holds only intact data: it checks intact itself, apart from the gap.
  const SalvageReport again = check_sqlite_store(path("copy.db"));
  EXPECT_EQ(run_of(again, "r1").blocks_damaged, 0u);
  EXPECT_EQ(run_of(again, "r1").blocks_intact, 19u);
}

TEST_F(Salvage, ALostPageCostsItsRowsOnlyAndEveryBlockIsAccountedFor) {
  make_store(200, 3);
  auto bytes = read_file(path());
  const size_t page = 65536;
  const size_t at = blob_offset(bytes, 100 * 256);
  ASSERT_NE(at, std::string::npos);
  const size_t first = at / page * page;
  std::fill(bytes.begin() + long(first), bytes.begin() + long(first + page),
            uint8_t(0));  // a bad sector, grown
  write_file(path(), bytes);

  const SalvageReport c = check_sqlite_store(path());
  EXPECT_FALSE(c.intact());
  EXPECT_FALSE(c.integrity.empty()) << "SQLite's own check sees the lost page";
  const RunSalvage& r1 = run_of(c, "r1");
  EXPECT_GT(r1.blocks_missing + r1.blocks_damaged, 0u) << c.to_json();
  EXPECT_LT(r1.blocks_missing + r1.blocks_damaged, 40u) << "one 64 KiB leaf holds about 20 blocks";
  EXPECT_EQ(r1.blocks_intact + r1.blocks_damaged + r1.blocks_missing, 200u) << c.to_json();

  const SalvageReport r = recover_sqlite_store(path(), path("copy.db"));
  SqliteStoreOptions o;
  o.read_only = true;
  auto copy = open_sqlite_store(path("copy.db"), o);
  std::set<uint64_t> lost;
  for (const auto& g : copy->gaps("r1", "acq-1"))
    for (uint64_t k = g.first_sequence; k <= g.last_sequence; ++k) lost.insert(k);
  for (int64_t k = copy->stored_through("r1", "acq-1") + 1; k < 200; ++k) {
    if (copy->read_blocks("r1", uint64_t(k) * 256, 256).empty()) lost.insert(uint64_t(k));
  }
  EXPECT_EQ(lost.size(), r1.blocks_missing + r1.blocks_damaged);
  EXPECT_TRUE(lost.count(100)) << "the page held block 100";
  expect_blocks(path("copy.db"), r1_, 200, lost);
  EXPECT_TRUE(run_of(r, "r2").whole());
}

// A store as a kill -9 of its writer leaves it: the database file and a WAL with the
// last commits, copied while the writer's connection is still open.
class SalvageWal : public Salvage {
 protected:
  void make_crashed_store(size_t blocks) {
    auto s = open_sqlite_store(path("live.db"));
    r1_ = make_run("r1");
    s->put_run(r1_);
    for (size_t k = 0; k < blocks; ++k) s->put_blocks(make_blocks(r1_, k, 1));  // one commit each
    for (const char* tail : {"", "-wal"})
      std::filesystem::copy_file(path(std::string("live.db") + tail),
                                 path(std::string("store.db") + tail));
  }
  std::filesystem::path wal() const { return path("store.db-wal"); }
};

// Damaged in a frame inside a commit: every put_blocks commit is either read (its block
// is there) or counted as lost. Damaged in a commit's last frame: that commit cannot be
// told from a torn last write, so it is lost without being counted, and all after it are.
TEST_F(SalvageWal, AWalDamagedInTheMiddleIsRefusedForWritingAndItsLostCommitsCounted) {
  for (const bool commit_frame : {false, true}) {
    SCOPED_TRACE(commit_frame ? "a commit's last frame damaged"
                              : "a frame inside a commit damaged");
    for (const char* f : {"live.db", "live.db-wal", "live.db-shm", "store.db", "store.db-wal",
                          "store.db-shm", "copy.db"})
      std::filesystem::remove(path(f));
    make_crashed_store(10);
    WalCheck before = check_wal(path());
    ASSERT_TRUE(before.present);
    EXPECT_EQ(before.first_bad_frame, -1);
    EXPECT_EQ(before.valid_frames, before.frames);
    ASSERT_GT(before.frames, 12u);
    // A frame three quarters in (inside the put_blocks commits) whose header's commit
    // field (bytes 4..7: the database size after a commit, 0 otherwise) is as wanted.
    auto bytes = read_file(wal());
    const uint64_t frame = 24 + before.page_size;
    uint64_t k = before.frames * 3 / 4;
    auto ends_commit = [&](uint64_t i) {
      const uint8_t* h = &bytes[32 + i * frame];
      return (h[4] | h[5] | h[6] | h[7]) != 0;
    };
    while (k + 1 < before.frames && ends_commit(k) != commit_frame) ++k;
    ASSERT_EQ(ends_commit(k), commit_frame);
    bytes[32 + k * frame + 24 + 1000] ^= 0xff;  // a byte of its page image
    write_file(wal(), bytes);

    const WalCheck w = check_wal(path());
    EXPECT_EQ(w.first_bad_frame, int64_t(k));
    EXPECT_EQ(w.valid_frames, k);
    EXPECT_GT(w.commits_lost, 0u);
    EXPECT_NE(w.problem.find("cannot be read"), std::string::npos) << w.problem;

    std::string message;
    EXPECT_EQ(error_kind([&] { open_sqlite_store(path()); }, &message), StoreError::Kind::kCorrupt);
    EXPECT_NE(message.find("store.db-wal: frame " + std::to_string(k)), std::string::npos)
        << message;
    EXPECT_NE(message.find("modalab store recover"), std::string::npos) << message;
    EXPECT_EQ(read_file(wal()), bytes) << "the refused open left the WAL as it was";

    const SalvageReport c = check_sqlite_store(path());
    EXPECT_FALSE(c.intact());
    EXPECT_EQ(c.wal.commits_lost, w.commits_lost);
    EXPECT_EQ(read_file(wal()), bytes) << "check changes nothing";
    const SalvageReport r = recover_sqlite_store(path(), path("copy.db"));
    const uint64_t kept = run_of(r, "r1").blocks_intact;
    EXPECT_LT(kept, 10u);
    EXPECT_EQ(kept + w.commits_lost + (commit_frame ? 1 : 0), 10u) << r.to_json();
    expect_blocks(path("copy.db"), r1_, kept, {});
  }
}

// A kill -9 between SQLite's two writes of a frame (its header, then its page) leaves a
// full-length last frame whose page is stale: a torn write, no damage.
TEST_F(SalvageWal, ALastFrameWithAStalePageIsATornWriteNotDamage) {
  make_crashed_store(6);
  const WalCheck before = check_wal(path());
  auto bytes = read_file(wal());
  const uint64_t last = before.frames - 1;
  ASSERT_NE(bytes[32 + last * (24 + before.page_size) + 7] |
                bytes[32 + last * (24 + before.page_size) + 6],
            0)
      << "the last frame ends a commit";
  bytes[32 + last * (24 + before.page_size) + 24 + 500] ^= 0x11;
  write_file(wal(), bytes);
  const WalCheck w = check_wal(path());
  EXPECT_EQ(w.commits_lost, 0u);
  EXPECT_TRUE(w.problem.empty()) << w.problem;
  EXPECT_EQ(w.valid_frames, last);
  auto s = open_sqlite_store(path());
  EXPECT_EQ(s->stored_through("r1", "acq-1"), 4)
      << "the torn last commit is gone, the ones before it stand";
}

TEST_F(SalvageWal, AWalTornInItsLastFrameIsNoDamage) {
  make_crashed_store(6);
  const WalCheck before = check_wal(path());
  std::filesystem::resize_file(wal(), std::filesystem::file_size(wal()) - before.page_size / 2);
  const WalCheck w = check_wal(path());
  EXPECT_EQ(w.commits_lost, 0u);
  EXPECT_TRUE(w.problem.empty()) << w.problem;
  auto s = open_sqlite_store(path());  // opens for writing, as after any crash
  EXPECT_EQ(s->stored_through("r1", "acq-1"), 4)
      << "the last commit was torn, the ones before it stand";
}

// Blocks a stream never delivered (above its stored_through) are the stream's gap, not
// damage: the store checks intact.
TEST_F(Salvage, AGapAStreamLeftIsNotDamage) {
  {
    auto s = open_sqlite_store(path());
    r1_ = make_run("r1");
    s->put_run(r1_);
    s->put_blocks(make_blocks(r1_, 0, 10));
    s->put_blocks(make_blocks(r1_, 12, 3));
    ASSERT_EQ(s->stored_through("r1", "acq-1"), 9);
  }
  const SalvageReport c = check_sqlite_store(path());
  EXPECT_TRUE(c.intact()) << c.to_json();
  EXPECT_EQ(run_of(c, "r1").blocks_intact, 13u);
  EXPECT_EQ(run_of(c, "r1").blocks_missing, 0u);
  EXPECT_EQ(run_of(c, "r1").samples, 10u * 256);
}

TEST_F(Salvage, WhatIsNotAStoreIsSaidAndRecoverNeitherOverwritesNorLeavesAnEmptyStore) {
  write_file(path("notes.db"), {'h', 'e', 'l', 'l', 'o', '\n'});
  const SalvageReport c = check_sqlite_store(path("notes.db"));
  EXPECT_NE(c.open_error.find("notes.db"), std::string::npos) << c.open_error;
  EXPECT_FALSE(c.intact());
  const SalvageReport r = recover_sqlite_store(path("notes.db"), path("copy.db"));
  EXPECT_FALSE(r.open_error.empty());
  EXPECT_FALSE(std::filesystem::exists(path("copy.db")));
  make_store(2, 2);
  write_file(path("taken.db"), {'x'});
  EXPECT_THROW(recover_sqlite_store(path(), path("taken.db")), std::invalid_argument);
  EXPECT_EQ(read_file(path("taken.db")), std::vector<uint8_t>{'x'});
  EXPECT_THROW(recover_sqlite_store(path(), path()), std::invalid_argument);
  EXPECT_THROW(recover_sqlite_store(path(), path("no/such/dir/copy.db")), std::invalid_argument);
  EXPECT_FALSE(nlohmann::json::parse(c.to_json())["intact"].get<bool>());
}

}  // namespace
}  // namespace modalab::storage::test
