// Traction-drive identification by prediction error (see the header for the method and
// docs/servo.md, "Identification from a joint test", for the derivation and figures).
//
// Identification model: the 8-state model of Eqs. 7-14 in the coordinates
//   z = [θ̇1, θ̇2, ψ̇, φ̇, δ1, δ2 (, ψ, φ)],  δ1 = θ1/nR − n1(ψ + φ), δ2 = θ2/nR − n1(ψ − φ)
// (the roller twists: T1 = K δ1, T2 = K δ2, Eqs. 11-12). Eqs. 7-10 then read
//   J1eq θ̈i + b1eq θ̇i + (K/nR) δi = Tmi
//   [Jroll Jceq; Jceq Jpitch] [ψ̈; φ̈] + diag(broll, bpitch) [ψ̇; φ̇] = (K/2n1) [δ1 + δ2; δ1 − δ2]
// and the angles themselves only enter through ψ and φ, which the six-state part does
// not need: the integrators of the rigid-body angles leave the model unless the encoders
// are fitted (θ1 = nR δ1 + nR n1 (ψ + φ), θ2 = nR δ2 + nR n1 (ψ − φ)).
//
// Criterion: the Gaussian negative log-likelihood of the innovations eₖ of the
// steady-state Kalman predictor, ½Σ eₖᵀS⁻¹eₖ + (N/2) log det S, over the log-parameters,
// the log noise levels (one per channel) and the initial state, as Ceres residual blocks:
// the whitened innovations L⁻¹eₖ (S = L Lᵀ), and per output i one residual Lᵢᵢ under the
// loss ρ(z) = N log z (Σᵢ ½ρ(Lᵢᵢ²) = (N/2) log det S). Gauss-Newton on the whitened
// innovations alone sees half the curvature of a noise level (its steps overshoot to the
// mirror point and Levenberg-Marquardt crawls, measured: 40-55 iterations instead of 11);
// the log-det blocks, which Ceres linearises as √ρ'·∂f, add the other half exactly for a
// level that dominates its channel's innovations.
#include "core/control/traction_drive_identification.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <stdexcept>

#include "core/control/dare.h"
#include "core/detail/check.h"
#include "core/io/json_matrix.h"

namespace modalab::core::control {
namespace {

using detail::num;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

constexpr int kParameters = 7;
const char* const kNames[kParameters] = {"J1eq", "Jroll", "Jpitch", "b1eq", "broll", "bpitch", "K"};
const char* const kUnits[kParameters] = {"kg*m^2",    "kg*m^2",    "kg*m^2", "N*m*s/rad",
                                         "N*m*s/rad", "N*m*s/rad", "N*m/rad"};
// Central-difference step in the log-parameters and log noise levels: the truncation
// error (h·ω·t)²/6 stays below 1e-5 relative for the lightly damped 108 Hz mode over
// 10 s; the rounding error of the innovations (double precision, whitened) is far below.
constexpr double kLogStep = 1e-6;
// Every parameter stays within this factor of its start (a bound, not a prior).
constexpr double kMaxFactor = 100;
// Noise levels, relative to their signal's RMS (the encoders': their quantisation), stay
// within [1e-8, 1e3]: float32 samples are rounded to 3e-8 of their value, so no recorded
// signal is more accurate than about 1e-8 of its RMS.
constexpr double kNoiseMin = 1e-8, kNoiseMax = 1e3;

std::array<double, kParameters> to_log(const TractionDriveEquivalent& e) {
  return {std::log(e.J1eq),  std::log(e.Jroll),  std::log(e.Jpitch), std::log(e.b1eq),
          std::log(e.broll), std::log(e.bpitch), std::log(e.K)};
}

TractionDriveEquivalent from_log(const double* x, const TractionDriveEquivalent& held) {
  TractionDriveEquivalent e = held;
  e.J1eq = std::exp(x[0]);
  e.Jroll = std::exp(x[1]);
  e.Jpitch = std::exp(x[2]);
  e.b1eq = std::exp(x[3]);
  e.broll = std::exp(x[4]);
  e.bpitch = std::exp(x[5]);
  e.K = std::exp(x[6]);
  return e;
}

double value_of(const TractionDriveEquivalent& e, int i) {
  const double v[kParameters] = {e.J1eq, e.Jroll, e.Jpitch, e.b1eq, e.broll, e.bpitch, e.K};
  return v[i];
}

// The continuous identification model in the z coordinates above. Outputs: T1, T2,
// θ̇1, θ̇2 (, θ1, θ2, ψ, φ). Precondition: e valid.
StateSpace identification_model(const TractionDriveEquivalent& e, bool angles) {
  const Index n = angles ? 8 : 6, m = angles ? 8 : 4;
  const double nR = e.nR, n1 = e.n1, K = e.K;
  StateSpace s;
  s.A = MatrixXd::Zero(n, n);
  s.B = MatrixXd::Zero(n, 2);
  s.C = MatrixXd::Zero(m, n);
  s.D = MatrixXd::Zero(m, 2);
  // Motors (Eqs. 7-8).
  for (int i = 0; i < 2; ++i) {
    s.A(i, i) = -e.b1eq / e.J1eq;
    s.A(i, 4 + i) = -K / (nR * e.J1eq);
    s.B(i, i) = 1 / e.J1eq;
  }
  // Roll and pitch (Eqs. 9-10): M2 q̈ = −C2 q̇ + F2 δ.
  Eigen::Matrix2d M2, C2, F2;
  M2 << e.Jroll, e.Jceq, e.Jceq, e.Jpitch;
  C2 << e.broll, 0, 0, e.bpitch;
  F2 << K / (2 * n1), K / (2 * n1), K / (2 * n1), -K / (2 * n1);
  const Eigen::Matrix2d M2inv = M2.inverse();
  s.A.block<2, 2>(2, 2) = -M2inv * C2;
  s.A.block<2, 2>(2, 4) = M2inv * F2;
  // Twists.
  s.A(4, 0) = 1 / nR;
  s.A(4, 2) = -n1;
  s.A(4, 3) = -n1;
  s.A(5, 1) = 1 / nR;
  s.A(5, 2) = -n1;
  s.A(5, 3) = +n1;
  s.C(0, 4) = K;
  s.C(1, 5) = K;
  s.C(2, 0) = 1;
  s.C(3, 1) = 1;
  if (angles) {
    s.A(6, 2) = 1;
    s.A(7, 3) = 1;
    s.C(4, 4) = nR;
    s.C(4, 6) = nR * n1;
    s.C(4, 7) = nR * n1;
    s.C(5, 5) = nR;
    s.C(5, 6) = nR * n1;
    s.C(5, 7) = -nR * n1;
    s.C(6, 6) = 1;
    s.C(7, 7) = 1;
  }
  return s;
}

struct Predictor {
  MatrixXd Ad, Bd, C;  // ZOH model
  MatrixXd Acl, Kp;    // Ad − Kp C, steady-state predictor gain
  MatrixXd S;          // innovation covariance
  MatrixXd W;          // L⁻¹, S = L Lᵀ
  VectorXd Ldiag;      // diagonal of L: log det S = 2 Σ log Lᵢᵢ
  double logdet = 0;   // log det S
};

// x_{k+1} = Acl x_k + v_k from x_0 = x0, into the columns of X (fixed-size inner loop:
// this recursion is the identification's inner loop, run ~20 times per iteration).
template <int n>
void propagate(const MatrixXd& Acl, const MatrixXd& V, const VectorXd& x0, MatrixXd& X) {
  const Eigen::Matrix<double, n, n> A = Acl;
  Eigen::Matrix<double, n, 1> x = x0;
  const Index N = V.cols();
  X.resize(n, N);
  for (Index k = 0; k < N; ++k) {
    X.col(k) = x;
    x = A * x + V.col(k).template head<n>();
  }
}

// Rows of d r_k / d x0 = −W C Acl^k, row-major (m·N rows of n).
template <int n, int m>
void state_jacobian_fixed(const MatrixXd& WC, const MatrixXd& Acl, Index N, double* jac) {
  const Eigen::Matrix<double, n, n> A = Acl;
  Eigen::Matrix<double, m, n> G = -WC;
  for (Index k = 0; k < N; ++k) {
    Eigen::Map<Eigen::Matrix<double, m, n, Eigen::RowMajor>>(jac + k * m * n) = G;
    G = G * A;
  }
}

// Noise parameters s: log of the standard deviations relative to a reference per channel
// (the RMS of the signal; an encoder's quantisation), [Tm1, Tm2, then every output].
// One level per channel: sensors of one kind differ, and the rig sets each channel's noise
// from that channel's own RMS.
class Evaluator {
 public:
  Evaluator(MatrixXd U, MatrixXd Y, double dt, bool angles, TractionDriveEquivalent held,
            VectorXd reference)
      : U_(std::move(U)),
        Y_(std::move(Y)),
        dt_(dt),
        angles_(angles),
        held_(held),
        reference_(std::move(reference)) {}

