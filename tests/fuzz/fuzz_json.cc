// libFuzzer harness: every JSON document a lab hands modalab, parsed and validated as the
// services and the CLI do before any analysis: a servo spec (its state-space model and
// weights), a synthesis spec (its file references resolve against the paddle case in
// tests/data/fuzz/json-case), an actuator/sensor channel model, and the bodies of a reduce request
// (a fit report's modal model, an FRF set). The first byte picks the reader, the rest is the
// document. std::invalid_argument / std::runtime_error (nlohmann's errors are those) is
// the right answer to a bad document; anything else is a finding.
#include <nlohmann/json.hpp>

#include "core/control/servo_spec.h"
#include "core/modal/modal_model.h"
#include "core/reduction/channel_dynamics.h"
#include "core/reduction/resonance_indices.h"
#include "core/signal/frf_set.h"
#include "core/synthesis/spec.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace modalab::core;
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  modalab::fuzz::read_or_clear_error([&] {
    switch (data[0] % 5) {
      case 0:
        control::parse_servo_spec(text, "fuzz.json");
        break;
      case 1:
        synthesis::parse_synthesis_spec(text, MODALAB_FUZZ_JSON_CASE, "fuzz.json");
        break;
      case 2:
        reduction::channel_dynamics_from_json(text, "--actuator-model");
        break;
      case 3:
      case 4: {
        // The services parse the body first and answer a document that is not JSON as a bad
        // request; what reaches these readers is JSON.
        const auto j = nlohmann::json::parse(text, nullptr, false);
        if (j.is_discarded()) return;
        if (data[0] % 5 == 3)
          modal::modal_model_from_json(j, "modes_json");
        else
          signal::frf_set_from_json(j, "frfs_json");
        break;
      }
    }
  });
  return 0;
}
