// SqliteStore: round trips, duplicates and conflicts, gaps, stitched reads, bad input,
// read-only and corrupt files.
#include "storage/sqlite_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "core/data/block_codec.h"
#include "storage_test_util.h"

namespace modalab::storage::test {
namespace {

using core::data::RunSpec;
using core::data::SampleBlock;
using Kind = StoreError::Kind;
using ::testing::HasSubstr;

class SqliteStoreTest : public TempDirTest {
 protected:
  std::unique_ptr<Store> open(SqliteStoreOptions o = {}) { return open_sqlite_store(path(), o); }

  // Runs SQL on the store file directly (outside the Store), to damage or inspect it.
  void raw_sql(const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path().c_str(), &db), SQLITE_OK);
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
    EXPECT_EQ(rc, SQLITE_OK) << (err ? err : "");
    sqlite3_free(err);
    sqlite3_close(db);
  }

  // A store holding run r1, turned back into an older version by `downgrade` (SQL), then
  // opened read-only: what a reader of an old store sees before any migration.
  std::unique_ptr<Store> old_store_read_only(const std::string& downgrade) {
    open()->put_run(make_run("r1", 2, 512));
    raw_sql(downgrade);
    SqliteStoreOptions read_only;
    read_only.read_only = true;
    return open(read_only);
  }
};

void expect_same_run(const RunSpec& a, const RunSpec& b) {
  EXPECT_EQ(a.run_id, b.run_id);
  EXPECT_EQ(a.rig, b.rig);
  EXPECT_EQ(a.component, b.component);
  EXPECT_EQ(a.test_kind, b.test_kind);
  EXPECT_EQ(a.source, b.source);
  EXPECT_EQ(a.description, b.description);
  EXPECT_EQ(a.start_time_ns, b.start_time_ns);
  ASSERT_EQ(a.channels.size(), b.channels.size());
  for (size_t i = 0; i < a.channels.size(); ++i) {
    const auto& x = a.channels[i];
    const auto& y = b.channels[i];
    EXPECT_EQ(x.index, y.index);
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.kind, y.kind);
    EXPECT_EQ(x.node, y.node);
    EXPECT_EQ(x.direction, y.direction);
    EXPECT_EQ(x.unit, y.unit);
    EXPECT_EQ(x.sensitivity, y.sensitivity);
    EXPECT_EQ(x.sample_rate_hz, y.sample_rate_hz);
    EXPECT_EQ(x.counts_per_rev, y.counts_per_rev);
  }
}

void expect_same_block(const SampleBlock& a, const SampleBlock& b) {
  EXPECT_EQ(a.run_id, b.run_id);
  EXPECT_EQ(a.source, b.source);
  EXPECT_EQ(a.sequence, b.sequence);
  EXPECT_EQ(a.first_sample, b.first_sample);
  EXPECT_EQ(a.channel_count, b.channel_count);
  EXPECT_EQ(a.sample_count, b.sample_count);
  EXPECT_EQ(a.sample_rate_hz, b.sample_rate_hz);
  EXPECT_EQ(a.samples, b.samples);
}

TEST_F(SqliteStoreTest, RoundTripsRunChannelsAndBlocksEveryField) {
  RunSpec run = make_run("r1", 4, 5120);
  run.channels[2].kind = core::data::ChannelKind::kEncoderAngle;
  run.channels[2].counts_per_rev = 4096;
  run.channels[2].unit = "rad";
  run.channels[3].direction = -6;
  run.description = std::string("with \"quotes\", 'apostrophes' and\nnewlines");
  const auto blocks = make_blocks(run, 0, 3, 512);
  {
    auto store = open();
    store->put_run(run);
    EXPECT_EQ(store->put_blocks(blocks).stored, 3u);
  }
  auto store = open();  // everything comes back from the file, not a cache
  auto stored = store->find_run("r1");
  ASSERT_TRUE(stored.has_value());
  expect_same_run(stored->spec, run);
  EXPECT_EQ(stored->blocks, 3u);
  EXPECT_EQ(stored->samples, 3u * 512);
  EXPECT_FALSE(stored->complete);
  EXPECT_GT(stored->created_ns, 1'600'000'000'000'000'000);

  auto back = store->read_blocks("r1", 0, 3 * 512);
  ASSERT_EQ(back.size(), 3u);
  for (size_t k = 0; k < 3; ++k) expect_same_block(back[k], blocks[k]);

  store->mark_complete("r1");
  store->mark_complete("r1");  // idempotent
  EXPECT_TRUE(store->find_run("r1")->complete);
  EXPECT_FALSE(store->find_run("nope").has_value());
  EXPECT_EQ(store->sources("r1"), std::vector<std::string>{"acq-1"});
}

TEST_F(SqliteStoreTest, ListsRunsInIdOrder) {
  auto store = open();
  store->put_run(make_run("b"));
  store->put_run(make_run("a", 2));
  store->put_blocks(make_blocks(make_run("a", 2), 0, 2));
  auto runs = store->list_runs();
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].spec.run_id, "a");
  EXPECT_EQ(runs[0].blocks, 2u);
  EXPECT_EQ(runs[0].samples, 512u);
  EXPECT_EQ(runs[1].spec.run_id, "b");
  EXPECT_EQ(runs[1].blocks, 0u);
}

