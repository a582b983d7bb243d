// modalab-synthd's work: component mode synthesis requests (kind "synth", body {"spec": the
// synthesis spec JSON object of CONTRACT.md, "base_dir": the folder its relative file
// names are relative to, "where"?: the name of the spec in messages}) answered with the
// `synth` JSON of CONTRACT.md. `modalab synth` runs the same function in process.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>


namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

// Called at each stage of a synthesis: fraction done (0..1) and the stage's name.
using SynthesisProgress = std::function<void(float fraction, const std::string& stage)>;

// Reads the spec (JSON text; the UFF files it names relative to `base_dir`), synthesizes
// the structure's modes and, when the spec names a "test", compares them with it. Returns
// the `synth` JSON text of CONTRACT.md (core::synthesis::synthesis_result_to_json) plus
// "geometry": [{"component", "node", "x", "y", "z"}] (m, the measured nodes, for plots)
// and, when compared, "mac_matrix": {"values": test rows × synthesized columns, "test_hz",
// "synthesis_hz"} over the shared DOFs (columns: modes up to 1.5 × the highest test
// frequency, at least as many as test modes). `where` names the spec in messages (its file
// name). When a component's residual flexibility was applied (docs/synthesis.md), each
// comparison row also gets "uncorrected_synthesis_hz", "uncorrected_error_percent" and
// "uncorrected_mac": the same comparison without it. The one path for modalab-synthd and
// `modalab synth`.
// Throws std::invalid_argument naming the component, joint, key or file at fault (a bad
// spec, a file that does not read, a joint naming an unknown component, a test sharing no
// DOF with the synthesis).
//
// With `fbs` the components' FRFs, synthesised from their modes (and residual flexibility),
// are also coupled by LM-FBS (core/synthesis/fbs.h; docs/synthesis.md) on log-spaced lines
// 0.1 % apart from half the first elastic synthesized frequency to 1.2 × the highest test
// frequency (without a test: the 10th synthesized mode), one input per component (its
// measured DOF farthest from the centroid of its nodes): "fbs": {"lines", "band_hz":
// [lo, hi], "damping_ratio", "joint_loss_factor", "max_condition", "peaks_hz",
// "inputs": [{"component", "node", "direction"}]}, and each comparison row gets "fbs_hz"
// (the peak nearest its synthesized frequency, null when none within 5 %).
std::string synthesize_spec(const std::string& spec_json, const std::filesystem::path& base_dir,
                            const std::string& where, const SynthesisProgress& progress = {},
                            bool fbs = false);

class SynthesisService {
 public:
  explicit SynthesisService(Participant& participant);
  ~SynthesisService();
  uint64_t served() const;
  std::string status_json() const;  // RequestServer::status_json

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
