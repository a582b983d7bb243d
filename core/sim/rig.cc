#include "core/sim/rig.h"

#include <cmath>
#include <complex>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <stdexcept>

#include "core/control/traction_drive.h"
#include "core/detail/format.h"
#include "core/io/json_matrix.h"

namespace modalab::core::sim {
namespace {
using json = nlohmann::json;
using data::ChannelKind;
using data::ChannelSpec;

void fail(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}

// Common machinery: a discrete state-space model driven by an input generator; outputs
// become channels; noise is added per channel at a level set from a warm-up run.
class StateSpaceRig : public Rig {
 public:
  StateSpaceRig(data::RunSpec spec, control::StateSpace continuous, const RigOptions& o)
      : spec_(std::move(spec)), opt_(o), rng_(o.seed) {
    sys_ = control::discretize_zoh(continuous, 1.0 / o.sample_rate_hz);
    x_ = Eigen::VectorXd::Zero(sys_.n());
    u_ = Eigen::VectorXd::Zero(sys_.m());
    y_ = Eigen::VectorXd::Zero(sys_.p());
  }
  const data::RunSpec& spec() const override { return spec_; }

  void generate(uint32_t samples, std::vector<float>& out) override {
    if (!noise_ready_) init_noise();
    const size_t p = size_t(sys_.p());
    out.resize(p * samples);
    for (uint32_t i = 0; i < samples; ++i) {
      step(y_);
      for (size_t c = 0; c < p; ++c) {
        double v = y_(Eigen::Index(c)) +
                   (noise_std_[c] > 0 ? noise_std_[c] * noise_gauss_(noise_rng_) : 0);
        out[c * samples + i] = float(quantise(c, v));
      }
    }
  }

 protected:
  virtual void input(uint64_t k, Eigen::VectorXd& u) = 0;
  virtual double quantise(size_t channel, double v) const {
    const auto& ch = spec_.channels[channel];
    if (ch.kind == ChannelKind::kEncoderAngle && ch.counts_per_rev > 0) {
      const double q = 2 * std::numbers::pi / ch.counts_per_rev;
      return std::round(v / q) * q;
    }
    return v;
  }
  std::mt19937_64& rng() { return rng_; }
  double gauss() { return gauss_(rng_); }
  // The state at sample 0 (default zero), e.g. a static deflection to release from.
  void set_initial_state(const Eigen::VectorXd& x0) { x_ = x0; }

 private:
  void step(Eigen::VectorXd& y) {
    input(k_++, u_);
    y.noalias() = sys_.C * x_;
    y.noalias() += sys_.D * u_;
    x_ = sys_.A * x_ + sys_.B * u_;  // aliasing-safe: Eigen evaluates into a temporary
  }
  // Noise level: noise_percent of each channel's RMS. For white input (random
  // excitation) that is the exact steady-state RMS, sqrt(diag(C P Cᵀ + D Q Dᵀ)) with P the
  // solution of the discrete Lyapunov equation P = A P Aᵀ + B Q Bᵀ (Smith's doubling
  // iteration); otherwise it is measured over a warm-up of the same rig (same seed). The
  // level thus does not depend on how the caller blocks the samples.
  void init_noise() {
    noise_ready_ = true;
    noise_std_.assign(size_t(sys_.p()), 0.0);
    noise_rng_.seed(opt_.seed ^ 0x9E3779B97F4A7C15ull);
    if (opt_.noise_percent <= 0) return;
    Eigen::VectorXd ms;
    if (auto Q = white_input_covariance()) ms = steady_state_mean_square(*Q);
    if (ms.size() == 0) ms = warm_up_mean_square();
    for (Eigen::Index c = 0; c < sys_.p(); ++c)
      if (spec_.channels[size_t(c)].kind != ChannelKind::kEncoderAngle)
        noise_std_[size_t(c)] = opt_.noise_percent / 100 * std::sqrt(ms(c));
  }
  // Empty when A is not stable (the iteration would not converge).
  Eigen::VectorXd steady_state_mean_square(const Eigen::MatrixXd& Q) const {
    Eigen::MatrixXd Ak = sys_.A, P = sys_.B * Q * sys_.B.transpose();
    for (int it = 0; it < 64; ++it) {
      const Eigen::MatrixXd inc = Ak * P * Ak.transpose();
      P += inc;
      Ak = Ak * Ak;
      if (!P.allFinite()) return {};
      if (inc.norm() <= 1e-15 * P.norm()) {
        return (sys_.C * P * sys_.C.transpose() + sys_.D * Q * sys_.D.transpose()).diagonal();
      }
    }
    return {};
  }
  Eigen::VectorXd warm_up_mean_square() {
    const Eigen::VectorXd x0 = x_;
    const uint64_t k0 = k_;
    const auto rng0 = rng_;
    const auto gauss0 = gauss_;  // the distribution caches a value: restore it too
    const uint64_t n = uint64_t(4.0 * opt_.sample_rate_hz);  // 4 s
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(sys_.p()), y(sys_.p());
    for (uint64_t i = 0; i < n; ++i) {
      step(y);
      sum.array() += y.array().square();
    }
    x_ = x0;
    k_ = k0;
    rng_ = rng0;
    gauss_ = gauss0;
    return sum / double(n);
  }

