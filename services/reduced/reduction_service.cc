// Journal note 3 beside the exact methods: Hankel singular values (square-root method),
// component costs, the note's indices read off the model's own resonances (Eqs. 2-4), and
// balanced or modal truncation with the a-priori bound and the H∞ error.
#include "services/reduced/reduction_service.h"

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "core/io/json_matrix.h"

#include "core/control/servo_spec.h"
#include "core/reduction/balanced.h"
#include "core/reduction/modal.h"
#include "core/reduction/test_data.h"
#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "services/common/rpc.h"

#include <fstream>
#include <sstream>

namespace modalab::services {
using json = nlohmann::ordered_json;
namespace red = core::reduction;

namespace {
std::vector<double> vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

void ReduceRequest::validate() const {
  if (order < -1 || order == 0) throw std::invalid_argument("--order must be a positive number of states");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument("give --order R or --tolerance E (> 0, the H-infinity error bound)");
  if (method != "balanced" && method != "balancing-free" && method != "cost" && method != "modal")
    throw std::invalid_argument("--method '" + method + "' is not balanced, balancing-free, cost or modal");
  if (model_json.empty() && model_file.empty()) throw std::invalid_argument("no model given (MODEL)");
  red::output_quantity_from_string(output);
  if (response_points < 2) throw std::invalid_argument("response_points must be >= 2");
}

namespace {
json resonance_json(const red::TestDataResult& td, json& from_res) {
  json res_costs = json::array();
  for (const auto& i : td.modes) {
    from_res.push_back(i.hsv);
    res_costs.push_back({{"frequency_hz", i.resonance.omega / (2 * M_PI)}, {"damping_ratio", i.resonance.zeta},
                         {"peak_norm", i.resonance.peak_norm}, {"hsv", i.hsv}, {"cost", i.cost}});
  }
  return res_costs;
}

// UFF 58 FRFs: the note's indices from the resonances, no exact model. Modes to keep: the
// largest γ first, whole modes (2 states each), by --order or by 2·Σ dropped HSVs ≤ E
// (each mode's γ counted for both of its states).
json reduce_frfs(const ReduceRequest& q, const core::io::UffFile& uff, const std::string& where) {
  const core::signal::FrfSet frf = red::frf_set_from_uff(uff, where);
  red::ResonanceSearchOptions o;
  o.band_hz = {q.band_hz[0], q.band_hz[1]};
  const auto found = red::resonances_from_frfs(frf, o);
  if (found.empty()) throw std::invalid_argument(where + ": no resolvable resonance in the FRFs (try --band)");
  std::vector<red::Resonance> res;
  for (const auto& r : found) res.push_back(r.resonance);
  const red::TestDataResult td = red::test_data_indices(res);
  json out;
  out["source"] = "uff58";
  out["states"] = nullptr;
  out["inputs"] = frf.inputs.size();
  out["outputs"] = frf.outputs.size();
  out["method"] = q.method;
  out["hankel_singular_values"] = nullptr;
  out["unstable_states_kept"] = 0;
  out["component_costs"] = nullptr;
  json from_res = json::array();
  json idx = resonance_json(td, from_res);
  for (size_t k = 0; k < found.size(); ++k) {
    idx[k]["lower_hz"] = found[k].lower_hz;
    idx[k]["upper_hz"] = found[k].upper_hz;
  }
  out["hankel_singular_values_from_resonances"] = from_res;
  out["resonance_indices"] = idx;
  out["resonance_norm"] = "spectral norm (largest singular value) of the measured H(jw) at each resonance peak";
  const std::vector<int>& rank = q.method == "cost" ? td.rank_by_cost : td.rank_by_hsv;
  size_t keep = 0;
  if (q.order > 0) {
    keep = std::min(found.size(), size_t((q.order + 1) / 2));
  } else {
    double tail = 0;
    for (int i : rank) tail += 4 * td.modes[size_t(i)].hsv;  // 2 states x 2 sigma
    keep = 0;
    while (keep < rank.size() && tail > q.tolerance) tail -= 4 * td.modes[size_t(rank[keep++])].hsv;
  }
  json kept = json::array();
  for (size_t k = 0; k < keep; ++k) kept.push_back(rank[k] + 1);
  out["kept_modes"] = kept;  // 1-based, in ranking order
  out["order"] = 2 * int(keep);
  double dropped = 0;
  for (size_t k = keep; k < rank.size(); ++k) dropped += 4 * td.modes[size_t(rank[k])].hsv;
  out["error_bound"] = dropped;  // 2·Σ of the dropped states' HSVs, with γ for the exact HSVs
  out["hinf_error"] = nullptr;
  out["hinf_frequency_hz"] = nullptr;
  out["model"] = nullptr;
  out["note"] = "FRFs only: the Hankel singular values and costs come from the resonances (journal note 3, "
                "Eqs. 2-4); there is no state-space model, so no exact HSVs, no reduced model and no H-infinity "
                "error. Give UFF 55 modes with --actuator/--sensor for a model.";
  if (q.include_response) {
    std::vector<double> fh, norm;
    for (Eigen::Index k = 0; k < frf.lines(); ++k) {
      Eigen::MatrixXcd H(frf.outputs.size(), frf.inputs.size());
      for (Eigen::Index i = 0; i < H.cols(); ++i)
        for (Eigen::Index r = 0; r < H.rows(); ++r) H(r, i) = frf.data(k, frf.column(r, i));
      fh.push_back(frf.frequency_hz(k));
      norm.push_back(red::spectral_norm(H));
    }
    out["frequency_response"] = {{"frequency_hz", fh}, {"measured", norm}};
  }
  return out;
}
}  // namespace

std::string reduce_model(const ReduceRequest& q, const std::string& where) {
  q.validate();
  std::string text = q.model_json;
  json out;
  core::control::StateSpace sys;
  if (text.empty()) {
    std::ifstream in(q.model_file, std::ios::binary);
    if (!in) throw std::invalid_argument(q.model_file + ": cannot read the model");
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  const size_t first = text.find_first_not_of(" \t\r\n");
  const bool is_json = first != std::string::npos && text[first] == '{';
  if (is_json) {
    // The state-space JSON of CONTRACT.md, parsed by the same code as the servo spec's.
    json m = json::parse(text, nullptr, false);
    if (m.is_discarded() || !m.is_object()) throw std::invalid_argument(where + ": the model is not a JSON object");
    m["model"] = "state-space";
    sys = core::control::parse_servo_spec(m.dump(), where).system;
    out["source"] = "state-space";
  } else {
    if (q.model_file.empty()) throw std::invalid_argument(where + ": the model is not a JSON object");
    const core::io::UffFile uff = core::io::read_uff(q.model_file);
    if (uff.modes.empty()) {
      bool frfs = false;
      for (const auto& f : uff.functions) frfs = frfs || f.function_type == 4;
      if (!frfs)
        throw std::invalid_argument(q.model_file + ": a universal file model needs datasets 55 (modes) or 58 "
                                    "with function type 4 (FRFs); this one has neither");
      if (!q.actuator.empty() || !q.sensor.empty())
        throw std::invalid_argument(q.model_file + ": --actuator/--sensor apply to UFF 55 modes; this file holds FRFs");
      return reduce_frfs(q, uff, q.model_file).dump();
    }
    if (q.actuator.empty() || q.sensor.empty())
      throw std::invalid_argument(q.model_file + ": UFF 55 modes need --actuator NODE:DIR and --sensor NODE:DIR");
    const core::modal::ModalModel mm = core::modal::modal_model_from_uff(uff, q.model_file);
    const core::modal::Dof act = red::parse_dof(q.actuator, "--actuator"), sen = red::parse_dof(q.sensor, "--sensor");
    const red::OutputQuantity oq = red::output_quantity_from_string(q.output);
    try {
      sys = red::modal_state_space(mm, act, sen, oq);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(q.model_file + ": " + e.what());
    }
    out["source"] = "uff55";
    out["actuator"] = red::dof_string(act);
    out["sensor"] = red::dof_string(sen);
    out["output_quantity"] = red::to_string(oq);
    out["modes"] = mm.modes.size();
  }
  out["states"] = sys.n();
  out["inputs"] = sys.m();
  out["outputs"] = sys.p();
  out["method"] = q.method;
  const red::HsvResult hsv = red::hankel_singular_values(sys);
  out["hankel_singular_values"] = vec(hsv.hsv);
  out["unstable_states_kept"] = hsv.n_unstable;
  // Component costs (Skelton) of each mode, and the note's indices from the resonances.
  json costs = json::array(), from_res = json::array();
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
  const json res_costs = resonance_json(td, from_res);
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
  out["model"] = {{"A", core::io::matrix_to_json(reduced.A)}, {"B", core::io::matrix_to_json(reduced.B)},
                  {"C", core::io::matrix_to_json(reduced.C)}, {"D", core::io::matrix_to_json(reduced.D)}};
  if (q.include_response) {
    const std::vector<double> fh = red::log_frequency_grid_hz(sys, q.response_points);
    out["frequency_response"] = {{"frequency_hz", fh}, {"full", red::response_norm(sys, fh)},
                                 {"reduced", red::response_norm(reduced, fh)}};
  }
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
    q.include_response = body.value("include_response", false);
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
