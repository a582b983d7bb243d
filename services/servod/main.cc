// modalab-servod: servo-joint analysis on request (journal note 2). Thin main.
#include "services/common/service_main.h"
#include "services/servod/servo_service.h"

int main(int argc, char** argv) {
  return modalab::services::run_analysis_service<modalab::services::ServoService>(
      argc, argv, "modalab-servod", "servod",
      "modalab-servod: evaluates servo joints on request: eigenvalues, controllability,\n"
      "observability for every subset of outputs, LQR and step responses, for the\n"
      "traction-drive joint or a state-space model (`modalab servo SPEC.json --remote`).");
}
