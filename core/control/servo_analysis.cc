// Journal note 2, "Performance Evaluation": controllability, observability (all outputs,
// roll and pitch alone, one of them), open-loop eigenvalues, LQR with R_x, R_u and the
// closed-loop roll step (Figs. 3a, 3b).
#include "core/control/servo_analysis.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/io/json_matrix.h"

namespace modalab::core::control {
namespace {
using json = nlohmann::ordered_json;

Eigen::VectorXcd sorted(const Eigen::VectorXcd& v) {
  std::vector<std::complex<double>> e(v.data(), v.data() + v.size());
  std::sort(e.begin(), e.end(), [](auto a, auto b) {
    if (std::abs(a.imag() - b.imag()) > 1e-9 * (1 + std::abs(a.imag()))) return a.imag() > b.imag();
    return a.real() < b.real();
  });
  Eigen::VectorXcd out(Eigen::Index(e.size()));
  for (size_t i = 0; i < e.size(); ++i) out(Eigen::Index(i)) = e[i];
  return out;
}

json step_info_json(const std::vector<std::optional<StepInfo>>& infos) {
  json out = json::array();
  for (const auto& s : infos) {
    if (!s) {
      out.push_back(nullptr);
      continue;
    }
    out.push_back({{"steady_state", s->steady_state},
                   {"rise_time_s", io::finite_or_null<json>(s->rise_time)},
                   {"overshoot_percent", s->overshoot_percent},
                   {"settling_time_s", io::finite_or_null<json>(s->settling_time)},
                   {"peak", s->peak},
                   {"peak_time_s", s->peak_time}});
  }
  return out;
}

std::string output_name(const StateSpace& s, int i) {
  return size_t(i) < s.outputs.size() ? s.outputs[size_t(i)] : "y" + std::to_string(i + 1);
}

// The studied model: the spec's selected outputs only.
StateSpace studied(const ServoSpec& spec) {
  if (spec.outputs.empty()) return spec.system;
  StateSpace s = spec.system;
  s.C.resize(Eigen::Index(spec.outputs.size()), spec.system.n());
  s.D.resize(Eigen::Index(spec.outputs.size()), spec.system.m());
  s.outputs.clear();
  for (size_t k = 0; k < spec.outputs.size(); ++k) {
    s.C.row(Eigen::Index(k)) = spec.system.C.row(spec.outputs[k]);
    s.D.row(Eigen::Index(k)) = spec.system.D.row(spec.outputs[k]);
    s.outputs.push_back(output_name(spec.system, spec.outputs[k]));
  }
  return s;
}

// Keeps about n points of a response for plotting (every k-th sample and the last one).
std::vector<size_t> keep(Eigen::Index samples, int n) {
  std::vector<size_t> idx;
  const size_t step = std::max<size_t>(1, size_t(samples) / size_t(std::max(1, n)));
  for (size_t i = 0; i < size_t(samples); i += step) idx.push_back(i);
  if (!idx.empty() && idx.back() != size_t(samples - 1)) idx.push_back(size_t(samples - 1));
  return idx;
}

// Step figures per output of the SISO loop driven by the step combination `u`; none for an
// output the step does not move (the roller torques and the pitch under equal torques
// settle back to zero: no rise or overshoot to speak of).
std::vector<std::optional<StepInfo>> step_figures(const StateSpace& loop, const Eigen::VectorXd& u,
                                                  const TimeResponse& response,
                                                  const ResponseOptions& ro) {
  StateSpace siso = loop;
  siso.B = loop.B * u;
  siso.D = loop.D * u;
  siso.inputs.clear();
  std::vector<std::optional<StepInfo>> out;
  const double excursion = response.y.cwiseAbs().maxCoeff();
  for (Eigen::Index k = 0; k < loop.p(); ++k) {
    try {
      StepInfo info = step_info(siso, 0, int(k), ro);
      const double travel = std::abs(info.steady_state - info.initial);
      if (!(travel > 1e-8 * excursion)) throw std::invalid_argument("no step");
      out.push_back(info);
    } catch (const std::invalid_argument&) {
      out.push_back(std::nullopt);
    }
  }
  return out;
}

}  // namespace

void ServoOptions::validate() const {
  if (!(step_duration_s > 0) || !std::isfinite(step_duration_s))
    throw std::invalid_argument("servo: step_duration_s must be positive");
  if (!(step_dt_s > 0) || step_dt_s > step_duration_s)
    throw std::invalid_argument("servo: step_dt_s must be in (0, step_duration_s]");
  if (plot_points < 2 || plot_points > 100000)
    throw std::invalid_argument("servo: plot_points must be 2..100000");
}

ServoReport analyse_servo(const ServoSpec& spec, const ServoOptions& o) {
  o.validate();
  spec.system.validate();
  ServoReport r;
  r.notes = spec.notes;
  const StateSpace sys = studied(spec);
  r.eigenvalues = sorted(Eigen::EigenSolver<Eigen::MatrixXd>(sys.A).eigenvalues());
  r.controllability = controllability(sys);
  r.observability = observability(sys);
  r.observability_by_outputs = observability_by_output_subsets(sys);
  const bool traction = spec.model == "traction-drive";
  r.step_input = Eigen::VectorXd::Zero(sys.m());
  if (traction)
    r.step_input.setOnes();  // equal torques: pure roll
  else
    r.step_input(0) = 1;
  ResponseOptions ro;
  ro.dt = o.step_dt_s;
  ro.duration = o.step_duration_s;
  r.open_loop_step = step_response(sys, r.step_input, ro);
  if (spec.lqr_q && spec.lqr_r) {
    r.lqr = lqr(sys, spec.lqr_q->asDiagonal().toDenseMatrix(),
                spec.lqr_r->asDiagonal().toDenseMatrix());
    r.lqr->closed_loop_eigenvalues = sorted(r.lqr->closed_loop_eigenvalues);
    const StateSpace cl = state_feedback(sys, r.lqr->K);
    r.closed_loop_step = step_response(cl, r.step_input, ro);
    r.closed_loop_step_info = step_figures(cl, r.step_input, r.closed_loop_step, ro);
  }
  if (spec.kalman) {
    StateSpace measured = spec.system;
    measured.C.resize(Eigen::Index(spec.kalman->outputs.size()), spec.system.n());
    measured.D.resize(measured.C.rows(), spec.system.m());
    measured.outputs.clear();
    for (size_t k = 0; k < spec.kalman->outputs.size(); ++k) {
      measured.C.row(Eigen::Index(k)) = spec.system.C.row(spec.kalman->outputs[k]);
      measured.D.row(Eigen::Index(k)) = spec.system.D.row(spec.kalman->outputs[k]);
    }
    r.kalman = kalman_filter(measured, spec.kalman->W.asDiagonal().toDenseMatrix(),
                             spec.kalman->V.asDiagonal().toDenseMatrix());
    r.kalman->observer_eigenvalues = sorted(r.kalman->observer_eigenvalues);
    if (r.lqr) {
      // The loop on the full model (the observer's outputs are rows of it), shown on the
      // studied outputs.
      StateSpace loop = lqg_closed_loop(spec.system, r.lqr->K, r.kalman->L, spec.kalman->outputs);
      r.lqg_eigenvalues = sorted(Eigen::EigenSolver<Eigen::MatrixXd>(loop.A, false).eigenvalues());
      if (!spec.outputs.empty()) {
        StateSpace shown = loop;
        shown.C.resize(Eigen::Index(spec.outputs.size()), loop.n());
        shown.D.resize(shown.C.rows(), loop.m());
        for (size_t k = 0; k < spec.outputs.size(); ++k) {
          shown.C.row(Eigen::Index(k)) = loop.C.row(spec.outputs[k]);
          shown.D.row(Eigen::Index(k)) = loop.D.row(spec.outputs[k]);
        }
        loop = std::move(shown);
      }
      r.lqg_step = step_response(loop, r.step_input, ro);
      r.lqg_step_info = step_figures(loop, r.step_input, r.lqg_step, ro);
    }
  }
  return r;
}

std::string servo_report_json(const ServoSpec& spec, const ServoReport& r, const ServoOptions& o) {
  const StateSpace sys = studied(spec);
  json j;
  j["model"] = spec.model;
  j["eigenvalues"] = io::complex_values_json<json>(r.eigenvalues);
  j["controllable"] = r.controllability.complete();
  j["controllable_dimension"] = r.controllability.dimension;
  j["observable"] = r.observability.complete();
  json obs = json::array();
  for (const auto& s : r.observability_by_outputs) {
    json names = json::array();
    for (int i : s.outputs) names.push_back(output_name(sys, i));
    obs.push_back({{"outputs", names}, {"observable_states", s.dimension}});
  }
  j["observability"] = obs;
  if (r.lqr) {
    j["lqr"] = {
        {"gain", io::matrix_to_json(r.lqr->K)},
        {"closed_loop_eigenvalues", io::complex_values_json<json>(r.lqr->closed_loop_eigenvalues)},
        {"residual", r.lqr->residual},
        {"Q", std::vector<double>(spec.lqr_q->data(), spec.lqr_q->data() + spec.lqr_q->size())},
        {"R", std::vector<double>(spec.lqr_r->data(), spec.lqr_r->data() + spec.lqr_r->size())}};
  }
  if (r.kalman) {
    json outs = json::array();
    for (int i : spec.kalman->outputs) outs.push_back(output_name(spec.system, i));
    j["kalman"] = {
        {"outputs", outs},
        {"gain", io::matrix_to_json(r.kalman->L)},
        {"observer_eigenvalues", io::complex_values_json<json>(r.kalman->observer_eigenvalues)},
        {"residual", r.kalman->residual},
        {"W",
         std::vector<double>(spec.kalman->W.data(), spec.kalman->W.data() + spec.kalman->W.size())},
        {"V", std::vector<double>(spec.kalman->V.data(),
                                  spec.kalman->V.data() + spec.kalman->V.size())}};
    if (r.lqr)
      j["lqg"] = {{"closed_loop_eigenvalues", io::complex_values_json<json>(r.lqg_eigenvalues)}};
  }
  json step;
  const auto idx = keep(r.open_loop_step.t.size(), o.plot_points);
  const bool lqg = r.lqg_step.t.size() > 0;
  json t = json::array(), ol = json::array(), cl = json::array(), lg = json::array();
  for (size_t i : idx) t.push_back(r.open_loop_step.t(Eigen::Index(i)));
  for (Eigen::Index k = 0; k < sys.p(); ++k) {
    json a = json::array(), b = json::array(), c = json::array();
    for (size_t i : idx) {
      a.push_back(r.open_loop_step.y(Eigen::Index(i), k));
      if (r.lqr) b.push_back(r.closed_loop_step.y(Eigen::Index(i), k));
      if (lqg) c.push_back(r.lqg_step.y(Eigen::Index(i), k));
    }
    ol.push_back(a);
    if (r.lqr) cl.push_back(b);
    if (lqg) lg.push_back(c);
  }
  json outs = json::array();
  for (Eigen::Index k = 0; k < sys.p(); ++k) outs.push_back(output_name(sys, int(k)));
  step["input"] =
      std::vector<double>(r.step_input.data(), r.step_input.data() + r.step_input.size());
  step["outputs"] = outs;
  step["t"] = t;
  step["open_loop"] = ol;
  if (r.lqr) {
    step["closed_loop"] = cl;
    step["closed_loop_info"] = step_info_json(r.closed_loop_step_info);
  }
  if (lqg) {
    step["lqg"] = lg;
    step["lqg_info"] = step_info_json(r.lqg_step_info);
  }
  j["step"] = step;
  j["notes"] = r.notes;
  return j.dump();
}

std::string analyse_servo_spec(const std::string& text, const std::string& where) {
  const ServoSpec spec = parse_servo_spec(text, where);
  const ServoReport report = analyse_servo(spec);
  return servo_report_json(spec, report);
}

}  // namespace modalab::core::control