  Index n() const { return angles_ ? 8 : 6; }
  Index m() const { return Y_.rows(); }
  int noise_parameters() const { return int(reference_.size()); }
  double noise_reference(Index i) const { return reference_(i); }
  Index samples() const { return Y_.cols(); }

  // Standard deviations in the signals' units, [Tm1, Tm2, outputs...].
  VectorXd noise_std(const double* s) const {
    VectorXd sd = reference_;
    for (Index i = 0; i < sd.size(); ++i) sd(i) *= std::exp(s[i]);
    return sd;
  }

  // The ZOH model at log-parameters x; false for parameters the model rejects.
  bool discretise(const double* x, Predictor& p) const {
    for (int i = 0; i < kParameters; ++i)
      if (!std::isfinite(x[i]) || std::abs(x[i]) > 700) return false;
    const TractionDriveEquivalent e = from_log(x, held_);
    try {
      e.validate();
    } catch (const std::invalid_argument&) {
      return false;
    }
    const StateSpace d = discretize_zoh(identification_model(e, angles_), dt_);
    if (!d.A.allFinite() || !d.B.allFinite()) return false;
    p.Ad = d.A;
    p.Bd = d.B;
    p.C = d.C;
    return true;
  }

  // Kalman predictor of a discretised model for the noise parameters s. The motor-torque
  // noise is held over a sample like the torque itself, so it enters as −Bd·e exactly
  // (Q = σu² Bd Bdᵀ); the sensors' is white (R diagonal).
  bool kalman(const double* s, Predictor& p) const {
    for (int i = 0; i < noise_parameters(); ++i)
      if (!std::isfinite(s[i]) || std::abs(s[i]) > 700) return false;
    const VectorXd sd = noise_std(s);
    const VectorXd r = sd.tail(m()).cwiseAbs2();
    // The gain depends on Q/R only: scale both to keep the doubling well conditioned.
    const double scale = r.maxCoeff();
    const MatrixXd Q = p.Bd * (sd.head(2).cwiseAbs2() / scale).asDiagonal() * p.Bd.transpose();
    const VectorXd rs = r / scale;
    // The filter Riccati equation (dare.h). Needs (A, C) detectable and (A, Q^½)
    // stabilisable: the motor-torque noise reaches every mode (the joint is controllable)
    // and the sensors see every mode.
    DareResult dare;
    try {
      dare = solve_filter_dare(p.Ad, p.C, Q, MatrixXd(rs.asDiagonal()));
    } catch (const std::invalid_argument&) {
      return false;  // a trial parameter vector made the model non-finite
    }
    if (!dare.converged) return false;
    const MatrixXd& P = dare.P;
    MatrixXd S = p.C * P * p.C.transpose();
    S.diagonal() += rs;
    Eigen::LLT<MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) return false;
    p.Kp = (p.Ad * P * p.C.transpose()) * llt.solve(MatrixXd::Identity(m(), m()));
    p.Acl = p.Ad - p.Kp * p.C;
    p.S = S * scale;
    const MatrixXd L = llt.matrixL();
    p.Ldiag = L.diagonal() * std::sqrt(scale);
    p.logdet = 2 * p.Ldiag.array().log().sum();
    p.W = L.triangularView<Eigen::Lower>().solve(MatrixXd::Identity(m(), m())) / std::sqrt(scale);
    return p.Kp.allFinite() && p.W.allFinite() && std::isfinite(p.logdet);
  }

  bool predictor(const double* x, const double* s, Predictor& p) const {
    return discretise(x, p) && kalman(s, p);
  }

  // Innovations E (m × N) of the predictor from the initial state x0.
  void innovations(const Predictor& p, const VectorXd& x0, MatrixXd& E) const {
    // Scratch reused across the ~20 runs per iteration (fresh megabyte-sized buffers
    // would each cost page faults). Single-threaded: Ceres runs one residual block at a time.
    V_.noalias() = p.Bd * U_;
    V_.noalias() += p.Kp * Y_;
    if (angles_)
      propagate<8>(p.Acl, V_, x0, X_);
    else
      propagate<6>(p.Acl, V_, x0, X_);
    E = Y_;
    E.noalias() -= p.C * X_;
  }

  // Whitened innovations L⁻¹eₖ, sample-major into r (m·N values).
  void residuals(const Predictor& p, const VectorXd& x0, double* r) const {
    innovations(p, x0, E_);
    Eigen::Map<MatrixXd>(r, m(), samples()).noalias() = p.W * E_;
  }

  // d r / d x0, row-major (m·N rows of n).
  void state_jacobian(const Predictor& p, double* jac) const {
    const MatrixXd WC = p.W * p.C;
    if (angles_)
      state_jacobian_fixed<8, 8>(WC, p.Acl, samples(), jac);
    else
      state_jacobian_fixed<6, 4>(WC, p.Acl, samples(), jac);
  }

 private:
  MatrixXd U_, Y_;
  double dt_;
  bool angles_;
  TractionDriveEquivalent held_;
  VectorXd reference_;
  mutable MatrixXd V_, X_, E_;
};

// The predictors at one point (log-parameters x, noise parameters s) and at its
// central-difference neighbours, shared by all cost functions of an evaluation (the
// discretisation and the Riccati solution are the expensive part of the log-det blocks).
// Ceres calls PrepareForEvaluation with the user's parameter blocks already at the point;
// a cost function called elsewhere prepares the cache itself (prepare_at).
class PredictorCache final : public ceres::EvaluationCallback {
 public:
  PredictorCache(const Evaluator& ev, const double* x, const double* s)
      : ev_(ev),
        x_(x),
        s_(s),
        size_(kParameters + ev.noise_parameters()),
        skipped_(size_t(size_)),
        plus_(size_t(size_)),
        minus_(size_t(size_)) {}