TEST_F(SqliteStoreTest, PutRunValidatesAndDetectsConflicts) {
  auto store = open();
  RunSpec run = make_run("r1");
  store->put_run(run);
  store->put_run(run);  // same spec again: no-op
  EXPECT_EQ(store->list_runs().size(), 1u);

  RunSpec other = run;
  other.channels[1].unit = "g";
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_run(other); }, &msg), Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("channel 1 unit is 'm/s^2' in the store, 'g' in this spec"));

  other = run;
  other.rig = "another rig";
  EXPECT_EQ(error_kind([&] { store->put_run(other); }, &msg), Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("rig is"));

  other = run;
  other.channels.pop_back();
  EXPECT_EQ(error_kind([&] { store->put_run(other); }, &msg), Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("channel count"));

  RunSpec bad = make_run("bad id with spaces");
  EXPECT_EQ(error_kind([&] { store->put_run(bad); }), Kind::kInvalid);
  bad = make_run("r2");
  bad.channels[1].sample_rate_hz = 1000;
  EXPECT_EQ(error_kind([&] { store->put_run(bad); }, &msg), Kind::kInvalid);
  EXPECT_THAT(msg, HasSubstr("sample_rate_hz"));
  EXPECT_FALSE(store->find_run("r2").has_value());
  expect_same_run(store->find_run("r1")->spec, run);  // the first spec is untouched
}

TEST_F(SqliteStoreTest, DuplicatesAreSkippedAndConflictsRejected) {
  auto store = open();
  RunSpec run = make_run("r1");
  store->put_run(run);
  auto first = make_blocks(run, 0, 4);
  EXPECT_EQ(store->put_blocks(first).stored, 4u);

  // Re-sent after a restart: blocks 2, 3 again plus new 4, 5.
  auto resend = make_blocks(run, 2, 4);
  PutResult r = store->put_blocks(resend);
  EXPECT_EQ(r.stored, 2u);
  EXPECT_EQ(r.duplicates, 2u);
  // A duplicate inside one batch.
  std::vector<SampleBlock> twice = {make_block(run, 6), make_block(run, 6)};
  r = store->put_blocks(twice);
  EXPECT_EQ(r.stored, 1u);
  EXPECT_EQ(r.duplicates, 1u);
  EXPECT_EQ(store->find_run("r1")->blocks, 7u);

  // Same (run, source, sequence), different samples: conflict, and nothing of the batch
  // (which also carries the new block 7) is stored.
  std::vector<SampleBlock> conflicting = {make_block(run, 7), make_block(run, 3, 256, "", 0.5f)};
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(conflicting); }, &msg), Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("run r1 block 3 from acq-1 is already stored with different content"));
  EXPECT_THAT(msg, HasSubstr("nothing of this batch was stored"));
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 6);
  EXPECT_EQ(store->find_run("r1")->blocks, 7u);

  // Different placement is a conflict too.
  SampleBlock moved = make_block(run, 2);
  moved.first_sample += 1;
  EXPECT_EQ(error_kind([&] { store->put_blocks({&moved, 1}); }, &msg), Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("samples 512+256 stored, this block has 513+256"));

  // The same sequence number from another source is a different block.
  SampleBlock other_source = make_block(run, 3, 256, "acq-2");
  EXPECT_EQ(store->put_blocks({&other_source, 1}).stored, 1u);
  EXPECT_EQ(store->sources("r1"), (std::vector<std::string>{"acq-1", "acq-2"}));
}

TEST_F(SqliteStoreTest, GapsAndStoredThroughWithOutOfOrderArrival) {
  auto store = open();
  RunSpec run = make_run("r1");
  store->put_run(run);
  EXPECT_EQ(store->stored_through("r1", "acq-1"), -1);
  EXPECT_TRUE(store->gaps("r1", "acq-1").empty());

  auto put = [&](std::initializer_list<uint64_t> seqs) {
    std::vector<SampleBlock> batch;
    for (uint64_t s : seqs) batch.push_back(make_block(run, s));
    store->put_blocks(batch);
  };
  put({1, 2});
  EXPECT_EQ(store->stored_through("r1", "acq-1"), -1);
  EXPECT_EQ(store->gaps("r1", "acq-1"), (std::vector<Gap>{{0, 0}}));
  EXPECT_EQ(store->find_run("r1")->samples, 0u);

  put({7, 5});
  EXPECT_EQ(store->gaps("r1", "acq-1"), (std::vector<Gap>{{0, 0}, {3, 4}, {6, 6}}));
  put({0});
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 2);
  EXPECT_EQ(store->gaps("r1", "acq-1"), (std::vector<Gap>{{3, 4}, {6, 6}}));
  EXPECT_EQ(store->find_run("r1")->samples, 3u * 256);
  put({4, 3});
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 5);
  EXPECT_EQ(store->gaps("r1", "acq-1"), (std::vector<Gap>{{6, 6}}));
  put({6});
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 7);
  EXPECT_TRUE(store->gaps("r1", "acq-1").empty());
  EXPECT_EQ(store->find_run("r1")->samples, 8u * 256);
  EXPECT_EQ(store->find_run("r1")->blocks, 8u);

  // Per source, and an unknown source has nothing.
  EXPECT_EQ(store->stored_through("r1", "acq-2"), -1);
  // Survives reopening (kept in the file, not in memory).
  store.reset();
  store = open();
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 7);
}

