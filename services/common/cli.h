// What every modalab binary shares on its command line (CONTRACT.md "Binaries") and the
// exit codes of DESIGN.md "Errors".
#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>
#include <vector>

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
  std::string keystore, identity;  // DDS Security; keystore empty: unsecured
};

// --domain, --partition (defaults from MODALAB_DOMAIN / MODALAB_PARTITION), --log-level,
// --keystore and --identity (MODALAB_KEYSTORE / MODALAB_IDENTITY).
void add_dds_flags(CLI::App& app, CommonFlags& flags);

struct DdsOptions;  // services/common/dds.h
// The participant options of the flags (partition: the flags' own).
DdsOptions dds_options(const CommonFlags& flags);
// The same for a command whose --timeout (seconds, ≥ 0) runs from now: joining a secured
// domain waits for handshakes no longer than that (DdsOptions::deadline).
DdsOptions dds_options(const CommonFlags& flags, double timeout_s);
// The flags as arguments for a child binary: --domain, --partition, and when secured
// --keystore and --identity `identity` (the child's own, e.g. "ingestd").
std::vector<std::string> dds_arguments(const CommonFlags& flags, const std::string& identity);
// --store (default MODALAB_STORE, else ./modalab.db).
void add_store_flag(CLI::App& app, CommonFlags& flags, bool required_default = true);
// Parses the command line. Returns the exit code when the process should end now:
// 0 after --help/--version, kExitUsage (2) after a usage error (printed with a hint).
std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv);

// One log format for every process: "[time] [name] [level] message" on stderr.
void setup_logging(const std::string& name, const std::string& level);

}  // namespace modalab::services
