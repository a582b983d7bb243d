// Process life: SIGINT/SIGTERM turn into a stop request that every loop polls; the
// process identity every status message carries.
#pragma once

#include <chrono>
#include <string>

namespace modalab::services {

// Installs SIGINT/SIGTERM handlers (SIGPIPE ignored). The first signal asks to stop; a
// second one while stopping exits at once with status 130.
void install_stop_handlers();
bool stop_requested();
void request_stop();
// Sleeps up to `d`, returning early (true) when a stop is requested.
bool wait_for_stop(std::chrono::milliseconds d);

std::string host_name();
// "<name>@<host>:<pid>"
std::string instance_id(const std::string& name);
int64_t now_ns();  // CLOCK_REALTIME, ns since the Unix epoch

}  // namespace modalab::services