  // Columns (parameters, then noise parameters) whose derivatives nobody needs (held).
  void set_skipped(std::vector<bool> skipped) {
    skipped_ = std::move(skipped);
    perturbed_ = false;
  }
  bool skipped(int j) const { return skipped_[size_t(j)]; }

  void PrepareForEvaluation(bool jacobians, bool) override { prepare_at(x_, s_, jacobians); }

  // False when the model fails at the point or a neighbour.
  bool prepare_at(const double* x, const double* s, bool jacobians) {
    if (!matches(x, s)) {
      point_.assign(x, x + kParameters);
      point_.insert(point_.end(), s, s + (size_ - kParameters));
      ok_ = ev_.predictor(x, s, center_);
      perturbed_ = false;
    }
    if (jacobians && ok_ && !perturbed_) {
      perturbed_ = true;
      perturbed_ok_ = true;
      std::vector<double> q = point_;
      for (int j = 0; j < size_ && perturbed_ok_; ++j) {
        if (skipped_[size_t(j)]) continue;
        q[size_t(j)] = point_[size_t(j)] + kLogStep;
        perturbed_ok_ = ev_.predictor(q.data(), q.data() + kParameters, plus_[size_t(j)]);
        q[size_t(j)] = point_[size_t(j)] - kLogStep;
        perturbed_ok_ =
            perturbed_ok_ && ev_.predictor(q.data(), q.data() + kParameters, minus_[size_t(j)]);
        q[size_t(j)] = point_[size_t(j)];
      }
    }
    return ok_ && (!jacobians || perturbed_ok_);
  }

  const Predictor& center() const { return center_; }
  const Predictor& plus(int j) const { return plus_[size_t(j)]; }
  const Predictor& minus(int j) const { return minus_[size_t(j)]; }

 private:
  bool matches(const double* x, const double* s) const {
    if (point_.empty()) return false;
    for (int j = 0; j < kParameters; ++j)
      if (point_[size_t(j)] != x[j]) return false;
    for (int j = kParameters; j < size_; ++j)
      if (point_[size_t(j)] != s[j - kParameters]) return false;
    return true;
  }

  const Evaluator& ev_;
  const double *x_, *s_;
  int size_;
  std::vector<bool> skipped_;
  std::vector<double> point_;
  Predictor center_;
  std::vector<Predictor> plus_, minus_;
  bool ok_ = false, perturbed_ = false, perturbed_ok_ = false;
};

// The whitened innovations over [log-parameters, noise parameters, initial state].
// Central differences for the first two blocks (each a predictor run on the cached
// neighbour), exact derivatives for the initial state.
class InnovationCost final : public ceres::CostFunction {
 public:
  InnovationCost(const Evaluator& ev, PredictorCache& cache) : ev_(ev), cache_(cache) {
    set_num_residuals(int(ev.m() * ev.samples()));
    mutable_parameter_block_sizes()->push_back(kParameters);
    mutable_parameter_block_sizes()->push_back(ev.noise_parameters());
    mutable_parameter_block_sizes()->push_back(int(ev.n()));
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const bool derivatives =
        jacobians != nullptr && (jacobians[0] != nullptr || jacobians[1] != nullptr);
    if (!cache_.prepare_at(parameters[0], parameters[1], derivatives)) return false;
    const VectorXd x0 = Eigen::Map<const VectorXd>(parameters[2], ev_.n());
    ev_.residuals(cache_.center(), x0, residuals);
    if (jacobians == nullptr) return true;
    const Index rows = ev_.m() * ev_.samples();
    plus_.resize(rows);
    minus_.resize(rows);
    for (int block = 0; block < 2; ++block) {
      if (jacobians[block] == nullptr) continue;
      const int size = block == 0 ? kParameters : ev_.noise_parameters();
      for (int j = 0; j < size; ++j) {
        const int column = block == 0 ? j : kParameters + j;
        if (cache_.skipped(column)) {
          for (Index r = 0; r < rows; ++r) jacobians[block][r * size + j] = 0;
          continue;
        }
        ev_.residuals(cache_.plus(column), x0, plus_.data());
        ev_.residuals(cache_.minus(column), x0, minus_.data());
        for (Index r = 0; r < rows; ++r)
          jacobians[block][r * size + j] = (plus_(r) - minus_(r)) / (2 * kLogStep);
      }
    }
    if (jacobians[2] != nullptr) ev_.state_jacobian(cache_.center(), jacobians[2]);
    return true;
  }

 private:
  const Evaluator& ev_;
  PredictorCache& cache_;
  mutable VectorXd plus_, minus_;  // scratch, as in Evaluator
};

// f = Lᵢᵢ, output i's diagonal entry of the Cholesky factor of S, over [log-parameters,
// noise parameters]; with LogLoss(N) the blocks of all outputs cost (N/2) log det S.
class LogDetCost final : public ceres::CostFunction {
 public:
  LogDetCost(const Evaluator& ev, PredictorCache& cache, Index output)
      : ev_(ev), cache_(cache), output_(output) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(kParameters);
    mutable_parameter_block_sizes()->push_back(ev.noise_parameters());
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const bool derivatives =
        jacobians != nullptr && (jacobians[0] != nullptr || jacobians[1] != nullptr);
    if (!cache_.prepare_at(parameters[0], parameters[1], derivatives)) return false;
    residuals[0] = cache_.center().Ldiag(output_);
    if (jacobians == nullptr) return true;
    for (int block = 0; block < 2; ++block) {
      if (jacobians[block] == nullptr) continue;
      const int size = block == 0 ? kParameters : ev_.noise_parameters();
      for (int j = 0; j < size; ++j) {
        const int column = block == 0 ? j : kParameters + j;
        jacobians[block][j] =
            cache_.skipped(column)
                ? 0.0
                : (cache_.plus(column).Ldiag(output_) - cache_.minus(column).Ldiag(output_)) /
                      (2 * kLogStep);
      }
    }
    return true;
  }

 private:
  const Evaluator& ev_;
  PredictorCache& cache_;
  Index output_;
};

// ρ(z) = c (log(z/z0) + offset): ½ρ(Lᵢᵢ²) = N log Lᵢᵢ + const for c = N. The offset
// keeps the total cost positive (Ceres' relative tolerances) for Lᵢᵢ down to e^(−offset/2)
// of its value at z0 = Lᵢᵢ². ρ'' < 0, so Ceres scales the residual by √ρ' and adds no
// second-order correction: for a noise level that dominates its outputs' innovations this
// adds exactly the curvature Gauss-Newton misses in the whitened innovations.
class LogLoss final : public ceres::LossFunction {
 public:
  LogLoss(double c, double z0, double offset) : c_(c), z0_(z0), offset_(offset) {}
  void Evaluate(double z, double rho[3]) const override {
    z = std::max(z, 1e-300);
    rho[0] = c_ * (std::log(z / z0_) + offset_);
    rho[1] = c_ / z;
    rho[2] = -c_ / (z * z);
  }