TEST_F(SqliteStoreTest, ReadChannelStitchesAcrossBlocksAndPartialRanges) {
  auto store = open();
  RunSpec run = make_run("r1", 3);
  store->put_run(run);
  // Blocks of different lengths: 100, 37, 250, 1 samples.
  std::vector<SampleBlock> blocks;
  uint64_t first = 0;
  uint64_t seq = 0;
  for (uint32_t n : {100u, 37u, 250u, 1u}) {
    SampleBlock b = make_block(run, seq++, n);
    b.first_sample = first;
    for (uint32_t c = 0; c < 3; ++c)
      for (uint32_t i = 0; i < n; ++i) b.samples[size_t(c) * n + i] = sample_value(c, first + i);
    first += n;
    blocks.push_back(b);
  }
  store->put_blocks(blocks);
  const uint64_t total = first;  // 388
  EXPECT_EQ(store->find_run("r1")->samples, total);

  auto expect_range = [&](uint32_t c, uint64_t from, uint64_t count) {
    SCOPED_TRACE("channel " + std::to_string(c) + " samples " + std::to_string(from) + "+" +
                 std::to_string(count));
    std::vector<float> got = store->read_channel("r1", c, from, count);
    ASSERT_EQ(got.size(), count);
    for (uint64_t i = 0; i < count; ++i) ASSERT_EQ(got[i], sample_value(c, from + i)) << i;
  };
  expect_range(0, 0, total);
  expect_range(2, 0, total);
  expect_range(1, 99, 2);     // across the first boundary
  expect_range(1, 90, 290);   // across three boundaries
  expect_range(2, 120, 10);   // inside one block
  expect_range(0, 387, 1);    // the last one-sample block
  expect_range(1, 137, 250);  // exactly one block
  EXPECT_TRUE(store->read_channel("r1", 0, 10, 0).empty());

  auto overlapping = store->read_blocks("r1", 99, 40);  // blocks 0, 1, 2
  ASSERT_EQ(overlapping.size(), 3u);
  EXPECT_EQ(overlapping[0].sequence, 0u);
  EXPECT_EQ(overlapping[2].sequence, 2u);
  EXPECT_EQ(store->read_blocks("r1", 100, 37).size(), 1u);
  EXPECT_TRUE(store->read_blocks("r1", total, 100).empty());

  std::string msg;
  EXPECT_EQ(error_kind([&] { store->read_channel("r1", 0, 380, 20); }, &msg), Kind::kNotFound);
  EXPECT_THAT(msg, HasSubstr("samples 388..399 are not stored"));
  EXPECT_EQ(error_kind([&] { store->read_channel("r1", 3, 0, 10); }, &msg), Kind::kInvalid);
  EXPECT_THAT(msg, HasSubstr("has 3 channels"));
  EXPECT_EQ(error_kind(
                [&] { store->read_channel("r1", 0, std::numeric_limits<uint64_t>::max() - 1, 5); }),
            Kind::kInvalid);
}

TEST_F(SqliteStoreTest, ReadChannelReportsAHoleInTheMiddle) {
  auto store = open();
  RunSpec run = make_run("r1");
  store->put_run(run);
  std::vector<SampleBlock> batch = {make_block(run, 0), make_block(run, 2)};
  store->put_blocks(batch);
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->read_channel("r1", 1, 100, 600); }, &msg), Kind::kNotFound);
  EXPECT_THAT(msg, HasSubstr("samples 256..511 are not stored"));
  EXPECT_EQ(store->read_channel("r1", 1, 512, 256).size(), 256u);
  EXPECT_EQ(store->find_run("r1")->samples, 256u);
}

TEST_F(SqliteStoreTest, UnknownRun) {
  auto store = open();
  RunSpec run = make_run("ghost");
  SampleBlock b = make_block(run, 0);
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks({&b, 1}); }, &msg), Kind::kNotFound);
  EXPECT_THAT(msg, HasSubstr("unknown run ghost"));
  EXPECT_EQ(error_kind([&] { store->read_channel("ghost", 0, 0, 1); }), Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->read_blocks("ghost", 0, 1); }), Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->stored_through("ghost", "acq-1"); }), Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->gaps("ghost", "acq-1"); }), Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->sources("ghost"); }), Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->mark_complete("ghost"); }), Kind::kNotFound);
  EXPECT_TRUE(store->list_runs().empty());
}

