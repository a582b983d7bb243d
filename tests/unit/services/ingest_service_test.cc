// IngestService in this process, driven by a DDS peer in this process: the take -> check
// -> commit pipeline. A second SQLite connection holding the write lock stalls the store
// writer's commit (it waits in SQLite's busy handler) for as long as a test wants, which
// is how a slow fsync or a 24 MiB batch looks from the take thread. Every ack received is
// checked against the store at that moment: an ack never claims a block that is not
// committed.
#include "services/ingestd/ingest_service.h"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>

#include "services/common/dds.h"
#include "storage/fault_vfs.h"
#include "storage/sqlite_store.h"
#include "tests/support/ingest_peer.h"

namespace modalab::services {
namespace {
using namespace std::chrono_literals;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using modalab::testing::IngestPeer;

// Holds the store's write lock (BEGIN IMMEDIATE on a connection of its own) until release().
class WriteLock {
 public:
  explicit WriteLock(const std::string& file) {
    EXPECT_EQ(sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
    EXPECT_EQ(sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db_);
  }
  ~WriteLock() { release(); }
  void release() {
    if (!db_) return;
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    sqlite3_close(db_);
    db_ = nullptr;
  }

 private:
  sqlite3* db_ = nullptr;
};

class IngestPipeline : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("modalab-ingest-" + std::to_string(getpid()) + "-" + info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    // Integration tests use domains 60..159; these use 160..219, each its own partition.
    dds_ = {};
    dds_.domain = 160 + int(unsigned(getpid()) % 60);
    dds_.partition = "ut-" + std::to_string(getpid()) + "-" + info->name();
    peer_ = std::make_unique<IngestPeer>(dds_);
  }
  void TearDown() override {
    stop();
    peer_.reset();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }
  std::string store_file() const { return (dir_ / "lab.db").string(); }

  void start(IngestOptions o = {}) {
    o.store = store_file();
    ingest_participant_ = std::make_unique<Participant>(dds_);
    service_ = std::make_unique<IngestService>(*ingest_participant_, o);
    thread_ = std::thread([this] { service_->run(); });
    storage::SqliteStoreOptions ro;
    ro.read_only = true;
    check_store_ = storage::open_sqlite_store(store_file(), ro);
    ASSERT_TRUE(peer_->wait_matched()) << "the ingest never matched the samples topic";
  }
  void stop() {
    if (!service_) return;
    service_->stop();
    if (thread_.joinable()) thread_.join();
    service_.reset();
    ingest_participant_.reset();
  }
  json detail() const { return json::parse(service_->detail_json()); }

  void describe(const std::string& id, uint32_t channels) {
    peer_->describe(IngestPeer::spec(id, channels, "pipeline"));
    ack(id, [](auto& a) { return a.status() == msg::ACK_OK; });
  }
  void send(const std::string& run, uint64_t seq, uint32_t channels, float value = 1.f) {
    peer_->send(run, seq, channels, value);
  }
  // The first ack of `run` satisfying `pred` within `timeout`, or nullopt. Every ack
  // received on the way is checked against the committed store.
  std::optional<msg::IngestAck> ack(const std::string& run, const IngestPeer::AckPredicate& pred,
                                    std::chrono::milliseconds timeout = 20s) {
    return peer_->wait_ack(run, pred, timeout, [&](const msg::IngestAck& a) {
      ++acks_seen_;
      if (check_store_ && a.stored_through() >= 0) {
        const int64_t stored = check_store_->stored_through(run, "test");
        EXPECT_LE(a.stored_through(), stored) << "an ack claims block " << a.stored_through()
                                              << " but the store holds through " << stored;
      }
    });
  }
  int64_t stored_through(const std::string& run) {
    return check_store_->stored_through(run, "test");
  }