 private:
  double c_, z0_, offset_;
};

Eigen::VectorXcd sorted_eigenvalues(const MatrixXd& A) {
  Eigen::VectorXcd ev = Eigen::EigenSolver<MatrixXd>(A).eigenvalues();
  std::vector<std::complex<double>> v(ev.data(), ev.data() + ev.size());
  std::sort(v.begin(), v.end(), [](auto a, auto b) {
    if (std::abs(a.imag() - b.imag()) > 1e-9 * (1 + std::abs(a.imag()))) return a.imag() < b.imag();
    return a.real() < b.real();
  });
  return Eigen::Map<Eigen::VectorXcd>(v.data(), Index(v.size()));
}

double rms(const MatrixXd& M) {
  return std::sqrt(M.squaredNorm() / double(std::max<Index>(1, M.size())));
}

// The first word of a channel name, lower-cased.
std::string first_word(const std::string& name) {
  std::string w;
  for (char c : name) {
    if (c == ' ' || c == '\t' || c == '_' || c == ',') break;
    w += char(std::tolower(static_cast<unsigned char>(c)));
  }
  return w;
}

}  // namespace

void JointTestData::validate() const {
  const std::string where = "joint test" + (run.empty() ? std::string() : " " + run) + ": ";
  MODALAB_REQUIRE(
      sample_rate_hz > 0 && std::isfinite(sample_rate_hz),
      where + "sample rate must be positive, is " + detail::precise(sample_rate_hz) + " Hz");
  const Index N = samples();
  MODALAB_REQUIRE(tacho.cols() == N && roller_torque.cols() == N &&
                      (encoder.cols() == 0 || encoder.cols() == N),
                  where + "signals differ in length (motor torque " + std::to_string(N) +
                      ", tacho " + std::to_string(tacho.cols()) + ", roller torque " +
                      std::to_string(roller_torque.cols()) + ", encoder " +
                      std::to_string(encoder.cols()) + " samples)");
  MODALAB_REQUIRE(N >= kMinSamples, where + "too short: " + std::to_string(N) +
                                        " samples, the identification needs at least " +
                                        std::to_string(kMinSamples));
  auto finite = [&](const auto& M, const char* const* names) {
    for (Index k = 0; k < M.cols(); ++k)
      for (Index i = 0; i < M.rows(); ++i)
        MODALAB_REQUIRE(std::isfinite(M(i, k)),
                        where + names[i] + " sample " + std::to_string(k) + " is " + num(M(i, k)));
  };
  static const char* const tm[] = {"Tm1", "Tm2"};
  static const char* const ta[] = {"theta1 tacho", "theta2 tacho"};
  static const char* const tr[] = {"T1", "T2"};
  static const char* const en[] = {"theta1 encoder", "theta2 encoder", "psi encoder",
                                   "phi encoder"};
  finite(motor_torque, tm);
  finite(tacho, ta);
  finite(roller_torque, tr);
  finite(encoder, en);
}

JointTestData joint_test_data(const io::TimeHistory& history, const std::string& run) {
  const std::string label = run.empty() ? history.spec.run_id : run;
  const std::string where = "joint test" + (label.empty() ? std::string() : " " + label) + ": ";
  MODALAB_REQUIRE(history.samples.size() == history.spec.channels.size(),
                  where + std::to_string(history.samples.size()) + " sample series for " +
                      std::to_string(history.spec.channels.size()) + " channels");
  using data::ChannelKind;
  // Finds the one channel of `kind` whose name's first word is one of `words`; -1 if none.
  auto find = [&](ChannelKind kind, std::initializer_list<const char*> words,
                  const std::string& what, bool required) {
    int found = -1;
    for (size_t c = 0; c < history.spec.channels.size(); ++c) {
      const auto& ch = history.spec.channels[c];
      if (ch.kind != kind) continue;
      const std::string w = first_word(ch.name);
      for (const char* word : words)
        if (w == word) {
          MODALAB_REQUIRE(found < 0, where + "two channels for " + what + ": '" +
                                         history.spec.channels[size_t(found)].name + "' and '" +
                                         ch.name + "'");
          found = int(c);
        }
    }
    MODALAB_REQUIRE(found >= 0 || !required, where + "no " + what + " channel (kind " +
                                                 std::string(data::to_string(kind)) +
                                                 ", name starting '" + *words.begin() + "')");
    return found;
  };
  const int tm1 = find(ChannelKind::kTorque, {"tm1"}, "motor torque Tm1", true);
  const int tm2 = find(ChannelKind::kTorque, {"tm2"}, "motor torque Tm2", true);
  const int w1 = find(ChannelKind::kTachoSpeed, {"theta1"}, "tacho theta1", true);
  const int w2 = find(ChannelKind::kTachoSpeed, {"theta2"}, "tacho theta2", true);
  const int t1 = find(ChannelKind::kTorque, {"t1"}, "roller torque T1", true);
  const int t2 = find(ChannelKind::kTorque, {"t2"}, "roller torque T2", true);
  const int e[4] = {find(ChannelKind::kEncoderAngle, {"theta1"}, "encoder theta1", false),
                    find(ChannelKind::kEncoderAngle, {"theta2"}, "encoder theta2", false),
                    find(ChannelKind::kEncoderAngle, {"psi", "roll"}, "roll encoder psi", false),
                    find(ChannelKind::kEncoderAngle, {"phi", "pitch"}, "pitch encoder phi", false)};
  const int encoders = int(std::count_if(e, e + 4, [](int c) { return c >= 0; }));
  if (encoders != 0 && encoders != 4) {
    static const char* const names[4] = {"theta1", "theta2", "psi", "phi"};
    for (int i = 0; i < 4; ++i)
      MODALAB_REQUIRE(e[i] >= 0, where + "no encoder " + names[i] +
                                     " channel (the others are there: all four or none)");
  }

  JointTestData d;
  d.run = label;
  const size_t N = history.sample_count();
  for (const auto& s : history.samples)
    MODALAB_REQUIRE(s.size() == N, where + "channels differ in length");
  const int used[6] = {tm1, tm2, w1, w2, t1, t2};
  d.sample_rate_hz = history.spec.channels[size_t(tm1)].sample_rate_hz;
  for (int c : used)
    MODALAB_REQUIRE(
        history.spec.channels[size_t(c)].sample_rate_hz == d.sample_rate_hz,
        where + "channel '" + history.spec.channels[size_t(c)].name + "' has another sample rate");
  auto row = [&](int c, auto&& dst) {
    for (size_t k = 0; k < N; ++k) dst(Index(k)) = double(history.samples[size_t(c)][k]);
  };
  d.motor_torque.resize(2, Index(N));
  d.tacho.resize(2, Index(N));
  d.roller_torque.resize(2, Index(N));
  row(tm1, d.motor_torque.row(0));
  row(tm2, d.motor_torque.row(1));
  row(w1, d.tacho.row(0));
  row(w2, d.tacho.row(1));
  row(t1, d.roller_torque.row(0));
  row(t2, d.roller_torque.row(1));
  if (encoders == 4) {
    d.encoder.resize(4, Index(N));
    for (int i = 0; i < 4; ++i) {
      row(e[i], d.encoder.row(i));
      d.counts_per_rev[size_t(i)] = history.spec.channels[size_t(e[i])].counts_per_rev;
    }
  }
  d.validate();
  return d;
}

