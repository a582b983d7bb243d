// bench_soak_check: is a stored run bit-exact against the deterministic rig that
// generated it? For bench/soak.sh: regenerates the run with core::sim (the generator
// modalab-acquire simulate streams, same rig, rate, seed and block length), reads the
// store read-only block by block and compares every value; --delete then deletes the run
// (the soak's retention, so that hours of 13 MB/s fit on the disk).
//
// Usage: bench_soak_check STORE RUN RIG FS SECONDS SEED [--block-ms 50] [--delete]
//        bench_soak_check --stats STORE
// Prints one JSON line; exit 0 bit-exact, 1 not (the first difference named), 2 usage.
#include <sqlite3.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench/bench_args.h"
#include "core/sim/rig.h"
#include "storage/sqlite_store.h"

using namespace modalab;

// --stats STORE: the file's pages (used and free) and the samples its runs hold, so that
// the soak can say how close the store is to its data (one JSON line).
int print_stats(const std::string& file) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(file.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    std::fprintf(stderr, "bench_soak_check: cannot open %s\n", file.c_str());
    sqlite3_close_v2(db);
    return 2;
  }
  auto one = [&](const char* sql) {
    sqlite3_stmt* s = nullptr;
    int64_t v = -1;
    if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) == SQLITE_OK && sqlite3_step(s) == SQLITE_ROW)
      v = sqlite3_column_int64(s, 0);
    sqlite3_finalize(s);
    return v;
  };
  nlohmann::json j{
      {"page_size", one("PRAGMA page_size")},
      {"pages", one("PRAGMA page_count")},
      {"free_pages", one("PRAGMA freelist_count")},
      {"runs", one("SELECT count(*) FROM runs")},
      {"data_bytes",
       one("SELECT COALESCE(sum(r.contiguous_samples * c.n * 4), 0) FROM runs r JOIN "
           "(SELECT run_id, count(*) AS n FROM channels GROUP BY run_id) c USING (run_id)")}};
  sqlite3_close_v2(db);
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

int main(int argc, char** argv) {
  bench::handle_help(
      argc, argv,
      "bench_soak_check STORE RUN RIG FS SECONDS SEED [--block-ms 50] [--delete]\n"
      "  compares the run RUN in STORE with RIG (modalab-acquire simulate's generator) at\n"
      "  FS Hz for SECONDS with SEED, block by block; --delete deletes the run afterwards.\n"
      "  One JSON line; exit 0 bit-exact, 1 not, 2 usage.\n");
  if (argc == 3 && std::strcmp(argv[1], "--stats") == 0) return print_stats(argv[2]);
  if (argc < 7) {
    std::fprintf(stderr, "bench_soak_check: STORE RUN RIG FS SECONDS SEED expected (--help)\n");
    return 2;
  }
  const std::string store_file = argv[1], run_id = argv[2], rig_name = argv[3];
  const double fs = bench::positive_number("bench_soak_check", "FS", argv[4]);
  const double seconds = bench::positive_number("bench_soak_check", "SECONDS", argv[5]);
  const uint64_t seed = uint64_t(bench::positive_integer("bench_soak_check", "SEED", argv[6]));
  double block_ms = 50;
  bool remove = false;
  for (int i = 7; i < argc; ++i) {
    if (std::strcmp(argv[i], "--delete") == 0)
      remove = true;
    else if (std::strcmp(argv[i], "--block-ms") == 0 && i + 1 < argc)
      block_ms = bench::positive_number("bench_soak_check", "--block-ms", argv[++i]);
    else {
      std::fprintf(stderr, "bench_soak_check: unknown argument '%s' (--help)\n", argv[i]);
      return 2;
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json out{{"run", run_id}};
  std::string difference;
  uint64_t blocks = 0;
  try {
    core::sim::RigOptions o;
    o.sample_rate_hz = fs;
    o.seed = seed;
    auto rig = core::sim::make_rig(rig_name, o);
    const uint64_t total = uint64_t(std::llround(seconds * fs));
    const uint32_t per_block = std::max<uint32_t>(1, uint32_t(std::lround(fs * block_ms / 1000)));
    storage::SqliteStoreOptions so;
    so.read_only = true;
    auto store = storage::open_sqlite_store(store_file, so);
    const auto run = store->find_run(run_id);
    if (!run) throw std::runtime_error("no run " + run_id + " in " + store_file);
    out["samples"] = run->samples;
    if (run->samples != total)
      difference = "the store holds " + std::to_string(run->samples) +
                   " samples per channel, the rig made " + std::to_string(total);
    std::vector<float> want;
    for (uint64_t first = 0; first < total && difference.empty(); first += per_block) {
      const uint32_t n = uint32_t(std::min<uint64_t>(per_block, total - first));
      rig->generate(n, want);
      const auto got = store->read_blocks(run_id, first, n);
      if (got.size() != 1 || got[0].first_sample != first || got[0].samples.size() != want.size()) {
        difference = "samples " + std::to_string(first) + "+" + std::to_string(n) + ": " +
                     std::to_string(got.size()) + " blocks stored where one was sent";
        break;
      }
      if (std::memcmp(got[0].samples.data(), want.data(), want.size() * sizeof(float)) != 0)
        difference = "block at sample " + std::to_string(first) + " differs from the generator";
      ++blocks;
    }
    store.reset();
    if (remove && difference.empty()) {
      storage::SqliteStoreOptions wo;
      wo.busy_timeout_ms = 30000;  // the ingest service commits meanwhile
      storage::open_sqlite_store(store_file, wo)->delete_run(run_id);
      out["deleted"] = true;
    }
  } catch (const std::exception& e) {
    difference = e.what();
  }
  out["blocks"] = blocks;
  out["bit_exact"] = difference.empty();
  if (!difference.empty()) out["difference"] = difference;
  out["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%s\n", out.dump().c_str());
  return difference.empty() ? 0 : 1;
}
