#include "services/servod/servo_service.h"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "core/control/servo_analysis.h"
#include "core/control/traction_drive_identification.h"
#include "services/common/rpc.h"
#include "services/common/run_reader.h"
#include "storage/store.h"

namespace modalab::services {
using json = nlohmann::json;
namespace control = core::control;

struct ServoService::State {
  State(Participant& p, const ServoServiceOptions& o) : runs(p, o) {}
  AnalysisRunSource runs;  // joint runs; identification results stored in its store
};

ServoService::ServoService(Participant& p, const ServoServiceOptions& o)
    : state_(std::make_unique<State>(p, o)) {
  server_ = std::make_unique<RequestServer>(
      p, "servo",
      [this](RequestContext& ctx) {
        const auto& req = ctx.request();
        HandlerResult r;
        r.message = "ok";
        if (req.kind() == "analyse") {
          ctx.progress(0, "analysing");
          r.result_json =
              control::analyse_servo_spec(req.body_json(), "servo request " + req.request_id());
        } else if (req.kind() == "identify") {
          json body = json::parse(req.body_json(), nullptr, false);
          if (body.is_discarded() || !body.is_object())
            throw std::invalid_argument("identify request: the body is not a JSON object");
          const std::string run = body.value("run_id", "");
          if (run.empty()) throw std::invalid_argument("identify request: 'run_id' is missing");
          ctx.progress(0, "reading run " + run);
          const core::io::TimeHistory history = state_->runs.read(
              run, [&](double f) { ctx.progress(float(0.3 * f), "reading run " + run); });
          ctx.progress(0.3f, "identifying the joint (grey box, Ceres)");
          json result = control::identify_joint_json(history, run, body);
          storage::StoredResult stored;
          stored.kind = "joint";
          stored.source = "run:" + run;
          stored.json = result.dump();
          stored.request_id = req.request_id();  // taken over: stored once
          state_->runs.store_result(stored, result);
          r.result_json = result.dump();
        } else {
          throw std::invalid_argument("servo: unknown request kind '" + req.kind() +
                                      "' (analyse, identify)");
        }
        spdlog::info("served {} {} from {}", req.kind(), req.request_id(), req.client_id());
        return r;
      },
      ServeMode::kOneInstance);
}

ServoService::~ServoService() = default;
uint64_t ServoService::served() const { return server_->served(); }
std::string ServoService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
