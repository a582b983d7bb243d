// modalab-servod's work: servo-joint analysis requests (kind "analyse", body the servo
// spec JSON of CONTRACT.md) answered with the `servo` report JSON.
#pragma once

#include <memory>
#include <string>

#include "services/common/dds.h"

namespace modalab::services {

class RequestServer;

// Analyses a servo spec text; the one path for the service and `modalab servo`.
// Throws std::invalid_argument for a bad spec (the message names the parameter).
std::string analyse_servo_spec(const std::string& spec_json, const std::string& where);

class ServoService {
 public:
  explicit ServoService(Participant& participant);
  ~ServoService();
  uint64_t served() const;

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