TractionDriveEquivalent offset_start(const TractionDriveEquivalent& e, double fraction) {
  MODALAB_REQUIRE(fraction >= 0 && fraction < 1,
                  "offset_start: fraction must be in [0, 1), is " + num(fraction));
  const double up = 1 + fraction, down = 1 - fraction;
  TractionDriveEquivalent s = e;
  s.J1eq *= up;
  s.Jroll *= down;
  s.Jpitch *= down;
  s.b1eq *= down;
  s.broll *= up;
  s.bpitch *= up;
  s.K *= up;
  return s;
}

void JointIdentificationOptions::validate() const {
  const std::string w = "JointIdentificationOptions: ";
  MODALAB_REQUIRE(max_iterations >= 1,
                  w + "max_iterations must be >= 1, is " + std::to_string(max_iterations));
  MODALAB_REQUIRE(max_rounds >= 1, w + "max_rounds must be >= 1, is " + std::to_string(max_rounds));
  MODALAB_REQUIRE(round_tolerance > 0 && std::isfinite(round_tolerance),
                  w + "round_tolerance must be positive, is " + num(round_tolerance));
  MODALAB_REQUIRE(start_process_noise > 0 && std::isfinite(start_process_noise),
                  w + "start_process_noise must be positive, is " + num(start_process_noise));
  MODALAB_REQUIRE(std::isfinite(motor_torque_noise_std),
                  w + "motor_torque_noise_std must be finite (< 0: estimate), is " +
                      num(motor_torque_noise_std));
  if (start) {
    try {
      start->validate();
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(w + "start: " + e.what());
    }
    MODALAB_REQUIRE(start->b1eq > 0 && start->broll > 0 && start->bpitch > 0,
                    w + "start: damping must be positive (it is estimated as a logarithm)");
  }
}

const IdentifiedValue& JointIdentificationResult::value(const std::string& name) const {
  for (const IdentifiedValue& v : values)
    if (v.name == name) return v;
  throw std::out_of_range("joint identification: no value '" + name + "'");
}

namespace {

// The output matrix [T1, T2, θ̇1, θ̇2 (, θ1, θ2, ψ, φ)] of a run.
MatrixXd outputs_of(const JointTestData& data, bool angles) {
  MatrixXd Y(angles ? 8 : 4, data.samples());
  Y.topRows(2) = data.roller_torque;
  Y.middleRows(2, 2) = data.tacho;
  if (angles) Y.bottomRows(4) = data.encoder;
  return Y;
}

// Noise references [Tm1, Tm2, outputs...]: each channel's RMS (an encoder's: its
// quantisation q/√12, when known). Throws naming a channel that is zero throughout.
VectorXd noise_references(const JointTestData& data, const MatrixXd& Y, bool angles,
                          const std::string& where) {
  const Index m = Y.rows();
  VectorXd reference(2 + m);
  static const char* const kChannel[10] = {"Tm1",
                                           "Tm2",
                                           "T1",
                                           "T2",
                                           "theta1 tacho",
                                           "theta2 tacho",
                                           "theta1 encoder",
                                           "theta2 encoder",
                                           "psi encoder",
                                           "phi encoder"};
  for (Index i = 0; i < 2; ++i) reference(i) = rms(data.motor_torque.row(i));
  for (Index i = 0; i < m; ++i) reference(2 + i) = rms(Y.row(i));
  for (Index i = 0; angles && i < 4; ++i)
    if (data.counts_per_rev[size_t(i)] > 0)
      reference(6 + i) = 2 * std::numbers::pi / data.counts_per_rev[size_t(i)] / std::sqrt(12.0);
  for (Index i = 0; i < reference.size(); ++i)
    MODALAB_REQUIRE(reference(i) > 0,
                    where + kChannel[i] + " is zero throughout: the run excites nothing");
  return reference;
}

// The run's evaluator: its output matrix formed once, the noise references from it.
Evaluator evaluator(const JointTestData& data, bool angles, const TractionDriveEquivalent& start,
                    const std::string& where) {
  MatrixXd Y = outputs_of(data, angles);
  VectorXd reference = noise_references(data, Y, angles, where);
  return Evaluator(data.motor_torque, std::move(Y), 1.0 / data.sample_rate_hz, angles, start,
                   std::move(reference));
}

// One identification: the run's evaluator and the search state (log-parameters x, log
// noise levels, initial state x0), and the steps identify_traction_drive takes on them:
// a robust round 0, then maximum-likelihood rounds with the motor-torque noise given,
// estimated or tested against none, then the covariance and the report.
class TractionDriveIdentification {
 public:
  TractionDriveIdentification(const JointTestData& data, const JointIdentificationOptions& options,
                              const std::string& where)
      : options_(options),
        where_(where),
        angles_(options.use_encoders),
        start_(options.start ? *options.start : equivalent_parameters(TractionDriveParameters{})),
        ev_(evaluator(data, angles_, start_, where)),
        N_(ev_.samples()),
        m_(ev_.m()),
        n_(ev_.n()),
        k_(ev_.noise_parameters()),
        rows_(m_ * N_),
        cols_(kParameters + k_ + n_),
        log_min_(std::log(kNoiseMin)),
        log_max_(std::log(kNoiseMax)),
        x_(to_log(start_)),
        x_start_(x_),
        noise_(size_t(k_), std::log(1e-2)),
        x0_(VectorXd::Zero(n_)),
        cache_(ev_, x_.data(), noise_.data()),
        innovation_cost_(ev_, cache_) {
    // Round 0's noise: sensors at 1 % of their RMS (encoders at their quantisation)
    // against a motor-torque noise of start_process_noise × the torques' RMS.
    noise_[0] = noise_[1] = std::log(options.start_process_noise);
    for (Index i = 0; angles_ && i < 4; ++i)
      if (data.counts_per_rev[size_t(i)] > 0) noise_[size_t(6 + i)] = 0.0;
    for (Index i = 0; i < m_; ++i)
      logdet_costs_.push_back(std::make_unique<LogDetCost>(ev_, cache_, i));
    out_.start = start_;
  }

  JointIdentificationResult run(const Eigen::VectorXcd& start_eigenvalues);

 private:
  struct State {
    std::array<double, kParameters> x;
    std::vector<double> noise;
    VectorXd x0;
    bool converged;
    std::string termination;
  };

