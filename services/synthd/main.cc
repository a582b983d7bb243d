// modalab-synthd: component mode synthesis on request (journal note 1). Thin main.
#include "services/common/service_main.h"
#include "services/synthd/synthesis_service.h"

int main(int argc, char** argv) {
  return modalab::services::run_analysis_service<modalab::services::SynthesisService>(
      argc, argv, "modalab-synthd", "synthd",
      "modalab-synthd: synthesizes a structure's modes from its components' measured modes\n"
      "and joint elements, compared with a complete-structure test when the spec names one\n"
      "(`modalab synth SPEC.json --remote`; the spec's files must be readable here).");
}
