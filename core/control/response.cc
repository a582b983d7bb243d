// Exact-discretisation time responses (zero-order hold, Van Loan's block exponential in
// discretize_zoh) and step-response figures. Journal note 2, "Performance Evaluation":
// unit torque steps (open loop), Fig. 3a/3b (roll step, closed and open loop).
#include "core/control/response.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::control {
namespace {

Eigen::Index samples(const ResponseOptions& o) {
  return Eigen::Index(std::floor(o.duration / o.dt * (1 + 1e-12))) + 1;
}

TimeResponse run(const StateSpace& sys, const Eigen::VectorXd& x0, const Eigen::VectorXd& u,
                 const ResponseOptions& o) {
  const StateSpace d = discretize_zoh(sys, o.dt);
  const Eigen::Index N = samples(o), n = sys.n();
  TimeResponse r;
  r.t = Eigen::VectorXd::LinSpaced(N, 0, double(N - 1) * o.dt);
  r.x.resize(N, n);
  Eigen::VectorXd x = x0;
  const Eigen::VectorXd bu = d.B * u;
  for (Eigen::Index k = 0; k < N; ++k) {
    r.x.row(k) = x.transpose();
    x = d.A * x + bu;
  }
  r.y = r.x * sys.C.transpose();
  r.y.rowwise() += (sys.D * u).transpose();
  return r;
}

void check_model(const StateSpace& sys, const char* what) {
  sys.validate();
  if (sys.dt != 0)
    throw std::invalid_argument(std::string(what) + ": the model must be continuous (dt = 0)");
}

}  // namespace

void ResponseOptions::validate() const {
  if (!(dt > 0) || !std::isfinite(dt))
    throw std::invalid_argument("ResponseOptions: dt must be positive, is " + detail::number(dt));
  if (!(duration >= dt) || !std::isfinite(duration))
    throw std::invalid_argument("ResponseOptions: duration must be >= dt, is " +
                                detail::number(duration));
  if (duration / dt > 1e8)
    throw std::invalid_argument("ResponseOptions: duration/dt exceeds 1e8 samples");
}

TimeResponse step_response(const StateSpace& sys, const Eigen::VectorXd& u,
                           const ResponseOptions& options) {
  options.validate();
  check_model(sys, "step_response");
  if (u.size() != sys.m())
    throw std::invalid_argument("step_response: u has " + std::to_string(u.size()) +
                                " entries, the model has " + std::to_string(sys.m()) + " inputs");
  return run(sys, Eigen::VectorXd::Zero(sys.n()), u, options);
}

TimeResponse impulse_response(const StateSpace& sys, const Eigen::VectorXd& u,
                              const ResponseOptions& options) {
  options.validate();
  check_model(sys, "impulse_response");
  if (u.size() != sys.m())
    throw std::invalid_argument("impulse_response: u has " + std::to_string(u.size()) +
                                " entries, the model has " + std::to_string(sys.m()) + " inputs");
  TimeResponse r = run(sys, sys.B * u, Eigen::VectorXd::Zero(sys.m()), options);
  return r;
}

TimeResponse initial_response(const StateSpace& sys, const Eigen::VectorXd& x0,
                              const ResponseOptions& options) {
  options.validate();
  check_model(sys, "initial_response");
  if (x0.size() != sys.n())
    throw std::invalid_argument("initial_response: x0 has " + std::to_string(x0.size()) +
                                " entries, the model has " + std::to_string(sys.n()) + " states");
  return run(sys, x0, Eigen::VectorXd::Zero(sys.m()), options);
}

void StepInfoOptions::validate() const {
  if (!(rise_low >= 0 && rise_low < rise_high && rise_high <= 1))
    throw std::invalid_argument("StepInfoOptions: need 0 <= rise_low < rise_high <= 1");
  if (!(settling_band > 0 && settling_band < 1))
    throw std::invalid_argument("StepInfoOptions: settling_band must be in (0, 1)");
}