 protected:
  // The covariance of the input when it is white (independent per sample), else none.
  virtual std::optional<Eigen::MatrixXd> white_input_covariance() const { return std::nullopt; }

 private:
  data::RunSpec spec_;
  RigOptions opt_;
  control::StateSpace sys_;
  Eigen::VectorXd x_, u_, y_;
  uint64_t k_ = 0;
  std::mt19937_64 rng_, noise_rng_;
  std::normal_distribution<double> gauss_, noise_gauss_;
  std::vector<double> noise_std_;
  bool noise_ready_ = false;
};

class LumpedRig : public StateSpaceRig {
 public:
  LumpedRig(data::RunSpec spec, const LumpedStructure& s, const RigOptions& o)
      : StateSpaceRig(std::move(spec), s.state_space(), o), s_(s), fs_(o.sample_rate_hz) {
    if (s.excitation == "free_decay") {
      // Held in the static deflection of the holding force from sample 0: K q0 = f.
      const auto n = s.M.rows();
      Eigen::VectorXd f = Eigen::VectorXd::Zero(n), x0 = Eigen::VectorXd::Zero(2 * n);
      f(s.force_dof) = s.impact_peak;
      x0.head(n) = s.K.ldlt().solve(f);
      set_initial_state(x0);
    }
  }

 protected:
  std::optional<Eigen::MatrixXd> white_input_covariance() const override {
    if (s_.excitation != "random") return std::nullopt;
    return Eigen::MatrixXd::Constant(1, 1, s_.force_rms * s_.force_rms);
  }
  void input(uint64_t k, Eigen::VectorXd& u) override {
    if (s_.excitation == "random") {
      u(0) = s_.force_rms * gauss();
      return;
    }
    const double t = double(k) / fs_;
    if (s_.excitation == "free_decay") {  // held until 0.1 s, then released
      u(0) = t < 0.1 ? s_.impact_peak : 0.0;
      return;
    }
    const double tau = std::fmod(t - 0.1 + s_.impact_period_s, s_.impact_period_s);
    u(0) = (t >= 0.1 && tau < s_.impact_width_s)
               ? s_.impact_peak * std::sin(std::numbers::pi * tau / s_.impact_width_s)
               : 0.0;
  }

 private:
  LumpedStructure s_;
  double fs_;
};

class TractionDriveRig : public StateSpaceRig {
 public:
  TractionDriveRig(data::RunSpec spec, control::StateSpace sys, const RigOptions& o,
                   double torque_rms)
      : StateSpaceRig(std::move(spec), std::move(sys), o), torque_rms_(torque_rms) {}

 protected:
  void input(uint64_t, Eigen::VectorXd& u) override {
    u(0) = torque_rms_ * gauss();
    u(1) = torque_rms_ * gauss();
  }

