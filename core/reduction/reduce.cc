#include "core/reduction/reduce.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <stdexcept>

#include "core/control/servo_spec.h"
#include "core/io/json_matrix.h"
#include "core/io/text_file.h"
#include "core/io/uff.h"
#include "core/modal/test_file.h"

namespace modalab::core::reduction {

namespace {
using json = nlohmann::ordered_json;
constexpr double kTwoPi = 2 * std::numbers::pi;

constexpr const char* kChannelNorm =
    "structure Y_i = spectral norm of S(jw)^-1 H(jw) A(jw)^-1 (each output row divided by its "
    "sensor's response, "
    "each input column by its actuator's); for one input and one output Y_struct = Y_joint / "
    "(|S(jw)| |A(jw)|)";

// 1-based position of each index in `rank` (mode numbers, most important first).
std::vector<int> positions(const std::vector<int>& rank) {
  std::vector<int> pos(rank.size());
  for (size_t k = 0; k < rank.size(); ++k) pos[size_t(rank[k])] = int(k) + 1;
  return pos;
}

std::vector<std::string> describe(const ChannelDynamics& d) {
  std::vector<std::string> v;
  for (const auto& m : d.channels) v.push_back(m.describe());
  return v;
}

std::vector<double> gains(const ChannelDynamics& d, size_t count, const std::string& what,
                          double w) {
  std::vector<double> v;
  if (d.empty()) return v;
  for (size_t k = 0; k < count; ++k) v.push_back(std::abs(d.at(k, count, what).response(w)));
  return v;
}

// The table of joint vs structure indices (one row per structure mode), ranked by the
// method's index (cost for kCost, else γ). joint_of[i]: the joint index matched to
// structure mode i, -1 when none.
void channel_table(const TestDataResult& joint, const TestDataResult& structure,
                   const std::vector<int>& joint_of, const ReductionOptions& o, size_t inputs,
                   size_t outputs, ChannelDynamicsReport& out) {
  out.by_cost = o.method == ReductionMethod::kCost;
  const std::vector<int> rj = positions(out.by_cost ? joint.rank_by_cost : joint.rank_by_hsv);
  const std::vector<int> rs =
      positions(out.by_cost ? structure.rank_by_cost : structure.rank_by_hsv);
  std::vector<int> matched;
  for (size_t i = 0; i < structure.modes.size(); ++i) {
    const int j = joint_of[i];
    ChannelModeIndices row;
    row.omega = structure.modes[i].resonance.omega;
    if (j >= 0) row.joint = joint.modes[size_t(j)], row.rank_joint = rj[size_t(j)];
    row.structure = structure.modes[i];
    row.actuator_gain = gains(o.actuator_model, inputs, "inputs", row.omega);
    row.sensor_gain = gains(o.sensor_model, outputs, "outputs", row.omega);
    row.rank_structure = rs[i];
    out.modes.push_back(std::move(row));
    if (j >= 0) matched.push_back(int(i));
  }
  // The matched structure modes ordered by their joint and by their own index.
  auto order = [&](bool by_joint) {
    std::vector<int> v = matched;
    std::sort(v.begin(), v.end(), [&](int a, int b) {
      return by_joint ? rj[size_t(joint_of[size_t(a)])] < rj[size_t(joint_of[size_t(b)])]
                      : rs[size_t(a)] < rs[size_t(b)];
    });
    return v;
  };
  out.ranking_changed = order(true) != order(false);
  out.actuator_model = describe(o.actuator_model);
  out.sensor_model = describe(o.sensor_model);
}

bool has_channels(const ReductionOptions& o) {
  return !o.actuator_model.empty() || !o.sensor_model.empty();
}

// FRFs: the note's indices from the resonances, no exact model. Modes to keep: the largest
// index first, whole modes (2 states each), by order or by 2·Σ dropped HSVs ≤ tolerance
// (each mode's γ counted for both of its states). With actuator/sensor models the indices
// are the structure's: the resonances of the FRFs with the channel dynamics removed line
// by line; the joint ones (of the measured FRFs) go to channel_dynamics.
void reduce_frfs(const ReductionInput& in, const ReductionOptions& o, ReductionReport& r) {
  const signal::FrfSet& measured = in.frfs;
  if (!o.actuator.empty() || !o.sensor.empty())
    throw std::invalid_argument(in.name +
                                ": --actuator/--sensor apply to UFF 55 modes; these are FRFs");
  ResonanceSearchOptions so;
  so.band_hz = {o.band_hz[0], o.band_hz[1]};
  const signal::FrfSet frf =
      has_channels(o) ? remove_channel_dynamics(measured, o.actuator_model, o.sensor_model)
                      : measured;
  r.frf_resonances = resonances_from_frfs(frf, so, &r.rejected_peaks);
  if (r.frf_resonances.empty())
    throw std::invalid_argument(
        in.name + ": no resolvable resonance in the FRFs" +
        (has_channels(o) ? std::string(" after removing the actuator/sensor dynamics") : "") +
        " (try --band)");
  std::vector<Resonance> res;
  for (const auto& f : r.frf_resonances) res.push_back(f.resonance);
  r.indices = test_data_indices(res);
  r.source = "uff58";
  r.exact_model = false;
  r.inputs = int(frf.inputs.size());
  r.outputs = int(frf.outputs.size());
  const auto& found = r.frf_resonances;
  if (has_channels(o)) {
    // The joint indices, as the measured FRFs show them; matched to a structure mode when
    // the structure's peak lies inside the joint resonance's half-power band.
    const auto joint_found = resonances_from_frfs(measured, so);
    std::vector<Resonance> jr;
    for (const auto& f : joint_found) jr.push_back(f.resonance);
    std::vector<int> joint_of(found.size(), -1);
    for (size_t i = 0; i < found.size(); ++i) {
      double best = INFINITY;
      for (size_t j = 0; j < joint_found.size(); ++j) {
        const double d = std::abs(joint_found[j].frequency_hz - found[i].frequency_hz);
        if (found[i].frequency_hz >= joint_found[j].lower_hz &&
            found[i].frequency_hz <= joint_found[j].upper_hz && d < best)
          best = d, joint_of[i] = int(j);
      }
    }
    ChannelDynamicsReport c;
    c.joint_resonances = joint_found.size();
    channel_table(test_data_indices(jr), r.indices, joint_of, o, frf.inputs.size(),
                  frf.outputs.size(), c);
    r.channel_dynamics = std::move(c);
  }
  const std::vector<int>& rank =
      o.method == ReductionMethod::kCost ? r.indices.rank_by_cost : r.indices.rank_by_hsv;
  size_t keep = 0;
  if (o.order > 0) {
    keep = std::min(found.size(), size_t((o.order + 1) / 2));
  } else {
    double tail = 0;
    for (int i : rank) tail += 4 * r.indices.modes[size_t(i)].hsv;  // 2 states x 2 sigma
    while (keep < rank.size() && tail > o.tolerance)
      tail -= 4 * r.indices.modes[size_t(rank[keep++])].hsv;
  }
  for (size_t k = 0; k < keep; ++k) r.kept_modes.push_back(rank[k] + 1);
  r.order = 2 * int(keep);
  double dropped = 0;
  for (size_t k = keep; k < rank.size(); ++k) dropped += 4 * r.indices.modes[size_t(rank[k])].hsv;
  r.error_bound = dropped;  // 2·Σ of the dropped states' HSVs, with γ for the exact HSVs
  if (o.include_response) {
    for (Eigen::Index k = 0; k < measured.lines(); ++k) {
      Eigen::MatrixXcd H(measured.outputs.size(), measured.inputs.size());
      for (Eigen::Index i = 0; i < H.cols(); ++i)
        for (Eigen::Index row = 0; row < H.rows(); ++row)
          H(row, i) = measured.data(k, measured.column(row, i));
      r.response_frequency_hz.push_back(measured.frequency_hz(k));
      r.response_measured.push_back(spectral_norm(H));
    }
  }
}

// An exact structure model G with actuator/sensor models: the joint S·G·A (series
// connection), its exact HSVs, and per structure resonance the joint index (S·G·A at the
// structure's pole frequency; ζ from the pole, which S·G·A shares) and the structure's
// index recovered from it.
ChannelDynamicsReport channel_section_model(const control::StateSpace& sys,
                                            const std::vector<Resonance>& structure_res,
                                            const ReductionOptions& o) {
  const control::StateSpace joint = joint_model(sys, o.actuator_model, o.sensor_model);
  std::vector<double> omegas;
  for (double f : log_frequency_grid_hz(sys, 200)) omegas.push_back(kTwoPi * f);
  for (const auto& res : structure_res) omegas.push_back(res.omega);
  const size_t m = size_t(sys.m()), p = size_t(sys.p());
  const auto ra = channel_reference_gains(o.actuator_model, m, "inputs", omegas);
  const auto rs = channel_reference_gains(o.sensor_model, p, "outputs", omegas);
  const FrequencyResponse gj(joint);
  std::vector<Resonance> joint_res, recovered;
  for (const auto& res : structure_res) {
    const Eigen::MatrixXcd H = gj(res.omega);
    joint_res.push_back({res.omega, res.zeta, spectral_norm(H)});
    recovered.push_back({res.omega, res.zeta,
                         spectral_norm(remove_channel_dynamics(H, res.omega, o.actuator_model,
                                                               o.sensor_model, ra, rs))});
  }
  std::vector<int> joint_of(structure_res.size());
  for (size_t i = 0; i < joint_of.size(); ++i) joint_of[i] = int(i);
  ChannelDynamicsReport c;
  c.joint_states = int(joint.n());
  channel_table(test_data_indices(joint_res), test_data_indices(recovered), joint_of, o, m, p, c);
  const HsvResult jh = hankel_singular_values(joint);
  c.joint_hsv = jh.hsv;
  c.joint_unstable_states = jh.n_unstable;
  return c;
}

json vec(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

json index_json(const TestDataIndex& i) {
  return {{"frequency_hz", i.resonance.omega / kTwoPi},
          {"damping_ratio", i.resonance.zeta},
          {"peak_norm", i.resonance.peak_norm},
          {"hsv", i.hsv},
          {"cost", i.cost}};
}

json channel_json(const ChannelDynamicsReport& c) {
  json out;
  if (c.joint_states) out["joint_states"] = *c.joint_states;
  if (c.joint_resonances) out["joint_resonances"] = *c.joint_resonances;
  json modes = json::array();
  for (size_t i = 0; i < c.modes.size(); ++i) {
    const ChannelModeIndices& row = c.modes[i];
    auto gain = [](const std::vector<double>& g) { return g.empty() ? json(nullptr) : json(g); };
    modes.push_back({{"mode", i + 1},
                     {"frequency_hz", row.omega / kTwoPi},
                     {"joint", row.joint ? index_json(*row.joint) : json(nullptr)},
                     {"structure", index_json(row.structure)},
                     {"actuator_gain", gain(row.actuator_gain)},
                     {"sensor_gain", gain(row.sensor_gain)},
                     {"rank_joint", row.rank_joint ? json(*row.rank_joint) : json(nullptr)},
                     {"rank_structure", row.rank_structure}});
  }
  auto models = [](const std::vector<std::string>& d) {
    return d.empty() ? json(nullptr) : json(d);
  };
  out["modes"] = modes;
  out["ranking"] = c.by_cost ? "cost" : "hsv";
  out["ranking_changed"] = c.ranking_changed;
  out["norm"] = kChannelNorm;
  out["actuator_model"] = models(c.actuator_model);
  out["sensor_model"] = models(c.sensor_model);
  if (c.joint_hsv) {
    out["joint_hankel_singular_values"] = vec(*c.joint_hsv);
    out["joint_unstable_states"] = c.joint_unstable_states;
    out["note"] =
        "exact model: joint = S*G*A (state-space series connection); hankel_singular_values are "
        "the "
        "structure's, joint_hankel_singular_values those of S*G*A; the structure indices are "
        "recovered "
        "from the joint response at the structure's natural frequencies";
  } else {
    out["joint_hankel_singular_values"] = nullptr;
    out["note"] =
        "FRFs: joint indices from the measured FRFs, structure indices from the FRFs divided by "
        "the "
        "actuator/sensor responses at every line (peak, half-power band and zeta re-estimated)";
  }
  return out;
}
}  // namespace

const char* to_string(ReductionMethod m) {
  switch (m) {
    case ReductionMethod::kBalanced:
      return "balanced";
    case ReductionMethod::kBalancingFree:
      return "balancing-free";
    case ReductionMethod::kCost:
      return "cost";
    case ReductionMethod::kModal:
      return "modal";
  }
  return "?";
}

ReductionMethod reduction_method_from_string(const std::string& text) {
  for (ReductionMethod m : {ReductionMethod::kBalanced, ReductionMethod::kBalancingFree,
                            ReductionMethod::kCost, ReductionMethod::kModal})
    if (text == to_string(m)) return m;
  throw std::invalid_argument("--method '" + text +
                              "' is not balanced, balancing-free, cost or modal");
}

control::StateSpace state_space_from_json_text(const std::string& text, const std::string& where) {
  nlohmann::json m = nlohmann::json::parse(text, nullptr, false);
  if (m.is_discarded() || !m.is_object())
    throw std::invalid_argument(where + ": the model is not a JSON object");
  m["model"] = "state-space";
  return control::parse_servo_spec_json(std::move(m), where).system;
}

bool is_state_space_json(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r\n");
  return first != std::string::npos && text[first] == '{';
}

ReductionInput read_reduction_input(const std::string& path) {
  ReductionInput in;
  in.name = path;
  const std::string text = io::read_text_file(path, "the model");
  if (is_state_space_json(text)) {
    in.kind = ReductionInput::Kind::kStateSpace;
    in.system = state_space_from_json_text(text, path);
    return in;
  }
  using Kind = modal::TestFile::Kind;
  modal::TestFile file = modal::load_test_file(path, {Kind::kModes, Kind::kFrfs});
  in.kind = file.kind == Kind::kModes ? ReductionInput::Kind::kModes : ReductionInput::Kind::kFrfs;
  in.modes = std::move(file.modes);
  in.frfs = std::move(file.frfs);
  return in;
}

void ReductionOptions::validate() const {
  if (order < -1 || order == 0)
    throw std::invalid_argument("--order must be a positive number of states");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument(
        "give --order R or --tolerance E (> 0, the H-infinity error bound)");
  if (response_points < 2) throw std::invalid_argument("response_points must be >= 2");
}

ReductionReport reduce(const ReductionInput& in, const ReductionOptions& o) {
  o.validate();
  ReductionReport r;
  r.method = o.method;
  if (in.kind == ReductionInput::Kind::kFrfs) {
    reduce_frfs(in, o, r);
    return r;
  }
  control::StateSpace sys;
  if (in.kind == ReductionInput::Kind::kModes) {
    if (o.actuator.empty() || o.sensor.empty())
      throw std::invalid_argument(in.name +
                                  ": modes need --actuator NODE:DIR and --sensor NODE:DIR");
    r.actuator = data::parse_dof(o.actuator, "--actuator");
    r.sensor = data::parse_dof(o.sensor, "--sensor");
    r.output = o.output;
    try {
      sys = modal_state_space(in.modes, *r.actuator, *r.sensor, o.output);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(in.name + ": " + e.what());
    }
    r.source = in.fit_result.empty() ? "uff55" : "fit";
    r.fit_result = in.fit_result;
    r.mode_count = in.modes.modes.size();
  } else {
    sys = in.system;
    r.source = "state-space";
  }
  r.states = int(sys.n());
  r.inputs = int(sys.m());
  r.outputs = int(sys.p());
  // Component costs (Skelton) of each mode, and the note's indices from the resonances.
  // One Schur form serves the eigenvectors and the balanced truncation, one modal form the
  // costs, the resonances and the error grid (dense n = 2000: three eigendecompositions
  // and two Schur forms were 10 s of the request). A modal A's Schur form costs O(n²).
  try {
    sys.validate_continuous("reduce");  // before any O(n³) work
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(in.name + ": " + e.what());
  }
  const linalg::RealSchur schur = linalg::real_schur(sys.A);
  std::optional<ModalForm> modal;
  try {
    modal = modal_form_with_condition(sys, 1e10, &schur);
    r.costs = modal_costs(modal->system);
  } catch (const std::invalid_argument& e) {
    r.costs_error = e.what();
  }
  const ModalForm* shared_modal = modal ? &*modal : nullptr;
  const auto resonances = resonances_from_model(sys, -1, shared_modal);
  r.indices = test_data_indices(resonances);
  if (has_channels(o)) r.channel_dynamics = channel_section_model(sys, resonances, o);
  if (o.method == ReductionMethod::kBalanced || o.method == ReductionMethod::kBalancingFree) {
    BalancedTruncationOptions bo;
    bo.order = o.order;
    bo.tolerance = o.tolerance;
    bo.method = o.method == ReductionMethod::kBalanced ? BalancingMethod::kSquareRoot
                                                       : BalancingMethod::kBalancingFree;
    bo.model_modal_form = shared_modal;
    bo.model_schur = &schur;
    const auto bt = balanced_truncation(sys, bo);
    // The HSVs come from the truncation's Schur form (the request's) and Gramian factors,
    // which hankel_singular_values computes the same way (the same defaults): not twice.
    r.hsv = bt.hsv;
    r.unstable_states = bt.n_unstable;
    r.order = bt.order;
    r.error_bound = bt.error_bound;
    r.hinf_error = bt.hinf_error;
    r.hinf_frequency = bt.hinf_frequency;
    r.reduced = bt.reduced;
  } else {
    const HsvResult hsv = hankel_singular_values(sys);
    r.hsv = hsv.hsv;
    r.unstable_states = hsv.n_unstable;
    ModalTruncationOptions mo;
    mo.order = o.order;
    mo.tolerance = o.tolerance;
    mo.ranking = o.method == ReductionMethod::kCost ? ModalRanking::kCost
                                                    : ModalRanking::kHankelSingularValue;
    const auto mt = modal_truncation(modal ? modal->system : modal_form(sys), mo);
    r.order = mt.order;
    r.hinf_error = mt.hinf_error;
    r.hinf_frequency = mt.hinf_frequency;
    r.reduced = mt.reduced;
  }
  if (o.include_response) {
    r.response_frequency_hz = log_frequency_grid_hz(sys, o.response_points);
    r.response_full = response_norm(sys, r.response_frequency_hz);
    r.response_reduced = response_norm(r.reduced, r.response_frequency_hz);
  }
  return r;
}

nlohmann::ordered_json reduction_report_json(const ReductionReport& r) {
  json out;
  out["source"] = r.source;
  if (!r.fit_result.empty()) out["fit_result"] = r.fit_result;
  if (r.actuator) {
    out["actuator"] = data::dof_string(*r.actuator);
    out["sensor"] = data::dof_string(*r.sensor);
    out["output_quantity"] = to_string(r.output);
    out["modes"] = r.mode_count;
  }
  out["states"] = r.exact_model ? json(r.states) : json(nullptr);
  out["inputs"] = r.inputs;
  out["outputs"] = r.outputs;
  out["method"] = to_string(r.method);
  json from_res = json::array(), idx = json::array();
  for (const auto& i : r.indices.modes) {
    from_res.push_back(i.hsv);
    idx.push_back(index_json(i));
  }
  if (r.exact_model) {
    out["hankel_singular_values"] = vec(r.hsv);
    out["unstable_states_kept"] = r.unstable_states;
    if (!r.costs_error.empty()) out["component_costs_error"] = r.costs_error;
    json costs = json::array();
    for (const auto& mode : r.costs.modes)
      costs.push_back({{"frequency_hz", mode.omega / kTwoPi},
                       {"damping_ratio", mode.zeta},
                       {"cost", io::finite_or_null<json>(mode.cost)},
                       {"h2_norm", io::finite_or_null<json>(mode.h2_norm)}});
    out["component_costs"] = costs;
    out["hankel_singular_values_from_resonances"] = from_res;
    out["resonance_indices"] = idx;
    out["resonance_norm"] = "spectral norm (largest singular value) of H(jw) at each resonance";
  } else {
    out["hankel_singular_values"] = nullptr;
    out["unstable_states_kept"] = 0;
    out["component_costs"] = nullptr;
    out["hankel_singular_values_from_resonances"] = from_res;
    for (size_t k = 0; k < r.frf_resonances.size(); ++k) {
      idx[k]["lower_hz"] = r.frf_resonances[k].lower_hz;
      idx[k]["upper_hz"] = r.frf_resonances[k].upper_hz;
      idx[k]["phase_turn_deg"] = r.frf_resonances[k].phase_turn_deg;
    }
    out["resonance_indices"] = idx;
    json rej = json::array();
    for (const auto& p : r.rejected_peaks)
      rej.push_back({{"frequency_hz", p.frequency_hz},
                     {"peak_norm", p.peak_norm},
                     {"apparent_damping_ratio", p.apparent_damping_ratio},
                     {"phase_turn_deg", p.phase_turn_deg},
                     {"reason", p.reason}});
    out["rejected_peaks"] = rej;
    out["resonance_norm"] =
        r.channel_dynamics
            ? std::string("after removing the actuator/sensor dynamics: ") + kChannelNorm
            : std::string(
                  "spectral norm (largest singular value) of the measured H(jw) at each "
                  "resonance peak");
  }
  if (r.channel_dynamics) out["channel_dynamics"] = channel_json(*r.channel_dynamics);
  if (r.exact_model) {
    out["order"] = r.order;
    out["error_bound"] =
        r.error_bound ? json(*r.error_bound) : json(nullptr);  // none for modal truncation
    out["hinf_error"] = io::finite_or_null<json>(r.hinf_error);
    out["hinf_frequency_hz"] = io::finite_or_null<json>(r.hinf_frequency / kTwoPi);
    out["model"] = {{"A", io::matrix_to_json(r.reduced.A)},
                    {"B", io::matrix_to_json(r.reduced.B)},
                    {"C", io::matrix_to_json(r.reduced.C)},
                    {"D", io::matrix_to_json(r.reduced.D)}};
    if (!r.response_frequency_hz.empty())
      out["frequency_response"] = {{"frequency_hz", r.response_frequency_hz},
                                   {"full", r.response_full},
                                   {"reduced", r.response_reduced}};
  } else {
    out["kept_modes"] = r.kept_modes;  // 1-based, in ranking order
    out["order"] = r.order;
    out["error_bound"] = r.error_bound ? json(*r.error_bound) : json(nullptr);
    out["hinf_error"] = nullptr;
    out["hinf_frequency_hz"] = nullptr;
    out["model"] = nullptr;
    out["note"] =
        "FRFs only: the Hankel singular values and costs come from the resonances (journal note 3, "
        "Eqs. 2-4); there is no state-space model, so no exact HSVs, no reduced model and no "
        "H-infinity "
        "error. Give UFF 55 modes with --actuator/--sensor for a model.";
    if (!r.response_frequency_hz.empty())
      out["frequency_response"] = {{"frequency_hz", r.response_frequency_hz},
                                   {"measured", r.response_measured}};
  }
  return out;
}

}  // namespace modalab::core::reduction