  std::filesystem::path dir_;
  DdsOptions dds_;
  std::unique_ptr<IngestPeer> peer_;
  std::unique_ptr<Participant> ingest_participant_;
  std::unique_ptr<IngestService> service_;
  std::unique_ptr<storage::Store> check_store_;
  std::thread thread_;
  int acks_seen_ = 0;
};

// Fails with a single take-and-commit thread: there the rejection waits for the commit.
TEST_F(IngestPipeline, BadBlocksAreAnsweredWhileACommitIsStalledAndAcksWaitForTheCommit) {
  start();
  describe("r1", 2);
  send("r1", 0, 2);
  ASSERT_TRUE(ack("r1", [](auto& a) { return a.stored_through() == 0; }));
  {
    WriteLock lock(store_file());
    send("r1", 1, 2);  // taken and handed to the writer, whose commit waits for the lock
    std::this_thread::sleep_for(300ms);
    send("r1", 2, 2, std::numeric_limits<float>::quiet_NaN());
    auto a = ack(
        "r1", [](auto& a) { return a.status() == msg::ACK_REJECTED; }, 2000ms);
    ASSERT_TRUE(a) << "no rejection while a commit is stalled: taking waits for the commit";
    EXPECT_EQ(a->rejected_sequence(), 2);
    EXPECT_NE(a->message().find("nan"), std::string::npos) << a->message();
    EXPECT_EQ(a->stored_through(), 0) << "block 1 is taken but not committed";
    EXPECT_EQ(stored_through("r1"), 0);
    EXPECT_EQ(detail()["blocks_taken"], 2);
  }
  // The commit goes through once the lock is gone; 2 is still the sticky rejection.
  auto a = ack("r1", [](auto& a) { return a.stored_through() == 1; });
  ASSERT_TRUE(a);
  EXPECT_EQ(a->status(), msg::ACK_REJECTED);
  send("r1", 2, 2);  // re-sent valid
  a = ack("r1", [](auto& a) { return a.stored_through() == 2; });
  ASSERT_TRUE(a);
  EXPECT_EQ(a->status(), msg::ACK_OK) << a->message();
  EXPECT_GT(acks_seen_, 0);
}

// While the writer cannot commit, the take thread stops taking once max_pending_bytes are
// handed over: memory stays bounded and DDS holds the rest.
TEST_F(IngestPipeline, TakingStopsWhenThePendingBytesAreFull) {
  IngestOptions o;
  o.batch_max_bytes = 64u << 10;
  o.max_pending_bytes = 160u << 10;  // two batches of 6 blocks of 12800 bytes
  start(o);
  describe("r2", 64);
  {
    WriteLock lock(store_file());
    for (uint64_t s = 0; s < 60; ++s) send("r2", s, 64);
    std::this_thread::sleep_for(1500ms);
    const json d = detail();
    // At most two batches of 6 blocks handed over (fewer if the first left early, alone).
    EXPECT_LE(d["blocks_taken"].get<uint64_t>(), 12u) << d.dump();
    EXPECT_GE(d["blocks_taken"].get<uint64_t>(), 2u) << d.dump();
    EXPECT_LE(d["pending_bytes"].get<uint64_t>(), o.max_pending_bytes) << d.dump();
    EXPECT_EQ(stored_through("r2"), -1);
  }
  auto a = ack("r2", [](auto& a) { return a.stored_through() == 59; });
  ASSERT_TRUE(a);
  EXPECT_EQ(a->status(), msg::ACK_OK);
  // The writer acknowledges, then frees the batch and its pending bytes.
  for (auto end = Clock::now() + 10s; Clock::now() < end && detail()["pending_bytes"] != 0;)
    std::this_thread::sleep_for(10ms);
  const json d = detail();
  EXPECT_LE(d["max_pending_bytes"].get<uint64_t>(), o.max_pending_bytes) << d.dump();
  EXPECT_EQ(d["blocks_stored"], 60);
  EXPECT_EQ(d["pending_bytes"], 0);
}

// A failing disk in the middle of the stream: STORE_ERROR for the batches it hits, later
// batches still tried, nothing acknowledged that is not stored, and the re-sent blocks
// close the gap once the disk is back.
TEST_F(IngestPipeline, StoreErrorsMidStreamAreReportedAndNothingAcknowledgedIsLost) {
  storage::FaultVfs& vfs = storage::register_fault_vfs("ingest-pipeline-fault");
  vfs.clear();
  IngestOptions o;
  o.vfs_name = vfs.name();
  start(o);
  describe("r3", 4);
  for (uint64_t s = 0; s < 10; ++s) send("r3", s, 4);
  ASSERT_TRUE(ack("r3", [](auto& a) { return a.stored_through() == 9; }));
  vfs.fail_all_writes(true);
  for (uint64_t s = 10; s < 20; ++s) send("r3", s, 4);
  auto a = ack("r3", [](auto& a) { return a.status() == msg::ACK_STORE_ERROR; });
  ASSERT_TRUE(a);
  EXPECT_NE(a->message().find("nothing of this batch was stored"), std::string::npos)
      << a->message();
  EXPECT_EQ(a->stored_through(), 9);
  // Let every block of 10..19 reach its (failing) commit before the disk heals.
  for (auto end = Clock::now() + 10s; Clock::now() < end && detail()["blocks_taken"] != 20;)
    std::this_thread::sleep_for(20ms);
  for (auto end = Clock::now() + 10s; Clock::now() < end && detail()["pending_bytes"] != 0;)
    std::this_thread::sleep_for(20ms);
  EXPECT_EQ(detail()["blocks_taken"], 20);
  EXPECT_EQ(stored_through("r3"), 9);
  EXPECT_GE(detail()["store_errors"].get<uint64_t>(), 1u);
  vfs.clear();
  for (uint64_t s = 10; s < 20; ++s) send("r3", s, 4);  // what the client does
  a = ack("r3", [](auto& a) { return a.stored_through() == 19; });
  ASSERT_TRUE(a);
  EXPECT_EQ(a->status(), msg::ACK_OK) << a->message();
  EXPECT_TRUE(check_store_->gaps("r3", "test").empty());
}

// A run described while a commit holds the write lock longer than busy_timeout is not
// refused (it is nobody's fault): it is registered once the lock is free.
TEST_F(IngestPipeline, ARunDescribedDuringALongCommitIsRegisteredAfterIt) {
  IngestOptions o;
  o.busy_timeout_ms = 200;
  start(o);
  describe("r5", 2);
  {
    WriteLock lock(store_file());
    peer_->describe(IngestPeer::spec("r6", 1, "pipeline"));
    auto refused = ack(
        "r6", [](auto& a) { return a.status() != msg::ACK_OK; }, 1500ms);
    EXPECT_FALSE(refused) << "refused while the store was busy: " << refused->message();
    EXPECT_FALSE(check_store_->find_run("r6"));
  }
  auto a = ack("r6", [](auto& a) { return a.status() == msg::ACK_OK; });
  ASSERT_TRUE(a) << "the run was never registered after the lock was released";
  EXPECT_EQ(a->message(), "run registered");
  ASSERT_TRUE(check_store_->find_run("r6"));
  send("r6", 0, 1);
  ASSERT_TRUE(ack("r6", [](auto& a) { return a.stored_through() == 0; }));
}

// Stopping while a commit is stalled: run() returns after committing what was handed
// over, and every block it took is then stored (none half-acknowledged).
TEST_F(IngestPipeline, StopCommitsWhatWasHandedOver) {
  start();
  describe("r4", 2);
  auto lock = std::make_unique<WriteLock>(store_file());
  for (uint64_t s = 0; s < 5; ++s) send("r4", s, 2);
  std::this_thread::sleep_for(500ms);
  service_->stop();
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(stored_through("r4"), -1);
  lock.reset();
  thread_.join();
  const uint64_t taken = detail()["blocks_taken"].get<uint64_t>();
  EXPECT_EQ(taken, 5u);
  EXPECT_EQ(detail()["blocks_stored"].get<uint64_t>(), taken);
  EXPECT_EQ(stored_through("r4"), int64_t(taken) - 1);
  ASSERT_TRUE(ack("r4", [&](auto& a) { return a.stored_through() == int64_t(taken) - 1; }));
}

// Issue 15: a RunSpec declaring more channels than core/data/limits.h allows is refused
// as soon as it arrives (not kept waiting for 10^9 ChannelSpecs), naming the limit, and
// the service goes on storing a good run.
TEST_F(IngestPipeline, ARunDeclaringMoreChannelsThanTheLimitIsRefusedOnArrival) {
  start();
  msg::RunSpec m = services::to_msg(IngestPeer::spec("wide1", 2, "pipeline"));
  m.channel_count(1000000000);
  peer_->describe_raw(m);
  auto a = ack(
      "wide1", [](auto& a) { return a.status() == msg::ACK_REJECTED; }, 10000ms);
  ASSERT_TRUE(a) << "no refusal of a run of 10^9 channels";
  EXPECT_NE(a->message().find("channel_count is 1000000000, more than the limit of 16384"),
            std::string::npos)
      << a->message();
  describe("good1", 2);
  send("good1", 0, 2);
  EXPECT_TRUE(ack("good1", [](auto& a) { return a.stored_through() == 0; }));
}

}  // namespace
}  // namespace modalab::services
