#include "core/control/servo_spec.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/io/json_matrix.h"

namespace modalab::core::control {
namespace {
using json = nlohmann::json;

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}

// `key` is the full name in messages, e.g. "lqr".Q.
Eigen::VectorXd diagonal(const json& j, const std::string& where, const std::string& key,
                         Eigen::Index n) {
  if (!j.is_array()) fail(where, key + " must be a list (the diagonal)");
  if (Eigen::Index(j.size()) != n)
    fail(where, key + " has " + std::to_string(j.size()) + " entries, the model needs " +
                    std::to_string(n));
  Eigen::VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!j[size_t(i)].is_number()) fail(where, key + "[" + std::to_string(i) + "] is not a number");
    v(i) = j[size_t(i)].get<double>();
    if (!std::isfinite(v(i))) fail(where, key + "[" + std::to_string(i) + "] is not finite");
  }
  return v;
}

// An output by name (T1, T2, psi, phi for the traction drive; the model's "outputs" names)
// or 0-based index.
int output_index(const json& o, const StateSpace& sys, const std::string& where,
                 const std::string& key) {
  int idx = -1;
  if (o.is_number_integer())
    idx = o.get<int>();
  else if (o.is_string())
    for (size_t k = 0; k < sys.outputs.size(); ++k)
      if (sys.outputs[k] == o.get<std::string>()) idx = int(k);
  if (idx < 0 || idx >= sys.p()) {
    std::string names;
    for (auto& n : sys.outputs) names += " " + n;
    fail(where, key + ": output " + o.dump() + " is not one of the model's outputs:" +
                    (names.empty() ? " 0.." + std::to_string(sys.p() - 1) : names));
  }
  return idx;
}

}  // namespace

ServoSpec parse_servo_spec(const std::string& text, const std::string& where) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) fail(where, "is not a JSON object");
  return parse_servo_spec_json(std::move(j), where);
}

