// The data path as separate processes on loopback (DESIGN.md "The data path"):
// modalab-acquire -> modalab-ingestd -> store -> modalab export, with crashes.
#include <signal.h>
#include <sqlite3.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "core/io/time_history.h"
#include "idl/modalabPubSubTypes.h"
#include "lab_fixture.h"
#include "scratch_filesystem.h"
#include "services/common/dds.h"
#include "storage/sqlite_store.h"

namespace modalab::testing {
namespace {
using core::data::ChannelKind;
using nlohmann::json;
using namespace std::chrono_literals;

// A multi-channel test as a lab records it: a force and accelerations at nodes with
// directions, values spanning float32's range of magnitudes.
core::io::TimeHistory make_test(double fs, double seconds, uint64_t seed) {
  core::io::TimeHistory th;
  struct Ch {
    const char* name;
    ChannelKind kind;
    int node, dir;
    const char* unit;
    double sens;
  };
  const Ch chans[] = {{"hammer", ChannelKind::kForce, 1, 3, "N", 2.25},
                      {"n1+Z", ChannelKind::kAcceleration, 1, 3, "m/s^2", 10.2},
                      {"n2-Y", ChannelKind::kAcceleration, 2, -2, "m/s^2", 9.87},
                      {"n3+X", ChannelKind::kAcceleration, 3, 1, "m/s^2", 10.01},
                      {"n4+RZ", ChannelKind::kVelocity, 4, 6, "rad/s", 1},
                      {"n5 disp", ChannelKind::kDisplacement, 5, 3, "m", 0.5}};
  const size_t n = size_t(fs * seconds);
  std::mt19937 rng{uint32_t(seed)};
  std::normal_distribution<float> g;
  for (uint32_t i = 0; i < std::size(chans); ++i) {
    core::data::ChannelSpec c;
    c.index = i;
    c.name = chans[i].name;
    c.kind = chans[i].kind;
    c.node = chans[i].node;
    c.direction = chans[i].dir;
    c.unit = chans[i].unit;
    c.sensitivity = chans[i].sens;
    c.sample_rate_hz = fs;
    th.spec.channels.push_back(c);
    std::vector<float> v(n);
    const float scale = std::pow(10.0f, float(int(i) - 3) * 3.0f);  // 1e-9 .. 1e6
    for (auto& x : v) x = g(rng) * scale;
    th.samples.push_back(std::move(v));
  }
  th.samples[1][0] = 1e-40f;  // a denormal
  th.samples[2][1] = -0.0f;
  return th;
}

void expect_identical(const core::io::TimeHistory& in, const core::io::TimeHistory& out,
                      const std::string& what) {
  ASSERT_EQ(out.spec.channels.size(), in.spec.channels.size()) << what;
  for (size_t c = 0; c < in.spec.channels.size(); ++c) {
    const auto &a = in.spec.channels[c], &b = out.spec.channels[c];
    EXPECT_EQ(b.index, a.index) << what;
    EXPECT_EQ(b.name, a.name) << what;
    EXPECT_EQ(b.kind, a.kind) << what << " channel " << c;
    EXPECT_EQ(b.node, a.node) << what;
    EXPECT_EQ(b.direction, a.direction) << what;
    EXPECT_EQ(b.unit, a.unit) << what;
    EXPECT_EQ(b.sensitivity, a.sensitivity) << what;
    EXPECT_EQ(b.sample_rate_hz, a.sample_rate_hz) << what;
    EXPECT_EQ(b.counts_per_rev, a.counts_per_rev) << what;
    ASSERT_EQ(out.samples[c].size(), in.samples[c].size()) << what << " channel " << c;
    ASSERT_EQ(std::memcmp(out.samples[c].data(), in.samples[c].data(), in.samples[c].size() * 4), 0)
        << what << ": channel " << c << " differs";
  }
}

class DataPath : public Lab {
 protected:
  core::io::TimeHistory export_run(const std::string& id, const std::string& format,
                                   bool from_store = false) {
    const std::string file = path(id + (from_store ? "-store." : ".") + format);
    std::vector<std::string> a = dds();
    a.insert(a.end(), {"export", id, "--format", format, "-o", file});
    if (from_store) a.insert(a.end(), {"--store", store()});
    EXPECT_EQ(run("modalab", a), 0) << "export " << id << " " << format;
    return format == "csv" ? core::io::read_csv_time_history(file)
                           : core::io::read_uff_time_history(file);
  }
  // Writes `in` as a binary UFF and starts modalab-acquire streaming it in real time as
  // run `id`, with `extra` arguments and its output in `log`.
  services::ChildProcess stream_in_real_time(const core::io::TimeHistory& in, const std::string& id,
                                             const std::vector<std::string>& extra = {},
                                             const std::string& log = "acquire.log") {
    const std::string file = path(id + "-input.uff");
    core::io::write_uff_time_history(file, in, true);
    auto a = dds();
    a.insert(a.end(), {"replay", file, "--run", id, "--realtime"});
    a.insert(a.end(), extra.begin(), extra.end());
    return services::ChildProcess(bin("modalab-acquire"), a, path(log));
  }
  void check_store(const std::string& id, uint64_t blocks, uint64_t samples) {
    storage::SqliteStoreOptions o;
    o.read_only = true;
    auto s = storage::open_sqlite_store(store(), o);
    auto r = s->find_run(id);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->blocks, blocks) << "no block lost, none stored twice";
    EXPECT_EQ(r->samples, samples);
    for (const auto& src : s->sources(id)) {
      EXPECT_EQ(s->stored_through(id, src), int64_t(blocks) - 1);
      EXPECT_TRUE(s->gaps(id, src).empty());
    }
  }
};

TEST_F(DataPath, ReplayOfUffFilesExportsIdentically) {
  // ASCII 58 at 2048 Hz and binary 58b at 51.2 kHz (dx = 1/51200 must stay 51200 Hz).
  for (auto [fs, binary] : {std::pair{2048.0, false}, std::pair{51200.0, true}}) {
    const std::string id = binary ? "uff58b" : "uff58";
    core::io::TimeHistory in = make_test(fs, binary ? 0.5 : 3.0, binary ? 7 : 3);
    const std::string file = path(id + "-input.uff");
    core::io::write_uff_time_history(file, in, binary);
    if (!ingest_) start_ingest();
    std::string out;
    auto a = dds();
    a.insert(a.end(), {"replay", file, "--run", id, "--quiet", "--json"});
    ASSERT_EQ(run("modalab-acquire", a, &out), 0) << out;
    const json summary = json::parse(last_json_line(out));
    const uint64_t per_block = uint64_t(std::lround(fs * 0.05));
    const uint64_t n = in.samples[0].size();
    const uint64_t blocks = (n + per_block - 1) / per_block;
    EXPECT_EQ(summary["stored_through"].get<int64_t>(), int64_t(blocks) - 1);
    expect_identical(in, export_run(id, "uff58"), id + " exported as uff58 over DDS");
    expect_identical(in, export_run(id, "uff58b"), id + " exported as uff58b over DDS");
    expect_identical(in, export_run(id, "csv"), id + " exported as csv over DDS");
    expect_identical(in, export_run(id, "uff58", true), id + " exported from the store file");
    check_store(id, blocks, n);
  }
}

TEST_F(DataPath, KillingIngestMidStreamLosesAndDuplicatesNothing) {
  core::io::TimeHistory in = make_test(2048, 8.0, 11);
  start_ingest("ingestd-1.log");
  auto acquire = stream_in_real_time(in, "crash1", {"--json"});
  std::this_thread::sleep_for(3s);
  ASSERT_TRUE(acquire.running()) << log_text("acquire.log");
  kill_ingest();  // kill -9 in the middle of the stream
  std::this_thread::sleep_for(1500ms);
  start_ingest("ingestd-2.log");
  auto st = acquire.wait(90s);
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  const json summary = json::parse(last_json_line(log_text("acquire.log")));
  EXPECT_GT(summary["blocks_sent"].get<uint64_t>(), 0u);
  // The first ingest stored part of the run and died; the second resumed after it.
  const std::string log2 = log_text("ingestd-2.log");
  EXPECT_NE(log2.find("run crash1"), std::string::npos) << log2;
  EXPECT_NE(log2.find("resuming after block"), std::string::npos) << log2;
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("crash1", blocks, in.samples[0].size());
  expect_identical(in, export_run("crash1", "uff58b"), "export after kill -9 of ingestd");
}

// Issue 15's fault matrix: ingestd stopped (SIGSTOP) for 30 s under a real-time stream.
// The acquisition fills its window, waits (back-pressure: it neither drops nor gives up
// within its --timeout), and once ingestd continues everything is stored once, in order,
// bit-exact.
TEST_F(DataPath, IngestStoppedThirtySecondsUnderAStreamLosesNothing) {
  core::io::TimeHistory in = make_test(2048, 20.0, 17);
  start_ingest("ingestd.log");
  auto acquire = stream_in_real_time(in, "stopped1", {"--timeout", "60", "--json"});
  std::this_thread::sleep_for(3s);
  ASSERT_TRUE(acquire.running()) << log_text("acquire.log");
  ingest_->signal(SIGSTOP);
  std::this_thread::sleep_for(30s);
  EXPECT_TRUE(acquire.running()) << "the acquisition gave up while ingestd was stopped: "
                                 << log_text("acquire.log");
  ingest_->signal(SIGCONT);
  auto st = acquire.wait(90s);
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  const json summary = json::parse(last_json_line(log_text("acquire.log")));
  EXPECT_TRUE(summary["window_full"].get<bool>())
      << "the stop did not reach back to the acquisition";
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("stopped1", blocks, in.samples[0].size());
  expect_identical(in, export_run("stopped1", "uff58b"), "export after ingestd was stopped 30 s");
}

// Issue 15's fault matrix: a rogue participant floods malformed blocks (unknown runs,
// the good run's id with the wrong channel count, NaN samples, values that disagree with
// the declared counts, a declared count beyond the limit) as fast as its writer takes
// them, aiming at 10 000 a second, while a good run streams in real time. The good run is
// stored whole and bit-exact, nothing of the rogue's is stored, and ingestd keeps
// answering requests meanwhile.
TEST_F(DataPath, ARogueFloodOfMalformedBlocksNeitherSpoilsAGoodRunNorSilencesIngest) {
  core::io::TimeHistory in = make_test(2048, 8.0, 23);
  start_ingest("ingestd.log");
  services::DdsOptions o;
  o.domain = domain_;
  o.partition = partition_;
  services::Participant rogue(o);
  auto* writer = rogue.writer(rogue.topic<msg::SampleBlockPubSubType>(services::kSamplesTopic),
                              "samples_writer");
  std::atomic<bool> flooding{true};
  std::atomic<uint64_t> sent{0};
  std::jthread flood([&] {
    msg::SampleBlock b;
    b.source("rogue");
    b.sample_rate_hz(2048);
    const auto start = std::chrono::steady_clock::now();
    for (uint64_t k = 0; flooding; ++k) {
      const int kind = int(k % 5);
      b.run_id(kind == 0 ? "rogue-" + std::to_string(k % 1000) : "flood1");
      b.sequence_number(k);
      b.channel_count(kind == 1 ? 7 : uint32_t(in.samples.size()));
      b.sample_count(kind == 4 ? 0x7fffffffu : 8);
      b.samples().assign(size_t(in.samples.size()) * 8 + (kind == 3 ? 1 : 0),
                         kind == 2 ? NAN : 0.25f);
      if (writer->write(&b)) ++sent;
      // Paced to at most 10 000 a second.
      std::this_thread::sleep_until(start + std::chrono::microseconds(100 * (k + 1)));
    }
  });
  auto acquire = stream_in_real_time(in, "flood1", {"--source", "stand-pc", "--json"});
  std::this_thread::sleep_for(3s);
  // Meanwhile ingestd answers a request.
  std::string out;
  auto r = dds();
  r.insert(r.end(), {"runs", "--timeout", "20"});
  EXPECT_EQ(run("modalab", r, &out), 0) << out;
  struct StopFlood {  // also when an assertion below returns early
    std::atomic<bool>& flag;
    std::jthread& thread;
    ~StopFlood() {
      flag = false;
      if (thread.joinable()) thread.join();
    }
  } stop_flood{flooding, flood};
  auto st = acquire.wait(90s);
  flooding = false;
  flood.join();
  rogue.remove(writer);
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  std::cerr << "rogue blocks written during the run: " << sent << "\n";
  EXPECT_GT(sent.load(), 8000u) << "the flood did not reach 1000 blocks a second";
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("flood1", blocks, in.samples[0].size());
  expect_identical(in, export_run("flood1", "uff58b"), "export after the flood");
  // Only the good run, and only the good source in it.
  storage::SqliteStoreOptions so;
  so.read_only = true;
  auto store = storage::open_sqlite_store(this->store(), so);
  EXPECT_EQ(store->sources("flood1"), std::vector<std::string>{"stand-pc"});
  EXPECT_FALSE(store->find_run("rogue-0"));
  // The rejections were counted, and logged in a few lines rather than one per block.
  const std::string log = log_text("ingestd.log");
  EXPECT_NE(log.find("rejected block"), std::string::npos) << log.substr(0, 2000);
  EXPECT_LT(log.size(), 200000u) << "ingestd logged every rejected block";
}

// Issue 15's fault matrix: the disk fills under a live real-time ingest (a real tmpfs,
// filled to its last byte). ingestd says so, stores nothing of the failing batches and
// keeps answering requests; the acquisition keeps its blocks and re-sends them; once
// space returns both go on by themselves and the run is stored once, whole, bit-exact.
TEST_F(DataPath, ADiskThatFillsUnderALiveIngestLosesNothingAndBothResume) {
  auto disk = ScratchFilesystem::tmpfs(dir_ / "disk", 128);
  store_file_ = disk.dir() / "lab.db";
  core::io::TimeHistory in = make_test(2048, 16.0, 29);
  start_ingest("ingestd.log");
  auto acquire = stream_in_real_time(in, "full1", {"--timeout", "60", "--json"});
  std::this_thread::sleep_for(3s);
  ASSERT_TRUE(acquire.running()) << log_text("acquire.log");
  disk.fill();
  ASSERT_LT(disk.free_bytes(), 4096u);
  ASSERT_TRUE(log_shows("ingestd.log", "disk full while", 20s)) << log_text("ingestd.log");
  ASSERT_TRUE(log_shows("acquire.log", "ingest could not store", 10s)) << log_text("acquire.log");
  // Full for 8 s more: the acquisition waits, ingestd answers, and says so in few lines.
  std::string out;
  auto r = dds();
  r.insert(r.end(), {"runs", "--json", "--timeout", "20"});
  EXPECT_EQ(run("modalab", r, &out), 0) << out;
  EXPECT_NE(out.find("\"full1\""), std::string::npos) << out;
  std::this_thread::sleep_for(8s);
  EXPECT_TRUE(acquire.running()) << "the acquisition gave up on a full disk: "
                                 << log_text("acquire.log");
  disk.unfill();
  auto st = acquire.wait(90s);
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  const std::string log = log_text("ingestd.log");
  EXPECT_NE(log.find("store writes again after"), std::string::npos) << log;
  size_t lines = 0;
  for (const char* what : {"] store: ", "store still failing"})
    for (size_t at = 0; (at = log.find(what, at)) != std::string::npos; ++at) ++lines;
  EXPECT_GE(lines, 1u) << log;
  EXPECT_LE(lines, 4u) << "a failing store is logged once and every 10 s, not per batch: " << log;
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("full1", blocks, in.samples[0].size());
  expect_identical(in, export_run("full1", "uff58b"), "export after the disk was full");
}

// Issue 15's fault matrix: the store's file system turns read-only live (ext4 on a loop
// device, mounted errors=remount-ro, as after a disk error). ingestd says it cannot write
// and keeps serving what is stored; the acquisition keeps its blocks. The operator stops
// ingestd, checks the file system and mounts it again; the restarted ingestd resumes the
// run where its store stands, and nothing stored before is lost.
TEST_F(DataPath, AStoreTurnedReadOnlyLiveKeepsWhatIsStoredAndTheRunResumesAfterRepair) {
  auto disk = ScratchFilesystem::ext4(dir_ / "disk.img", dir_ / "disk", 256);
  store_file_ = disk.dir() / "lab.db";
  core::io::TimeHistory before = make_test(2048, 2.0, 31), in = make_test(2048, 16.0, 37);
  core::io::write_uff_time_history(path("before.uff"), before, true);
  start_ingest("ingestd-1.log");
  auto b = dds();
  b.insert(b.end(), {"replay", path("before.uff"), "--run", "before1", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", b), 0);
  auto acquire = stream_in_real_time(in, "ro1", {"--timeout", "60", "--json"});
  std::this_thread::sleep_for(3s);
  ASSERT_TRUE(acquire.running()) << log_text("acquire.log");
  disk.fail_read_only();
  ASSERT_TRUE(log_shows("ingestd-1.log", "the file system is read-only", 20s))
      << log_text("ingestd-1.log");
  ASSERT_TRUE(log_shows("acquire.log", "ingest could not store", 10s)) << log_text("acquire.log");
  // What is stored is still served, bit-exact, from the read-only file system.
  expect_identical(before, export_run("before1", "uff58b"), "export from a read-only store");
  std::this_thread::sleep_for(3s);
  EXPECT_TRUE(acquire.running()) << log_text("acquire.log");
  // The operator's repair; the acquisition waits meanwhile (its --timeout is 60 s).
  EXPECT_EQ(stop_ingest(), 0) << log_text("ingestd-1.log");
  disk.repair();
  start_ingest("ingestd-2.log");
  auto st = acquire.wait(90s);
  ASSERT_TRUE(st) << log_text("acquire.log");
  ASSERT_EQ(*st, 0) << log_text("acquire.log");
  EXPECT_NE(log_text("ingestd-2.log").find("resuming after block"), std::string::npos)
      << log_text("ingestd-2.log");
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("ro1", blocks, in.samples[0].size());
  check_store("before1", (before.samples[0].size() + 101) / 102, before.samples[0].size());
  expect_identical(in, export_run("ro1", "uff58b"),
                   "export after the read-only store was repaired");
  expect_identical(before, export_run("before1", "uff58b"), "the earlier run after the repair");
}

// Issue 15's fault matrix: the write-ahead log damaged in the middle after a crash (kill
// -9 of ingestd mid-stream, then one byte of a WAL frame three quarters in flipped). The
// restarted ingestd refuses the store, saying what is wrong and what to run; `modalab
// store check` names what is lost, `modalab store recover` copies what is intact into a
// new store, and ingestd on that store takes the run again from the acquisition client,
// which resumes where the recovered store stands: the run ends up whole and bit-exact.
TEST_F(DataPath, ADamagedWalIsRefusedAtOpenAndTheRecoveredStoreTakesTheRunAgain) {
  core::io::TimeHistory before = make_test(2048, 2.0, 41), in = make_test(2048, 8.0, 43);
  core::io::write_uff_time_history(path("before.uff"), before, true);
  core::io::write_uff_time_history(path("input.uff"), in, true);
  start_ingest("ingestd-1.log");
  auto b = dds();
  b.insert(b.end(), {"replay", path("before.uff"), "--run", "before1", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", b), 0);
  auto a = dds();
  a.insert(a.end(),
           {"replay", path("input.uff"), "--run", "wal1", "--realtime", "--source", "stand-pc"});
  {
    // A reader holding one snapshot all along (an export or an analysis reading while the
    // stand records): no checkpoint passes it, so the WAL keeps every frame of the stream
    // (without it ingestd's checkpointer keeps the WAL a commit or two long).
    sqlite3* reader = nullptr;
    ASSERT_EQ(sqlite3_open_v2(store().c_str(), &reader, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(reader, "BEGIN; SELECT count(*) FROM runs;", nullptr, nullptr, nullptr),
              SQLITE_OK);
    services::ChildProcess acquire(bin("modalab-acquire"), a, path("acquire-1.log"));
    std::this_thread::sleep_for(4s);
    kill_ingest();
    acquire.signal(SIGKILL);
    acquire.wait(10s);
    sqlite3_close(reader);  // read-only: closing it checkpoints nothing
  }
  // Flip one byte of the page image in a frame three quarters into the WAL.
  const std::string wal = store() + "-wal";
  std::vector<char> bytes;
  {
    std::ifstream f(wal, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  ASSERT_GT(bytes.size(), 32u);
  const uint32_t page = uint32_t(uint8_t(bytes[8])) << 24 | uint32_t(uint8_t(bytes[9])) << 16 |
                        uint32_t(uint8_t(bytes[10])) << 8 | uint8_t(bytes[11]);
  const size_t frames = (bytes.size() - 32) / (24 + page);
  ASSERT_GE(frames, 8u) << "the crash left too little in the WAL";
  bytes[32 + frames * 3 / 4 * (24 + page) + 24 + 777] ^= 0x40;
  std::ofstream(wal, std::ios::binary | std::ios::trunc)
      .write(bytes.data(), std::streamsize(bytes.size()));

  // ingestd refuses the store and says what to do.
  start_ingest("ingestd-2.log");
  auto refused = ingest_->wait(20s);
  ASSERT_TRUE(refused) << "ingestd opened a store whose WAL lost commits";
  EXPECT_EQ(*refused, 3);
  ingest_.reset();
  const std::string log2 = log_text("ingestd-2.log");
  EXPECT_NE(log2.find("lab.db-wal: frame " + std::to_string(frames * 3 / 4) + " of " +
                      std::to_string(frames) + " is damaged"),
            std::string::npos)
      << log2;
  EXPECT_NE(log2.find("modalab store recover"), std::string::npos) << log2;

  // check: exit 4, the table and the JSON say what is lost; the files stay as they are.
  std::string out;
  EXPECT_EQ(run("modalab", {"store", "check", store()}, &out), 4) << out;
  EXPECT_NE(out.find("DAMAGED"), std::string::npos) << out;
  EXPECT_NE(out.find("LOST COMMITS"), std::string::npos) << out;
  EXPECT_EQ(run("modalab", {"store", "check", store(), "--json"}, &out), 4) << out;
  const json report = json::parse(out.substr(out.find('{'), out.rfind('}') + 1 - out.find('{')));
  EXPECT_FALSE(report["intact"].get<bool>());
  EXPECT_GT(report["wal"]["commits_lost"].get<uint64_t>(), 0u);
  for (const auto& r : report["runs"]) {
    if (r["run_id"] == "before1") {
      EXPECT_TRUE(r["whole"].get<bool>()) << r.dump();
    }
  }
  {
    std::ifstream f(wal, std::ios::binary);
    EXPECT_EQ(std::vector<char>(std::istreambuf_iterator<char>(f), {}), bytes)
        << "check changed the WAL";
  }

  // recover into a new store: exit 4 (something was lost), everything intact in it.
  const std::string recovered = path("recovered.db");
  EXPECT_EQ(run("modalab", {"store", "recover", store(), "-o", recovered}, &out), 4) << out;
  EXPECT_NE(out.find("a new store with everything intact"), std::string::npos) << out;
  EXPECT_EQ(run("modalab", {"store", "recover", store(), "-o", recovered}, &out), 3)
      << "overwrote a store: " << out;
  uint64_t kept = 0;
  {
    storage::SqliteStoreOptions o;
    o.read_only = true;
    auto s = storage::open_sqlite_store(recovered, o);
    kept = s->find_run("wal1")->samples;
    ASSERT_GT(kept, 0u);
    ASSERT_LT(kept, in.samples[0].size());
    for (uint32_t c = 0; c < in.samples.size(); ++c) {
      const auto got = s->read_channel("wal1", c, 0, kept);
      ASSERT_EQ(std::memcmp(got.data(), in.samples[c].data(), kept * 4), 0) << "channel " << c;
    }
  }
  // The operator puts the recovered store in place; the acquisition resumes into it.
  for (const char* tail : {"", "-wal", "-shm"}) std::filesystem::remove(store() + tail);
  std::filesystem::rename(recovered, store());
  start_ingest("ingestd-3.log");
  a.push_back("--json");
  ASSERT_EQ(run("modalab-acquire", a, &out), 0) << out;
  EXPECT_GT(json::parse(last_json_line(out))["skipped_on_resume"].get<uint64_t>(), 0u) << out;
  check_store("wal1", (in.samples[0].size() + 101) / 102, in.samples[0].size());
  expect_identical(in, export_run("wal1", "uff58b"),
                   "the run after the WAL was damaged and the store recovered");
  expect_identical(before, export_run("before1", "uff58b"), "the earlier run after the recovery");
}

TEST_F(DataPath, RestartedAcquisitionResumesWhereTheStoreStands) {
  core::io::TimeHistory in = make_test(2048, 6.0, 5);
  const std::string file = path("input.uff");
  core::io::write_uff_time_history(file, in, true);
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"replay", file, "--run", "resume1", "--realtime", "--source", "rig-pc-1"});
  {
    services::ChildProcess acquire(bin("modalab-acquire"), a, path("acquire-1.log"));
    std::this_thread::sleep_for(2500ms);
    ASSERT_TRUE(acquire.running());
    acquire.signal(SIGKILL);
    acquire.wait(10s);
  }
  a.push_back("--json");
  std::string out;
  ASSERT_EQ(run("modalab-acquire", a, &out), 0) << out;
  const json summary = json::parse(last_json_line(out));
  EXPECT_GT(summary["skipped_on_resume"].get<uint64_t>(), 0u) << out;
  const uint64_t blocks = (in.samples[0].size() + 101) / 102;
  check_store("resume1", blocks, in.samples[0].size());
  expect_identical(in, export_run("resume1", "uff58b"), "export after a restart of acquire");
}

TEST_F(DataPath, AcquisitionWithoutIngestExitsFiveAfterTimeout) {
  auto a = dds();
  a.insert(a.end(), {"simulate", "lumped3", "--run", "lonely", "--seconds", "1", "--timeout", "2"});
  std::string out;
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(run("modalab-acquire", a, &out), 5) << out;
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 20s);
  EXPECT_NE(out.find("no ingest service acknowledged run lonely"), std::string::npos) << out;
}

TEST_F(DataPath, ExportNamesUnknownRunsAndMissingServices) {
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"export", "nope", "--format", "csv", "-o", path("x.csv"), "--timeout", "10"});
  std::string out;
  EXPECT_EQ(run("modalab", a, &out), 3) << out;
  EXPECT_NE(out.find("nope"), std::string::npos) << out;
  stop_ingest();
  a = dds();
  a.insert(a.end(), {"export", "nope", "--format", "csv", "-o", path("x.csv"), "--timeout", "2"});
  EXPECT_EQ(run("modalab", a, &out), 5) << out;
  a = {"export", "x", "--format", "wav", "-o", path("x.wav")};
  EXPECT_EQ(run("modalab", a, &out), 2) << out;  // usage error
}

TEST_F(DataPath, SimulatedRigRunIsListedWithItsChannels) {
  start_ingest();
  auto a = dds();
  a.insert(a.end(), {"simulate", "traction-drive", "--run", "joint1", "--seconds", "2", "--fs",
                     "5000", "--quiet"});
  ASSERT_EQ(run("modalab-acquire", a), 0);
  a = dds();
  a.insert(a.end(), {"runs", "--json"});
  std::string out;
  ASSERT_EQ(run("modalab", a, &out), 0) << out;
  const json runs = json::parse(out.substr(out.find('{')))["runs"];
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0]["run_id"], "joint1");
  EXPECT_EQ(runs[0]["samples"], 10000);
  ASSERT_EQ(runs[0]["channels"].size(), 10u);
  EXPECT_EQ(runs[0]["channels"][4]["kind"], "encoder_angle");
  EXPECT_EQ(runs[0]["channels"][4]["counts_per_rev"], 4096);
}

}  // namespace
}  // namespace modalab::testing