StepInfo step_info(const Eigen::VectorXd& t, const Eigen::VectorXd& y, double steady_state,
                   const StepInfoOptions& options) {
  options.validate();
  if (t.size() != y.size() || t.size() < 2)
    throw std::invalid_argument("step_info: need t and y of equal length >= 2, have " +
                                std::to_string(t.size()) + " and " + std::to_string(y.size()));
  if (!y.allFinite() || !t.allFinite() || !std::isfinite(steady_state))
    throw std::invalid_argument("step_info: non-finite samples or steady state");
  StepInfo s;
  s.initial = y(0);
  s.steady_state = steady_state;
  const double step = steady_state - s.initial;
  if (step == 0) throw std::invalid_argument("step_info: steady state equals the initial value");
  // Normalised response: 0 at start, 1 at steady state.
  const Eigen::VectorXd z = (y.array() - s.initial) / step;
  const Eigen::Index N = z.size();
  Eigen::Index ipk = 0;
  z.maxCoeff(&ipk);
  s.peak = y(ipk);
  s.peak_time = t(ipk);
  s.overshoot_percent = std::max(0.0, (z(ipk) - 1) * 100);
  auto crossing = [&](double level) {
    for (Eigen::Index k = 1; k < N; ++k)
      if (z(k) >= level) {
        if (z(k - 1) >= level) return t(k - 1);
        return t(k - 1) + (level - z(k - 1)) / (z(k) - z(k - 1)) * (t(k) - t(k - 1));
      }
    return double(NAN);
  };
  const double t_lo = crossing(options.rise_low), t_hi = crossing(options.rise_high);
  s.rise_time = t_hi - t_lo;
  // Settling: after the last sample outside the band (relative to |y_ss − y0|, the
  // usual definition for a step from rest).
  const double band = options.settling_band;
  Eigen::Index last_out = -1;
  for (Eigen::Index k = 0; k < N; ++k)
    if (std::abs(z(k) - 1) > band) last_out = k;
  s.settled = last_out < N - 1;
  if (s.settled) {
    if (last_out < 0) {
      s.settling_time = t(0);
    } else {
      // Interpolate the band crossing between last_out and last_out + 1.
      const Eigen::Index k = last_out;
      const double e0 = std::abs(z(k) - 1), e1 = std::abs(z(k + 1) - 1);
      s.settling_time = e0 == e1 ? t(k + 1) : t(k) + (e0 - band) / (e0 - e1) * (t(k + 1) - t(k));
    }
  }
  return s;
}

Eigen::MatrixXd dc_gain(const StateSpace& sys) {
  check_model(sys, "dc_gain");
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(sys.A);
  if (sys.n() > 0 && !(lu.rcond() > 1e-14))
    throw std::invalid_argument("dc_gain: A is singular (free integrators): no steady state");
  if (sys.n() == 0) return sys.D;
  return sys.D - sys.C * lu.solve(sys.B);
}

StepInfo step_info(const StateSpace& sys, int input, int output, const ResponseOptions& options,
                   const StepInfoOptions& info_options) {
  check_model(sys, "step_info");
  if (input < 0 || input >= sys.m() || output < 0 || output >= sys.p())
    throw std::invalid_argument("step_info: input " + std::to_string(input) + " / output " +
                                std::to_string(output) + " out of range (" +
                                std::to_string(sys.m()) + " inputs, " + std::to_string(sys.p()) +
                                " outputs)");
  if (sys.n() > 0) {
    const double re =
        Eigen::EigenSolver<Eigen::MatrixXd>(sys.A, false).eigenvalues().real().maxCoeff();
    if (!(re < 0))
      throw std::invalid_argument("step_info: the model is not asymptotically stable (max Re λ = " +
                                  detail::number(re) + " 1/s): the step has no steady state");
  }
  const double yss = dc_gain(sys)(output, input);
  Eigen::VectorXd u = Eigen::VectorXd::Zero(sys.m());
  u(input) = 1;
  const TimeResponse r = step_response(sys, u, options);
  return step_info(r.t, r.y.col(output), yss, info_options);
}

StateSpace state_feedback(const StateSpace& sys, const Eigen::MatrixXd& K) {
  sys.validate();
  if (K.rows() != sys.m() || K.cols() != sys.n())
    throw std::invalid_argument("state_feedback: K is " + std::to_string(K.rows()) + "x" +
                                std::to_string(K.cols()) + ", expected " + std::to_string(sys.m()) +
                                "x" + std::to_string(sys.n()));
  StateSpace c = sys;
  c.A = sys.A - sys.B * K;
  c.C = sys.C - sys.D * K;
  return c;
}

}  // namespace modalab::core::control
