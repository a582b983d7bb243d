// Journal note 3 beside the exact methods: Hankel singular values (square-root method),
// component costs, the note's indices read off the model's own resonances (Eqs. 2-4), and
// balanced or modal truncation with the a-priori bound and the H∞ error.
#include "services/reduced/reduction_service.h"

#include <numbers>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "core/control/servo_spec.h"
#include "core/io/json_matrix.h"
#include "core/io/text_file.h"
#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "core/reduction/balanced.h"
#include "core/reduction/channel_dynamics.h"
#include "core/reduction/modal.h"
#include "core/reduction/resonance_indices.h"
#include "services/common/rpc.h"
#include "storage/sqlite_store.h"

namespace modalab::services {
using json = nlohmann::ordered_json;
namespace red = core::reduction;

namespace {
std::vector<double> vec(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

namespace {
json resonance_json(const red::TestDataResult& td, json& from_res) {
  json res_costs = json::array();
  for (const auto& i : td.modes) {
    from_res.push_back(i.hsv);
    res_costs.push_back({{"frequency_hz", i.resonance.omega / (2 * std::numbers::pi)}, {"damping_ratio", i.resonance.zeta},
                         {"peak_norm", i.resonance.peak_norm}, {"hsv", i.hsv}, {"cost", i.cost}});
  }
  return res_costs;
}

json index_json(const red::TestDataIndex& i) {
  return {{"frequency_hz", i.resonance.omega / (2 * std::numbers::pi)}, {"damping_ratio", i.resonance.zeta},
          {"peak_norm", i.resonance.peak_norm}, {"hsv", i.hsv}, {"cost", i.cost}};
}

// 1-based position of each index in `rank` (mode numbers, most important first).
std::vector<int> positions(const std::vector<int>& rank) {
  std::vector<int> pos(rank.size());
  for (size_t k = 0; k < rank.size(); ++k) pos[size_t(rank[k])] = int(k) + 1;
  return pos;
}

// The actuator and sensor channel models of a request (either may be empty).
struct Channels {
  red::ChannelDynamics actuator, sensor;
  bool any() const { return !actuator.empty() || !sensor.empty(); }
};
Channels channels_of(const ReduceRequest& q) {
  Channels c;
  if (!q.actuator_model_json.empty())
    c.actuator = red::channel_dynamics_from_json(q.actuator_model_json, q.actuator_model_name);
  if (!q.sensor_model_json.empty()) c.sensor = red::channel_dynamics_from_json(q.sensor_model_json, q.sensor_model_name);
  return c;
}
json describe(const red::ChannelDynamics& d) {
  if (d.empty()) return nullptr;
  json a = json::array();
  for (const auto& m : d.channels) a.push_back(m.describe());
  return a;
}
json gains(const red::ChannelDynamics& d, size_t count, const std::string& what, double w) {
  if (d.empty()) return nullptr;
  json a = json::array();
  for (size_t k = 0; k < count; ++k) a.push_back(std::abs(d.at(k, count, what).response(w)));
  return a;
}

constexpr const char* kChannelNorm =
    "structure Y_i = spectral norm of S(jw)^-1 H(jw) A(jw)^-1 (each output row divided by its sensor's response, "
    "each input column by its actuator's); for one input and one output Y_struct = Y_joint / (|S(jw)| |A(jw)|)";

// The table of joint vs structure indices (one row per structure mode) with the ranks by
// the request's index (cost for --method cost, else gamma). joint_of[i]: the joint index
// matched to structure mode i, -1 when none.
json channel_table(const red::TestDataResult& joint, const red::TestDataResult& structure,
                   const std::vector<int>& joint_of, const std::string& method, const Channels& ch, size_t inputs,
                   size_t outputs, json& out) {
  const bool by_cost = method == "cost";
  const std::vector<int> rj = positions(by_cost ? joint.rank_by_cost : joint.rank_by_hsv);
  const std::vector<int> rs = positions(by_cost ? structure.rank_by_cost : structure.rank_by_hsv);
  json modes = json::array();
  std::vector<int> matched;
  for (size_t i = 0; i < structure.modes.size(); ++i) {
    const int j = joint_of[i];
    const double w = structure.modes[i].resonance.omega;
    modes.push_back({{"mode", i + 1},
                     {"frequency_hz", w / (2 * std::numbers::pi)},
                     {"joint", j < 0 ? json(nullptr) : index_json(joint.modes[size_t(j)])},
                     {"structure", index_json(structure.modes[i])},
                     {"actuator_gain", gains(ch.actuator, inputs, "inputs", w)},
                     {"sensor_gain", gains(ch.sensor, outputs, "outputs", w)},
                     {"rank_joint", j < 0 ? json(nullptr) : json(rj[size_t(j)])},
                     {"rank_structure", rs[i]}});
    if (j >= 0) matched.push_back(int(i));
  }
  // The matched structure modes ordered by their joint and by their own index.
  auto order = [&](bool by_joint) {
    std::vector<int> v = matched;
    std::sort(v.begin(), v.end(), [&](int a, int b) {
      return by_joint ? rj[size_t(joint_of[size_t(a)])] < rj[size_t(joint_of[size_t(b)])] : rs[size_t(a)] < rs[size_t(b)];
    });
    return v;
  };
  out["modes"] = modes;
  out["ranking"] = by_cost ? "cost" : "hsv";
  out["ranking_changed"] = order(true) != order(false);
  out["norm"] = kChannelNorm;
  out["actuator_model"] = describe(ch.actuator);
  out["sensor_model"] = describe(ch.sensor);
  return out;
}

// UFF 58 FRFs: the note's indices from the resonances, no exact model. Modes to keep: the
// largest γ first, whole modes (2 states each), by --order or by 2·Σ dropped HSVs ≤ E
// (each mode's γ counted for both of its states). With actuator/sensor models the indices
// are the structure's: the resonances of the FRFs with the channel dynamics removed
// line by line; the joint ones (of the measured FRFs) go to "channel_dynamics".
json reduce_frfs(const ReduceRequest& q, const core::signal::FrfSet& measured, const std::string& source,
                 const std::string& where, const Channels& ch) {
  red::ResonanceSearchOptions o;
  o.band_hz = {q.band_hz[0], q.band_hz[1]};
  const core::signal::FrfSet frf = ch.any() ? red::remove_channel_dynamics(measured, ch.actuator, ch.sensor) : measured;
  std::vector<red::RejectedPeak> rejected;
  const auto found = red::resonances_from_frfs(frf, o, &rejected);
  if (found.empty())
    throw std::invalid_argument(where + ": no resolvable resonance in the FRFs" +
                                (ch.any() ? std::string(" after removing the actuator/sensor dynamics") : "") +
                                " (try --band)");
  std::vector<red::Resonance> res;
  for (const auto& r : found) res.push_back(r.resonance);
  const red::TestDataResult td = red::test_data_indices(res);
  json out;
  out["source"] = source;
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
    idx[k]["phase_turn_deg"] = found[k].phase_turn_deg;
  }
  out["hankel_singular_values_from_resonances"] = from_res;
  out["resonance_indices"] = idx;
  json rej = json::array();
  for (const auto& p : rejected)
    rej.push_back({{"frequency_hz", p.frequency_hz}, {"peak_norm", p.peak_norm},
                   {"apparent_damping_ratio", p.apparent_damping_ratio}, {"phase_turn_deg", p.phase_turn_deg},
                   {"reason", p.reason}});
  out["rejected_peaks"] = rej;
  out["resonance_norm"] = "spectral norm (largest singular value) of the measured H(jw) at each resonance peak";
  if (ch.any()) {
    out["resonance_norm"] = std::string("after removing the actuator/sensor dynamics: ") + kChannelNorm;
    // The joint indices, as the measured FRFs show them; matched to a structure mode when
    // the structure's peak lies inside the joint resonance's half-power band.
    const auto joint_found = red::resonances_from_frfs(measured, o);
    std::vector<red::Resonance> jr;
    for (const auto& r : joint_found) jr.push_back(r.resonance);
    const red::TestDataResult jtd = red::test_data_indices(jr);
    std::vector<int> joint_of(found.size(), -1);
    for (size_t i = 0; i < found.size(); ++i) {
      double best = INFINITY;
      for (size_t j = 0; j < joint_found.size(); ++j) {
        const double d = std::abs(joint_found[j].frequency_hz - found[i].frequency_hz);
        if (found[i].frequency_hz >= joint_found[j].lower_hz && found[i].frequency_hz <= joint_found[j].upper_hz &&
            d < best)
          best = d, joint_of[i] = int(j);
      }
    }
    json c;
    c["joint_resonances"] = joint_found.size();
    channel_table(jtd, td, joint_of, q.method, ch, frf.inputs.size(), frf.outputs.size(), c);
    c["joint_hankel_singular_values"] = nullptr;
    c["note"] = "FRFs: joint indices from the measured FRFs, structure indices from the FRFs divided by the "
                "actuator/sensor responses at every line (peak, half-power band and zeta re-estimated)";
    out["channel_dynamics"] = c;
  }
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
    for (Eigen::Index k = 0; k < measured.lines(); ++k) {
      Eigen::MatrixXcd H(measured.outputs.size(), measured.inputs.size());
      for (Eigen::Index i = 0; i < H.cols(); ++i)
        for (Eigen::Index r = 0; r < H.rows(); ++r) H(r, i) = measured.data(k, measured.column(r, i));
      fh.push_back(measured.frequency_hz(k));
      norm.push_back(red::spectral_norm(H));
    }
    out["frequency_response"] = {{"frequency_hz", fh}, {"measured", norm}};
  }
  return out;
}

// An exact structure model G with actuator/sensor models: the joint S·G·A (series
// connection), its exact HSVs, and per structure resonance the joint index (S·G·A at the
// structure's pole frequency; ζ from the pole, which S·G·A shares) and the structure's
// index recovered from it.
json channel_section_model(const core::control::StateSpace& sys, const std::vector<red::Resonance>& structure_res,
                           const std::string& method, const Channels& ch) {
  const core::control::StateSpace joint = red::joint_model(sys, ch.actuator, ch.sensor);
  std::vector<double> omegas;
  for (double f : red::log_frequency_grid_hz(sys, 200)) omegas.push_back(2 * std::numbers::pi * f);
  for (const auto& r : structure_res) omegas.push_back(r.omega);
  const size_t m = size_t(sys.m()), p = size_t(sys.p());
  const auto ra = red::channel_reference_gains(ch.actuator, m, "inputs", omegas);
  const auto rs = red::channel_reference_gains(ch.sensor, p, "outputs", omegas);
  const red::FrequencyResponse gj(joint);
  std::vector<red::Resonance> joint_res, recovered;
  for (const auto& r : structure_res) {
    const Eigen::MatrixXcd H = gj(r.omega);
    joint_res.push_back({r.omega, r.zeta, red::spectral_norm(H)});
    recovered.push_back(
        {r.omega, r.zeta, red::spectral_norm(red::remove_channel_dynamics(H, r.omega, ch.actuator, ch.sensor, ra, rs))});
  }
  const red::TestDataResult jtd = red::test_data_indices(joint_res), rtd = red::test_data_indices(recovered);
  std::vector<int> joint_of(structure_res.size());
  for (size_t i = 0; i < joint_of.size(); ++i) joint_of[i] = int(i);
  json c;
  c["joint_states"] = joint.n();
  channel_table(jtd, rtd, joint_of, method, ch, m, p, c);
  const red::HsvResult jh = red::hankel_singular_values(joint);
  c["joint_hankel_singular_values"] = vec(jh.hsv);
  c["joint_unstable_states"] = jh.n_unstable;
  c["note"] = "exact model: joint = S*G*A (state-space series connection); hankel_singular_values are the "
              "structure's, joint_hankel_singular_values those of S*G*A; the structure indices are recovered from "
              "the joint response at the structure's natural frequencies";
  return c;
}
}  // namespace

void ReduceRequest::validate() const {
  if (order < -1 || order == 0) throw std::invalid_argument("--order must be a positive number of states");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument("give --order R or --tolerance E (> 0, the H-infinity error bound)");
  if (method != "balanced" && method != "balancing-free" && method != "cost" && method != "modal")
    throw std::invalid_argument("--method '" + method + "' is not balanced, balancing-free, cost or modal");
  if (model_json.empty() && model_file.empty() && modes_json.empty() && frfs_json.empty() && fit_result.empty())
    throw std::invalid_argument("no model given (MODEL)");
  red::output_quantity_from_string(output);
  if (response_points < 2) throw std::invalid_argument("response_points must be >= 2");
}

nlohmann::json reduce_request_body(const ReduceRequest& q) {
  using json = nlohmann::json;
  json b;
  auto object = [](const std::string& text, const std::string& name) {
    json j = json::parse(text, nullptr, false);
    if (j.is_discarded()) throw std::invalid_argument(name + ": not JSON");
    return j;
  };
  if (!q.model_json.empty()) b["model"] = object(q.model_json, "the model");
  if (!q.modes_json.empty()) b["modes"] = object(q.modes_json, q.modes_source), b["modes_source"] = q.modes_source;
  if (!q.frfs_json.empty()) b["frfs"] = object(q.frfs_json, q.frfs_source), b["frfs_source"] = q.frfs_source;
  if (!q.fit_result.empty()) b["fit"] = q.fit_result;
  b["order"] = q.order;
  b["tolerance"] = q.tolerance;
  b["method"] = q.method;
  b["include_response"] = q.include_response;
  b["response_points"] = q.response_points;
  if (!q.actuator.empty()) b["actuator"] = q.actuator;
  if (!q.sensor.empty()) b["sensor"] = q.sensor;
  b["output"] = q.output;
  b["band_hz"] = {q.band_hz[0], q.band_hz[1]};
  if (!q.actuator_model_json.empty())
    b["actuator_model"] = object(q.actuator_model_json, q.actuator_model_name),
    b["actuator_model_name"] = q.actuator_model_name;
  if (!q.sensor_model_json.empty())
    b["sensor_model"] = object(q.sensor_model_json, q.sensor_model_name), b["sensor_model_name"] = q.sensor_model_name;
  return b;
}

ReduceRequest reduce_request_from_body(const nlohmann::json& b, const std::string& where) {
  using json = nlohmann::json;
  if (!b.is_object()) throw std::invalid_argument(where + ": the body is not a JSON object");
  const int given = int(b.contains("model")) + int(b.contains("modes")) + int(b.contains("frfs")) + int(b.contains("fit"));
  if (given != 1)
    throw std::invalid_argument(where + ": needs exactly one of \"model\" (state-space JSON), \"modes\", \"frfs\" or "
                                "\"fit\" (a stored result id)");
  ReduceRequest q;
  auto get = [&](const char* key, auto& dst) {
    if (!b.contains(key)) return;
    try {
      dst = b[key].get<std::decay_t<decltype(dst)>>();
    } catch (const json::exception&) {
      throw std::invalid_argument(where + ": '" + key + "' has the wrong type");
    }
  };
  if (b.contains("model")) q.model_json = b["model"].dump();
  if (b.contains("modes")) q.modes_json = b["modes"].dump(), q.modes_source = "modes";
  if (b.contains("frfs")) q.frfs_json = b["frfs"].dump(), q.frfs_source = "frfs";
  get("modes_source", q.modes_source);
  get("frfs_source", q.frfs_source);
  get("fit", q.fit_result);
  get("order", q.order);
  get("tolerance", q.tolerance);
  get("method", q.method);
  get("include_response", q.include_response);
  get("response_points", q.response_points);
  get("actuator", q.actuator);
  get("sensor", q.sensor);
  get("output", q.output);
  if (b.contains("band_hz")) {
    std::vector<double> band;
    get("band_hz", band);
    if (band.size() != 2) throw std::invalid_argument(where + ": 'band_hz' must be [F1, F2]");
    q.band_hz[0] = band[0], q.band_hz[1] = band[1];
  }
  if (b.contains("actuator_model")) q.actuator_model_json = b["actuator_model"].dump();
  if (b.contains("sensor_model")) q.sensor_model_json = b["sensor_model"].dump();
  get("actuator_model_name", q.actuator_model_name);
  get("sensor_model_name", q.sensor_model_name);
  return q;
}

std::string reduce_model(const ReduceRequest& q, const std::string& where) {
  q.validate();
  if (!q.fit_result.empty() && q.modes_json.empty())
    throw std::invalid_argument(where + ": a stored result (" + q.fit_result + ") is read by modalab-reduced from its "
                                "store; send the request with --remote");
  const Channels ch = channels_of(q);
  std::string text = q.model_json;
  json out;
  core::control::StateSpace sys;
  std::optional<core::modal::ModalModel> modes;  // UFF 55 or a fit's modes
  std::string modes_name;
  if (!q.frfs_json.empty()) {
    const std::string name = q.frfs_source.empty() ? "frfs" : q.frfs_source;
    if (!q.actuator.empty() || !q.sensor.empty())
      throw std::invalid_argument(name + ": --actuator/--sensor apply to UFF 55 modes; these are FRFs");
    return reduce_frfs(q, red::frf_set_from_json(nlohmann::json::parse(q.frfs_json), name), "uff58", name, ch).dump();
  }
  if (!q.modes_json.empty()) {
    modes_name = q.modes_source.empty() ? "modes" : q.modes_source;
    modes = red::modal_model_from_json(nlohmann::json::parse(q.modes_json), modes_name);
  } else {
    if (text.empty()) {
      text = core::io::read_text_file(q.model_file, "the model");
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
        return reduce_frfs(q, red::frf_set_from_uff(uff, q.model_file), "uff58", q.model_file, ch).dump();
      }
      modes = core::modal::modal_model_from_uff(uff, q.model_file);
      modes_name = q.model_file;
    }
  }
  if (modes) {
    if (q.actuator.empty() || q.sensor.empty())
      throw std::invalid_argument(modes_name + ": modes need --actuator NODE:DIR and --sensor NODE:DIR");
    const core::modal::Dof act = red::parse_dof(q.actuator, "--actuator"), sen = red::parse_dof(q.sensor, "--sensor");
    const red::OutputQuantity oq = red::output_quantity_from_string(q.output);
    try {
      sys = red::modal_state_space(*modes, act, sen, oq);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(modes_name + ": " + e.what());
    }
    out["source"] = q.fit_result.empty() ? "uff55" : "fit";
    if (!q.fit_result.empty()) out["fit_result"] = q.fit_result;
    out["actuator"] = red::dof_string(act);
    out["sensor"] = red::dof_string(sen);
    out["output_quantity"] = red::to_string(oq);
    out["modes"] = modes->modes.size();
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
      costs.push_back({{"frequency_hz", mode.omega / (2 * std::numbers::pi)}, {"damping_ratio", mode.zeta},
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
  if (ch.any()) out["channel_dynamics"] = channel_section_model(sys, resonances, q.method, ch);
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
    out["hinf_frequency_hz"] = num(r.hinf_frequency / (2 * std::numbers::pi));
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
    out["hinf_frequency_hz"] = num(r.hinf_frequency / (2 * std::numbers::pi));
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

namespace {
// The stored fit `id` of the service's store as the `fit` JSON text. Throws
// std::invalid_argument naming the id: no store, an unknown id, a result of another kind.
std::string stored_fit(const std::string& store_file, const std::string& id) {
  if (store_file.empty()) throw std::invalid_argument(id + ": modalab-reduced was started without --store");
  std::unique_ptr<storage::Store> st;
  try {
    storage::SqliteStoreOptions o;
    o.read_only = true;
    o.create = false;
    st = storage::open_sqlite_store(store_file, o);
  } catch (const storage::StoreError& e) {
    throw std::invalid_argument(id + ": cannot read modalab-reduced's store: " + std::string(e.what()));
  }
  const auto r = st->find_result(id);
  if (!r) {
    std::string some;
    const auto fits = st->list_results("fit");
    for (size_t k = 0; k < fits.size() && k < 8; ++k) some += (k ? ", " : "") + fits[k].result_id;
    throw std::invalid_argument("result '" + id + "' is not in the store " + store_file + " (fit results: " +
                                (some.empty() ? std::string("none") : some + (fits.size() > 8 ? ", ..." : "")) + ")");
  }
  if (r->kind != "fit")
    throw std::invalid_argument("result '" + id + "' is a '" + r->kind + "' result, not a fit (modal modes)");
  return r->json;
}
}  // namespace

ReductionService::ReductionService(Participant& p, const ReductionServiceOptions& options) {
  server_ = std::make_unique<RequestServer>(p, "reduce", [store = options.store](RequestContext& ctx) {
    const auto& req = ctx.request();
    if (req.kind() != "reduce")
      throw std::invalid_argument("reduce: unknown request kind '" + req.kind() + "' (reduce)");
    const std::string where = "reduce request " + req.request_id();
    const nlohmann::json body = nlohmann::json::parse(req.body_json(), nullptr, false);
    if (body.is_discarded()) throw std::invalid_argument(where + ": the body is not JSON");
    ReduceRequest q = reduce_request_from_body(body, where);
    if (!q.fit_result.empty()) {
      // A stored fit's modes, as for UFF 55 input: "fit-N" (the CLI's fit:N).
      q.modes_json = stored_fit(store, q.fit_result);
      q.modes_source = q.fit_result;
    }
    ctx.progress(0, "reducing");
    HandlerResult r;
    r.result_json = reduce_model(q, where);
    spdlog::info("served {} from {}", req.request_id(), req.client_id());
    return r;
  }, ServeMode::kOneInstance);
}

ReductionService::~ReductionService() = default;
uint64_t ReductionService::served() const { return server_->served(); }
std::string ReductionService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
