// modalab store check|recover: what is intact in a (damaged) store file, and a new store
// with all of it (storage/sqlite_salvage.h). No DDS: a store file on this machine.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/modalab/commands.h"
#include "services/common/process.h"
#include "storage/sqlite_salvage.h"

namespace modalab::clients {
namespace {

void print_report(const storage::SalvageReport& r, bool recovering) {
  std::printf("%s: %s\n", r.file.c_str(),
              !r.open_error.empty() ? "cannot be read"
              : r.intact()          ? "intact"
                                    : "DAMAGED");
  if (!r.open_error.empty()) {
    std::printf("  %s\n", r.open_error.c_str());
    return;
  }
  if (r.wal.present)
    std::printf("  write-ahead log: %llu frames, %llu read by SQLite%s\n",
                (unsigned long long)r.wal.frames, (unsigned long long)r.wal.valid_frames,
                r.wal.problem.empty() ? "" : "; LOST COMMITS");
  if (!r.wal.problem.empty()) std::printf("  %s\n", r.wal.problem.c_str());
  if (!r.integrity.empty()) {
    std::printf("  SQLite integrity check: %zu findings\n", r.integrity.size());
    for (const auto& m : r.integrity) std::printf("    %s\n", m.c_str());
  }
  int w = 3;
  for (const auto& run : r.runs) w = std::max(w, int(run.run_id.size()));
  std::printf("\n%-*s  %-5s %9s %8s %8s %12s%s\n", w, "RUN", "WHOLE", "INTACT", "DAMAGED",
              "MISSING", "SAMPLES", recovering ? "  COPIED" : "");
  for (const auto& run : r.runs) {
    std::printf("%-*s  %-5s %9llu %8llu %8llu %12llu%s\n", w, run.run_id.c_str(),
                run.whole() ? "yes" : "NO", (unsigned long long)run.blocks_intact,
                (unsigned long long)run.blocks_damaged, (unsigned long long)run.blocks_missing,
                (unsigned long long)run.samples,
                recovering ? (run.spec_readable ? "  yes" : "  no: description unreadable") : "");
    for (const auto& p : run.problems) std::printf("%*s  %s\n", w, "", p.c_str());
  }
  if (r.runs.empty()) std::printf("(no runs)\n");
  std::printf("\nresults: %llu intact, %llu damaged\n", (unsigned long long)r.results_intact,
              (unsigned long long)r.results_damaged);
  for (const auto& p : r.problems) std::printf("  %s\n", p.c_str());
  if (recovering)
    std::printf("\n%s: a new store with everything intact%s\n", r.output.c_str(),
                r.intact() ? "" : " (what is listed above as damaged or missing is not in it)");
}

}  // namespace

void add_store_command(CLI::App& app, services::CommonFlags&, std::function<int()>& fn,
                       CLI::App*& sub) {
  sub = app.add_subcommand(
      "store", "check a store file, or salvage a damaged one into a new store (no service needed)");
  sub->require_subcommand(1);
  auto json_out = std::make_shared<bool>(false);
  auto file = std::make_shared<std::string>();
  auto output = std::make_shared<std::string>();
  auto* check = sub->add_subcommand(
      "check",
      "reads every run, block and result of a store and says what is intact: the write-ahead "
      "log's\n"
      "frames, SQLite's integrity check, every block's CRC. Changes nothing. Exit 0 intact, 4 "
      "damage\n"
      "found, 3 not a store.\n  Example: modalab store check /var/lib/modalab/lab.db");
  check->add_option("PATH", *file, "the store file")->required();
  check->add_flag("--json", *json_out, "one JSON document on stdout (docs/formats.md)");
  auto* recover = sub->add_subcommand(
      "recover",
      "copies everything intact of a damaged store into a new store -o NEW: every run whose\n"
      "description is readable with its intact blocks, completion marks, identities, results "
      "under\n"
      "their ids. The damaged file is not changed. Exit 0 nothing lost, 4 something lost "
      "(listed),\n"
      "3 bad input.\n  Example: modalab store recover lab.db -o lab-recovered.db");
  recover->add_option("PATH", *file, "the damaged store file")->required();
  recover->add_option("-o,--output", *output, "the new store to write (must not exist)")
      ->required();
  recover->add_flag("--json", *json_out, "one JSON document on stdout (docs/formats.md)");
  fn = [=] {
    return guarded([&] {
      const bool recovering = recover->parsed();
      double shown = 0;
      auto progress = [&](double f) {
        if (!*json_out && f - shown >= 0.1 && f < 1) {
          shown = f;
          spdlog::info("{:3.0f} % of the blocks read", 100 * f);
        }
      };
      const storage::SalvageReport r = recovering
                                           ? storage::recover_sqlite_store(*file, *output, progress)
                                           : storage::check_sqlite_store(*file, progress);
      if (*json_out)
        std::cout << nlohmann::json::parse(r.to_json()).dump(2) << std::endl;
      else
        print_report(r, recovering);
      if (!r.open_error.empty()) {
        spdlog::error("{}", r.open_error);
        return int(services::kExitBadInput);
      }
      return r.intact() ? 0 : int(services::kExitAnalysisFailed);
    });
  };
}

}  // namespace modalab::clients
