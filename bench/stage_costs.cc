// bench_stage_costs: the CPU cost of each stage a SampleBlock goes through on the
// acquire -> DDS -> ingestd -> SQLite path, one stage at a time in one process, without
// DDS transport (docs/benchmarks.md). It explains which stage limits the channel count
// bench/ingest_throughput.sh finds. A benchmark: it prints figures, never fails on them.
//
//   bench_stage_costs [--channels 512] [--samples 512] [--blocks 200] [--dir DIR] [--json]
//
// Stages, in path order (what the code does per block):
//   acquire  generate     core::sim synthetic:N rig (two sin() + mt19937 noise per sample)
//   acquire  to_msg       samples().assign(): the copy into msg::SampleBlock (streamer.cc)
//   dds      serialize    SampleBlockPubSubType::serialize (write(): copy into the history)
//   dds      deserialize  SampleBlockPubSubType::deserialize (take_next_sample())
//   ingestd  from_msg     services::from_msg: the copy into core::data::SampleBlock
//   ingestd  check_block  core::data::check_block (run, counts, NaN/Inf scan)
//   store    encode       core::data::encode_block_samples (new vector, copy, CRC-32)
//   store    crc32        core::data::crc32 alone, over the same bytes
//   store    put_blocks   SqliteStore::put_blocks in batches of --batch, fsync on and off
//            (wall time: includes the disk; the store's own check_block + encode too)
// Each figure: CPU ms per block and wall ms per block (wall > CPU: waiting for the disk,
// or for a CPU other work holds), the MB/s one core sustains in that stage and "ch/core"
// = the 51.2 kHz float32 channel count that stage alone would fill one core with.
#include <time.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/data/block_codec.h"
#include "core/data/run.h"
#include "core/sim/rig.h"
#include "idl/modalabPubSubTypes.h"
#include "services/common/cli.h"
#include "services/common/convert.h"
#include "storage/sqlite_store.h"