TEST_F(SqliteStoreTest, BadBlocksAreRejectedWithNothingOfTheBatchStored) {
  auto store = open();
  RunSpec run = make_run("r1", 3);
  store->put_run(run);
  store->put_blocks(make_blocks(run, 0, 2));

  auto batch = make_blocks(run, 2, 5);
  batch[3].samples[256 + 17] = std::nanf("");  // channel 1, sample 17 of block 5
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch); }, &msg), Kind::kInvalid);
  EXPECT_THAT(msg, HasSubstr("block 5 of run r1"));
  EXPECT_THAT(msg, HasSubstr("channel 1"));
  EXPECT_THAT(msg, HasSubstr("nothing of this batch was stored"));

  batch = make_blocks(run, 2, 5);
  batch[4].channel_count = 2;
  batch[4].samples.resize(2 * 256);
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch); }, &msg), Kind::kInvalid);
  EXPECT_THAT(msg, HasSubstr("has 2 channels, the run has 3"));

  batch = make_blocks(run, 2, 5);
  batch[1].samples.pop_back();
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch); }), Kind::kInvalid);

  batch = make_blocks(run, 2, 5);
  batch[2].sample_rate_hz = 1000;
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch); }), Kind::kInvalid);

  batch = make_blocks(run, 2, 5);
  batch[2].sequence = uint64_t(1) << 63;
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch); }), Kind::kInvalid);

  EXPECT_EQ(store->stored_through("r1", "acq-1"), 1);
  EXPECT_EQ(store->find_run("r1")->blocks, 2u);
  EXPECT_TRUE(store->gaps("r1", "acq-1").empty());
  // And the good part goes in once fixed.
  EXPECT_EQ(store->put_blocks(make_blocks(run, 2, 5)).stored, 5u);
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 6);
}

// Prepared blocks (checked and encoded by the caller, as the ingest take thread does) are
// stored and read back like put_blocks' own; a header that does not fit the run or an
// unknown run is still refused, nothing of the batch stored.
TEST_F(SqliteStoreTest, PreparedBlocksStoreAsTheirBlocksAndWrongHeadersAreRefused) {
  auto store = open();
  RunSpec run = make_run("r1", 3);
  store->put_run(run);
  const auto blocks = make_blocks(run, 0, 4);
  std::vector<PreparedBlock> prepared;
  for (const auto& b : blocks) {
    ASSERT_EQ(core::data::check_block(run, b), "");
    prepared.push_back(prepare_block(b));
    EXPECT_TRUE(prepared.back().block.samples.empty());
    EXPECT_EQ(prepared.back().blob,
              core::data::encode_block_samples(b.channel_count, b.sample_count, b.samples));
  }
  EXPECT_EQ(store->put_prepared_blocks(prepared).stored, 4u);
  EXPECT_EQ(store->put_prepared_blocks(prepared).duplicates, 4u);  // the same content again
  const auto back = store->read_blocks("r1", 0, 4 * 256);
  ASSERT_EQ(back.size(), 4u);
  for (size_t i = 0; i < 4; ++i) expect_same_block(back[i], blocks[i]);
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 3);

  auto more = make_blocks(run, 4, 2);
  std::vector<PreparedBlock> bad{prepare_block(more[0]), prepare_block(more[1])};
  bad[1].block.channel_count = 2;
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_prepared_blocks(bad); }, &msg), Kind::kInvalid);
  EXPECT_THAT(
      msg, HasSubstr(
               "run r1 block 5 from acq-1: 2 channels of 256 samples at 2560 Hz do not fit the run "
               "(3 channels at 2560 Hz)"));
  EXPECT_THAT(msg, HasSubstr("nothing of this batch was stored"));
  bad[1] = prepare_block(more[1]);
  bad[1].block.run_id = "r9";
  EXPECT_EQ(error_kind([&] { store->put_prepared_blocks(bad); }, &msg), Kind::kNotFound);
  EXPECT_THAT(msg, HasSubstr("unknown run r9"));
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 3);
  SampleBlock short_one = more[0];
  short_one.samples.pop_back();
  EXPECT_THROW(prepare_block(short_one), core::data::BlockCodecError);
}

// A writer that leaves checkpoints to another connection: its commits do not move the WAL
// into the file (the WAL grows with them), another connection's checkpoint() does, and then
// the writer's next commit starts the WAL over; with nobody checkpointing, the commits
// themselves checkpoint once the WAL reaches kCommitCheckpointBacklogPages, so it stays
// bounded. The WAL's size on disk says which happened.
TEST_F(SqliteStoreTest, CheckpointsLeftToAnotherConnectionKeepTheWalBounded) {
  SqliteStoreOptions writer_options;
  writer_options.checkpoint_on_commit = false;
  writer_options.fsync_every_commit = false;  // the WAL's bookkeeping is what is tested
  auto writer = open(writer_options);
  auto checkpointer = open();
  RunSpec run = make_run("r1", 64);
  writer->put_run(run);
  const std::string wal = path().string() + "-wal";
  auto wal_bytes = [&] {
    return std::filesystem::exists(wal) ? std::filesystem::file_size(wal) : 0;
  };
  // 256 samples × 64 channels × 4 bytes = 64 KiB per block (2 pages with the header); a
  // commit of 8 writes about 21 pages (the blobs, the tables' and indexes' pages).
  uint64_t sequence = 0;
  auto commit_blocks = [&](int commits) {
    for (int i = 0; i < commits; ++i, sequence += 8)
      writer->put_blocks(make_blocks(run, sequence, 8));
  };
  commit_blocks(150);  // ~3150 pages: past SQLite's default of 1000, below the backlog limit
  const auto grown = wal_bytes();
  EXPECT_GT(grown, uint64_t(2000) * 65536) << "the writer's commits checkpointed";
  const CheckpointResult c = checkpointer->checkpoint();
  EXPECT_GT(c.log_frames, 2000);
  EXPECT_EQ(c.checkpointed_frames, c.log_frames);  // nobody was reading or writing
  commit_blocks(1);  // starts the WAL over, truncated to journal_size_limit (64 MiB)
  EXPECT_LE(wal_bytes(), uint64_t(64) << 20);
  // Nobody checkpoints: the commits do at the backlog limit; the WAL never holds much more.
  uint64_t largest = 0;
  for (int i = 0; i < 400; ++i) {
    commit_blocks(1);
    largest = std::max<uint64_t>(largest, wal_bytes());
  }
  EXPECT_LT(largest, uint64_t(kCommitCheckpointBacklogPages + 64) * 65536 + (64 << 20));
  EXPECT_EQ(writer->find_run("r1")->blocks, sequence);  // and every block is there
  SqliteStoreOptions read_only;
  read_only.read_only = true;
  EXPECT_EQ(error_kind([&] { open(read_only)->checkpoint(); }), Kind::kReadOnly);
}

