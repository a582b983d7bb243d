#include "clients/modalab/commands.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "storage/store.h"

namespace modalab::clients {

Commands::Commands(CLI::App& app, services::CommonFlags& flags) : flags_(flags) {
  for (auto add :
       {add_up_command, add_demo_command, add_status_command, add_runs_command, add_echo_command,
        add_export_command, add_fit_command, add_servo_command, add_reduce_command,
        add_synth_command, add_security_command, add_store_command}) {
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

std::string call_service(const services::CommonFlags& f, const std::string& topic,
                         const std::string& service, const std::string& kind,
                         const std::string& body, double timeout_s, bool show_progress) {
  services::Participant p(services::dds_options(f, timeout_s));
  return call_service(p, f, topic, service, kind, body, timeout_s, show_progress);
}

std::string call_service(services::Participant& p, const services::CommonFlags& f,
                         const std::string& topic, const std::string& service,
                         const std::string& kind, const std::string& body, double timeout_s,
                         bool show_progress) {
  using namespace services;
  // Until the service is matched, --timeout counts from the start: a secured join's
  // handshake wait is silence from the service too (it stops at the deadline).
  const auto ms = std::chrono::milliseconds(int64_t(timeout_s * 1000));
  RequestClient client(p, topic, instance_id("modalab"));
  const auto left = p.options().left(ms);
  // Discovery takes a second or two; a long analysis may take the whole timeout.
  if (!client.wait_for_service(std::min(left, std::chrono::milliseconds(30000))))
    throw TimeoutError("no " + service + " answered on domain " + std::to_string(f.domain) +
                       ", partition '" + f.partition + "' (" + client.matching_state() + ")" +
                       p.unanswered_hint());
  RequestClient::Callbacks cb;
  std::string last_stage;
  cb.on_progress = [&](const msg::Progress& pr) {
    if (show_progress && pr.stage() != last_stage)
      spdlog::info("{:3.0f} % {}", 100 * pr.fraction(), pr.stage());
    last_stage = pr.stage();
  };
  msg::Reply r = client.call(kind, body, ms, cb);
  if (r.status() == msg::REPLY_BAD_REQUEST) throw std::invalid_argument(r.message());
  if (r.status() != msg::REPLY_OK) throw std::runtime_error(service + ": " + r.message());
  return r.result_json();
}

int Commands::run() {
  for (auto& e : entries_)
    if (e.sub->parsed()) return e.fn();
  return services::kExitUsage;
}

}  // namespace modalab::clients
