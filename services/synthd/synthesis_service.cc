// Journal note 1 on request: the spec's components (measured modes, rigid bodies) and
// joints synthesized into the structure's modes, compared with a complete-structure test.
#include "services/synthd/synthesis_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/synthesis/fbs.h"
#include "core/synthesis/spec.h"
#include "core/synthesis/synthesis.h"
#include "services/common/rpc.h"

namespace modalab::services {
using json = nlohmann::json;
namespace syn = core::synthesis;

namespace {

// A joint's stiffness values, for reports: the beam's EA, EIy, EIz, GJ or the springs.
json joint_stiffness_json(const syn::Joint& j) {
  if (j.beam) return {{"EA", j.beam->EA}, {"EIy", j.beam->EIy}, {"EIz", j.beam->EIz}, {"GJ", j.beam->GJ}};
  json k = json::object();
  if (j.springs) {
    const char* names[] = {"kx", "ky", "kz", "krx", "kry", "krz"};
    for (size_t i = 0; i < 6; ++i) k[names[i]] = j.springs->k[i];
  }
  return k;
}

// The identification of joint stiffness from the test (a "synth" extension of CONTRACT.md):
// each factor with its 1-sigma, the joints before and after, how the numerics went.
json identification_json(const std::vector<syn::Joint>& given, const syn::IdentificationResult& id) {
  json params = json::array();
  for (const auto& p : id.parameters)
    params.push_back({{"label", p.label}, {"factor", p.factor}, {"factor_std", p.factor_std},
                      {"factor_std_prior", p.factor_std_prior}, {"relative_std", p.relative_std}});
  json joints = json::array();
  for (size_t i = 0; i < id.joints.size() && i < given.size(); ++i)
    joints.push_back({{"name", id.joints[i].name}, {"given", joint_stiffness_json(given[i])},
                      {"identified", joint_stiffness_json(id.joints[i])}});
  json before = json::array();
  for (const auto& r : id.initial_comparison)
    before.push_back({{"test_hz", r.test_hz},
                      {"synthesis_hz", r.synthesis_mode >= 0 ? json(r.synthesis_hz) : json()},
                      {"error_percent", r.synthesis_mode >= 0 ? json(r.error_percent) : json()},
                      {"mac", r.synthesis_mode >= 0 ? json(r.mac) : json()}});
  return {{"parameters", params}, {"joints", joints}, {"initial_comparison", before},
          {"converged", id.converged}, {"termination", id.termination}, {"iterations", id.iterations},
          {"repairings", id.repairings}, {"residuals", id.residuals}, {"initial_cost", id.initial_cost},
          {"final_cost", id.final_cost}, {"jacobian_condition", id.jacobian_condition},
          {"warnings", id.warnings}};
}

// The measured nodes' coordinates (m) of every component, for plots of the shapes.
json geometry_json(const syn::SynthesisSpec& spec, const syn::SynthesisResult& r) {
  json out = json::array();
  std::vector<std::pair<int, int>> seen;  // (component, node)
  for (const syn::SynthesisDof& d : r.dofs) {
    const std::pair<int, int> key{d.component, d.dof.node};
    if (std::find(seen.begin(), seen.end(), key) != seen.end()) continue;
    seen.push_back(key);
    const syn::Component& c = spec.components[static_cast<size_t>(d.component)];
    const auto it = c.nodes.find(d.dof.node);
    if (it == c.nodes.end()) continue;  // prepare_synthesis rejects this; be safe
    out.push_back({{"component", c.name}, {"node", d.dof.node}, {"x", it->second.x()},
                   {"y", it->second.y()}, {"z", it->second.z()}});
  }
  return out;
}

// MAC of every test mode (rows) with the first synthesized modes (columns) over the DOFs
// they share (syn::shared_dofs, syn::mac_at_shared_dofs: the same as the comparison).
json mac_matrix_json(const syn::SynthesisResult& r, const core::modal::ModalModel& test) {
  const syn::SharedDofs shared = syn::shared_dofs(r.dofs, test);
  double top_hz = 0;
  for (const auto& m : test.modes) top_hz = std::max(top_hz, m.frequency_hz);
  size_t columns = 0;
  while (columns < r.modes.size() &&
         (columns < test.modes.size() || r.modes[columns].frequency_hz <= 1.5 * top_hz))
    ++columns;
  const Eigen::MatrixXd mac = syn::mac_at_shared_dofs(
      shared.test_shapes(test), shared.synthesis_shapes(r.modes).leftCols(static_cast<Eigen::Index>(columns)));
  json values = json::array(), test_hz = json::array(), synth_hz = json::array();
  for (size_t k = 0; k < columns; ++k) synth_hz.push_back(r.modes[k].frequency_hz);
  for (size_t t = 0; t < test.modes.size(); ++t) {
    json row = json::array();
    for (size_t k = 0; k < columns; ++k) row.push_back(mac(static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(k)));
    values.push_back(row);
    test_hz.push_back(test.modes[t].frequency_hz);
  }
  return {{"values", values}, {"test_hz", test_hz}, {"synthesis_hz", synth_hz},
          {"shared_dofs", shared.size()}};
}

// LM-FBS of the components' modal FRFs next to the modal synthesis (synthesize_spec, fbs).
json fbs_json(const syn::SynthesisSpec& spec, const syn::SynthesisResult& result, json& out) {
  double lo = 0, hi = 0;
  for (const auto& m : result.modes)
    if (m.frequency_hz > 1e-6 && m.shape.squaredNorm() > 0) {
      lo = 0.5 * m.frequency_hz;
      break;
    }
  if (spec.test)
    for (const auto& m : spec.test->modes) hi = std::max(hi, 1.2 * m.frequency_hz);
  if (hi <= 0 && !result.modes.empty())
    hi = 1.2 * result.modes[std::min<size_t>(9, result.modes.size() - 1)].frequency_hz;
  if (!(lo > 0) || !(hi > lo))
    throw std::invalid_argument("fbs: no band to sample (no elastic synthesized mode below the "
                                "test's highest frequency)");
  syn::FbsOptions o;
  for (double f = lo; f <= hi; f *= 1.001) o.frequencies_hz.push_back(f);
  // One input per component: its measured DOF farthest from the centroid of its nodes (a
  // corner sees bending and torsion modes alike).
  json inputs = json::array();
  for (size_t c = 0; c < spec.components.size(); ++c) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int count = 0, best = -1;
    for (const auto& d : result.dofs)
      if (d.component == static_cast<int>(c)) centroid += spec.components[c].nodes.at(d.dof.node), ++count;
    if (count == 0) continue;
    centroid /= count;
    double far = -1;
    for (size_t i = 0; i < result.dofs.size(); ++i) {
      const auto& d = result.dofs[i];
      if (d.component != static_cast<int>(c)) continue;
      const double dist = (spec.components[c].nodes.at(d.dof.node) - centroid).norm();
      if (dist > far) far = dist, best = static_cast<int>(i);
    }
    o.inputs.push_back(best);
    inputs.push_back({{"component", spec.components[c].name},
                      {"node", result.dofs[best].dof.node},
                      {"direction", result.dofs[best].dof.direction}});
  }
  const syn::FbsResult r = syn::fbs_synthesize(spec.components, spec.joints, o);
  if (out.contains("comparison"))
    for (json& row : out["comparison"]) {
      row["fbs_hz"] = nullptr;
      if (row["synthesis_hz"].is_null()) continue;
      const double f = row["synthesis_hz"].get<double>();
      double nearest = 0;
      for (double p : r.peaks_hz)
        if (nearest == 0 || std::abs(p - f) < std::abs(nearest - f)) nearest = p;
      if (nearest > 0 && std::abs(nearest - f) <= 0.05 * f) row["fbs_hz"] = nearest;
    }
  return {{"lines", o.frequencies_hz.size()},
          {"band_hz", {lo, o.frequencies_hz.back()}},
          {"damping_ratio", o.damping_ratio},
          {"joint_loss_factor", o.joint_loss_factor},
          {"max_condition", r.max_condition},
          {"peaks_hz", r.peaks_hz},
          {"inputs", inputs}};
}

}  // namespace