  void fit_initial_state();
  double negative_log_likelihood();
  void solve(bool robust, bool held_torque, double torque_floor);
  void covariance(bool held_torque, double torque_floor);
  void refine(int min_rounds, bool held_torque, double torque_floor);
  State save() const {
    return State{x_, noise_, x0_, out_.summary.converged, out_.summary.termination};
  }
  void restore(const State& st) {
    x_ = st.x;
    noise_ = st.noise;
    x0_ = st.x0;
    out_.summary.converged = st.converged;
    out_.summary.termination = st.termination;
  }
  // A noise level at its floor (the run cannot tell it from zero), or the torque noise held.
  bool held_noise(Index i, bool held_torque, double torque_floor) const {
    return (i < 2 && held_torque) || noise_[size_t(i)] <= (i < 2 ? torque_floor : log_min_) + 1e-6;
  }
  void report(const Eigen::VectorXcd& start_eigenvalues);

  const JointIdentificationOptions& options_;
  const std::string where_;
  const bool angles_;
  const TractionDriveEquivalent start_;
  const Evaluator ev_;
  const Index N_, m_, n_;
  const int k_;
  const Index rows_, cols_;
  const double log_min_, log_max_;
  std::array<double, kParameters> x_;
  const std::array<double, kParameters> x_start_;
  std::vector<double> noise_;
  VectorXd x0_;
  PredictorCache cache_;  // points at x_ and noise_
  InnovationCost innovation_cost_;
  std::vector<std::unique_ptr<LogDetCost>> logdet_costs_;
  // Gauss-Newton covariance of the log-parameters (covariance()).
  Eigen::Matrix<double, kParameters, kParameters> cov_;
  JointIdentificationResult out_;
};

// The initial state at the current parameters: the residuals are linear in it.
void TractionDriveIdentification::fit_initial_state() {
  Predictor p;
  MODALAB_REQUIRE(ev_.predictor(x_.data(), noise_.data(), p),
                  where_ + "no steady-state Kalman predictor at the current parameters");
  VectorXd r(rows_);
  ev_.residuals(p, VectorXd::Zero(n_), r.data());
  RowMajorMatrix Jx(rows_, n_);
  ev_.state_jacobian(p, Jx.data());
  x0_ = Jx.colPivHouseholderQr().solve(-r);
}

// The negative log-likelihood (constants dropped) at the current state.
double TractionDriveIdentification::negative_log_likelihood() {
  Predictor p;
  MODALAB_REQUIRE(ev_.predictor(x_.data(), noise_.data(), p),
                  where_ + "the model failed at the solution");
  VectorXd r(rows_);
  ev_.residuals(p, x0_, r.data());
  return 0.5 * r.squaredNorm() + 0.5 * double(N_) * p.logdet;
}

// One Levenberg-Marquardt solve from the current state. robust: round 0 (noise levels and
// damping held, no log-det blocks). held_torque: the torque noise stays as it is.
void TractionDriveIdentification::solve(bool robust, bool held_torque, double torque_floor) {
  fit_initial_state();
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.evaluation_callback = &cache_;
  ceres::Problem problem(po);
  std::vector<bool> skipped(size_t(kParameters + k_), false);
  problem.AddResidualBlock(&innovation_cost_, nullptr, x_.data(), noise_.data(), x0_.data());
  if (robust) {
    // The damping constants are held too: a predictor that follows the measurements sees
    // the slow decays (time constants 13-40 s) only through one-step predictions and
    // would let them wander; the frequencies and the inertia ratios it pins down well.
    problem.SetParameterBlockConstant(noise_.data());
    problem.SetManifold(x_.data(), new ceres::SubsetManifold(kParameters, {3, 4, 5}));
    for (int j : {3, 4, 5}) skipped[size_t(j)] = true;
    for (int j = 0; j < k_; ++j) skipped[size_t(kParameters + j)] = true;
  } else {
    // Room for every noise level to fall to kNoiseMin/kNoiseMax of its start.
    const double offset = 2 * (log_max_ - log_min_);
    Predictor p;
    MODALAB_REQUIRE(ev_.predictor(x_.data(), noise_.data(), p),
                    where_ + "no steady-state Kalman predictor at the current parameters");
    for (Index i = 0; i < m_; ++i)
      problem.AddResidualBlock(logdet_costs_[size_t(i)].get(),
                               new LogLoss(double(N_), p.Ldiag(i) * p.Ldiag(i), offset), x_.data(),
                               noise_.data());
    for (int i = 0; i < 2; ++i)
      noise_[size_t(i)] = std::clamp(noise_[size_t(i)], torque_floor, log_max_);
    for (int i = 0; i < k_; ++i) {
      problem.SetParameterLowerBound(noise_.data(), i, i < 2 ? torque_floor : log_min_);
      problem.SetParameterUpperBound(noise_.data(), i, log_max_);
    }
    // Active set: a noise level that a previous round left at its floor is held there
    // (the run cannot tell it from zero). Left free against an active bound, every
    // Gauss-Newton step would move the parameters for a noise change the bound then
    // clips, and Levenberg-Marquardt would crawl.
    std::vector<int> held;
    for (int i = 0; i < k_; ++i)
      if (held_noise(i, held_torque, torque_floor)) held.push_back(i);
    if (Index(held.size()) == k_)
      problem.SetParameterBlockConstant(noise_.data());
    else if (!held.empty())
      problem.SetManifold(noise_.data(), new ceres::SubsetManifold(k_, held));
    for (int j : held) skipped[size_t(kParameters + j)] = true;
  }
  for (int i = 0; i < kParameters; ++i) {
    problem.SetParameterLowerBound(x_.data(), i, x_start_[size_t(i)] - std::log(kMaxFactor));
    problem.SetParameterUpperBound(x_.data(), i, x_start_[size_t(i)] + std::log(kMaxFactor));
  }
  cache_.set_skipped(skipped);
  ceres::Solver::Options so;
  // Normal equations: the Jacobian is tall (m·N rows, ~20 columns) and its scaled
  // condition number ~1e4, far from what squaring it could hurt.
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.max_num_iterations = options_.max_iterations;
  so.function_tolerance = 1e-10;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-10;
  // The bounds are a safety net, not active at the solution: no projected line search
  // (it would evaluate the Jacobian a second time per iteration).
  so.max_num_line_search_step_size_iterations = 0;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  JointIdentificationSummary& s = out_.summary;
  if (s.rounds == 0) s.initial_cost = summary.initial_cost;
  s.final_cost = summary.final_cost;
  s.iterations += int(summary.iterations.size()) - 1;
  s.round_iterations.push_back(int(summary.iterations.size()) - 1);
  s.termination = summary.message;
  s.converged = summary.termination_type == ceres::CONVERGENCE;
  s.rounds += 1;
  s.residuals = long(rows_);
}

// Gauss-Newton covariance of the log-parameters at the current state, (JᵀJ)⁻¹ s² with
// s² = Σr²/(rows − free columns) of the whitened innovations; J also has the log-det
// blocks' rows (√ρ'·∂f, as Ceres linearises them). The noise levels and the initial state
// are marginalised (the log-parameter block of the inverse); a noise level held or at its
// floor (one the run cannot tell from zero: its column vanishes) is not.
void TractionDriveIdentification::covariance(bool held_torque, double torque_floor) {
  cache_.set_skipped(std::vector<bool>(size_t(kParameters + k_), false));
  VectorXd r(rows_);
  MatrixXd J(rows_ + m_, cols_);
  {
    RowMajorMatrix Jp(rows_, kParameters), Js(rows_, k_), Jx(rows_, n_);
    double* jac[3] = {Jp.data(), Js.data(), Jx.data()};
    const double* params[3] = {x_.data(), noise_.data(), x0_.data()};
    MODALAB_REQUIRE(innovation_cost_.Evaluate(params, r.data(), jac),
                    where_ + "the model failed at the solution");
    J.topRows(rows_) << Jp, Js, Jx;
    for (Index i = 0; i < m_; ++i) {
      double f = 0;
      RowMajorMatrix fp(1, kParameters), fs(1, k_);
      double* fjac[2] = {fp.data(), fs.data()};
      MODALAB_REQUIRE(logdet_costs_[size_t(i)]->Evaluate(params, &f, fjac),
                      where_ + "the model failed at the solution");
      J.row(rows_ + i) << std::sqrt(double(N_)) / f * fp, std::sqrt(double(N_)) / f * fs,
          MatrixXd::Zero(1, n_);
    }
  }
  std::vector<Index> free_columns;
  for (Index j = 0; j < cols_; ++j) {
    const Index s = j - kParameters;
    const bool noise_column = s >= 0 && s < k_;
    if (!(noise_column && held_noise(s, held_torque, torque_floor))) free_columns.push_back(j);
  }
  const Index nf = Index(free_columns.size());
  MatrixXd Jf(J.rows(), nf);
  for (Index j = 0; j < nf; ++j) Jf.col(j) = J.col(free_columns[size_t(j)]);
  const VectorXd d = Jf.colwise().norm().cwiseMax(1e-300).cwiseInverse().transpose();
  const MatrixXd F = d.asDiagonal() * (Jf.transpose() * Jf) * d.asDiagonal();
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(F);
  const VectorXd lam = es.eigenvalues();
  const double s2 = r.squaredNorm() / double(rows_ - nf);
  if (lam(0) > 1e-15 * lam(nf - 1)) {
    const MatrixXd inv =
        es.eigenvectors() * lam.cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
    cov_ = s2 * d.head(kParameters).asDiagonal() * inv.topLeftCorner(kParameters, kParameters) *
           d.head(kParameters).asDiagonal();
  } else {
    cov_.setConstant(INFINITY);
  }
  const VectorXd dp = d.head(kParameters);
  const MatrixXd Fp = dp.asDiagonal() *
                      (J.leftCols(kParameters).transpose() * J.leftCols(kParameters)) *
                      dp.asDiagonal();
  const VectorXd lp = Eigen::SelfAdjointEigenSolver<MatrixXd>(Fp).eigenvalues();
  out_.jacobian_condition = lp(0) > 0 ? std::sqrt(lp(kParameters - 1) / lp(0)) : INFINITY;
}

// Maximum-likelihood rounds from the current state until the parameters stop moving (at
// least `min_rounds`), the torque noise held or above `torque_floor`.
void TractionDriveIdentification::refine(int min_rounds, bool held_torque, double torque_floor) {
  std::array<double, kParameters> previous = x_;
  for (int round = 1; round <= min_rounds || out_.summary.rounds < options_.max_rounds; ++round) {
    solve(false, held_torque, torque_floor);
    covariance(held_torque, torque_floor);
    double moved = 0;
    for (int i = 0; i < kParameters; ++i) {
      const double sd = std::sqrt(cov_(i, i)), step = std::abs(x_[size_t(i)] - previous[size_t(i)]);
      moved = std::max(moved, std::isfinite(sd) && sd > 0 ? step / sd : step > 0 ? INFINITY : 0.0);
    }
    previous = x_;
    if (round >= min_rounds && moved <= options_.round_tolerance) break;
  }
}

JointIdentificationResult TractionDriveIdentification::run(
    const Eigen::VectorXcd& start_eigenvalues) {
  // Round 0, robust.
  solve(true, false, log_min_);

  double torque_floor = log_min_;
  bool held_torque = options_.motor_torque_noise_std >= 0;
  if (held_torque) {
    for (int i = 0; i < 2; ++i)
      noise_[size_t(i)] =
          std::max(std::log(options_.motor_torque_noise_std / ev_.noise_reference(i)), log_min_);
    torque_floor = std::min(noise_[0], noise_[1]);
    out_.summary.motor_torque_noise = "given";
    refine(2, true, torque_floor);
  } else {
    // Round 1 keeps the torque noise above 1/100 of round 0's (0.1 % of the torques' RMS
    // by default): with little torque noise the predictor tends to output error, whose
    // likelihood has local minima (Monte Carlo: about one run in twenty lands in one when
    // the noise may fall from round 0's level straight to zero).
    out_.summary.motor_torque_noise = "estimated";
    const double round1_floor = std::log(options_.start_process_noise * 1e-2);
    solve(false, false, round1_floor);
    if (noise_[0] <= round1_floor + 1e-6 && noise_[1] <= round1_floor + 1e-6) {
      // The run wants less torque noise than that: none. Letting it fall freely instead
      // would leave the parameters wandering along the flat valley its likelihood has near
      // zero (and, in about one run in twenty, into a local minimum of the
      // output-error-like criterion); a known small level can be given instead.
      noise_[0] = noise_[1] = log_min_;
      held_torque = true;
      out_.summary.motor_torque_noise =
          "none (below " + num(100 * std::exp(round1_floor)) + " % of the torques' RMS)";
      refine(1, true, log_min_);
    } else {
      refine(2, false, log_min_);
      // Estimated but small: keep it only if the likelihood ratio rejects none (χ²₂ at
      // 5 %: ΔNLL > 3.0), for the same reason.
      if (noise_[0] < round1_floor && noise_[1] < round1_floor) {
        const State estimated = save();
        const double nll_estimated = negative_log_likelihood();
        noise_[0] = noise_[1] = log_min_;
        refine(1, true, log_min_);
        if (negative_log_likelihood() - nll_estimated < 3.0) {
          held_torque = true;
          out_.summary.motor_torque_noise = "none (likelihood-ratio test)";
        } else {
          restore(estimated);
        }
      }
    }
  }
  covariance(held_torque, torque_floor);
  report(start_eigenvalues);
  return std::move(out_);
}

// The result: parameters with uncertainties and correlations, derived values, residuals
// per output group, whiteness, the model and its eigenvalues, warnings.
void TractionDriveIdentification::report(const Eigen::VectorXcd& start_eigenvalues) {
  JointIdentificationResult& out = out_;
  out.parameters = from_log(x_.data(), start_);
  out.covariance_log = cov_;
  for (int i = 0; i < kParameters; ++i)
    for (int j = 0; j < kParameters; ++j)
      out.correlation(i, j) = cov_(i, j) / std::sqrt(cov_(i, i) * cov_(j, j));
  for (int i = 0; i < kParameters; ++i) {
    const double v = value_of(out.parameters, i);
    out.values.push_back({kNames[i], kUnits[i], v, v * std::sqrt(cov_(i, i)), value_of(start_, i)});
  }
  // Derived: half sums and differences of roll and pitch; Cov(v) = diag(v) Cov(log v) diag(v).
  const auto derived = [&](const char* name, const char* unit, int a, int b, double sign,
                           double value, double start_value) {
    const double va = value_of(out.parameters, a), vb = value_of(out.parameters, b);
    const double var =
        0.25 * (va * va * cov_(a, a) + vb * vb * cov_(b, b) + 2 * sign * va * vb * cov_(a, b));
    out.values.push_back({name, unit, value, std::sqrt(std::max(0.0, var)), start_value});
  };
  const TractionDriveEquivalent& e = out.parameters;
  derived("J2eq", "kg*m^2", 1, 2, +1, e.J2eq(), start_.J2eq());
  derived("J3eq", "kg*m^2", 2, 1, -1, e.J3eq(), start_.J3eq());
  derived("b2eq", "N*m*s/rad", 4, 5, +1, e.b2eq(), start_.b2eq());
  derived("b3eq", "N*m*s/rad", 5, 4, -1, e.b3eq(), start_.b3eq());

  Predictor p;
  MODALAB_REQUIRE(ev_.predictor(x_.data(), noise_.data(), p),
                  where_ + "the model failed at the solution");
  MatrixXd E;
  ev_.innovations(p, x0_, E);
  const VectorXd sd = ev_.noise_std(noise_.data());
  const char* names[3] = {"roller torque", "tacho", "encoder"};
  const char* units[3] = {"N*m", "rad/s", "rad"};
  const int groups = angles_ ? 3 : 2;
  for (int g = 0; g < groups; ++g) {
    const Index first = g == 0 ? 0 : g == 1 ? 2 : 4, count = g == 2 ? 4 : 2;
    out.residuals.push_back(
        {names[g], units[g], rms(E.middleRows(first, count)),
         std::sqrt(sd.segment(2 + first, count).squaredNorm() / double(count))});
  }
  const bool none = noise_[0] <= log_min_ + 1e-6 && noise_[1] <= log_min_ + 1e-6;
  out.summary.motor_torque_noise_std = none ? 0.0 : std::sqrt(0.5 * sd.head(2).squaredNorm());
  // Whiteness: the largest normalised autocorrelation of the whitened innovations at lags
  // 1-10 (about 1/√N for a model that fits).
  const MatrixXd w = p.W * E;
  double worst = 0;
  for (Index i = 0; i < m_; ++i) {
    const double c0 = w.row(i).squaredNorm();
    for (Index lag = 1; lag <= 10; ++lag)
      worst = std::max(worst, std::abs(w.row(i).head(N_ - lag).dot(w.row(i).tail(N_ - lag))) / c0);
  }
  out.summary.innovation_autocorrelation = worst;
  out.initial_state = x0_;
  out.model = equivalent_traction_drive_model(out.parameters);
  out.eigenvalues = sorted_eigenvalues(out.model.A);
  out.start_eigenvalues = start_eigenvalues;

  if (!out.summary.converged)
    out.warnings.push_back("the last round did not converge: " + out.summary.termination);
  for (int i = 0; i < kParameters; ++i) {
    const IdentifiedValue& v = out.values[size_t(i)];
    if (!(v.std <= 0.5 * v.value))
      out.warnings.push_back("the run hardly determines " + v.name + " (standard uncertainty " +
                             num(v.std) + " " + v.unit + " for " + num(v.value) + ")");
    if (std::abs(x_[size_t(i)] - x_start_[size_t(i)]) >= std::log(kMaxFactor) * (1 - 1e-9))
      out.warnings.push_back(v.name + " ended at its bound, a factor " + num(kMaxFactor) +
                             " from the start");
  }
  if (out.summary.innovation_autocorrelation > 0.1)
    out.warnings.push_back("the innovations are not white (autocorrelation " +
                           num(out.summary.innovation_autocorrelation) +
                           " at lags 1-10): the model does not fit this run well");
}

}  // namespace

