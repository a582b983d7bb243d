#include "services/servod/servo_service.h"

#include <spdlog/spdlog.h>

#include "core/control/servo_analysis.h"
#include "core/control/traction_drive_identification.h"
#include "services/common/rpc.h"
#include "services/common/run_reader.h"
#include "storage/store.h"

namespace modalab::services {
using json = nlohmann::json;
namespace control = core::control;

std::string analyse_servo_spec(const std::string& text, const std::string& where) {
  const control::ServoSpec spec = control::parse_servo_spec(text, where);
  const control::ServoReport report = control::analyse_servo(spec);
  return control::servo_report_json(spec, report);
}

namespace {

json eigenvalues_json(const Eigen::VectorXcd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i)
    a.push_back({{"re", v(i).real()}, {"im", v(i).imag()}});
  return a;
}

control::JointIdentificationOptions identification_options(const json& body) {
  control::JointIdentificationOptions o;
  try {
    if (body.contains("use_encoders")) o.use_encoders = body["use_encoders"].get<bool>();
    if (body.contains("max_rounds")) o.max_rounds = body["max_rounds"].get<int>();
  } catch (const json::exception&) {
    throw std::invalid_argument(
        "identify request: 'use_encoders' must be true/false and "
        "'max_rounds' an integer");
  }
  o.validate();
  return o;
}

}  // namespace

json identify_joint_json(const core::io::TimeHistory& history, const std::string& run,
                         const json& options) {
  const control::JointIdentificationOptions o = identification_options(options);
  const control::JointTestData data = control::joint_test_data(history, run);
  const control::JointIdentificationResult r = control::identify_traction_drive(data, o);
  json out;
  out["run_id"] = run;
  json values = json::array();
  for (const auto& v : r.values)
    values.push_back({{"name", v.name},
                      {"unit", v.unit},
                      {"value", v.value},
                      {"std", v.std},
                      {"start", v.start}});
  out["parameters"] = values;
  out["eigenvalues"] = eigenvalues_json(r.eigenvalues);
  out["start_eigenvalues"] = eigenvalues_json(r.start_eigenvalues);
  json res = json::array();
  for (const auto& g : r.residuals)
    res.push_back({{"group", g.group},
                   {"unit", g.unit},
                   {"innovation_rms", g.innovation_rms},
                   {"noise_std", g.noise_std}});
  out["residuals"] = res;
  const auto& s = r.summary;
  out["summary"] = {{"converged", s.converged},
                    {"termination", s.termination},
                    {"iterations", s.iterations},
                    {"rounds", s.rounds},
                    {"seconds", s.seconds},
                    {"samples", data.samples()},
                    {"sample_rate_hz", data.sample_rate_hz},
                    {"used_encoders", o.use_encoders},
                    {"motor_torque_noise_std", s.motor_torque_noise_std},
                    {"innovation_autocorrelation", s.innovation_autocorrelation},
                    {"jacobian_condition", r.jacobian_condition}};
  out["warnings"] = r.warnings;
  return out;
}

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
          r.result_json = analyse_servo_spec(req.body_json(), "servo request " + req.request_id());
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
          json result = identify_joint_json(history, run, body);
          storage::StoredResult stored;
          stored.kind = "joint";
          stored.source = "run:" + run;
          stored.json = result.dump();
          result["result_id"] = state_->runs.store().put_result(stored);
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
