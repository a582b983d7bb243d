// Joint stiffness identification from a test of joined components (journal note 1, Fig.
// 3: joint parameters "experimentally determined"). Parameters are log factors on joint
// stiffness (positive by construction, and a factor of 2 up or down is the same step);
// residuals are weighted frequency errors and (1 - MAC) per paired test mode. Solved with
// Ceres' Levenberg-Marquardt on central-difference derivatives (each residual evaluation
// is a small dense eigenproblem, so automatic derivatives through it would buy little).
// Uncertainty: Cov(log f) = (JᵀJ)⁻¹ (a priori, sigmas as standard deviations) or
// s² (JᵀJ)⁻¹ with s² = 2·cost/(m - n) (a posteriori); std(f) = f · std(log f).
#include "core/synthesis/joint_stiffness_identification.h"

#include <ceres/ceres.h>

#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace modalab::core::synthesis {
namespace {

const std::set<std::string> kBeamQuantities{"EA", "EIy", "EIz", "GJ", "EI", "beam", "all"};
const std::set<std::string> kSpringQuantities{"kx", "ky", "kz", "krx", "kry", "krz", "k", "all"};

void scale_joint(Joint& j, const std::string& q, double f) {
  if (j.beam) {
    BeamProperties& b = *j.beam;
    if (q == "EA" || q == "beam" || q == "all") b.EA *= f;
    if (q == "EIy" || q == "EI" || q == "beam" || q == "all") b.EIy *= f;
    if (q == "EIz" || q == "EI" || q == "beam" || q == "all") b.EIz *= f;
    if (q == "GJ" || q == "beam" || q == "all") b.GJ *= f;
  } else if (j.springs) {
    static const char* names[6] = {"kx", "ky", "kz", "krx", "kry", "krz"};
    for (int i = 0; i < 6; ++i)
      if (q == names[i] || q == "k" || q == "all") j.springs->k[i] *= f;
  }
}

// A test mode in the fit. Each evaluation follows it to the synthesized mode of highest
// MAC, so modes crossing in frequency while the stiffness changes do not swap residuals.
struct Pair {
  int test = 0, synthesis = 0;  // synthesis: the mode paired at the start of the round
};

// Shared state of the residual evaluation.
struct Evaluation {
  const PreparedSynthesis* prepared = nullptr;
  const std::vector<Joint>* base = nullptr;
  std::vector<std::vector<int>> parameter_joints;  // joint indices per parameter
  std::vector<std::string> quantities;
  SynthesisOptions synthesis_options;
  SharedDofs shared;
  Eigen::MatrixXd test_shapes;  // at the shared DOFs, one column per test mode
  std::vector<double> test_hz;
  std::vector<Pair> pairs;
  double frequency_sigma = 0.01, mac_sigma = 0.05;
  bool use_mac = true;

  std::vector<Joint> joints_at(const double* log_factors) const {
    std::vector<Joint> js = *base;
    for (size_t p = 0; p < parameter_joints.size(); ++p)
      for (int j : parameter_joints[p]) scale_joint(js[j], quantities[p], std::exp(log_factors[p]));
    return js;
  }
  int residual_count() const { return static_cast<int>(pairs.size()) * (use_mac ? 2 : 1); }

  bool residuals(const double* x, double* r) const {
    SynthesisOptions so = synthesis_options;
    so.max_frequency_hz = 0;
    SynthesisResult s;
    try {
      s = solve_synthesis(*prepared, joints_at(x), so);
    } catch (const std::exception&) {
      return false;  // Ceres treats the step as unsuccessful
    }
    if (s.modes.empty()) return false;
    const Eigen::MatrixXd mac = mac_at_shared_dofs(test_shapes, shared.synthesis_shapes(s.modes));
    int k = 0;
    for (const Pair& p : pairs) {
      Eigen::Index best = 0;
      const double best_mac = mac.row(p.test).maxCoeff(&best);
      const SynthesizedMode& m = s.modes[static_cast<size_t>(best)];
      r[k++] = (m.frequency_hz - test_hz[p.test]) / test_hz[p.test] / frequency_sigma;
      if (use_mac) r[k++] = (1.0 - best_mac) / mac_sigma;
    }
    return true;
  }
};

struct CostFunctor {
  const Evaluation* evaluation;
  bool operator()(double const* const* parameters, double* residuals) const {
    return evaluation->residuals(parameters[0], residuals);
  }
};

std::vector<Pair> pairs_from(const std::vector<ComparisonRow>& rows, int max_modes,
                             const std::vector<double>& test_hz) {
  std::vector<Pair> pairs;
  for (const ComparisonRow& r : rows) {
    if (r.synthesis_mode < 0 || !(test_hz[r.test_mode] > 0)) continue;
    if (max_modes > 0 && static_cast<int>(pairs.size()) >= max_modes) break;
    pairs.push_back({r.test_mode, r.synthesis_mode});
  }
  return pairs;
}

// The same test modes in the fit (their synthesized partners are followed by MAC anyway).
bool same_pairs(const std::vector<Pair>& a, const std::vector<Pair>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].test != b[i].test) return false;
  return true;
}

}  // namespace