namespace {
namespace msg = modalab::msg;
namespace data = modalab::core::data;
using json = nlohmann::json;

double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) / 1e9;
}
double wall_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Row {
  std::string side, stage;
  double cpu_ms, wall_ms;  // per block: CPU time of this process, wall time
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bench_stage_costs: CPU cost of each stage of a SampleBlock's path"};
  uint32_t channels = 512, samples = 512, blocks = 200, batch = 64;
  std::string dir = "/work/tmp/modalab-bench";
  bool json_out = false;
  app.add_option("--channels", channels)->capture_default_str();
  app.add_option("--samples", samples, "samples per channel per block")->capture_default_str();
  app.add_option("--blocks", blocks, "blocks per stage")->capture_default_str();
  app.add_option("--batch", batch, "blocks per put_blocks transaction (ingestd: up to 64)")
      ->capture_default_str();
  app.add_option("--dir", dir, "where the put_blocks store goes (a disk, not tmpfs)")
      ->capture_default_str();
  app.add_flag("--json", json_out, "one JSON line per stage instead of a table");
  if (auto rc = modalab::services::parse_command_line(app, argc, argv)) return *rc;

  const double fs = 51200;
  modalab::core::sim::RigOptions ro;
  ro.sample_rate_hz = fs;
  auto rig = modalab::core::sim::make_rig("synthetic:" + std::to_string(channels), ro);
  data::RunSpec spec = rig->spec();
  spec.run_id = "stage-costs";
  spec.source = "bench";
  spec.start_time_ns = 1;
  const double block_bytes = double(channels) * samples * 4;
  std::vector<Row> rows;
  auto measure = [&](const char* side, const char* stage, auto&& body) {
    const double c0 = cpu_now(), w0 = wall_now();
    for (uint32_t k = 0; k < blocks; ++k) body(k);
    rows.push_back(
        {side, stage, (cpu_now() - c0) * 1e3 / blocks, (wall_now() - w0) * 1e3 / blocks});
  };

  std::vector<float> buf;
  measure("acquire", "generate", [&](uint32_t) { rig->generate(samples, buf); });
  msg::SampleBlock m;
  m.run_id(spec.run_id);
  m.source(spec.source);
  m.channel_count(channels);
  m.sample_count(samples);
  m.sample_rate_hz(fs);
  // streamer.cc builds a new Pending per block: a fresh vector every time.
  measure("acquire", "to_msg", [&](uint32_t) {
    msg::SampleBlock fresh;
    fresh.samples().assign(buf.begin(), buf.end());
    m.samples().swap(fresh.samples());
  });
  msg::SampleBlockPubSubType type;
  const uint32_t ser_size = type.getSerializedSizeProvider(&m)();
  eprosima::fastrtps::rtps::SerializedPayload_t payload(ser_size);
  measure("dds", "serialize", [&](uint32_t) {
    payload.length = 0;
    type.serialize(&m, &payload);
  });
  msg::SampleBlock back;
  measure("dds", "deserialize", [&](uint32_t) {
    payload.pos = 0;
    type.deserialize(&payload, &back);
  });
  // ingest_batch() keeps the converted blocks of one batch, then drops them.
  std::vector<data::SampleBlock> batch_blocks;
  measure("ingestd", "from_msg", [&](uint32_t k) {
    if (batch_blocks.size() == batch) batch_blocks.clear();
    back.sequence_number(k);
    back.first_sample(uint64_t(k) * samples);
    batch_blocks.push_back(modalab::services::from_msg(back));
  });
  batch_blocks.clear();
  std::vector<data::SampleBlock> converted;
  for (uint32_t k = 0; k < blocks; ++k) {
    back.sequence_number(k);
    back.first_sample(uint64_t(k) * samples);
    converted.push_back(modalab::services::from_msg(back));
  }
  size_t bad = 0;
  measure("ingestd", "check_block",
          [&](uint32_t k) { bad += !data::check_block(spec, converted[k]).empty(); });
  if (bad) std::cerr << "bench_stage_costs: check_block refused " << bad << " blocks\n";
  measure("store", "encode", [&](uint32_t k) {
    auto blob = data::encode_block_samples(channels, samples, converted[k].samples);
    if (blob.size() < 16) std::abort();
  });
  uint32_t crc = 0;
  measure("store", "crc32", [&](uint32_t k) {
    crc ^= data::crc32({reinterpret_cast<const uint8_t*>(converted[k].samples.data()),
                        converted[k].samples.size() * sizeof(float)});
  });

  namespace fsys = std::filesystem;
  fsys::create_directories(dir);
  for (bool fsync : {true, false}) {
    const fsys::path file = fsys::path(dir) / ("stage-costs-" + std::to_string(getpid()) + ".db");
    for (const char* ext : {"", "-wal", "-shm"}) fsys::remove(file.string() + ext);
    modalab::storage::SqliteStoreOptions so;
    so.fsync_every_commit = fsync;
    {
      auto store = modalab::storage::open_sqlite_store(file, so);
      store->put_run(spec);
      const double w0 = wall_now(), c0 = cpu_now();
      for (uint32_t k = 0; k < blocks; k += batch) {
        const uint32_t n = std::min(batch, blocks - k);
        store->put_blocks(std::span<const data::SampleBlock>(converted.data() + k, n));
      }
      rows.push_back({"store", fsync ? "put_blocks fsync" : "put_blocks no-fsync",
                      (cpu_now() - c0) * 1e3 / blocks, (wall_now() - w0) * 1e3 / blocks});
    }
    for (const char* ext : {"", "-wal", "-shm"}) fsys::remove(file.string() + ext);
  }

  const double rate_per_channel = fs * 4;  // bytes/s of one channel
  if (!json_out) {
    std::printf(
        "# bench_stage_costs: blocks of %u ch x %u samples = %.0f KiB, %u blocks per stage, batch "
        "%u, store in %s\n",
        channels, samples, block_bytes / 1024, blocks, batch, dir.c_str());
    std::printf("%-8s %-20s %10s %10s %10s %14s\n", "side", "stage", "cpu ms/blk", "wall ms",
                "MB/s cpu", "ch/core");
  }
  for (const auto& r : rows) {
    const double mbps = block_bytes / 1e6 / (r.cpu_ms / 1e3);
    const double ch = block_bytes / (r.cpu_ms / 1e3) / rate_per_channel;
    if (json_out) {
      std::cout << json{{"bench", "stage_costs"},
                        {"side", r.side},
                        {"stage", r.stage},
                        {"channels", channels},
                        {"samples", samples},
                        {"batch", batch},
                        {"block_kib", block_bytes / 1024},
                        {"cpu_ms_per_block", r.cpu_ms},
                        {"wall_ms_per_block", r.wall_ms},
                        {"mb_per_s_per_core", mbps},
                        {"channels_per_core", ch},
                        {"wall_mb_per_s", block_bytes / 1e6 / (r.wall_ms / 1e3)}}
                       .dump()
                << "\n";
    } else {
      std::printf("%-8s %-20s %10.3f %10.3f %10.0f %14.0f\n", r.side.c_str(), r.stage.c_str(),
                  r.cpu_ms, r.wall_ms, mbps, ch);
    }
  }
  return 0;
}