 private:
  double torque_rms_;
};

// Cheap synthetic channels for throughput tests: two sines per channel plus noise.
class SyntheticRig : public Rig {
 public:
  SyntheticRig(uint32_t channels, const RigOptions& o)
      : opt_(o), noise_(0x9E3779B97F4A7C15ull ^ (o.seed * 0xD1B54A32D192ED03ull)) {
    spec_.rig = "synthetic:" + std::to_string(channels);
    spec_.component = "synthetic";
    spec_.test_kind = "synthetic";
    for (uint32_t c = 0; c < channels; ++c) {
      ChannelSpec ch;
      ch.index = c;
      ch.name = "ch" + std::to_string(c);
      ch.kind = ChannelKind::kAcceleration;
      ch.node = int32_t(c + 1);
      ch.direction = 3;
      ch.unit = "m/s^2";
      ch.sample_rate_hz = o.sample_rate_hz;
      spec_.channels.push_back(ch);
    }
  }
  const data::RunSpec& spec() const override { return spec_; }
  void generate(uint32_t samples, std::vector<float>& out) override {
    const size_t n = spec_.channels.size();
    out.resize(n * samples);
    // Each sine advances by a rotation of its phasor (two complex multiplications per
    // sample instead of two sin() calls), re-anchored to the exact phase at every block so
    // rounding cannot accumulate. Noise: a cheap xorshift, uniform in ±1e-3.
    const double w = 2 * std::numbers::pi / opt_.sample_rate_hz;
    for (size_t c = 0; c < n; ++c) {
      const double f1 = 10.0 + double(c), f2 = 100.0 + 3.0 * double(c);
      std::complex<double> p1 = std::polar(1.0, w * f1 * double(k_));
      std::complex<double> p2 = std::polar(1.0, w * f2 * double(k_));
      const std::complex<double> r1 = std::polar(1.0, w * f1), r2 = std::polar(1.0, w * f2);
      float* o = out.data() + c * samples;
      for (uint32_t i = 0; i < samples; ++i) {
        noise_ ^= noise_ << 13;
        noise_ ^= noise_ >> 7;
        noise_ ^= noise_ << 17;
        const float u = float(int32_t(uint32_t(noise_ >> 32))) * (1e-3f / 2147483648.0f);
        o[i] = float(p1.imag() + 0.5 * p2.imag()) + u;
        p1 *= r1;
        p2 *= r2;
      }
    }
    k_ += samples;
  }

