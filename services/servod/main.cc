// modalab-servod: servo-joint analysis on request (journal note 2). Thin main.
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "services/common/cli.h"
#include "services/common/process.h"
#include "services/common/status.h"
#include "services/servod/servo_service.h"

using namespace modalab::services;

int main(int argc, char** argv) {
  CLI::App app{
      "modalab-servod: evaluates servo joints on request: eigenvalues, controllability,\n"
      "observability for every subset of outputs, LQR and step responses, for the\n"
      "traction-drive joint or a state-space model (`modalab servo SPEC.json --remote`)."};
  // --domain/--partition are accepted before or after the subcommand.
  app.fallthrough();
  CommonFlags flags;
  add_dds_flags(app, flags);
  add_store_flag(app, flags);
  app.set_version_flag("--version", version());
  if (auto rc = parse_command_line(app, argc, argv)) return *rc;
  setup_logging("servod", flags.log_level);
  install_stop_handlers();
  try {
    Participant participant({flags.domain, flags.partition, ""});
    ServoService service(participant);
    StatusPublisher status(participant, "modalab-servod", "service", [&] {
      return nlohmann::json{{"requests_served", service.served()}}.dump();
    });
    status.set_state("ready");
    spdlog::info("ready on domain {} partition '{}'", flags.domain, flags.partition);
    while (!wait_for_stop(std::chrono::milliseconds(500))) {
    }
    status.set_state("stopping");
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  }
  return kExitOk;
}