TEST_F(SqliteStoreTest, ReadOnlyOption) {
  RunSpec run = make_run("r1");
  {
    auto store = open();
    store->put_run(run);
    store->put_blocks(make_blocks(run, 0, 2));
  }
  SqliteStoreOptions ro;
  ro.read_only = true;
  auto store = open(ro);
  EXPECT_EQ(store->find_run("r1")->blocks, 2u);
  EXPECT_EQ(store->read_channel("r1", 2, 0, 512).size(), 512u);
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(make_blocks(run, 2, 1)); }, &msg), Kind::kReadOnly);
  EXPECT_THAT(msg, HasSubstr("read-only"));
  EXPECT_EQ(error_kind([&] { store->put_run(make_run("r2")); }), Kind::kReadOnly);
  EXPECT_EQ(error_kind([&] { store->mark_complete("r1"); }), Kind::kReadOnly);
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 1);

  // A read-only store is never created.
  ro.read_only = true;
  EXPECT_EQ(error_kind([&] { open_sqlite_store(path("missing.db"), ro); }), Kind::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(path("missing.db")));
  SqliteStoreOptions no_create;
  no_create.create = false;
  EXPECT_EQ(error_kind([&] { open_sqlite_store(path("missing.db"), no_create); }), Kind::kNotFound);
}

TEST_F(SqliteStoreTest, ReadOnlyFile) {
  RunSpec run = make_run("r1");
  {
    auto store = open();
    store->put_run(run);
    store->put_blocks(make_blocks(run, 0, 3));
  }
  ASSERT_EQ(chmod(path().c_str(), 0444), 0);
  SqliteStoreOptions ro;
  ro.read_only = true;
  {
    auto store = open(ro);
    EXPECT_EQ(store->stored_through("r1", "acq-1"), 2);
    EXPECT_EQ(store->read_channel("r1", 0, 0, 768).size(), 768u);
    EXPECT_EQ(error_kind([&] { store->put_blocks(make_blocks(run, 3, 1)); }), Kind::kReadOnly);
  }
  if (geteuid() != 0) {
    // Opening a write-protected file for writing.
    std::string msg;
    EXPECT_EQ(error_kind([&] { open(); }, &msg), Kind::kReadOnly);
    EXPECT_THAT(msg, HasSubstr("not writable"));
  } else {
    // root writes through file permissions: the read_only option is what protects a
    // store then (tested above and in ReadOnlyOption).
    auto store = open();
    EXPECT_EQ(store->put_blocks(make_blocks(run, 3, 1)).stored, 1u);
  }
}

TEST_F(SqliteStoreTest, GarbageFileIsNotAStore) {
  {
    std::ofstream f(path(), std::ios::binary);
    for (int i = 0; i < 4096; ++i) f.put(char((i * 7919) & 0xff));
  }
  for (bool read_only : {false, true}) {
    SqliteStoreOptions o;
    o.read_only = read_only;
    std::string msg;
    EXPECT_EQ(error_kind([&] { open(o); }, &msg), Kind::kCorrupt);
    EXPECT_THAT(msg, HasSubstr(path().string() + " is not a modalab store: "));
  }
  // Untouched: no WAL switch, no schema written into someone else's file.
  EXPECT_EQ(std::filesystem::file_size(path()), 4096u);
}

TEST_F(SqliteStoreTest, SqliteFileOfAnotherSchemaIsNotAStore) {
  raw_sql(
      "CREATE TABLE invoices(id INTEGER PRIMARY KEY, amount REAL);"
      "INSERT INTO invoices(amount) VALUES (12.5);");
  std::string msg;
  EXPECT_EQ(error_kind([&] { open(); }, &msg), Kind::kCorrupt);
  EXPECT_THAT(msg, HasSubstr(path().string() + " is not a modalab store: "));
  EXPECT_THAT(msg, HasSubstr("invoices"));

  // Ours by application_id but from a newer schema.
  std::filesystem::remove(path());
  open();
  raw_sql("PRAGMA user_version = 7");
  EXPECT_EQ(error_kind([&] { open(); }, &msg), Kind::kCorrupt);
  EXPECT_THAT(msg, HasSubstr("schema version 7 is newer"));
}

