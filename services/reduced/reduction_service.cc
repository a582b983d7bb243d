// Journal note 3 beside the exact methods: Hankel singular values (square-root method),
// component costs, the note's indices read off the model's own resonances (Eqs. 2-4), and
// balanced or modal truncation with the a-priori bound and the H∞ error.
#include "services/reduced/reduction_service.h"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "core/control/servo_spec.h"
#include "core/reduction/balanced.h"
#include "core/reduction/modal.h"
#include "services/common/rpc.h"

namespace modalab::services {
using json = nlohmann::ordered_json;
namespace red = core::reduction;

namespace {
json matrix_json(const Eigen::MatrixXd& M) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json r = json::array();
    for (Eigen::Index k = 0; k < M.cols(); ++k) r.push_back(M(i, k));
    rows.push_back(r);
  }
  return rows;
}
std::vector<double> vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

void ReduceRequest::validate() const {
  if (order < -1 || order == 0) throw std::invalid_argument("--order must be a positive number of states");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument("give --order R or --tolerance E (> 0, the H-infinity error bound)");
  if (method != "balanced" && method != "balancing-free" && method != "cost" && method != "modal")
    throw std::invalid_argument("--method '" + method + "' is not balanced, balancing-free, cost or modal");
}

std::string reduce_model(const ReduceRequest& q, const std::string& where) {
  q.validate();
  // The state-space JSON of CONTRACT.md, parsed by the same code as the servo spec's.
  json m = json::parse(q.model_json, nullptr, false);
  if (m.is_discarded() || !m.is_object()) throw std::invalid_argument(where + ": the model is not a JSON object");
  m["model"] = "state-space";
  const core::control::StateSpace sys = core::control::parse_servo_spec(m.dump(), where).system;
  json out;
  out["states"] = sys.n();
  out["inputs"] = sys.m();
  out["outputs"] = sys.p();
  out["method"] = q.method;
  const red::HsvResult hsv = red::hankel_singular_values(sys);
  out["hankel_singular_values"] = vec(hsv.hsv);
  out["unstable_states_kept"] = hsv.n_unstable;
  // Component costs (Skelton) of each mode, and the note's indices from the resonances.
  json costs = json::array(), from_res = json::array(), res_costs = json::array();
  try {
    const red::ModalCostResult mc = red::modal_costs(red::modal_form(sys));
    for (const auto& mode : mc.modes)
      costs.push_back({{"frequency_hz", mode.omega / (2 * M_PI)}, {"damping_ratio", mode.zeta},
                       {"cost", num(mode.cost)}, {"h2_norm", num(mode.h2_norm)}});
  } catch (const std::invalid_argument& e) {
    out["component_costs_error"] = e.what();
  }
  const auto resonances = red::resonances_from_model(sys);
  const red::TestDataResult td = red::test_data_indices(resonances);
  for (const auto& i : td.modes) {
    from_res.push_back(i.hsv);
    res_costs.push_back({{"frequency_hz", i.resonance.omega / (2 * M_PI)}, {"damping_ratio", i.resonance.zeta},
                         {"peak_norm", i.resonance.peak_norm}, {"hsv", i.hsv}, {"cost", i.cost}});
  }
  out["component_costs"] = costs;
  out["hankel_singular_values_from_resonances"] = from_res;
  out["resonance_indices"] = res_costs;
  out["resonance_norm"] = "spectral norm (largest singular value) of H(jw) at each resonance";
  core::control::StateSpace reduced;
  if (q.method == "balanced" || q.method == "balancing-free") {
    red::BalancedTruncationOptions o;
    o.order = q.order;
    o.tolerance = q.tolerance;
    o.method = q.method == "balanced" ? red::BalancingMethod::kSquareRoot : red::BalancingMethod::kBalancingFree;
    const auto r = red::balanced_truncation(sys, o);
    out["order"] = r.order;
    out["error_bound"] = r.error_bound;
    out["hinf_error"] = num(r.hinf_error);
    out["hinf_frequency_hz"] = num(r.hinf_frequency / (2 * M_PI));
    reduced = r.reduced;
  } else {
    red::ModalTruncationOptions o;
    o.order = q.order;
    o.tolerance = q.tolerance;
    o.ranking = q.method == "cost" ? red::ModalRanking::kCost : red::ModalRanking::kHankelSingularValue;
    const auto r = red::modal_truncation(red::modal_form(sys), o);
    out["order"] = r.order;
    out["error_bound"] = nullptr;  // modal truncation has no a-priori bound
    out["hinf_error"] = num(r.hinf_error);
    out["hinf_frequency_hz"] = num(r.hinf_frequency / (2 * M_PI));
    reduced = r.reduced;
  }
  out["model"] = {{"A", matrix_json(reduced.A)}, {"B", matrix_json(reduced.B)},
                  {"C", matrix_json(reduced.C)}, {"D", matrix_json(reduced.D)}};
  return out.dump();
}

ReductionService::ReductionService(Participant& p) {
  server_ = std::make_unique<RequestServer>(p, "reduce", [](RequestContext& ctx) {
    const auto& req = ctx.request();
    if (req.kind() != "reduce")
      throw std::invalid_argument("reduce: unknown request kind '" + req.kind() + "' (reduce)");
    json body = json::parse(req.body_json(), nullptr, false);
    if (body.is_discarded() || !body.contains("model"))
      throw std::invalid_argument("reduce request needs {\"model\": {...}}");
    ReduceRequest q;
    q.model_json = body["model"].dump();
    q.order = body.value("order", -1);
    q.tolerance = body.value("tolerance", 0.0);
    q.method = body.value("method", "balanced");
    ctx.progress(0, "reducing");
    HandlerResult r;
    r.result_json = reduce_model(q, "reduce request " + req.request_id());
    spdlog::info("served {} from {}", req.request_id(), req.client_id());
    return r;
  });
}

ReductionService::~ReductionService() = default;
uint64_t ReductionService::served() const { return server_->served(); }

}  // namespace modalab::services
