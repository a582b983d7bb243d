// Disk full, write errors and fsync errors injected through the fault VFS: the failed
// batch leaves no trace, what was committed before is intact, and the store works again
// once the fault is gone.
#include "storage/fault_vfs.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "storage/sqlite_store.h"
#include "storage_test_util.h"

namespace modalab::storage::test {
namespace {

using core::data::RunSpec;
using core::data::SampleBlock;
using Kind = StoreError::Kind;
using ::testing::HasSubstr;

constexpr uint32_t kChannels = 8;
constexpr uint32_t kSamples = 2560;  // 80 KiB per block

class FaultVfsTest : public TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    vfs_ = &register_fault_vfs("fault");
    vfs_->clear();
    run_ = make_run("r1", kChannels);
  }
  void TearDown() override {
    vfs_->clear();
    TempDirTest::TearDown();
  }
  std::unique_ptr<Store> open_faulty() {
    SqliteStoreOptions o;
    o.vfs_name = "fault";
    return open_sqlite_store(path(), o);
  }
  std::vector<SampleBlock> batch(uint64_t first_sequence, size_t n = 12) {
    return make_blocks(run_, first_sequence, n, kSamples);
  }
  // Everything through `through` is stored, readable and right; nothing beyond it.
  void expect_intact(Store& store, int64_t through) {
    EXPECT_EQ(store.stored_through("r1", "acq-1"), through);
    EXPECT_TRUE(store.gaps("r1", "acq-1").empty());
    auto run = store.find_run("r1");
    ASSERT_TRUE(run.has_value());
    EXPECT_EQ(run->blocks, uint64_t(through + 1));
    EXPECT_EQ(run->samples, uint64_t(through + 1) * kSamples);
    for (uint32_t c : {0u, kChannels - 1}) {
      auto v = store.read_channel("r1", c, 0, uint64_t(through + 1) * kSamples);
      for (size_t i = 0; i < v.size(); i += 97) ASSERT_EQ(v[i], sample_value(c, i)) << i;
    }
    EXPECT_TRUE(store.read_blocks("r1", uint64_t(through + 1) * kSamples, 1).empty());
  }

  FaultVfs* vfs_ = nullptr;
  RunSpec run_;
};

TEST_F(FaultVfsTest, PassesThroughWhenHealthy) {
  auto store = open_faulty();
  store->put_run(run_);
  EXPECT_EQ(store->put_blocks(batch(0)).stored, 12u);
  EXPECT_GT(vfs_->bytes_written(), 12u * kChannels * kSamples * 4);
  EXPECT_GT(vfs_->syncs(), 0u);
  expect_intact(*store, 11);
}

TEST_F(FaultVfsTest, DiskFullMidBatchStoresNothingOfTheBatch) {
  auto store = open_faulty();
  store->put_run(run_);
  store->put_blocks(batch(0));
  store->put_blocks(batch(12));
  int64_t through = 23;
  uint64_t next = 24;
  // Run out of space at different points of the commit: before the first frame, inside
  // the WAL write, near its end.
  for (int64_t budget : {int64_t(0), int64_t(4096), int64_t(300'000), int64_t(900'000)}) {
    SCOPED_TRACE("budget " + std::to_string(budget));
    vfs_->fail_writes_after(budget);
    const uint64_t faults = vfs_->faults();
    std::string msg;
    EXPECT_EQ(error_kind([&] { store->put_blocks(batch(next)); }, &msg), Kind::kDiskFull);
    EXPECT_THAT(msg, HasSubstr(path().string() + ": disk full while storing 12 blocks of run r1; "
                                                 "nothing of this batch was stored"));
    EXPECT_GT(vfs_->faults(), faults);
    // Still full: reads work and see exactly what was committed before.
    expect_intact(*store, through);
    // The disk has room again: the same store object stores the same batch.
    vfs_->clear();
    PutResult r = store->put_blocks(batch(next));
    EXPECT_EQ(r.stored, 12u);
    EXPECT_EQ(r.duplicates, 0u);
    through += 12;
    next += 12;
    expect_intact(*store, through);
  }
  store.reset();
  // A fresh connection on the default VFS sees the same.
  auto reopened = open_sqlite_store(path());
  expect_intact(*reopened, through);
}

TEST_F(FaultVfsTest, DiskFullWhileStoringARun) {
  auto store = open_faulty();
  store->put_run(run_);
  vfs_->fail_writes_after(0);
  EXPECT_EQ(error_kind([&] { store->put_run(make_run("r2")); }), Kind::kDiskFull);
  vfs_->clear();
  EXPECT_FALSE(store->find_run("r2").has_value());
  store->put_run(make_run("r2"));
  EXPECT_TRUE(store->find_run("r2").has_value());
}

TEST_F(FaultVfsTest, WriteErrorIsIoAndRecoverable) {
  auto store = open_faulty();
  store->put_run(run_);
  store->put_blocks(batch(0));
  vfs_->fail_all_writes(true);
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch(12)); }, &msg), Kind::kIo);
  EXPECT_THAT(msg, HasSubstr("(write failed) while storing 12 blocks of run r1; nothing of "
                             "this batch was stored"));
  EXPECT_EQ(error_kind([&] { store->mark_complete("r1"); }), Kind::kIo);
  expect_intact(*store, 11);
  EXPECT_FALSE(store->find_run("r1")->complete);
  vfs_->clear();
  EXPECT_EQ(store->put_blocks(batch(12)).stored, 12u);
  store->mark_complete("r1");
  expect_intact(*store, 23);
  EXPECT_TRUE(store->find_run("r1")->complete);
}

TEST_F(FaultVfsTest, FsyncErrorIsIoAndRecoverable) {
  auto store = open_faulty();  // fsync_every_commit: synchronous=FULL syncs the WAL on commit
  store->put_run(run_);
  store->put_blocks(batch(0));
  vfs_->fail_sync(true);
  const uint64_t faults = vfs_->faults();
  std::string msg;
  EXPECT_EQ(error_kind([&] { store->put_blocks(batch(12)); }, &msg), Kind::kIo);
  EXPECT_THAT(msg, HasSubstr("fsync failed"));
  EXPECT_GT(vfs_->faults(), faults);
  expect_intact(*store, 11);
  vfs_->clear();
  EXPECT_EQ(store->put_blocks(batch(12)).stored, 12u);
  expect_intact(*store, 23);
  store.reset();
  expect_intact(*open_sqlite_store(path()), 23);
}

TEST_F(FaultVfsTest, UnknownVfsIsInvalid) {
  SqliteStoreOptions o;
  o.vfs_name = "no-such-vfs";
  EXPECT_EQ(error_kind([&] { open_sqlite_store(path(), o); }), Kind::kInvalid);
  EXPECT_EQ(&register_fault_vfs("fault"), vfs_);  // registered once
}

}  // namespace
}  // namespace modalab::storage::test