TEST_F(SqliteStoreTest, FlippedByteInABlobIsCorruptOnRead) {
  RunSpec run = make_run("r1");
  {
    auto store = open();
    store->put_run(run);
    store->put_blocks(make_blocks(run, 0, 3));
  }
  // Flip one payload byte of block 1 (offset 100 of its blob), keeping the blob's length.
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path().c_str(), &db), SQLITE_OK);
    sqlite3_stmt* s = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT blob FROM blocks WHERE sequence = 1", -1, &s, nullptr),
              SQLITE_OK);
    ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
    const auto* p = static_cast<const uint8_t*>(sqlite3_column_blob(s, 0));
    std::vector<uint8_t> blob(p, p + sqlite3_column_bytes(s, 0));
    sqlite3_finalize(s);
    auto good = core::data::encode_block_samples(3, 256, make_block(run, 1).samples);
    ASSERT_EQ(blob, good);  // stored exactly as the codec encodes it
    blob[100] ^= 0x10;
    ASSERT_EQ(
        sqlite3_prepare_v2(db, "UPDATE blocks SET blob = ?1 WHERE sequence = 1", -1, &s, nullptr),
        SQLITE_OK);
    sqlite3_bind_blob(s, 1, blob.data(), int(blob.size()), SQLITE_TRANSIENT);
    ASSERT_EQ(sqlite3_step(s), SQLITE_DONE);
    sqlite3_finalize(s);
    sqlite3_close(db);
  }
  auto store = open();
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->read_blocks("r1", 0, 768); }, &msg), Kind::kCorrupt);
  EXPECT_THAT(msg, HasSubstr("run r1 block 1 from acq-1"));
  EXPECT_THAT(msg, HasSubstr("CRC"));
  EXPECT_EQ(error_kind([&] { store->read_channel("r1", 0, 300, 10); }), Kind::kCorrupt);
  // The good blocks around it still read.
  EXPECT_EQ(store->read_channel("r1", 0, 0, 256).size(), 256u);
  EXPECT_EQ(store->read_channel("r1", 0, 512, 256).size(), 256u);
  // Re-sending the good block 1 is a conflict (the stored one differs), not silently
  // "duplicate": the damage is visible.
  EXPECT_EQ(error_kind([&] { store->put_blocks(make_blocks(run, 1, 1)); }), Kind::kConflict);
}

TEST_F(SqliteStoreTest, WriterLockedOutIsBusyAndRecovers) {
  RunSpec run = make_run("r1");
  SqliteStoreOptions o;
  o.busy_timeout_ms = 100;
  auto store = open(o);
  store->put_run(run);
  store->put_blocks(make_blocks(run, 0, 2));
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open(path().c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(make_blocks(run, 2, 2)); }, &msg), Kind::kBusy);
  EXPECT_THAT(msg, HasSubstr("locked by another connection"));
  // Readers are not blocked by a writer in WAL mode.
  EXPECT_EQ(store->read_channel("r1", 0, 0, 512).size(), 512u);
  ASSERT_EQ(sqlite3_exec(other, "ROLLBACK", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(other);
  EXPECT_EQ(store->put_blocks(make_blocks(run, 2, 2)).stored, 2u);
  EXPECT_EQ(store->stored_through("r1", "acq-1"), 3);
}

TEST_F(SqliteStoreTest, FileIsWalWithOurIdAndVersion) {
  open();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path().c_str(), &db), SQLITE_OK);
  auto pragma = [&](const char* sql) {
    sqlite3_stmt* s = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &s, nullptr), SQLITE_OK);
    EXPECT_EQ(sqlite3_step(s), SQLITE_ROW);
    std::string v = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    sqlite3_finalize(s);
    return v;
  };
  EXPECT_EQ(pragma("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(pragma("PRAGMA user_version"), std::to_string(kSqliteSchemaVersion));
  EXPECT_EQ(pragma("PRAGMA application_id"), std::to_string(kSqliteApplicationId));
  EXPECT_EQ(pragma("SELECT count(*) FROM sqlite_master WHERE name = 'blocks_by_time'"), "1");
  sqlite3_close(db);
}

TEST_F(SqliteStoreTest, ResultsRoundTripNumberedPerKindAndSurviveReopen) {
  {
    auto store = open();
    EXPECT_EQ(store->put_result({"", "fit", "run:r1", R"({"modes":[]})", 0, ""}), "fit-1");
    EXPECT_EQ(store->put_result({"", "fit", "run:r2", R"({"modes":[1]})", 0, ""}), "fit-2");
    EXPECT_EQ(store->put_result({"", "reduce", "model.json", R"({"order":4})", 0, ""}), "reduce-1");
  }
  auto store = open();
  const auto fit2 = store->find_result("fit-2");
  ASSERT_TRUE(fit2.has_value());
  EXPECT_EQ(fit2->kind, "fit");
  EXPECT_EQ(fit2->source, "run:r2");
  EXPECT_EQ(fit2->json, R"({"modes":[1]})");
  EXPECT_GT(fit2->created_ns, 0);
  EXPECT_EQ(store->list_results("fit").size(), 2u);
  EXPECT_EQ(store->list_results().size(), 3u);
  EXPECT_FALSE(store->find_result("fit-3").has_value());
  EXPECT_FALSE(store->find_result("nonsense").has_value());
  // Bad input names the problem and stores nothing.
  std::string msg;
  EXPECT_EQ(error_kind(
                [&] {
                  store->put_result({"", "Fit!", "x", "{}", 0, ""});
                },
                &msg),
            Kind::kInvalid);
  EXPECT_THAT(msg, HasSubstr("'Fit!'"));
  EXPECT_EQ(error_kind(
                [&] {
                  store->put_result({"", "fit", "x", "", 0, ""});
                },
                &msg),
            Kind::kInvalid);
  EXPECT_EQ(store->list_results().size(), 3u);
}

// One result per request (issue 17): an instance taking over a request whose first server
// stored the result and died before replying stores it again under the same request id;
// the store keeps the first and returns its id. Results without a request id are all kept.
TEST_F(SqliteStoreTest, AResultStoredAgainForTheSameRequestIsStoredOnce) {
  auto store = open();
  StoredResult first{"", "fit", "run:r1", R"({"modes":[1]})", 0, "cli#1@100"};
  bool first_stored_before = true;
  EXPECT_EQ(store->put_result(first, first_stored_before), "fit-1");
  EXPECT_FALSE(first_stored_before);
  EXPECT_EQ(store->put_result({"", "fit", "run:r2", R"({"modes":[]})", 0, "cli#2@200"}), "fit-2");
  StoredResult again = first;
  again.json = R"({"modes":[1.0]})";  // the takeover's own computation of it
  bool stored_before = false;
  EXPECT_EQ(store->put_result(again, stored_before), "fit-1");
  EXPECT_TRUE(stored_before);
  store.reset();
  store = open();
  EXPECT_EQ(store->put_result(first), "fit-1") << "the request id survives reopening";
  const auto results = store->list_results("fit");
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].json, first.json) << "the first stored stays";
  // Without a request id every result is stored (a CLI fit in-process, an older service).
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, ""}), "fit-3");
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, ""}), "fit-4");
  // The same request id under another kind is a conflict that names both; nothing stored.
  std::string msg;
  EXPECT_EQ(error_kind(
                [&] {
                  store->put_result({"", "joint", "run:r1", "{}", 0, "cli#1@100"});
                },
                &msg),
            Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("cli#1@100"));
  EXPECT_THAT(msg, HasSubstr("fit-1"));
  // The same under another source: a reused id, not the same request again.
  EXPECT_EQ(error_kind(
                [&] {
                  store->put_result({"", "fit", "run:r9", "{}", 0, "cli#1@100"});
                },
                &msg),
            Kind::kConflict);
  EXPECT_THAT(msg, HasSubstr("run:r9"));
  EXPECT_TRUE(store->list_results("joint").empty());
  EXPECT_EQ(store->list_results().size(), 4u);
}

