// modalab-modald: modal identification of stored runs on request. Thin main.
#include "services/common/service_main.h"
#include "services/modald/modal_service.h"

int main(int argc, char** argv) {
  return modalab::services::run_analysis_service<modalab::services::ModalService>(
      argc, argv, "modalab-modald", "modald",
      "modalab-modald: identifies vibration modes of stored runs on request (pLSCF/PolyMAX\n"
      "with LSFD, SSI-COV, ERA; stabilization diagram and automatic selection). Runs are read\n"
      "from --store, or from modalab-ingestd over DDS when not there; results are stored in\n"
      "--store. Client: `modalab fit run:ID --method polymax|ssi|era`.");
}
