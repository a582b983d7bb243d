// Synthesis spec parsing (CONTRACT.md) and the `synth` JSON result.
#include "core/synthesis/spec.h"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/io/text_file.h"
#include "core/io/uff.h"
#include "core/modal/test_file.h"
#include "core/modal/uff_modes.h"

namespace modalab::core::synthesis {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& where, const std::string& who, const std::string& what) {
  throw std::invalid_argument(where + ": " + who + ": " + what);
}

double number(const json& j, const char* key, const std::string& where, const std::string& who) {
  if (!j.contains(key)) bad(where, who, std::string("missing \"") + key + "\"");
  if (!j[key].is_number()) bad(where, who, std::string("\"") + key + "\" is not a number");
  return j[key].get<double>();
}

Eigen::Vector3d vec3(const json& j, const char* key, const std::string& where,
                     const std::string& who) {
  if (!j.contains(key)) bad(where, who, std::string("missing \"") + key + "\"");
  const json& v = j[key];
  if (!v.is_array() || v.size() != 3)
    bad(where, who, std::string("\"") + key + "\" is not [x, y, z]");
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) {
    if (!v[i].is_number()) bad(where, who, std::string("\"") + key + "\" holds a non-number");
    out(i) = v[i].get<double>();
  }
  return out;
}

std::filesystem::path resolve(const std::filesystem::path& base, const std::string& file) {
  const std::filesystem::path p(file);
  return p.is_absolute() ? p : base / p;
}

io::UffFile read_for(const std::filesystem::path& file, const std::string& where,
                     const std::string& who) {
  try {
    io::UffFile uff = io::read_uff(file);
    io::require_si_units(uff, file);  // modes and geometry are used as SI
    return uff;
  } catch (const std::exception& e) {
    bad(where, who, e.what());
  }
}

// "residual_flexibility": {"points": [[x, y, z], ...], and "matrix": 6p × 6p rows, or
// "blocks": one 6 × 6 per point (no coupling between points)}. Content checks (symmetry,
// semi-definiteness) are validate_residual_flexibility's, here with the spec's name.
ResidualFlexibility parse_residual(const json& j, const std::string& where,
                                   const std::string& who) {
  const std::string what = who + " residual_flexibility";
  if (!j.is_object()) bad(where, who, "\"residual_flexibility\" is not an object");
  if (!j.contains("points") || !j["points"].is_array() || j["points"].empty())
    bad(where, what, "\"points\" is missing or empty");
  ResidualFlexibility r;
  r.source = "spec";
  for (const json& p : j["points"]) {
    if (!p.is_array() || p.size() != 3) bad(where, what, "a point is not [x, y, z]");
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) {
      if (!p[i].is_number()) bad(where, what, "a point holds a non-number");
      v(i) = p[i].get<double>();
    }
    r.points.push_back(v);
  }
  const Eigen::Index n = 6 * static_cast<Eigen::Index>(r.points.size());
  auto square = [&](const json& m, Eigen::Index size, const std::string& name) {
    if (!m.is_array() || static_cast<Eigen::Index>(m.size()) != size)
      bad(where, what,
          name + " is not " + std::to_string(size) + " rows (6 DOFs per point, " +
              std::to_string(r.points.size()) + " points)");
    Eigen::MatrixXd out(size, size);
    for (Eigen::Index i = 0; i < size; ++i) {
      const json& row = m[static_cast<size_t>(i)];
      if (!row.is_array() || static_cast<Eigen::Index>(row.size()) != size)
        bad(where, what,
            name + " row " + std::to_string(i + 1) + " does not hold " + std::to_string(size) +
                " numbers");
      for (Eigen::Index k = 0; k < size; ++k) {
        if (!row[static_cast<size_t>(k)].is_number())
          bad(where, what, name + " holds a non-number (row " + std::to_string(i + 1) + ")");
        out(i, k) = row[static_cast<size_t>(k)].get<double>();
      }
    }
    return out;
  };
  if (j.contains("matrix") == j.contains("blocks"))
    bad(where, what,
        "give exactly one of \"matrix\" (6p × 6p) and \"blocks\" (one 6 × 6 per point)");
  if (j.contains("matrix")) {
    r.matrix = square(j["matrix"], n, "\"matrix\"");
  } else {
    const json& b = j["blocks"];
    if (!b.is_array() || b.size() != r.points.size())
      bad(where, what, "\"blocks\" does not hold one 6 × 6 matrix per point");
    r.matrix = Eigen::MatrixXd::Zero(n, n);
    for (size_t k = 0; k < b.size(); ++k)
      r.matrix.block<6, 6>(6 * static_cast<Eigen::Index>(k), 6 * static_cast<Eigen::Index>(k)) =
          square(b[k], 6, "block " + std::to_string(k + 1));
  }
  try {
    validate_residual_flexibility(r, who);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(where + ": " + e.what());
  }
  return r;
}

}  // namespace

