// modalab-synthd's work: component mode synthesis requests (kind "synth", body {"spec": the
// synthesis spec JSON object of CONTRACT.md, "base_dir": the folder its relative file
// names are relative to, "where"?: the name of the spec in messages, "fbs"?: true for
// LM-FBS too}) answered with the `synth` JSON of CONTRACT.md by
// core::synthesis::synthesize_spec_text, which `modalab synth` runs in process.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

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
