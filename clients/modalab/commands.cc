#include "clients/modalab/commands.h"

#include <spdlog/spdlog.h>

#include "services/common/rpc.h"
#include "storage/store.h"

namespace modalab::clients {

Commands::Commands(CLI::App& app, services::CommonFlags& flags) : flags_(flags) {
  for (auto add : {add_up_command, add_demo_command, add_status_command, add_runs_command,
                   add_echo_command, add_export_command, add_fit_command, add_servo_command,
                   add_reduce_command, add_synth_command}) {
    Entry e{nullptr, {}};
    add(app, flags, e.fn, e.sub);
    entries_.push_back(std::move(e));
  }
}

int guarded(const std::function<int()>& body) {
  using namespace services;
  try {
    return body();
  } catch (const TimeoutError& e) {
    spdlog::error("{}", e.what());
    return kExitTimeout;
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const storage::StoreError& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return kExitAnalysisFailed;
  }
}

int Commands::run() {
  for (auto& e : entries_)
    if (e.sub->parsed()) return e.fn();
  return services::kExitUsage;
}

}  // namespace modalab::clients
