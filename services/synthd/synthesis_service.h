// modalab-synthd's work: component mode synthesis requests (kind "synth", body {"spec": the
// synthesis spec JSON object of CONTRACT.md, "base_dir": the folder its relative file
// names are relative to, "where"?: the name of the spec in messages}) answered with the
// `synth` JSON of CONTRACT.md. `modalab synth` runs the same function in process.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "services/common/dds.h"

namespace modalab::services {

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
// name). The one path for modalab-synthd and `modalab synth`.
// Throws std::invalid_argument naming the component, joint, key or file at fault (a bad
// spec, a file that does not read, a joint naming an unknown component, a test sharing no
// DOF with the synthesis).
std::string synthesize_spec(const std::string& spec_json, const std::filesystem::path& base_dir,
                            const std::string& where, const SynthesisProgress& progress = {});

class SynthesisService {
 public:
  explicit SynthesisService(Participant& participant);
  ~SynthesisService();
  uint64_t served() const;

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