JointIdentificationResult identify_traction_drive(const JointTestData& data,
                                                  const JointIdentificationOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.validate();
  data.validate();
  const std::string where =
      "identify_traction_drive" + (data.run.empty() ? std::string() : " (" + data.run + ")") + ": ";
  MODALAB_REQUIRE(!options.use_encoders || data.has_encoders(),
                  where + "use_encoders, but the run has no encoders");
  const TractionDriveEquivalent start =
      options.start ? *options.start : equivalent_parameters(TractionDriveParameters{});
  const Eigen::VectorXcd start_eigenvalues =
      sorted_eigenvalues(equivalent_traction_drive_model(start).A);
  const double wmax = start_eigenvalues.cwiseAbs().maxCoeff();
  MODALAB_REQUIRE(wmax * (1.0 / data.sample_rate_hz) < std::numbers::pi,
                  where + "sample rate " + detail::precise(data.sample_rate_hz) +
                      " Hz is below twice the start model's highest natural frequency (" +
                      num(wmax / (2 * std::numbers::pi)) + " Hz)");
  JointIdentificationResult out =
      TractionDriveIdentification(data, options, where).run(start_eigenvalues);
  out.summary.seconds = detail::seconds_since(t0);
  return out;
}

namespace {
using json = nlohmann::json;

JointIdentificationOptions identification_options(const json& body) {
  JointIdentificationOptions o;
  try {
    if (body.contains("use_encoders")) o.use_encoders = body["use_encoders"].get<bool>();
    if (body.contains("max_rounds")) o.max_rounds = body["max_rounds"].get<int>();
  } catch (const json::exception&) {
    throw std::invalid_argument(
        "identify request: 'use_encoders' must be true/false and "
        "'max_rounds' an integer");
  }
  o.validate();
  return o;
}

}  // namespace

