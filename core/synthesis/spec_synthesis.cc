#include "core/synthesis/spec_synthesis.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace modalab::core::synthesis {

namespace {
using json = nlohmann::json;

// Runs `f`, the message of what it throws prefixed with the spec's name (prepare_synthesis
// names the component or joint; this adds which spec it is).
template <class F>
auto naming(const std::string& where, F&& f) {
  try {
    return f();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(where + ": " + e.what());
  }
}

std::vector<NodePosition> geometry_of(const SynthesisSpec& spec, const SynthesisResult& r) {
  std::vector<NodePosition> out;
  std::vector<std::pair<int, int>> seen;  // (component, node)
  for (const SynthesisDof& d : r.dofs) {
    const std::pair<int, int> key{d.component, d.dof.node};
    if (std::find(seen.begin(), seen.end(), key) != seen.end()) continue;
    seen.push_back(key);
    const Component& c = spec.components[static_cast<size_t>(d.component)];
    const auto it = c.nodes.find(d.dof.node);
    if (it == c.nodes.end()) continue;  // prepare_synthesis rejects this; be safe
    out.push_back({c.name, d.dof.node, it->second});
  }
  return out;
}

std::vector<TraceLine> trace_lines_of(const SynthesisSpec& spec) {
  std::vector<TraceLine> out;
  for (const Component& c : spec.components)
    for (const auto& line : c.trace_lines) {
      TraceLine t{c.name, {}};
      bool complete = true;
      for (int id : line) {
        const auto it = c.nodes.find(id);
        if (it == c.nodes.end()) {
          complete = false;
          break;
        }
        t.points.push_back({c.name, id, it->second});
      }
      if (complete) out.push_back(std::move(t));
    }
  return out;
}

MacMatrix mac_matrix_of(const SynthesisResult& r, const modal::ModalModel& test) {
  const SharedDofs shared = shared_dofs(r.dofs, test);
  double top_hz = 0;
  for (const auto& m : test.modes) top_hz = std::max(top_hz, m.frequency_hz);
  size_t columns = 0;
  while (columns < r.modes.size() &&
         (columns < test.modes.size() || r.modes[columns].frequency_hz <= 1.5 * top_hz))
    ++columns;
  MacMatrix m;
  m.values = mac_at_shared_dofs(shared.test_shapes(test), shared.synthesis_shapes(r.modes).leftCols(
                                                              static_cast<Eigen::Index>(columns)));
  for (size_t k = 0; k < columns; ++k) m.synthesis_hz.push_back(r.modes[k].frequency_hz);
  for (const auto& t : test.modes) m.test_hz.push_back(t.frequency_hz);
  m.shared_dofs = shared.size();
  return m;
}

FbsReport fbs_of(const SynthesisSpec& spec, const SynthesisResult& result) {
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
    throw std::invalid_argument(
        "fbs: no band to sample (no elastic synthesized mode below the "
        "test's highest frequency)");
  FbsReport f;
  for (double hz = lo; hz <= hi; hz *= 1.001) f.options.frequencies_hz.push_back(hz);
  // One input per component: its measured DOF farthest from the centroid of its nodes (a
  // corner sees bending and torsion modes alike).
  for (size_t c = 0; c < spec.components.size(); ++c) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    int count = 0, best = -1;
    for (const auto& d : result.dofs)
      if (d.component == static_cast<int>(c))
        centroid += spec.components[c].nodes.at(d.dof.node), ++count;
    if (count == 0) continue;
    centroid /= count;
    double far = -1;
    for (size_t i = 0; i < result.dofs.size(); ++i) {
      const auto& d = result.dofs[i];
      if (d.component != static_cast<int>(c)) continue;
      const double dist = (spec.components[c].nodes.at(d.dof.node) - centroid).norm();
      if (dist > far) far = dist, best = static_cast<int>(i);
    }
    f.options.inputs.push_back(best);
    f.inputs.emplace_back(spec.components[c].name, result.dofs[size_t(best)].dof);
  }
  f.result = fbs_synthesize(spec.components, spec.joints, f.options);
  return f;
}

