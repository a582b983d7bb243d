// Actuator and sensor channel models, the series connection S·G·A, and removing the channel
// dynamics from measured FRFs (the structure's own FRFs).
#include "core/reduction/channel_dynamics.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <stdexcept>

#include "core/data/limits.h"
#include "core/detail/check.h"
#include "core/io/json_matrix.h"

namespace modalab::core::reduction {
namespace {
using detail::num;
constexpr double kTwoPi = 2 * std::numbers::pi;

std::string list(const std::vector<double>& v) {
  std::string s = "[";
  for (size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + num(v[k]);
  return s + "]";
}

// The polynomial with leading zeros removed (at least one coefficient kept).
std::vector<double> strip(const std::vector<double>& p) {
  size_t k = 0;
  while (k + 1 < p.size() && p[k] == 0) ++k;
  return {p.begin() + long(k), p.end()};
}

std::complex<double> horner(const std::vector<double>& p, std::complex<double> s) {
  std::complex<double> v = 0;
  for (double c : p) v = v * s + c;
  return v;
}

// Throws naming `field` when an eigenvalue of A has Re λ ≥ 0.
void require_stable(const Eigen::MatrixXd& A, const std::string& field) {
  if (A.rows() == 0) return;
  const Eigen::VectorXcd ev = A.eigenvalues();
  for (Eigen::Index k = 0; k < ev.size(); ++k)
    if (!(ev(k).real() < 0))
      throw std::invalid_argument(
          field + ": pole " + num(ev(k).real() + 0.0) + (ev(k).imag() < 0 ? " - " : " + ") +
          num(std::abs(ev(k).imag())) +
          "j rad/s is not stable (Re >= 0); an actuator or sensor model must be stable");
}

ChannelModel model_from_json(const nlohmann::json& j, const std::string& field) {
  if (!j.is_object())
    throw std::invalid_argument(field + ": a channel model must be a JSON object");
  const bool tf = j.contains("num") || j.contains("den"), ss = j.contains("A");
  if (tf == ss)
    throw std::invalid_argument(
        field + (tf ? ": give either {\"num\", \"den\"} or {\"A\", \"B\", \"C\", \"D\"}, not both"
                    : ": needs {\"num\": [...], \"den\": [...]} (coefficients in s, highest "
                      "power first) or {\"A\", \"B\", \"C\", \"D\"}"));
  ChannelModel m;
  if (tf) {
    for (const char* key : {"num", "den"}) {
      if (!j.contains(key) || !j[key].is_array())
        throw std::invalid_argument(field + ": '" + key + "' must be an array of numbers");
      std::vector<double>& dst = std::string(key) == "num" ? m.num : m.den;
      for (size_t k = 0; k < j[key].size(); ++k) {
        if (!j[key][k].is_number())
          throw std::invalid_argument(field + ": " + key + "[" + std::to_string(k) +
                                      "] is not a number");
        dst.push_back(j[key][k].get<double>());
      }
    }
    if (m.den.empty()) throw std::invalid_argument(field + ": 'den' is empty");
    data::check_limit(field + ": the order of den", m.den.size() - 1, data::kMaxChannelModelOrder);
    data::check_limit(field + ": the order of num", m.num.empty() ? 0 : m.num.size() - 1,
                      data::kMaxChannelModelOrder);
  } else {
    if (j.contains("A") && j["A"].is_array())
      data::check_limit(field + ": the order of A (its rows)", j["A"].size(),
                        data::kMaxChannelModelOrder);
    m.ss.A = io::matrix_from_json(j, field, "A");
    m.ss.B = io::matrix_from_json(j, field, "B");
    m.ss.C = io::matrix_from_json(j, field, "C");
    m.ss.D = j.contains("D") ? io::matrix_from_json(j, field, "D") : Eigen::MatrixXd::Zero(1, 1);
  }
  m.validate(field);
  return m;
}
}  // namespace

void ChannelModel::validate(const std::string& field) const {
  if (is_transfer_function()) {
    if (num.empty()) throw std::invalid_argument(field + ": 'num' is empty");
    for (size_t k = 0; k < num.size(); ++k)
      if (!std::isfinite(num[k]))
        throw std::invalid_argument(field + ": num[" + std::to_string(k) + "] is not finite");
    for (size_t k = 0; k < den.size(); ++k)
      if (!std::isfinite(den[k]))
        throw std::invalid_argument(field + ": den[" + std::to_string(k) + "] is not finite");
    if (den[0] == 0)
      throw std::invalid_argument(field + ": den[0] (the highest power's coefficient) is 0");
    const std::vector<double> n = strip(num);
    if (n.size() == 1 && n[0] == 0)
      throw std::invalid_argument(field + ": num is zero (no response to divide by)");
    if (n.size() > den.size())
      throw std::invalid_argument(field + ": not proper: num " + list(num) + " has degree " +
                                  std::to_string(n.size() - 1) + ", above den's " +
                                  std::to_string(den.size() - 1));
    require_stable(state_space().A, field);
    return;
  }
  if (ss.A.size() == 0 && ss.B.size() == 0 && ss.C.size() == 0 && ss.D.size() == 0)
    throw std::invalid_argument(field + ": no model (neither num/den nor A, B, C, D)");
  try {
    ss.validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(field + ": " + e.what());
  }
  if (ss.m() != 1 || ss.p() != 1)
    throw std::invalid_argument(field +
                                ": a channel model is single input single output; this one has " +
                                std::to_string(ss.m()) + " inputs (B columns) and " +
                                std::to_string(ss.p()) + " outputs (C rows)");
  if (ss.dt != 0)
    throw std::invalid_argument(field + ": the channel model must be continuous (dt = 0)");
  require_stable(ss.A, field);
}

std::complex<double> ChannelModel::response(double omega) const {
  const std::complex<double> s(0, omega);
  if (is_transfer_function()) return horner(num, s) / horner(den, s);
  const Eigen::Index n = ss.n();
  if (n == 0) return ss.D(0, 0);
  const Eigen::MatrixXcd M =
      s * Eigen::MatrixXcd::Identity(n, n) - ss.A.cast<std::complex<double>>();
  const Eigen::VectorXcd x = M.partialPivLu().solve(ss.B.cast<std::complex<double>>());
  return (ss.C.cast<std::complex<double>>() * x)(0) + ss.D(0, 0);
}

control::StateSpace ChannelModel::state_space() const {
  if (!is_transfer_function()) return ss;
  // Controllable canonical form of N/D with D monic: x1' = −a1 x1 − … − an xn + u,
  // x_{k+1}' = x_k, so x_k = s^{n−k}/D(s)·u; y = Σ c_k x_k + b0 u with N − b0 D = Σ c_k s^{n−k}.
  const size_t n = den.size() - 1;
  const double d0 = den[0];
  std::vector<double> b(n + 1, 0.0);
  const std::vector<double> nn = strip(num);
  for (size_t k = 0; k < nn.size(); ++k) b[n + 1 - nn.size() + k] = nn[k] / d0;
  control::StateSpace s;
  s.A = Eigen::MatrixXd::Zero(Eigen::Index(n), Eigen::Index(n));
  s.B = Eigen::MatrixXd::Zero(Eigen::Index(n), 1);
  s.C = Eigen::MatrixXd::Zero(1, Eigen::Index(n));
  s.D = Eigen::MatrixXd::Constant(1, 1, b[0]);
  for (size_t k = 0; k < n; ++k) {
    s.A(0, Eigen::Index(k)) = -den[k + 1] / d0;
    if (k + 1 < n) s.A(Eigen::Index(k + 1), Eigen::Index(k)) = 1;
    s.C(0, Eigen::Index(k)) = b[k + 1] - b[0] * den[k + 1] / d0;
  }
  if (n > 0) s.B(0, 0) = 1;
  return s;
}

std::string ChannelModel::describe() const {
  if (is_transfer_function()) return "tf num " + list(num) + " den " + list(den);
  return "state-space, " + std::to_string(ss.n()) + " states";
}

const ChannelModel& ChannelDynamics::at(size_t k, size_t count, const std::string& what) const {
  if (channels.size() == 1) return channels[0];
  if (channels.size() != count)
    throw std::invalid_argument(
        field + ": " + std::to_string(channels.size()) + " channel models for " +
        std::to_string(count) + " " + what + " (give one model for all, or one per " +
        (what.empty() ? std::string("channel") : what.substr(0, what.size() - 1)) + ")");
  return channels.at(k);
}

ChannelDynamics channel_dynamics_from_json(const std::string& text, const std::string& field) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    throw std::invalid_argument(
        field +
        ": not a JSON object ({\"num\", \"den\"}, {\"A\", \"B\", \"C\", \"D\"} or "
        "{\"channels\": [...]})");
  ChannelDynamics d;
  d.field = field;
  if (j.contains("channels")) {
    if (!j["channels"].is_array() || j["channels"].empty())
      throw std::invalid_argument(field +
                                  ": 'channels' must be a non-empty array of channel models");
    data::check_limit(field + ": the number of channel models", j["channels"].size(),
                      data::kMaxChannels);
    for (size_t k = 0; k < j["channels"].size(); ++k)
      d.channels.push_back(
          model_from_json(j["channels"][k], field + " channels[" + std::to_string(k) + "]"));
  } else {
    d.channels.push_back(model_from_json(j, field));
  }
  return d;
}

control::StateSpace series(const control::StateSpace& first, const control::StateSpace& second) {
  first.validate();
  second.validate();
  if (second.m() != first.p())
    throw std::invalid_argument("series connection: the second model has " +
                                std::to_string(second.m()) + " inputs, the first " +
                                std::to_string(first.p()) + " outputs");
  if (first.dt != second.dt)
    throw std::invalid_argument("series connection: the models' sample times differ");
  const Eigen::Index n1 = first.n(), n2 = second.n();
  control::StateSpace s;
  s.dt = first.dt;
  s.A = Eigen::MatrixXd::Zero(n1 + n2, n1 + n2);
  s.A.topLeftCorner(n1, n1) = first.A;
  s.A.bottomLeftCorner(n2, n1) = second.B * first.C;
  s.A.bottomRightCorner(n2, n2) = second.A;
  s.B.resize(n1 + n2, first.m());
  s.B << first.B, second.B * first.D;
  s.C.resize(second.p(), n1 + n2);
  s.C << second.D * first.C, second.C;
  s.D = second.D * first.D;
  s.inputs = first.inputs;
  s.outputs = second.outputs;
  if (!first.states.empty() || !second.states.empty()) {
    for (Eigen::Index k = 0; k < n1; ++k)
      s.states.push_back(first.states.empty() ? "first " + std::to_string(k + 1)
                                              : first.states[size_t(k)]);
    for (Eigen::Index k = 0; k < n2; ++k)
      s.states.push_back(second.states.empty() ? "second " + std::to_string(k + 1)
                                               : second.states[size_t(k)]);
  }
  return s;
}

namespace {
// diag(channel models) for `count` channels as one state-space model.
control::StateSpace block_diagonal(const ChannelDynamics& side, size_t count,
                                   const std::string& what, const std::string& prefix) {
  std::vector<control::StateSpace> parts;
  Eigen::Index n = 0;
  for (size_t k = 0; k < count; ++k) {
    parts.push_back(side.at(k, count, what).state_space());
    n += parts.back().n();
  }
  control::StateSpace s;
  const Eigen::Index c = Eigen::Index(count);
  s.A = Eigen::MatrixXd::Zero(n, n);
  s.B = Eigen::MatrixXd::Zero(n, c);
  s.C = Eigen::MatrixXd::Zero(c, n);
  s.D = Eigen::MatrixXd::Zero(c, c);
  Eigen::Index at = 0;
  for (Eigen::Index k = 0; k < c; ++k) {
    const control::StateSpace& p = parts[size_t(k)];
    s.A.block(at, at, p.n(), p.n()) = p.A;
    s.B.block(at, k, p.n(), 1) = p.B;
    s.C.block(k, at, 1, p.n()) = p.C;
    s.D(k, k) = p.D(0, 0);
    for (Eigen::Index i = 0; i < p.n(); ++i)
      s.states.push_back(prefix + " " + std::to_string(k + 1) + " state " + std::to_string(i + 1));
    at += p.n();
  }
  return s;
}
}  // namespace

control::StateSpace joint_model(const control::StateSpace& g, const ChannelDynamics& actuator,
                                const ChannelDynamics& sensor) {
  g.validate();
  control::StateSpace j = g;
  if (j.states.empty())
    for (Eigen::Index k = 0; k < g.n(); ++k)
      j.states.push_back("structure " + std::to_string(k + 1));
  if (!actuator.empty()) {
    control::StateSpace a = block_diagonal(actuator, size_t(g.m()), "inputs", "actuator");
    a.inputs = g.inputs;
    j = series(a, j);
  }
  if (!sensor.empty()) {
    control::StateSpace s = block_diagonal(sensor, size_t(g.p()), "outputs", "sensor");
    s.outputs = g.outputs;
    j = series(j, s);
  }
  return j;
}

std::vector<double> channel_reference_gains(const ChannelDynamics& side, size_t count,
                                            const std::string& what,
                                            const std::vector<double>& omegas) {
  std::vector<double> out;
  if (side.empty()) return out;
  for (size_t k = 0; k < count; ++k) {
    const ChannelModel& m = side.at(k, count, what);
    double g = 0;
    for (double w : omegas) g = std::max(g, std::abs(m.response(w)));
    out.push_back(g);
  }
  return out;
}

Eigen::MatrixXcd remove_channel_dynamics(const Eigen::MatrixXcd& H, double omega,
                                         const ChannelDynamics& actuator,
                                         const ChannelDynamics& sensor,
                                         const std::vector<double>& actuator_reference,
                                         const std::vector<double>& sensor_reference) {
  Eigen::MatrixXcd out = H;
  auto divide = [&](const ChannelDynamics& side, const std::vector<double>& ref, bool rows) {
    if (side.empty()) return;
    const size_t count = size_t(rows ? H.rows() : H.cols());
    const std::string what = rows ? "outputs" : "inputs";
    if (ref.size() != count)
      throw std::invalid_argument(side.field + ": reference gains for " +
                                  std::to_string(ref.size()) + " channels, " +
                                  std::to_string(count) + " " + what);
    for (size_t k = 0; k < count; ++k) {
      const std::complex<double> v = side.at(k, count, what).response(omega);
      if (!(std::abs(v) >= kChannelZeroRelative * ref[k]) || !std::isfinite(std::abs(v)))
        throw std::invalid_argument(
            side.field + " (channel " + std::to_string(k + 1) + "): |response| " +
            num(std::abs(v)) + " at " + detail::precise(omega / kTwoPi) + " Hz is below " +
            num(kChannelZeroRelative) + " of its largest, " + num(ref[k]) +
            ": a zero of the channel there; dividing the test data by it would blow up");
      if (rows)
        out.row(Eigen::Index(k)) /= v;
      else
        out.col(Eigen::Index(k)) /= v;
    }
  };
  divide(sensor, sensor_reference, true);
  divide(actuator, actuator_reference, false);
  return out;
}

signal::FrfSet remove_channel_dynamics(const signal::FrfSet& measured,
                                       const ChannelDynamics& actuator,
                                       const ChannelDynamics& sensor) {
  const size_t no = measured.outputs.size(), ni = measured.inputs.size();
  std::vector<double> omegas;
  for (Eigen::Index k = 0; k < measured.lines(); ++k)
    omegas.push_back(kTwoPi * measured.frequency_hz(k));
  const std::vector<double> ra = channel_reference_gains(actuator, ni, "inputs", omegas);
  const std::vector<double> rs = channel_reference_gains(sensor, no, "outputs", omegas);
  signal::FrfSet out = measured;
  for (Eigen::Index k = 0; k < measured.lines(); ++k) {
    Eigen::MatrixXcd H(static_cast<Eigen::Index>(no), static_cast<Eigen::Index>(ni));
    for (Eigen::Index i = 0; i < H.cols(); ++i)
      for (Eigen::Index o = 0; o < H.rows(); ++o) H(o, i) = measured.data(k, measured.column(o, i));
    const Eigen::MatrixXcd G =
        remove_channel_dynamics(H, omegas[size_t(k)], actuator, sensor, ra, rs);
    for (Eigen::Index i = 0; i < H.cols(); ++i)
      for (Eigen::Index o = 0; o < H.rows(); ++o) out.data(k, measured.column(o, i)) = G(o, i);
  }
  return out;
}

}  // namespace modalab::core::reduction