 private:
  data::RunSpec spec_;
  RigOptions opt_;
  uint64_t k_ = 0;
  uint64_t noise_;
};

data::RunSpec lumped_spec(const std::string& name, const LumpedStructure& s, double fs) {
  data::RunSpec spec;
  spec.rig = name;
  spec.component = name;
  spec.test_kind = s.excitation;
  const auto n = s.M.rows();
  for (Eigen::Index i = 0; i < n; ++i) {
    ChannelSpec ch;
    ch.index = uint32_t(i);
    ch.node = s.nodes[size_t(i)];
    ch.direction = s.direction;
    ch.name = "acc n" + std::to_string(ch.node) + data::direction_to_string(s.direction);
    ch.kind = ChannelKind::kAcceleration;
    ch.unit = "m/s^2";
    ch.sample_rate_hz = fs;
    spec.channels.push_back(ch);
  }
  ChannelSpec f;
  f.index = uint32_t(n);
  f.node = s.nodes[size_t(s.force_dof)];
  f.direction = s.direction;
  f.name = "force n" + std::to_string(f.node) + data::direction_to_string(s.direction);
  f.kind = ChannelKind::kForce;
  f.unit = "N";
  f.sample_rate_hz = fs;
  spec.channels.push_back(f);
  return spec;
}

// A chain of masses with springs and dampers between neighbours and to ground at the
// first mass. The damping is deliberately not proportional (one extra dashpot).
}  // namespace

LumpedStructure lumped_chain(int n, const std::string& excitation) {
  LumpedStructure s;
  s.M = Eigen::MatrixXd::Zero(n, n);
  s.K = s.M;
  s.C = s.M;
  for (int i = 0; i < n; ++i) s.M(i, i) = 1.0 + 0.25 * i;
  const double k = 4.0e5, c = 8.0;
  for (int i = 0; i < n; ++i) {
    const double ki = k * (1.0 + 0.1 * i);
    // spring i connects mass i-1 (or ground) to mass i
    s.K(i, i) += ki;
    s.C(i, i) += c;
    if (i > 0) {
      s.K(i - 1, i - 1) += ki;
      s.K(i - 1, i) -= ki;
      s.K(i, i - 1) -= ki;
      s.C(i - 1, i - 1) += c;
      s.C(i - 1, i) -= c;
      s.C(i, i - 1) -= c;
    }
  }
  s.C(n - 1, n - 1) += 20.0;  // the extra dashpot at the free end: non-proportional
  s.force_dof = n - 1;
  s.excitation = excitation;
  for (int i = 0; i < n; ++i) s.nodes.push_back(i + 1);
  return s;
}

namespace {

std::unique_ptr<Rig> traction_drive_rig(const control::TractionDriveParameters& p,
                                        const RigOptions& o, double torque_rms,
                                        uint32_t counts_per_rev) {
  control::StateSpace joint = control::traction_drive_model(p);
  // Channels: the two motor torques (measured inputs), motor encoders θ1 θ2, roll and
  // pitch encoders ψ φ, tachometers θ̇1 θ̇2, roller torques T1 T2 (Eqs. 11-12).
  control::StateSpace sys = joint;
  sys.C = Eigen::MatrixXd::Zero(10, 8);
  sys.D = Eigen::MatrixXd::Zero(10, 2);
  sys.D(0, 0) = 1;
  sys.D(1, 1) = 1;
  sys.C(2, 0) = 1;
  sys.C(3, 2) = 1;
  sys.C(4, 4) = 1;
  sys.C(5, 6) = 1;
  sys.C(6, 1) = 1;
  sys.C(7, 3) = 1;
  sys.C.row(8) = joint.C.row(0);
  sys.C.row(9) = joint.C.row(1);
  sys.outputs.clear();
  data::RunSpec spec;
  spec.rig = "traction-drive";
  spec.component = "traction-drive joint";
  spec.test_kind = "servo";
  struct Def {
    const char* name;
    ChannelKind kind;
    int node;
    int dir;
    const char* unit;
  };
  const Def defs[] = {
      {"Tm1 motor torque", ChannelKind::kTorque, 1, 4, "N*m"},
      {"Tm2 motor torque", ChannelKind::kTorque, 2, 4, "N*m"},
      {"theta1 motor encoder", ChannelKind::kEncoderAngle, 1, 4, "rad"},
      {"theta2 motor encoder", ChannelKind::kEncoderAngle, 2, 4, "rad"},
      {"psi roll encoder", ChannelKind::kEncoderAngle, 5, 4, "rad"},
      {"phi pitch encoder", ChannelKind::kEncoderAngle, 5, 5, "rad"},
      {"theta1 tacho", ChannelKind::kTachoSpeed, 1, 4, "rad/s"},
      {"theta2 tacho", ChannelKind::kTachoSpeed, 2, 4, "rad/s"},
      {"T1 roller torque", ChannelKind::kTorque, 3, 4, "N*m"},
      {"T2 roller torque", ChannelKind::kTorque, 4, 4, "N*m"},
  };
  for (uint32_t i = 0; i < 10; ++i) {
    ChannelSpec ch;
    ch.index = i;
    ch.name = defs[i].name;
    ch.kind = defs[i].kind;
    ch.node = defs[i].node;
    ch.direction = defs[i].dir;
    ch.unit = defs[i].unit;
    ch.sample_rate_hz = o.sample_rate_hz;
    ch.counts_per_rev = ch.kind == ChannelKind::kEncoderAngle ? counts_per_rev : 0;
    spec.channels.push_back(ch);
  }
  return std::make_unique<TractionDriveRig>(std::move(spec), std::move(sys), o, torque_rms);
}

}  // namespace

void RigOptions::validate() const {
  if (!(sample_rate_hz > 0) || !std::isfinite(sample_rate_hz))
    throw std::invalid_argument("rig: sample rate must be positive, is " +
                                detail::precise(sample_rate_hz));
  if (!(noise_percent >= 0) || noise_percent > 1000)
    throw std::invalid_argument("rig: noise must be 0..1000 %, is " +
                                std::to_string(noise_percent));
}

void LumpedStructure::validate() const {
  const auto n = M.rows();
  if (n == 0 || M.cols() != n || K.rows() != n || K.cols() != n || C.rows() != n || C.cols() != n)
    throw std::invalid_argument("lumped structure: M, C and K must be square and of one size");
  if ((M - M.transpose()).norm() > 1e-12 * M.norm() ||
      (K - K.transpose()).norm() > 1e-12 * K.norm() ||
      (C - C.transpose()).norm() > 1e-12 * (C.norm() + 1))
    throw std::invalid_argument("lumped structure: M, C and K must be symmetric");
  if (Eigen::LLT<Eigen::MatrixXd>(M).info() != Eigen::Success)
    throw std::invalid_argument("lumped structure: M is not positive definite");
  if (force_dof < 0 || force_dof >= n)
    throw std::invalid_argument("lumped structure: force_dof " + std::to_string(force_dof) +
                                " outside 0.." + std::to_string(n - 1));
  if (Eigen::Index(nodes.size()) != n)
    throw std::invalid_argument("lumped structure: " + std::to_string(nodes.size()) +
                                " node ids for " + std::to_string(n) + " DOFs");
  if (excitation != "random" && excitation != "impact" && excitation != "free_decay")
    throw std::invalid_argument("lumped structure: excitation '" + excitation +
                                "' is not random, impact or free_decay");
  if (excitation == "free_decay" && Eigen::LDLT<Eigen::MatrixXd>(K).info() != Eigen::Success)
    throw std::invalid_argument("lumped structure: free_decay needs a grounded (invertible) K");
}

control::StateSpace LumpedStructure::state_space() const {
  validate();
  const auto n = M.rows();
  const Eigen::MatrixXd Minv = M.llt().solve(Eigen::MatrixXd::Identity(n, n));
  control::StateSpace s;
  s.A = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  s.A.topRightCorner(n, n).setIdentity();
  s.A.bottomLeftCorner(n, n) = -Minv * K;
  s.A.bottomRightCorner(n, n) = -Minv * C;
  s.B = Eigen::MatrixXd::Zero(2 * n, 1);
  s.B.bottomRows(n) = Minv.col(force_dof);
  // Outputs: accelerations q'' = -M⁻¹K q - M⁻¹C q' + M⁻¹ f, then the force itself.
  s.C = Eigen::MatrixXd::Zero(n + 1, 2 * n);
  s.C.topRows(n) = s.A.bottomRows(n);
  s.D = Eigen::MatrixXd::Zero(n + 1, 1);
  s.D.topRows(n) = Minv.col(force_dof);
  s.D(n, 0) = 1;
  return s;
}

std::vector<std::string> builtin_rigs() {
  return {"lumped3: 3-mass chain, random force at mass 3, non-proportional damping",
          "lumped5: 5-mass chain, random force at mass 5",
          "impact3: the lumped3 chain hit by a hammer every 2 s",
          "decay3: the lumped3 chain held by 100 N at mass 3, released at 0.1 s (free decay)",
          "traction-drive: the NASA-ORNL joint, random motor torques, 4096-count encoders",
          "synthetic:N: N cheap sine channels, for throughput tests"};
}

io::TimeHistory record_time_history(Rig& rig, double seconds) {
  if (!(seconds > 0) || !std::isfinite(seconds))
    throw std::invalid_argument("record_time_history: seconds must be positive, got " +
                                detail::number(seconds));
  const double fs = rig.spec().sample_rate_hz();
  const auto n = uint32_t(std::lround(seconds * fs));
  std::vector<float> all;
  rig.generate(n, all);
  io::TimeHistory h;
  h.spec = rig.spec();
  for (size_t c = 0; c < h.spec.channels.size(); ++c)
    h.samples.emplace_back(all.begin() + long(c * n), all.begin() + long((c + 1) * n));
  return h;
}

std::unique_ptr<Rig> make_rig(const std::string& rig, const RigOptions& o) {
  o.validate();
  if (rig == "lumped3" || rig == "lumped5" || rig == "impact3" || rig == "decay3") {
    LumpedStructure s = lumped_chain(rig == "lumped5" ? 5 : 3, rig == "impact3"  ? "impact"
                                                               : rig == "decay3" ? "free_decay"
                                                                                 : "random");
    return std::make_unique<LumpedRig>(lumped_spec(rig, s, o.sample_rate_hz), s, o);
  }
  if (rig == "traction-drive") return traction_drive_rig({}, o, 0.01, 4096);
  if (rig.rfind("synthetic:", 0) == 0) {
    long n = std::strtol(rig.c_str() + 10, nullptr, 10);
    if (n <= 0 || n > 65536) fail("rig " + rig, "channel count must be 1..65536");
    return std::make_unique<SyntheticRig>(uint32_t(n), o);
  }
  std::ifstream in(rig);
  if (!in) {
    std::string names;
    for (auto& b : builtin_rigs()) names += "\n  " + b;
    fail("rig '" + rig + "'", "neither a built-in rig nor a readable JSON file; built-in:" + names);
  }
  json j = json::parse(in, nullptr, false);
  const std::string where = "rig file " + rig;
  if (j.is_discarded() || !j.is_object()) fail(where, "is not a JSON object");
  const std::string type = j.value("type", "");
  if (type == "lumped") {
    LumpedStructure s;
    s.M = io::matrix_from_json(j, where, "M");
    s.C = io::matrix_from_json(j, where, "C");
    s.K = io::matrix_from_json(j, where, "K");
    s.force_dof = j.value("force_dof", 0);
    s.excitation = j.value("excitation", "random");
    s.force_rms = j.value("force_rms", 1.0);
    s.impact_peak = j.value("impact_peak", 100.0);
    s.impact_width_s = j.value("impact_width_s", 0.002);
    s.impact_period_s = j.value("impact_period_s", 2.0);
    s.direction = data::direction_from_string(j.value("direction", "+Z"));
    if (j.contains("nodes"))
      s.nodes = j["nodes"].get<std::vector<int32_t>>();
    else
      for (Eigen::Index i = 0; i < s.M.rows(); ++i) s.nodes.push_back(int32_t(i + 1));
    try {
      s.validate();
    } catch (const std::invalid_argument& e) {
      fail(where, e.what());
    }
    const std::string name = j.value("name", "lumped");
    return std::make_unique<LumpedRig>(lumped_spec(name, s, o.sample_rate_hz), s, o);
  }
  if (type == "traction-drive") {
    control::TractionDriveParameters p;
    const json q = j.value("parameters", json::object());
    auto get = [&](const char* k, double& v) {
      if (q.contains(k)) v = q[k].get<double>();
    };
    get("J1", p.J1);
    get("J2", p.J2);
    get("J3", p.J3);
    get("J4", p.J4);
    get("J51", p.J51);
    get("J52", p.J52);
    get("J6", p.J6);
    get("Jc", p.Jc);
    get("b1", p.b1);
    get("b2", p.b2);
    get("b3", p.b3);
    get("b4", p.b4);
    get("b51", p.b51);
    get("b52", p.b52);
    get("b6", p.b6);
    get("nR", p.nR);
    get("n1", p.n1);
    get("K", p.K);
    try {
      return traction_drive_rig(p, o, j.value("torque_rms", 0.01),
                                j.value("counts_per_rev", 4096u));
    } catch (const std::invalid_argument& e) {
      fail(where, e.what());
    }
  }
  fail(where, "'type' must be \"lumped\" or \"traction-drive\", is '" + type + "'");
  return nullptr;
}

}  // namespace modalab::core::sim
