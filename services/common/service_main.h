// The main of a request/reply analysis service (modalab-servod, modalab-reduced, ...):
// flags, logging and signals, one participant, the status heartbeat, and serving until
// SIGINT/SIGTERM. `Service` is constructed from the Participant (and, when it has a
// nested Options type with a `store` member, from the --store flag too) and has served().
#pragma once

#include <spdlog/spdlog.h>

#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>

#include "services/common/cli.h"
#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/status.h"

namespace modalab::services {

template <class Service>
int run_analysis_service(int argc, char** argv, const std::string& name,
                         const std::string& log_name, const std::string& help) {
  CLI::App app{help};
  app.fallthrough();  // --domain/--partition before or after anything else
  CommonFlags flags;
  add_dds_flags(app, flags);
  add_store_flag(app, flags);
  constexpr bool kUsesStore = requires { typename Service::Options; };
  app.set_version_flag("--version", version());
  if (auto rc = parse_command_line(app, argc, argv)) return *rc;
  setup_logging(log_name, flags.log_level);
  install_stop_handlers();
  try {
    DdsOptions dds = dds_options(flags);
    // Announced, so that a lab-wide lookup knows how many instances to wait for.
    if constexpr (requires { Service::kService; }) dds.service = Service::kService;
    Participant participant(dds);
    auto make = [&] {
      if constexpr (kUsesStore) {
        typename Service::Options o;
        o.store = flags.store;
        return std::make_unique<Service>(participant, o);
      } else {
        return std::make_unique<Service>(participant);
      }
    };
    std::unique_ptr<Service> owned = make();
    Service& service = *owned;
    StatusPublisher status(participant, name, "service", [&] { return service.status_json(); });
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

}  // namespace modalab::services