json joint_stiffness_json(const Joint& j) {
  if (j.beam)
    return {{"EA", j.beam->EA}, {"EIy", j.beam->EIy}, {"EIz", j.beam->EIz}, {"GJ", j.beam->GJ}};
  json k = json::object();
  if (j.springs) {
    const char* names[] = {"kx", "ky", "kz", "krx", "kry", "krz"};
    for (size_t i = 0; i < 6; ++i) k[names[i]] = j.springs->k[i];
  }
  return k;
}

json identification_json(const std::vector<Joint>& given, const IdentificationResult& id) {
  json params = json::array();
  for (const auto& p : id.parameters)
    params.push_back({{"label", p.label},
                      {"factor", p.factor},
                      {"factor_std", p.factor_std},
                      {"factor_std_prior", p.factor_std_prior},
                      {"relative_std", p.relative_std}});
  json joints = json::array();
  for (size_t i = 0; i < id.joints.size() && i < given.size(); ++i)
    joints.push_back({{"name", id.joints[i].name},
                      {"given", joint_stiffness_json(given[i])},
                      {"identified", joint_stiffness_json(id.joints[i])}});
  json before = json::array();
  for (const auto& r : id.initial_comparison)
    before.push_back({{"test_hz", r.test_hz},
                      {"synthesis_hz", r.synthesis_mode >= 0 ? json(r.synthesis_hz) : json()},
                      {"error_percent", r.synthesis_mode >= 0 ? json(r.error_percent) : json()},
                      {"mac", r.synthesis_mode >= 0 ? json(r.mac) : json()}});
  return {{"parameters", params},
          {"joints", joints},
          {"initial_comparison", before},
          {"converged", id.converged},
          {"termination", id.termination},
          {"iterations", id.iterations},
          {"repairings", id.repairings},
          {"residuals", id.residuals},
          {"initial_cost", id.initial_cost},
          {"final_cost", id.final_cost},
          {"jacobian_condition", id.jacobian_condition},
          {"warnings", id.warnings}};
}

json position_json(const NodePosition& p, bool with_component) {
  json j = {{"node", p.node}, {"x", p.x.x()}, {"y", p.x.y()}, {"z", p.x.z()}};
  if (with_component) j["component"] = p.component;
  return j;
}
}  // namespace

SpecSynthesisReport synthesize_spec(SynthesisSpec spec, const SpecSynthesisOptions& options,
                                    const std::string& where, const SynthesisProgress& progress) {
  auto stage = [&](float f, const std::string& s) {
    if (progress) progress(f, s);
  };
  SpecSynthesisReport report;
  if (!spec.identify.empty()) {
    // The joints' stiffness from the test first; everything below then uses the
    // identified joints (the comparison shows how well they fit).
    stage(0.1f, "identifying " + std::to_string(spec.identify.size()) +
                    " joint stiffness factors from " + spec.test_file.filename().string());
    IdentificationOptions io;
    io.parameters = spec.identify;
    report.identification = naming(where, [&] {
      return identify_joint_stiffness(spec.components, spec.joints, *spec.test, io);
    });
    report.given_joints = spec.joints;
    spec.joints = report.identification->joints;
  }
  stage(0.3f, "synthesizing " + std::to_string(spec.components.size()) + " components, " +
                  std::to_string(spec.joints.size()) + " joints");
  report.result = naming(where, [&] {
    SynthesisResult r = synthesize(spec.components, spec.joints);
    if (spec.test) {
      stage(0.8f, "comparing with " + spec.test_file.filename().string());
      r.comparison = compare_with_test(r, *spec.test, {}, &r.warnings);
    }
    return r;
  });
  if (report.result.residual_flexibility_applied && spec.test &&
      !report.result.comparison.empty()) {
    // What the residual flexibility did: the same comparison without it.
    stage(0.9f, "comparing without the residual flexibility");
    SynthesisOptions plain;
    plain.use_residual_flexibility = false;
    report.uncorrected = naming(where, [&] {
      return compare_with_test(synthesize(spec.components, spec.joints, plain), *spec.test, plain);
    });
  }
  if (options.fbs) {
    stage(0.95f, "LM-FBS of the components' FRFs");
    report.fbs = naming(where, [&] { return fbs_of(spec, report.result); });
  }
  report.geometry = geometry_of(spec, report.result);
  report.trace_lines = trace_lines_of(spec);
  if (spec.test) {
    report.test_file = spec.test_file.string();
    report.mac = mac_matrix_of(report.result, *spec.test);
  }
  stage(1.0f, "done: " + std::to_string(report.result.modes.size()) + " modes");
  return report;
}

