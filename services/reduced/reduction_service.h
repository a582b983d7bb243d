// modalab-reduced's work: model-reduction requests (kind "reduce", body {"model": the
// state-space JSON of CONTRACT.md, "order"?, "tolerance"?, "method"?}) answered with the
// `reduce` JSON of CONTRACT.md. `modalab reduce` runs the same function in process.
#pragma once

#include <memory>
#include <string>

#include "services/common/dds.h"

namespace modalab::services {

class RequestServer;

struct ReduceRequest {
  std::string model_json;     // {"A", "B", "C", "D"?, "inputs"?, "outputs"?, "states"?}
  int order = -1;             // states to keep; -1: from tolerance
  double tolerance = 0;       // a-priori H∞ bound when order < 0
  std::string method = "balanced";  // balanced | balancing-free | cost | modal
  void validate() const;      // throws std::invalid_argument naming the field
};

// Throws std::invalid_argument for a bad model (the message says what is wrong: non-square
// A, a dimension mismatch, NaN, an order the model cannot have).
std::string reduce_model(const ReduceRequest& request, const std::string& where);

class ReductionService {
 public:
  explicit ReductionService(Participant& participant);
  ~ReductionService();
  uint64_t served() const;

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