ServoSpec parse_servo_spec_json(json j, const std::string& where) {
  if (!j.is_object()) fail(where, "is not a JSON object");
  ServoSpec s;
  if (j.contains("model") &&
      !j["model"].is_string())  // value() would throw nlohmann's type_error (fuzz finding)
    fail(where, "\"model\" must be \"traction-drive\" or \"state-space\", is " +
                    j["model"].dump().substr(0, 40));
  s.model = j.value("model", "");
  if (s.model == "traction-drive") {
    if (!j.contains("parameters") || !j["parameters"].is_object())
      fail(where, "traction-drive model needs \"parameters\" (SI units)");
    const json& p = j["parameters"];
    TractionDriveParameters& t = s.parameters;
    struct P {
      const char* name;
      double* value;
      bool required;
    };
    const P params[] = {{"J1", &t.J1, true},   {"J2", &t.J2, true},    {"J3", &t.J3, true},
                        {"J4", &t.J4, true},   {"J51", &t.J51, true},  {"J52", &t.J52, true},
                        {"J6", &t.J6, true},   {"Jc", &t.Jc, false},   {"b1", &t.b1, true},
                        {"b2", &t.b2, true},   {"b3", &t.b3, true},    {"b4", &t.b4, true},
                        {"b51", &t.b51, true}, {"b52", &t.b52, false}, {"b6", &t.b6, true},
                        {"nR", &t.nR, true},   {"n1", &t.n1, true},    {"K", &t.K, true}};
    for (const auto& q : params) {
      if (!p.contains(q.name)) {
        if (q.required) fail(where, std::string("parameter ") + q.name + " is missing");
        continue;
      }
      if (!p[q.name].is_number())
        fail(where, std::string("parameter ") + q.name + " is not a number");
      *q.value = p[q.name].get<double>();
    }
    if (!p.contains("Jc")) {
      t.Jc = 0;
      s.notes.push_back("Jc not given: the cross inertia is neglected, as in the note");
    }
    if (!p.contains("b52")) {
      t.b52 = t.b51;
      s.notes.push_back("b52 not given (the note gives none): b52 = b51");
    }
    try {
      s.system = traction_drive_model(t);
    } catch (const std::invalid_argument& e) {
      fail(where, e.what());
    }
  } else if (s.model == "state-space") {
    s.system.A = io::matrix_from_json(j, where, "A");
    s.system.B = io::matrix_from_json(j, where, "B");
    s.system.C = io::matrix_from_json(j, where, "C");
    s.system.D = j.contains("D") ? io::matrix_from_json(j, where, "D")
                                 : Eigen::MatrixXd::Zero(s.system.C.rows(), s.system.B.cols());
    // The state-space JSON of CONTRACT.md: optional name lists.
    auto names = [&](const char* k) {
      if (!j.contains(k)) return std::vector<std::string>{};
      if (!j[k].is_array()) fail(where, std::string("\"") + k + "\" must be a list of names");
      for (const auto& n : j[k])
        if (!n.is_string()) fail(where, std::string("\"") + k + "\" must be a list of names");
      return j[k].get<std::vector<std::string>>();
    };
    s.system.inputs = names("inputs");
    s.system.outputs = names("outputs");
    s.system.states = names("states");
    try {
      s.system.validate();
    } catch (const std::invalid_argument& e) {
      fail(where, e.what());
    }
  } else {
    fail(where, "\"model\" must be \"traction-drive\" or \"state-space\", is \"" + s.model + "\"");
  }
  // Traction drive: "outputs" selects, by name (T1, T2, psi, phi) or 0-based index, the
  // outputs to study.
  if (j.contains("outputs") && s.model == "traction-drive") {
    if (!j["outputs"].is_array()) fail(where, "\"outputs\" must be a list");
    for (const auto& o : j["outputs"])
      s.outputs.push_back(output_index(o, s.system, where, "\"outputs\""));
  }
  if (j.contains("lqr")) {
    const json& l = j["lqr"];
    if (!l.is_object() || !l.contains("Q") || !l.contains("R"))
      fail(where, "\"lqr\" needs \"Q\" and \"R\" (diagonals)");
    s.lqr_q = diagonal(l["Q"], where, "\"lqr\".Q", s.system.n());
    s.lqr_r = diagonal(l["R"], where, "\"lqr\".R", s.system.m());
    for (Eigen::Index i = 0; i < s.lqr_q->size(); ++i)
      if ((*s.lqr_q)(i) < 0)
        fail(where,
             "\"lqr\".Q[" + std::to_string(i) + "] is negative: Q must be positive semidefinite");
    for (Eigen::Index i = 0; i < s.lqr_r->size(); ++i)
      if ((*s.lqr_r)(i) <= 0)
        fail(where, "\"lqr\".R[" + std::to_string(i) + "] = " + std::to_string((*s.lqr_r)(i)) +
                        ": R must be positive definite");
  }
  if (j.contains("kalman")) {
    const json& k = j["kalman"];
    if (!k.is_object() || !k.contains("outputs") || !k.contains("W") || !k.contains("V"))
      fail(where,
           "\"kalman\" needs \"outputs\" (the measured ones), \"W\" (noise intensity "
           "on each input) and \"V\" (on each measured output), diagonals");
    if (!k["outputs"].is_array() || k["outputs"].empty())
      fail(where, "\"kalman\".outputs must be a non-empty list of outputs");
    ServoSpec::Kalman f;
    for (const auto& o : k["outputs"])
      f.outputs.push_back(output_index(o, s.system, where, "\"kalman\".outputs"));
    f.W = diagonal(k["W"], where, "\"kalman\".W", s.system.m());
    f.V = diagonal(k["V"], where, "\"kalman\".V", Eigen::Index(f.outputs.size()));
    for (Eigen::Index i = 0; i < f.W.size(); ++i)
      if (f.W(i) < 0)
        fail(where,
             "\"kalman\".W[" + std::to_string(i) + "] is negative: a noise intensity is >= 0");
    for (Eigen::Index i = 0; i < f.V.size(); ++i)
      if (f.V(i) <= 0)
        fail(where, "\"kalman\".V[" + std::to_string(i) + "] = " + std::to_string(f.V(i)) +
                        ": V must be positive definite (every measurement is noisy)");
    s.kalman = std::move(f);
  }
  return s;
}

}  // namespace modalab::core::control