void IdentificationOptions::validate() const {
  if (parameters.empty()) throw std::invalid_argument("IdentificationOptions: no parameters");
  for (const JointParameter& p : parameters) {
    if (p.joints.empty())
      throw std::invalid_argument("IdentificationOptions: parameter " + p.quantity +
                                  " names no joint");
    if (!kBeamQuantities.count(p.quantity) && !kSpringQuantities.count(p.quantity))
      throw std::invalid_argument("IdentificationOptions: unknown quantity '" + p.quantity +
                                  "' (EA EIy EIz GJ EI beam kx ky kz krx kry krz k all)");
  }
  if (!(frequency_sigma > 0) || !(mac_sigma > 0))
    throw std::invalid_argument("IdentificationOptions: sigmas must be > 0");
  if (!(max_factor > 1))
    throw std::invalid_argument("IdentificationOptions: max_factor must be > 1");
  if (max_iterations < 1) throw std::invalid_argument("IdentificationOptions: max_iterations < 1");
  if (!(min_pair_mac >= 0 && min_pair_mac <= 1))
    throw std::invalid_argument("IdentificationOptions: min_pair_mac must be in 0..1");
}

IdentificationResult identify_joint_stiffness(const std::vector<Component>& components,
                                              const std::vector<Joint>& joints,
                                              const modal::ModalModel& test,
                                              const IdentificationOptions& options,
                                              const SynthesisOptions& synthesis_options) {
  options.validate();
  const PreparedSynthesis prepared = prepare_synthesis(components, joints, synthesis_options);
  IdentificationResult out;

  Evaluation ev;
  ev.prepared = &prepared;
  ev.base = &joints;
  ev.synthesis_options = synthesis_options;
  ev.frequency_sigma = options.frequency_sigma;
  ev.mac_sigma = options.mac_sigma;
  ev.use_mac = options.use_mac;
  std::map<std::string, int> joint_index;
  for (size_t j = 0; j < joints.size(); ++j) joint_index[joints[j].name] = static_cast<int>(j);
  for (const JointParameter& p : options.parameters) {
    std::vector<int> idx;
    for (const std::string& name : p.joints) {
      auto it = joint_index.find(name);
      if (it == joint_index.end())
        throw std::invalid_argument("identify_joint_stiffness: parameter " + p.quantity +
                                    " names unknown joint " + name);
      const Joint& j = joints[it->second];
      const bool ok =
          j.beam ? kBeamQuantities.count(p.quantity) > 0 : kSpringQuantities.count(p.quantity) > 0;
      if (!ok)
        throw std::invalid_argument("joint " + name + ": has no " + p.quantity + " (it is a " +
                                    (j.beam ? "beam" : "spring") + " joint)");
      idx.push_back(it->second);
    }
    ev.parameter_joints.push_back(idx);
    ev.quantities.push_back(p.quantity);
    std::string label = p.label;
    if (label.empty()) {
      label = p.quantity + "(";
      for (size_t i = 0; i < p.joints.size(); ++i) label += (i ? "," : "") + p.joints[i];
      label += ")";
    }
    out.parameters.push_back({label});
  }

  ev.shared = shared_dofs(prepared.dofs, test);
  ev.test_shapes = ev.shared.test_shapes(test);
  for (const modal::Mode& m : test.modes) ev.test_hz.push_back(m.frequency_hz);

  SynthesisOptions pair_options = synthesis_options;
  pair_options.min_pair_mac = options.min_pair_mac;
  const int n = static_cast<int>(options.parameters.size());
  std::vector<double> x(n, 0.0);
  {
    SynthesisResult s0 = solve_synthesis(prepared, joints, synthesis_options);
    out.initial_comparison = compare_with_test(s0, test, pair_options, &out.warnings);
    ev.pairs = pairs_from(out.initial_comparison, options.max_test_modes, ev.test_hz);
  }
  if (static_cast<int>(ev.pairs.size()) < n)
    throw std::invalid_argument(
        "identify_joint_stiffness: " + std::to_string(ev.pairs.size()) +
        " test modes pair with the synthesis (MAC >= " + std::to_string(options.min_pair_mac) +
        "), fewer than the " + std::to_string(n) + " parameters");

  for (int round = 0;; ++round) {
    ceres::Problem problem;
    auto* cost = new ceres::DynamicNumericDiffCostFunction<CostFunctor, ceres::CENTRAL>(
        new CostFunctor{&ev});
    cost->AddParameterBlock(n);
    cost->SetNumResiduals(ev.residual_count());
    problem.AddResidualBlock(cost, nullptr, x.data());
    for (int i = 0; i < n; ++i) {
      problem.SetParameterLowerBound(x.data(), i, -std::log(options.max_factor));
      problem.SetParameterUpperBound(x.data(), i, std::log(options.max_factor));
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = options.max_iterations;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (round == 0) out.initial_cost = summary.initial_cost;
    out.final_cost = summary.final_cost;
    out.iterations += static_cast<int>(summary.iterations.size());
    out.termination = summary.message;
    out.converged = summary.termination_type == ceres::CONVERGENCE;
    out.residuals = ev.residual_count();

    // The Jacobian at the solution for the covariance.
    double cost_value = 0;
    ceres::CRSMatrix crs;
    problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost_value, nullptr, nullptr, &crs);
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
    for (int r = 0; r < crs.num_rows; ++r)
      for (int k = crs.rows[r]; k < crs.rows[r + 1]; ++k) J(r, crs.cols[k]) = crs.values[k];
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinV);
    const Eigen::VectorXd sv = svd.singularValues();
    out.jacobian_condition = sv(n - 1) > 0 ? sv(0) / sv(n - 1) : INFINITY;
    Eigen::MatrixXd cov_prior = Eigen::MatrixXd::Constant(n, n, INFINITY);
    if (sv(n - 1) > 1e-12 * sv(0))
      cov_prior =
          svd.matrixV() * sv.cwiseAbs2().cwiseInverse().asDiagonal() * svd.matrixV().transpose();
    else
      out.warnings.push_back(
          "the test does not determine every parameter (Jacobian rank "
          "deficient); uncertainties are infinite");
    const int m = crs.num_rows;
    const double s2 = m > n ? 2 * cost_value / (m - n) : 0.0;
    out.correlation = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i < n; ++i) {
      IdentifiedParameter& p = out.parameters[i];
      p.factor = std::exp(x[i]);
      p.factor_std_prior = p.factor * std::sqrt(cov_prior(i, i));
      p.factor_std = p.factor * std::sqrt(s2 * cov_prior(i, i));
      p.relative_std = p.factor_std / p.factor;
      if (std::abs(x[i]) >= std::log(options.max_factor) * (1 - 1e-9))
        out.warnings.push_back("parameter " + p.label + " ended at its bound (factor " +
                               std::to_string(p.factor) + ")");
      for (int k = 0; k < n; ++k)
        out.correlation(i, k) = cov_prior(i, k) / std::sqrt(cov_prior(i, i) * cov_prior(k, k));
    }

    out.joints = ev.joints_at(x.data());
    out.synthesis = solve_synthesis(prepared, out.joints, synthesis_options);
    std::vector<std::string> pair_warnings;
    out.final_comparison = compare_with_test(out.synthesis, test, pair_options, &pair_warnings);
    const std::vector<Pair> repaired =
        pairs_from(out.final_comparison, options.max_test_modes, ev.test_hz);
    if (same_pairs(repaired, ev.pairs) || round >= options.max_repairings ||
        static_cast<int>(repaired.size()) < n)
      break;
    ev.pairs = repaired;
    ++out.repairings;
  }
  out.synthesis.comparison = out.final_comparison;
  return out;
}

}  // namespace modalab::core::synthesis