// A version-3 store (results without request ids) gains the column and its index on open
// for writing; its results keep their ids and new ones are stored once per request.
TEST_F(SqliteStoreTest, VersionThreeStoreGainsTheRequestIds) {
  open()->put_result({"", "fit", "run:r1", R"({"modes":[]})", 0, ""});
  {
    auto store = old_store_read_only(
        "DROP INDEX results_by_request; ALTER TABLE results DROP COLUMN request_id; "
        "PRAGMA user_version = 3;");
    EXPECT_EQ(store->list_results().size(), 1u);  // read-only: read as it is
    EXPECT_EQ(error_kind([&] {
                store->put_result({"", "fit", "x", "{}", 0, "r#1@1"});
              }),
              Kind::kReadOnly);
  }
  auto store = open();
  EXPECT_EQ(store->find_result("fit-1")->json, R"({"modes":[]})");
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, "r#1@1"}), "fit-2");
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, "r#1@1"}), "fit-2");
  EXPECT_EQ(store->list_results().size(), 2u);
  store.reset();
  // The migration made the unique index: a second row of one request is refused by SQLite.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path().c_str(), &db), SQLITE_OK);
  EXPECT_EQ(sqlite3_exec(db,
                         "INSERT INTO results(kind, number, source, created_ns, crc32, json, "
                         "request_id) VALUES('fit', 9, 'x', 0, 0, '{}', 'r#1@1')",
                         nullptr, nullptr, nullptr),
            SQLITE_CONSTRAINT);
  sqlite3_close(db);
}

// A version-2 store (no run_identities, results without request ids) gains both.
TEST_F(SqliteStoreTest, VersionTwoStoreGainsTheRequestIdsToo) {
  open()->put_result({"", "fit", "run:r1", R"({"modes":[]})", 0, ""});
  raw_sql(
      "DROP INDEX results_by_request; ALTER TABLE results DROP COLUMN request_id; "
      "DROP TABLE run_identities; PRAGMA user_version = 2;");
  auto store = open();
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, "r#2@2"}), "fit-2");
  EXPECT_EQ(store->put_result({"", "fit", "x", "{}", 0, "r#2@2"}), "fit-2");
  EXPECT_EQ(store->list_results().size(), 2u);
}

TEST_F(SqliteStoreTest, DamagedResultIsCorruptOnRead) {
  open()->put_result({"", "fit", "run:r1", R"({"modes":[]})", 0, ""});
  raw_sql("UPDATE results SET json = '{\"modes\":[2]}'");
  std::string msg;
  EXPECT_EQ(error_kind([&] { open()->find_result("fit-1"); }, &msg), Kind::kCorrupt);
  EXPECT_THAT(msg, HasSubstr("fit-1"));
}

