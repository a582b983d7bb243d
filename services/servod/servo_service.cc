#include "services/servod/servo_service.h"

#include <spdlog/spdlog.h>

#include "core/control/servo_analysis.h"
#include "services/common/rpc.h"

namespace modalab::services {

std::string analyse_servo_spec(const std::string& text, const std::string& where) {
  const core::control::ServoSpec spec = core::control::parse_servo_spec(text, where);
  const core::control::ServoReport report = core::control::analyse_servo(spec);
  return core::control::servo_report_json(spec, report);
}

ServoService::ServoService(Participant& p) {
  server_ = std::make_unique<RequestServer>(p, "servo", [](RequestContext& ctx) {
    const auto& req = ctx.request();
    if (req.kind() != "analyse")
      throw std::invalid_argument("servo: unknown request kind '" + req.kind() + "' (analyse)");
    ctx.progress(0, "analysing");
    HandlerResult r;
    r.result_json = analyse_servo_spec(req.body_json(), "servo request " + req.request_id());
    r.message = "ok";
    spdlog::info("served {} from {}", req.request_id(), req.client_id());
    return r;
  });
}

ServoService::~ServoService() = default;
uint64_t ServoService::served() const { return server_->served(); }

}  // namespace modalab::services