SynthesisSpec parse_synthesis_spec(const std::string& json_text,
                                   const std::filesystem::path& base_dir,
                                   const std::string& where) {
  json root;
  try {
    root = json::parse(json_text);
  } catch (const json::exception&
               e) {  // parse_error, and out_of_range for a number beyond double (fuzz finding)
    throw std::invalid_argument(where + ": not JSON: " + e.what());
  }
  if (!root.is_object()) throw std::invalid_argument(where + ": the spec is not a JSON object");
  if (!root.contains("components") || !root["components"].is_array() || root["components"].empty())
    throw std::invalid_argument(where + ": \"components\" is missing or empty");
  SynthesisSpec spec;
  int ordinal = 0;
  for (const json& jc : root["components"]) {
    ++ordinal;
    std::string who = "component #" + std::to_string(ordinal);
    if (!jc.is_object()) bad(where, who, "is not an object");
    if (!jc.contains("name") || !jc["name"].is_string() || jc["name"].get<std::string>().empty())
      bad(where, who, "missing \"name\"");
    Component c;
    c.name = jc["name"].get<std::string>();
    who = "component " + c.name;
    if (jc.contains("boundary") && !jc["boundary"].is_string())
      bad(where, who, "\"boundary\" must be \"free\" or \"constrained\"");
    const std::string boundary = jc.value("boundary", std::string("constrained"));
    if (boundary == "free")
      c.boundary = Boundary::kFree;
    else if (boundary == "constrained")
      c.boundary = Boundary::kConstrained;
    else
      bad(where, who, "\"boundary\" is '" + boundary + "', not \"constrained\" or \"free\"");
    if (jc.contains("polynomial_order")) {
      if (!jc["polynomial_order"].is_number_integer())
        bad(where, who, "\"polynomial_order\" is not an integer");
      c.polynomial_order = jc["polynomial_order"].get<int>();
      if (c.polynomial_order < 1 || c.polynomial_order > 6)
        bad(where, who,
            "\"polynomial_order\" " + std::to_string(c.polynomial_order) +
                " is not 1..6 (the note uses up to 4)");
    }
    if (jc.contains("rigid_body")) {
      const json& rb = jc["rigid_body"];
      if (!rb.is_object()) bad(where, who, "\"rigid_body\" is not an object");
      RigidBodyProperties p;
      p.mass_kg = number(rb, "mass", where, who + " rigid_body");
      p.center_m = vec3(rb, "center", where, who + " rigid_body");
      if (!rb.contains("inertia") || !rb["inertia"].is_array() || rb["inertia"].size() != 3)
        bad(where, who, "rigid_body \"inertia\" is not a 3 × 3 array");
      for (int r = 0; r < 3; ++r) {
        const json& row = rb["inertia"][r];
        if (!row.is_array() || row.size() != 3)
          bad(where, who, "rigid_body \"inertia\" is not a 3 × 3 array");
        for (int k = 0; k < 3; ++k) {
          if (!row[k].is_number()) bad(where, who, "rigid_body \"inertia\" holds a non-number");
          p.inertia_kg_m2(r, k) = row[k].get<double>();
        }
      }
      if (rb.contains("motions")) {
        static const char* names[6] = {"tx", "ty", "tz", "rx", "ry", "rz"};
        p.motions.fill(false);
        for (const json& m : rb["motions"]) {
          int k = -1;
          for (int i = 0; i < 6; ++i)
            if (m.is_string() && m.get<std::string>() == names[i]) k = i;
          if (k < 0)
            bad(where, who,
                "rigid_body \"motions\" holds " + m.dump() + ", not one of tx ty tz rx ry rz");
          p.motions[k] = true;
        }
      }
      try {
        p.validate(who);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(where + ": " + e.what());
      }
      c.rigid_body = p;
    } else if (c.boundary == Boundary::kFree) {
      bad(where, who, "is free but has no \"rigid_body\" (mass, center, inertia)");
    }
    if (jc.contains("residual_flexibility"))
      c.residual_flexibility = parse_residual(jc["residual_flexibility"], where, who);
    if (!jc.contains("modes") || !jc["modes"].is_string())
      bad(where, who, "missing \"modes\" (a UFF 55 file)");
    const std::filesystem::path modes_file = resolve(base_dir, jc["modes"].get<std::string>());
    const io::UffFile modes_uff = read_for(modes_file, where, who);
    io::UffFile geometry_uff;
    if (jc.contains("geometry")) {
      if (!jc["geometry"].is_string()) bad(where, who, "\"geometry\" is not a file name");
      geometry_uff = read_for(resolve(base_dir, jc["geometry"].get<std::string>()), where, who);
    }
    for (const io::UffFile* f : {&modes_uff, static_cast<const io::UffFile*>(&geometry_uff)})
      for (const io::UffNode& n : f->nodes) {
        if (n.coord_system != 0 && n.coord_system != 1)
          bad(where, who,
              "node " + std::to_string(n.id) + " is defined in coordinate system " +
                  std::to_string(n.coord_system) + "; only global coordinates are read");
        c.nodes[n.id] = {n.xyz[0], n.xyz[1], n.xyz[2]};
      }
    for (const io::UffFile* f : {&modes_uff, static_cast<const io::UffFile*>(&geometry_uff)})
      for (const io::UffTraceLine& t : f->traces) {
        std::vector<int> line;
        for (int id : t.nodes) {
          if (id == 0) {  // the pen lifts
            if (line.size() > 1) c.trace_lines.push_back(line);
            line.clear();
          } else {
            line.push_back(id);
          }
        }
        if (line.size() > 1) c.trace_lines.push_back(line);
      }
    try {
      c.modes = modal::modal_model_from_uff(modes_uff, modes_file);
    } catch (const std::invalid_argument& e) {
      bad(where, who, e.what());
    }
    spec.components.push_back(std::move(c));
  }

  if (root.contains("joints")) {
    if (!root["joints"].is_array())
      throw std::invalid_argument(where + ": \"joints\" is not an array");
    ordinal = 0;
    for (const json& jj : root["joints"]) {
      ++ordinal;
      std::string who = "joint #" + std::to_string(ordinal);
      if (!jj.is_object()) bad(where, who, "is not an object");
      if (!jj.contains("name") || !jj["name"].is_string()) bad(where, who, "missing \"name\"");
      Joint j;
      j.name = jj["name"].get<std::string>();
      who = "joint " + j.name;
      for (const char* end : {"a", "b"}) {
        if (!jj.contains(end) || !jj[end].is_object())
          bad(where, who, std::string("missing end \"") + end + "\"");
        const json& je = jj[end];
        if (!je.contains("component") || !je["component"].is_string())
          bad(where, who, std::string("end ") + end + " has no \"component\"");
        JointEnd e{je["component"].get<std::string>(),
                   vec3(je, "point", where, who + " end " + end)};
        (end[0] == 'a' ? j.a : j.b) = e;
      }
      if (jj.contains("beam") == jj.contains("springs"))
        bad(where, who, "give exactly one of \"beam\" and \"springs\"");
      if (jj.contains("beam")) {
        const json& b = jj["beam"];
        BeamProperties p;
        p.EA = number(b, "EA", where, who + " beam");
        p.EIy = number(b, "EIy", where, who + " beam");
        p.EIz = number(b, "EIz", where, who + " beam");
        p.GJ = number(b, "GJ", where, who + " beam");
        if (b.contains("y_axis")) p.y_axis = vec3(b, "y_axis", where, who + " beam");
        for (double v : {p.EA, p.EIy, p.EIz, p.GJ})
          if (v < 0) bad(where, who, "beam stiffness must be >= 0");
        j.beam = p;
      } else {
        const json& s = jj["springs"];
        SpringProperties p;
        static const char* names[6] = {"kx", "ky", "kz", "krx", "kry", "krz"};
        for (int i = 0; i < 6; ++i) {
          p.k[i] = s.contains(names[i]) ? number(s, names[i], where, who + " springs") : 0.0;
          if (p.k[i] < 0) bad(where, who, std::string("spring ") + names[i] + " must be >= 0");
        }
        j.springs = p;
      }
      spec.joints.push_back(std::move(j));
    }
  }
  if (root.contains("test")) {
    if (!root["test"].is_string())
      throw std::invalid_argument(where + ": \"test\" is not a file name");
    spec.test_file = resolve(base_dir, root["test"].get<std::string>());
    try {
      spec.test = modal::load_test_file(spec.test_file, {modal::TestFile::Kind::kModes}).modes;
    } catch (const std::exception& e) {
      bad(where, "test", e.what());
    }
  }
  if (root.contains("identify")) {
    const json& list = root["identify"];
    if (!list.is_array() || list.empty())
      throw std::invalid_argument(where +
                                  ": \"identify\" is not a non-empty array of "
                                  "{\"joints\": [...], \"quantity\": ...}");
    for (size_t i = 0; i < list.size(); ++i) {
      const std::string who = "identify[" + std::to_string(i) + "]";
      const json& e = list[i];
      if (!e.is_object()) bad(where, who, "is not an object");
      JointParameter p;
      if (!e.contains("joints") || !e["joints"].is_array() || e["joints"].empty())
        bad(where, who, "\"joints\" must be a non-empty array of joint names");
      for (const json& name : e["joints"]) {
        if (!name.is_string()) bad(where, who, "a joint name is not a string");
        const std::string n = name.get<std::string>();
        if (std::none_of(spec.joints.begin(), spec.joints.end(),
                         [&](const Joint& j) { return j.name == n; }))
          bad(where, who, "no joint named \"" + n + "\" in the spec");
        p.joints.push_back(n);
      }
      if (e.contains("quantity")) {
        if (!e["quantity"].is_string()) bad(where, who, "\"quantity\" is not a string");
        p.quantity = e["quantity"].get<std::string>();
      }
      if (e.contains("label")) {
        if (!e["label"].is_string()) bad(where, who, "\"label\" is not a string");
        p.label = e["label"].get<std::string>();
      }
      IdentificationOptions check;
      check.parameters = {p};
      try {
        check.validate();
      } catch (const std::invalid_argument& err) {
        bad(where, who, err.what());
      }
      spec.identify.push_back(std::move(p));
    }
    if (!spec.test)
      throw std::invalid_argument(where +
                                  ": \"identify\" needs a \"test\" to identify the joints from");
  }
  return spec;
}