SpecSynthesisReport synthesize_spec_text(const std::string& spec_json,
                                         const std::filesystem::path& base_dir,
                                         const std::string& where,
                                         const SpecSynthesisOptions& options,
                                         const SynthesisProgress& progress) {
  if (progress) progress(0.0f, "reading the spec and its UFF files");
  return synthesize_spec(parse_synthesis_spec(spec_json, base_dir, where), options, where,
                         progress);
}

nlohmann::json spec_synthesis_json(const SpecSynthesisReport& report) {
  json out = synthesis_result_to_json(report.result);
  if (report.identification)
    out["identification"] = identification_json(report.given_joints, *report.identification);
  if (report.uncorrected && out.contains("comparison")) {
    const auto& rows = *report.uncorrected;
    for (size_t i = 0; i < rows.size() && i < out["comparison"].size(); ++i) {
      json& row = out["comparison"][i];
      const bool paired = rows[i].synthesis_mode >= 0;
      row["uncorrected_synthesis_hz"] = paired ? json(rows[i].synthesis_hz) : json(nullptr);
      row["uncorrected_error_percent"] = paired ? json(rows[i].error_percent) : json(nullptr);
      row["uncorrected_mac"] = paired ? json(rows[i].mac) : json(nullptr);
    }
  }
  if (report.fbs) {
    const FbsReport& f = *report.fbs;
    if (out.contains("comparison"))
      for (json& row : out["comparison"]) {
        row["fbs_hz"] = nullptr;
        if (row["synthesis_hz"].is_null()) continue;
        const double hz = row["synthesis_hz"].get<double>();
        double nearest = 0;
        for (double p : f.result.peaks_hz)
          if (nearest == 0 || std::abs(p - hz) < std::abs(nearest - hz)) nearest = p;
        if (nearest > 0 && std::abs(nearest - hz) <= 0.05 * hz) row["fbs_hz"] = nearest;
      }
    json inputs = json::array();
    for (const auto& [component, dof] : f.inputs)
      inputs.push_back(
          {{"component", component}, {"node", dof.node}, {"direction", dof.direction}});
    out["fbs"] = {{"lines", f.options.frequencies_hz.size()},
                  {"band_hz", {f.options.frequencies_hz.front(), f.options.frequencies_hz.back()}},
                  {"damping_ratio", f.options.damping_ratio},
                  {"joint_loss_factor", f.options.joint_loss_factor},
                  {"max_condition", f.result.max_condition},
                  {"peaks_hz", f.result.peaks_hz},
                  {"inputs", inputs}};
  }
  json geometry = json::array();
  for (const auto& p : report.geometry) geometry.push_back(position_json(p, true));
  out["geometry"] = geometry;
  json traces = json::array();
  for (const auto& t : report.trace_lines) {
    json pts = json::array();
    for (const auto& p : t.points) pts.push_back(position_json(p, false));
    traces.push_back({{"component", t.component}, {"points", pts}});
  }
  if (!traces.empty()) out["trace_lines"] = traces;
  if (report.mac) {
    out["test"] = report.test_file;
    json values = json::array();
    for (Eigen::Index t = 0; t < report.mac->values.rows(); ++t) {
      json row = json::array();
      for (Eigen::Index k = 0; k < report.mac->values.cols(); ++k)
        row.push_back(report.mac->values(t, k));
      values.push_back(row);
    }
    out["mac_matrix"] = {{"values", values},
                         {"test_hz", report.mac->test_hz},
                         {"synthesis_hz", report.mac->synthesis_hz},
                         {"shared_dofs", report.mac->shared_dofs}};
  }
  return out;
}

}  // namespace modalab::core::synthesis