std::string synthesize_spec(const std::string& spec_json, const std::filesystem::path& base_dir,
                            const std::string& where, const SynthesisProgress& progress, bool fbs) {
  auto stage = [&](float f, const std::string& s) {
    if (progress) progress(f, s);
  };
  stage(0.0f, "reading the spec and its UFF files");
  syn::SynthesisSpec spec = syn::parse_synthesis_spec(spec_json, base_dir, where);
  json identification;
  if (!spec.identify.empty()) {
    // The joints' stiffness from the test first; everything below then uses the
    // identified joints (the comparison shows how well they fit).
    stage(0.1f, "identifying " + std::to_string(spec.identify.size()) + " joint stiffness factors from " +
                    spec.test_file.filename().string());
    syn::IdentificationOptions io;
    io.parameters = spec.identify;
    syn::IdentificationResult id;
    try {
      id = syn::identify_joint_stiffness(spec.components, spec.joints, *spec.test, io);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
    identification = identification_json(spec.joints, id);
    spec.joints = id.joints;
  }
  stage(0.3f, "synthesizing " + std::to_string(spec.components.size()) + " components, " +
                  std::to_string(spec.joints.size()) + " joints");
  syn::SynthesisResult result;
  try {
    result = syn::synthesize(spec.components, spec.joints);
    if (spec.test) {
      stage(0.8f, "comparing with " + spec.test_file.filename().string());
      result.comparison = syn::compare_with_test(result, *spec.test, {}, &result.warnings);
    }
  } catch (const std::invalid_argument& e) {
    // prepare_synthesis names the component or joint; add which spec it is.
    throw std::invalid_argument(where + ": " + e.what());
  }
  json out = syn::synthesis_result_to_json(result);
  if (!identification.is_null()) out["identification"] = identification;
  if (result.residual_flexibility_applied && spec.test && out.contains("comparison")) {
    // Show what the residual flexibility did: the same comparison without it, as
    // "uncorrected_*" keys on each row (an extension of CONTRACT.md's comparison rows).
    stage(0.9f, "comparing without the residual flexibility");
    syn::SynthesisOptions plain;
    plain.use_residual_flexibility = false;
    try {
      syn::SynthesisResult u = syn::synthesize(spec.components, spec.joints, plain);
      const auto rows = syn::compare_with_test(u, *spec.test, plain);
      for (size_t i = 0; i < rows.size() && i < out["comparison"].size(); ++i) {
        json& row = out["comparison"][i];
        if (rows[i].synthesis_mode >= 0) {
          row["uncorrected_synthesis_hz"] = rows[i].synthesis_hz;
          row["uncorrected_error_percent"] = rows[i].error_percent;
          row["uncorrected_mac"] = rows[i].mac;
        } else {
          row["uncorrected_synthesis_hz"] = nullptr;
          row["uncorrected_error_percent"] = nullptr;
          row["uncorrected_mac"] = nullptr;
        }
      }
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
  }
  if (fbs) {
    stage(0.95f, "LM-FBS of the components' FRFs");
    try {
      out["fbs"] = fbs_json(spec, result, out);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
  }
  out["geometry"] = geometry_json(spec, result);
  // The components' trace lines whose nodes all have coordinates (others are left out).
  json traces = json::array();
  for (const syn::Component& c : spec.components)
    for (const auto& line : c.trace_lines) {
      json pts = json::array();
      for (int id : line) {
        const auto it = c.nodes.find(id);
        if (it == c.nodes.end()) {
          pts = json();
          break;
        }
        pts.push_back({{"node", id}, {"x", it->second.x()}, {"y", it->second.y()}, {"z", it->second.z()}});
      }
      if (pts.is_array()) traces.push_back({{"component", c.name}, {"points", pts}});
    }
  if (!traces.empty()) out["trace_lines"] = traces;
  if (spec.test) {
    out["test"] = spec.test_file.string();
    out["mac_matrix"] = mac_matrix_json(result, *spec.test);
  }
  stage(1.0f, "done: " + std::to_string(result.modes.size()) + " modes");
  return out.dump();
}

SynthesisService::SynthesisService(Participant& p) {
  server_ = std::make_unique<RequestServer>(p, "synth", [](RequestContext& ctx) {
    const auto& req = ctx.request();
    if (req.kind() != "synth")
      throw std::invalid_argument("synth: unknown request kind '" + req.kind() + "' (synth)");
    const json body = json::parse(req.body_json(), nullptr, false);
    if (body.is_discarded() || !body.is_object() || !body.contains("spec") || !body["spec"].is_object())
      throw std::invalid_argument("synth request needs {\"spec\": {...}, \"base_dir\": \"...\"}");
    if (body.contains("base_dir") && !body["base_dir"].is_string())
      throw std::invalid_argument("synth request: \"base_dir\" is not a string");
    const std::string base = body.value("base_dir", std::string("."));
    const std::string where = body.contains("where") && body["where"].is_string()
                                  ? body["where"].get<std::string>()
                                  : "synth request " + req.request_id();
    HandlerResult r;
    if (body.contains("fbs") && !body["fbs"].is_boolean())
      throw std::invalid_argument("synth request: \"fbs\" is not true or false");
    r.result_json = synthesize_spec(body["spec"].dump(), base, where,
                                    [&](float f, const std::string& s) { ctx.progress(f, s); },
                                    body.value("fbs", false));
    spdlog::info("served {} from {}", req.request_id(), req.client_id());
    return r;
  }, ServeMode::kOneInstance);
}

SynthesisService::~SynthesisService() = default;
uint64_t SynthesisService::served() const { return server_->served(); }
std::string SynthesisService::status_json() const { return server_->status_json(); }

}  // namespace modalab::services