SynthesisSpec read_synthesis_spec(const std::filesystem::path& spec_file) {
  return parse_synthesis_spec(io::read_text_file(spec_file, "the synthesis spec"),
                              spec_file.parent_path(), spec_file.filename().string());
}

json synthesis_result_to_json(const SynthesisResult& r) {
  auto v3 = [](const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); };
  json modes = json::array();
  for (const SynthesizedMode& m : r.modes) {
    json shape = json::array();
    for (size_t i = 0; i < r.dofs.size(); ++i) {
      const SynthesisDof& d = r.dofs[i];
      shape.push_back({{"component", r.components[d.component].name},
                       {"node", d.dof.node},
                       {"direction", d.dof.direction},
                       {"re", m.shape(static_cast<Eigen::Index>(i))},
                       {"im", 0.0}});
    }
    modes.push_back({{"frequency_hz", m.frequency_hz}, {"shape", shape}});
  }
  json comparison = json::array();
  for (const ComparisonRow& c : r.comparison) {
    json row{
        {"test_hz", c.test_hz}, {"mac", c.mac}, {"name", c.name}, {"test_mode", c.test_mode + 1}};
    if (c.synthesis_mode >= 0) {
      row["synthesis_hz"] = c.synthesis_hz;
      row["error_percent"] = c.error_percent;
      row["synthesis_mode"] = c.synthesis_mode + 1;
    } else {
      row["synthesis_hz"] = nullptr;
      row["error_percent"] = nullptr;
      row["synthesis_mode"] = nullptr;
    }
    comparison.push_back(row);
  }
  json components = json::array();
  for (const ComponentReport& c : r.components) {
    json fits = json::array();
    for (const JointEndFit& f : c.fits)
      fits.push_back({{"joint", f.joint},
                      {"end", std::string(1, f.end)},
                      {"point", v3(f.point)},
                      {"order", f.order},
                      {"degree_x", f.degree_x},
                      {"degree_y", f.degree_y},
                      {"order_reason", f.order_reason},
                      {"condition_number", f.condition_number},
                      {"max_relative_residual", f.max_relative_residual},
                      {"worst_mode", f.worst_mode + 1},
                      {"height_m", f.height_m}});
    components.push_back({{"name", c.name},
                          {"boundary", c.boundary == Boundary::kFree ? "free" : "constrained"},
                          {"elastic_modes", c.elastic_modes},
                          {"rigid_modes", c.rigid_modes},
                          {"measured_dofs", c.measured_dofs},
                          {"measured_axis", v3(c.measured_axis)},
                          {"plane",
                           {{"origin", v3(c.plane.origin)},
                            {"e1", v3(c.plane.e1)},
                            {"e2", v3(c.plane.e2)},
                            {"normal", v3(c.plane.normal)},
                            {"tilt_deg", c.plane.tilt_deg},
                            {"flatness_rms_m", c.plane.flatness_rms_m}}},
                          {"fits", fits}});
    if (!c.residual_source.empty())
      components.back()["residual_flexibility"] = {
          {"source", c.residual_source},
          {"max_translation_m_per_n", c.residual_max_translation},
          {"max_rotation_rad_per_nm", c.residual_max_rotation}};
  }
  json out{{"modes", modes},
           {"components", components},
           {"coordinates", r.coordinates.size()},
           {"warnings", r.warnings}};
  if (!r.comparison.empty()) out["comparison"] = comparison;
  out["residual_flexibility_applied"] = r.residual_flexibility_applied;
  return out;
}

}  // namespace modalab::core::synthesis
