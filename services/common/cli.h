// What every modalab binary shares on its command line (CONTRACT.md "Binaries") and the
// exit codes of DESIGN.md "Errors".
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace modalab::services {

enum ExitCode : int {
  kExitOk = 0,
  kExitUsage = 2,
  kExitBadInput = 3,
  kExitAnalysisFailed = 4,
  kExitTimeout = 5,
};

struct CommonFlags {
  int domain = 0;
  std::string partition;
  std::string store;
  std::string log_level = "info";
};

// --domain, --partition (defaults from MODALAB_DOMAIN / MODALAB_PARTITION), --log-level.
void add_dds_flags(CLI::App& app, CommonFlags& flags);
// --store (default MODALAB_STORE, else ./modalab.db).
void add_store_flag(CLI::App& app, CommonFlags& flags, bool required_default = true);
// One log format for every process: "[time] [name] [level] message" on stderr.
void setup_logging(const std::string& name, const std::string& level);

}  // namespace modalab::services
