#include "services/common/cli.h"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdlib>

#include "services/common/dds.h"

namespace modalab::services {

void add_dds_flags(CLI::App& app, CommonFlags& f) {
  f.domain = default_domain();
  f.partition = default_partition();
  app.add_option("--domain", f.domain, "DDS domain id (env MODALAB_DOMAIN, default 0)")
      ->check(CLI::Range(0, 232))
      ->capture_default_str();
  app.add_option("--partition", f.partition,
                 "DDS partition, to keep labs or tests apart (env MODALAB_PARTITION)");
  app.add_option("--log-level", f.log_level, "trace, debug, info, warn, error")
      ->capture_default_str();
  const char* k = std::getenv("MODALAB_KEYSTORE");
  const char* i = std::getenv("MODALAB_IDENTITY");
  f.keystore = k ? k : "";
  f.identity = i ? i : "";
  app.add_option(
      "--keystore", f.keystore,
      "a lab keystore (modalab security init): join the secured lab (env MODALAB_KEYSTORE)");
  app.add_option(
      "--identity", f.identity,
      "the keystore identity to join as (env MODALAB_IDENTITY); ignored without --keystore");
}

DdsOptions dds_options(const CommonFlags& f) {
  return {f.domain, f.partition, "", f.keystore, f.identity, ""};
}

DdsOptions dds_options(const CommonFlags& f, double timeout_s) {
  DdsOptions o = dds_options(f);
  if (timeout_s >= 0 && timeout_s < 1e9)
    o.deadline = std::chrono::steady_clock::now() +
                 std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                     std::chrono::duration<double>(timeout_s));
  return o;
}

std::vector<std::string> dds_arguments(const CommonFlags& f, const std::string& identity) {
  std::vector<std::string> a = {"--domain", std::to_string(f.domain)};
  if (!f.partition.empty()) a.insert(a.end(), {"--partition", f.partition});
  if (!f.keystore.empty()) a.insert(a.end(), {"--keystore", f.keystore, "--identity", identity});
  return a;
}

void add_store_flag(CLI::App& app, CommonFlags& f, bool with_default) {
  if (with_default) {
    const char* s = std::getenv("MODALAB_STORE");
    f.store = s && *s ? s : "./modalab.db";
  }
  app.add_option("--store", f.store, "SQLite store file (env MODALAB_STORE, default ./modalab.db)")
      ->capture_default_str();
}

std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
    return std::nullopt;
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help, version or the error
    return rc == 0 ? kExitOk : kExitUsage;
  }
}

void setup_logging(const std::string& name, const std::string& level) {
  auto logger = spdlog::stderr_color_mt(name);
  logger->set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%n] [%l] %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

}  // namespace modalab::services