TEST_F(SqliteStoreTest, VersionOneStoreGainsTheResultsTable) {
  {
    auto store = old_store_read_only("DROP TABLE results; PRAGMA user_version = 1;");
    EXPECT_TRUE(store->list_results().empty());  // read-only: no migration, no results
    EXPECT_TRUE(store->find_run("r1").has_value());
  }
  auto store = open();
  EXPECT_TRUE(store->find_run("r1").has_value());
  EXPECT_EQ(store->put_result({"", "servo", "spec.json", "{}", 0, ""}), "servo-1");
}

// Who described and wrote a run (secured labs): recorded once each, listed with the run,
// kept across reopening; an unknown run or an empty subject is refused.
TEST_F(SqliteStoreTest, RunIdentitiesAreRecordedOnceAndListedWithTheRun) {
  auto store = open();
  store->put_run(make_run("r1", 2, 512));
  store->add_run_identity("r1", "CN=stand1,O=lab", false);
  store->add_run_identity("r1", "CN=stand1,O=lab", true);
  store->add_run_identity("r1", "CN=stand1,O=lab", true);  // again: no change
  store->add_run_identity("r1", "CN=stand2,O=lab", true);
  EXPECT_EQ(error_kind([&] { store->add_run_identity("r9", "CN=x,O=lab", true); }),
            Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { store->add_run_identity("r1", "", true); }), Kind::kInvalid);
  store.reset();
  const auto run = open()->find_run("r1");
  ASSERT_TRUE(run.has_value());
  EXPECT_EQ(run->described_by, (std::vector<std::string>{"CN=stand1,O=lab"}));
  EXPECT_EQ(run->written_by, (std::vector<std::string>{"CN=stand1,O=lab", "CN=stand2,O=lab"}));
}

// delete_run: the run and all of it go, other runs and the results stay, and the pages it
// freed are reused: writing as much again does not grow the file.
TEST_F(SqliteStoreTest, DeletedRunsAreGoneAndTheirPagesAreReused) {
  auto s = open_sqlite_store(path());
  auto a = make_run("a", 4), b = make_run("b", 4), c = make_run("c", 4);
  s->put_run(a);
  s->put_run(b);
  s->add_run_identity("a", "CN=stand1,O=lab", true);
  for (uint64_t k = 0; k < 600; k += 50) s->put_blocks(make_blocks(a, k, 50, 2048));
  s->put_blocks(make_blocks(b, 0, 3));
  const std::string fit = s->put_result({"", "fit", "run:a", R"({"modes":[]})", 0, ""});
  s.reset();  // the last connection's close checkpoints: the file holds everything
  s = open_sqlite_store(path());
  const auto size_with_a = std::filesystem::file_size(path());
  s->delete_run("a");
  EXPECT_FALSE(s->find_run("a"));
  EXPECT_EQ(error_kind([&] { s->stored_through("a", "acq-1"); }), StoreError::Kind::kNotFound);
  EXPECT_EQ(error_kind([&] { s->delete_run("a"); }), StoreError::Kind::kNotFound);
  EXPECT_EQ(s->find_run("b")->blocks, 3u);
  EXPECT_EQ(s->read_blocks("b", 0, 3 * 256).size(), 3u);
  EXPECT_TRUE(s->find_result(fit)) << "results name their source; they stay";
  // As much data again, in a new run: into the freed pages (within 2 % of the file).
  s->put_run(c);
  for (uint64_t k = 0; k < 600; k += 50) s->put_blocks(make_blocks(c, k, 50, 2048));
  s.reset();
  s = open_sqlite_store(path());
  EXPECT_LE(double(std::filesystem::file_size(path())), 1.02 * double(size_with_a));
  EXPECT_GT(size_with_a, 19u << 20) << "run a was ~19.7 MB of samples";
  // The same run id can be stored again after its deletion, with another spec.
  auto a2 = make_run("a", 2);
  s->put_run(a2);
  EXPECT_EQ(s->find_run("a")->spec, a2);
  EXPECT_TRUE(s->find_run("a")->written_by.empty());
  SqliteStoreOptions ro;
  ro.read_only = true;
  EXPECT_EQ(error_kind([&] { open_sqlite_store(path(), ro)->delete_run("b"); }),
            StoreError::Kind::kReadOnly);
}

TEST_F(SqliteStoreTest, VersionTwoStoreGainsTheIdentitiesTable) {
  {
    auto store = old_store_read_only("DROP TABLE run_identities; PRAGMA user_version = 2;");
    const auto run = store->find_run("r1");  // read-only: no migration, no identities
    ASSERT_TRUE(run.has_value());
    EXPECT_TRUE(run->described_by.empty());
  }
  auto store = open();
  store->add_run_identity("r1", "CN=stand1,O=lab", false);
  EXPECT_EQ(store->find_run("r1")->described_by, (std::vector<std::string>{"CN=stand1,O=lab"}));
}

TEST(StoreErrorTest, KindNames) {
  EXPECT_EQ(to_string(StoreError::Kind::kDiskFull), "disk_full");
  EXPECT_EQ(to_string(StoreError::Kind::kReadOnly), "read_only");
  StoreError e(StoreError::Kind::kBusy, "x");
  EXPECT_EQ(e.kind(), StoreError::Kind::kBusy);
  EXPECT_STREQ(e.what(), "x");
}

}  // namespace
}  // namespace modalab::storage::test