json identify_joint_json(const io::TimeHistory& history, const std::string& run,
                         const json& options) {
  const JointIdentificationOptions o = identification_options(options);
  const JointTestData data = joint_test_data(history, run);
  const JointIdentificationResult r = identify_traction_drive(data, o);
  json out;
  out["run_id"] = run;
  json values = json::array();
  for (const auto& v : r.values)
    values.push_back({{"name", v.name},
                      {"unit", v.unit},
                      {"value", v.value},
                      {"std", v.std},
                      {"start", v.start}});
  out["parameters"] = values;
  out["eigenvalues"] = io::complex_values_json(r.eigenvalues);
  out["start_eigenvalues"] = io::complex_values_json(r.start_eigenvalues);
  json res = json::array();
  for (const auto& g : r.residuals)
    res.push_back({{"group", g.group},
                   {"unit", g.unit},
                   {"innovation_rms", g.innovation_rms},
                   {"noise_std", g.noise_std}});
  out["residuals"] = res;
  const auto& s = r.summary;
  out["summary"] = {{"converged", s.converged},
                    {"termination", s.termination},
                    {"iterations", s.iterations},
                    {"rounds", s.rounds},
                    {"seconds", s.seconds},
                    {"samples", data.samples()},
                    {"sample_rate_hz", data.sample_rate_hz},
                    {"used_encoders", o.use_encoders},
                    {"motor_torque_noise_std", s.motor_torque_noise_std},
                    {"innovation_autocorrelation", s.innovation_autocorrelation},
                    {"jacobian_condition", r.jacobian_condition}};
  out["warnings"] = r.warnings;
  return out;
}

}  // namespace modalab::core::control
