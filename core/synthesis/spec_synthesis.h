// Journal note 1 as one call: a synthesis spec's components (measured modes, rigid
// bodies) and joints synthesized into the structure's modes, the joints' stiffness first
// identified from a complete-structure test when the spec asks, compared with that test,
// and optionally coupled by LM-FBS too. modalab-synthd and `modalab synth` both call
// synthesize_spec(); spec_synthesis_json() is the `synth` document of CONTRACT.md with
// this project's extensions (docs/synthesis.md).
#pragma once

#include <Eigen/Dense>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/synthesis/fbs.h"
#include "core/synthesis/joint_stiffness_identification.h"
#include "core/synthesis/spec.h"
#include "core/synthesis/synthesis.h"

namespace modalab::core::synthesis {

// Called at each stage of a synthesis: fraction done (0..1) and the stage's name.
using SynthesisProgress = std::function<void(float fraction, const std::string& stage)>;

struct SpecSynthesisOptions {
  // Also couple the components' FRFs, synthesised from their modes (and residual
  // flexibility), by LM-FBS (fbs.h) on log-spaced lines 0.1 % apart from half the first
  // elastic synthesized frequency to 1.2 × the highest test frequency (without a test:
  // the 10th synthesized mode), one input per component (its measured DOF farthest from
  // the centroid of its nodes).
  bool fbs = false;
};

// A measured node of a component, global coordinates (m), for plots of the shapes.
struct NodePosition {
  std::string component;
  int node = 0;
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
};

// A component's trace line (UFF 82) whose nodes all have coordinates.
struct TraceLine {
  std::string component;
  std::vector<NodePosition> points;
};

// MAC of every test mode (rows) with the first synthesized modes (columns: up to 1.5 ×
// the highest test frequency, at least as many as test modes) over the shared DOFs.
struct MacMatrix {
  Eigen::MatrixXd values;
  std::vector<double> test_hz, synthesis_hz;
  size_t shared_dofs = 0;
};

struct FbsReport {
  FbsOptions options;  // the lines and damping used
  FbsResult result;
  std::vector<std::pair<std::string, modal::Dof>> inputs;  // (component, DOF) per input
};

struct SpecSynthesisReport {
  // The synthesis at the spec's joints, or at the identified ones; compared with the test
  // when the spec names one.
  SynthesisResult result;
  std::optional<IdentificationResult> identification;
  std::vector<Joint> given_joints;  // the spec's, when identified
  // Residual flexibility applied and a test: the same comparison without it.
  std::optional<std::vector<ComparisonRow>> uncorrected;
  std::optional<FbsReport> fbs;
  std::vector<NodePosition> geometry;  // every measured node, once
  std::vector<TraceLine> trace_lines;
  std::string test_file;         // empty: no test
  std::optional<MacMatrix> mac;  // with a test
};

// Synthesizes `spec` (parse_synthesis_spec). `where` names it in messages (its file).
// Throws std::invalid_argument naming `where` and the component, joint or key at fault
// (prepare_synthesis's refusals, a test sharing no DOF with the synthesis, an
// identification the test cannot support, no band for LM-FBS).
SpecSynthesisReport synthesize_spec(SynthesisSpec spec, const SpecSynthesisOptions& options,
                                    const std::string& where,
                                    const SynthesisProgress& progress = {});

// The spec's JSON text parsed (parse_synthesis_spec: its files relative to `base_dir`) and
// synthesized: the one entry of modalab-synthd and `modalab synth`, which both hold the
// text. Throws what the two throw.
SpecSynthesisReport synthesize_spec_text(const std::string& spec_json,
                                         const std::filesystem::path& base_dir,
                                         const std::string& where,
                                         const SpecSynthesisOptions& options,
                                         const SynthesisProgress& progress = {});

// The `synth` JSON: synthesis_result_to_json plus "identification" ({"parameters",
// "joints": [{"name", "given", "identified"}], "initial_comparison", "converged",
// "termination", "iterations", ...}), per comparison row "uncorrected_synthesis_hz",
// "uncorrected_error_percent", "uncorrected_mac" and (LM-FBS) "fbs_hz" (the peak nearest
// its synthesized frequency, null when none within 5 %), "fbs": {"lines", "band_hz",
// "damping_ratio", "joint_loss_factor", "max_condition", "peaks_hz", "inputs":
// [{"component", "node", "direction"}]}, "geometry": [{"component", "node", "x", "y",
// "z"}], "trace_lines"?: [{"component", "points"}], and with a test "test" (its file)
// and "mac_matrix": {"values", "test_hz", "synthesis_hz", "shared_dofs"}.
nlohmann::json spec_synthesis_json(const SpecSynthesisReport& report);

}  // namespace modalab::core::synthesis
