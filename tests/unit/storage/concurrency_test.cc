// One writer and readers side by side (WAL), and a writer killed with SIGKILL mid-write.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <random>
#include <thread>

#include "storage/sqlite_store.h"
#include "storage_test_util.h"

namespace modalab::storage::test {
namespace {

using core::data::RunSpec;
using core::data::SampleBlock;

class ConcurrencyTest : public TempDirTest {};

TEST_F(ConcurrencyTest, ReadersReadChannelsWhileTheWriterAppends) {
  constexpr uint32_t kChannels = 16;
  constexpr uint32_t kSamples = 1024;
  constexpr int kBatches = 60;
  constexpr int kPerBatch = 5;
  const RunSpec run = make_run("r1", kChannels);
  open_sqlite_store(path())->put_run(run);

  std::atomic<bool> done{false};
  std::atomic<int> writer_errors{0};
  std::thread writer([&] {
    try {
      auto store = open_sqlite_store(path());
      for (int k = 0; k < kBatches; ++k)
        store->put_blocks(make_blocks(run, uint64_t(k) * kPerBatch, kPerBatch, kSamples));
    } catch (const std::exception& e) {
      ADD_FAILURE() << "writer: " << e.what();
      ++writer_errors;
    }
    done = true;
  });

  auto reader = [&](bool read_only, uint32_t channel, int* reads, int64_t* seen) {
    try {
      SqliteStoreOptions o;
      o.read_only = read_only;
      auto store = open_sqlite_store(path(), o);
      int64_t last = -1;
      for (;;) {
        const bool finished = done.load();
        const int64_t through = store->stored_through("r1", "acq-1");
        EXPECT_GE(through, last) << "stored_through went backwards";
        last = through;
        if (through >= 0) {
          const uint64_t n = uint64_t(through + 1) * kSamples;
          std::vector<float> v = store->read_channel("r1", channel, 0, n);
          EXPECT_EQ(v.size(), n);
          for (size_t i = 0; i < v.size(); ++i)
            if (v[i] != sample_value(channel, i)) {
              ADD_FAILURE() << "channel " << channel << " sample " << i << " is " << v[i];
              return;
            }
          EXPECT_GE(store->find_run("r1")->samples, n);
          ++*reads;
        }
        if (finished) break;
      }
      *seen = last;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "reader: " << e.what();
    }
  };
  int reads_a = 0, reads_b = 0;
  int64_t seen_a = -1, seen_b = -1;
  std::thread ra(reader, true, 3u, &reads_a, &seen_a);
  std::thread rb(reader, false, kChannels - 1, &reads_b, &seen_b);
  writer.join();
  ra.join();
  rb.join();
  EXPECT_EQ(writer_errors.load(), 0);
  EXPECT_GT(reads_a, 0);
  EXPECT_GT(reads_b, 0);
  // The last read (after the writer finished) sees everything.
  EXPECT_EQ(seen_a, kBatches * kPerBatch - 1);
  EXPECT_EQ(seen_b, kBatches * kPerBatch - 1);
}

// The child stores batches of kPerBatch blocks starting at `first_sequence` and writes the
// last sequence of every batch put_blocks returned for to `fd`. It never returns.
[[noreturn]] void child_writer(const std::filesystem::path& file, const RunSpec& run,
                               uint64_t first_sequence, uint32_t per_batch, uint32_t samples,
                               bool fsync, int fd) {
  try {
    SqliteStoreOptions o;
    o.fsync_every_commit = fsync;
    auto store = open_sqlite_store(file, o);
    for (uint64_t seq = first_sequence;; seq += per_batch) {
      store->put_blocks(make_blocks(run, seq, per_batch, samples));
      const uint64_t last = seq + per_batch - 1;
      if (write(fd, &last, sizeof last) != sizeof last) _exit(3);
    }
  } catch (...) {
    _exit(2);
  }
}

TEST_F(ConcurrencyTest, SigkillMidWriteLosesNothingThatWasAcknowledged) {
  constexpr uint32_t kChannels = 16;
  constexpr uint32_t kSamples = 2048;  // 128 KiB per block
  constexpr uint32_t kPerBatch = 6;
  const RunSpec run = make_run("r1", kChannels);
  open_sqlite_store(path())->put_run(run);

  std::mt19937 rng(12345);
  int64_t acknowledged = -1;  // highest sequence a put_blocks returned for, over all rounds
  for (int round = 0; round < 6; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    int64_t start;
    {
      auto store = open_sqlite_store(path());
      start = store->stored_through("r1", "acq-1") + 1;
    }
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      child_writer(path(), run, uint64_t(start), kPerBatch, kSamples, round % 2 == 0, fds[1]);
    }
    close(fds[1]);
    const int wanted = 2 + int(rng() % 4);  // acknowledged batches before the kill
    int got = 0;
    uint64_t last = 0;
    while (got < wanted && read(fds[0], &last, sizeof last) == sizeof last) {
      acknowledged = std::max(acknowledged, int64_t(last));
      ++got;
    }
    ASSERT_EQ(got, wanted) << "the child died early";
    // Land the kill somewhere inside the next batch.
    std::this_thread::sleep_for(std::chrono::microseconds(rng() % 20000));
    ASSERT_EQ(kill(pid, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    // Reports written before the kill landed.
    while (read(fds[0], &last, sizeof last) == sizeof last)
      acknowledged = std::max(acknowledged, int64_t(last));
    close(fds[0]);
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
        << "child exited with status " << status;

    auto store = open_sqlite_store(path());
    const int64_t through = store->stored_through("r1", "acq-1");
    EXPECT_GE(through, acknowledged);
    EXPECT_EQ((through + 1) % kPerBatch, 0) << "a batch was stored in part";
    EXPECT_TRUE(store->gaps("r1", "acq-1").empty());
    auto stored = store->find_run("r1");
    ASSERT_TRUE(stored.has_value());
    EXPECT_EQ(stored->blocks, uint64_t(through + 1));
    EXPECT_EQ(stored->samples, uint64_t(through + 1) * kSamples);
    // Every block reads back with a good CRC and the right samples.
    auto blocks = store->read_blocks("r1", 0, uint64_t(through + 1) * kSamples);
    ASSERT_EQ(blocks.size(), size_t(through + 1));
    for (const SampleBlock& b : blocks) {
      ASSERT_EQ(b.samples.size(), size_t(kChannels) * kSamples);
      for (uint32_t c = 0; c < kChannels; c += 5)
        ASSERT_EQ(b.at(c, kSamples - 1), sample_value(c, b.first_sample + kSamples - 1))
            << "block " << b.sequence;
    }
  }
  EXPECT_GT(acknowledged, 0);
}

// Services started together (modalab up, the demo, the integration tests) open one new
// store file at the same moment: one creates the schema and switches the file to WAL while
// the others read its header. SQLite answers some of those lock conflicts with SQLITE_BUSY
// at once, without waiting in the busy handler (where waiting could deadlock), so opening
// must retry instead of failing with "the store is locked".
TEST_F(ConcurrencyTest, ProcessesOpeningANewStoreTogetherAllSucceed) {
  constexpr int kRounds = 12;
  constexpr int kProcesses = 6;
  for (int round = 0; round < kRounds; ++round) {
    const std::filesystem::path file = path("new-" + std::to_string(round) + ".db");
    int go[2];
    ASSERT_EQ(pipe(go), 0);
    std::vector<pid_t> children;
    for (int k = 0; k < kProcesses; ++k) {
      const pid_t pid = fork();
      ASSERT_GE(pid, 0);
      if (pid == 0) {
        close(go[1]);
        char c;
        (void)!read(go[0], &c, 1);  // all start together once the pipe closes
        try {
          SqliteStoreOptions o;
          o.read_only = (k % 3 == 2);  // readers too (they wait for the file to exist)
          if (o.read_only) {
            for (int i = 0; i < 200 && !std::filesystem::exists(file); ++i) usleep(1000);
          }
          auto store = open_sqlite_store(file, o);
          store->list_runs();
          _exit(0);
        } catch (const std::exception& e) {
          fprintf(stderr, "process %d: %s\n", k, e.what());
          _exit(1);
        }
      }
      children.push_back(pid);
    }
    close(go[0]);
    close(go[1]);
    for (pid_t pid : children) {
      int status = 0;
      ASSERT_EQ(waitpid(pid, &status, 0), pid);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0)
          << "round " << round << ": a process failed to open the new store (stderr above)";
    }
  }
}

}  // namespace
}  // namespace modalab::storage::test
