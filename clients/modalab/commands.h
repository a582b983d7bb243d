#pragma once

#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "services/common/cli.h"

namespace modalab::services {
class Participant;
}

namespace modalab::clients {

// Registers every subcommand on `app`; run() executes the one parsed and returns the
// process exit code (services::ExitCode).
class Commands {
 public:
  Commands(CLI::App& app, services::CommonFlags& flags);
  int run();

 private:
  struct Entry {
    CLI::App* sub;
    std::function<int()> fn;
  };
  std::vector<Entry> entries_;
  services::CommonFlags& flags_;
};

// Runs a command body, turning exceptions into exit codes: TimeoutError 5,
// std::invalid_argument and StoreError 3, anything else 4; the message goes to the log.
int guarded(const std::function<int()>& body);

// Sends one request of `kind` to the service on `topic` (services/common/rpc.h) and returns
// its result JSON, logging its progress stages when show_progress. `service` names it in
// messages ("modalab-servod"). Throws services::TimeoutError when no service answers within
// min(timeout_s, 30 s) or the reply takes longer than timeout_s, std::invalid_argument for a
// request the service calls bad (its message), std::runtime_error for other failures.
std::string call_service(const services::CommonFlags& f, const std::string& topic,
                         const std::string& service, const std::string& kind,
                         const std::string& body, double timeout_s, bool show_progress);
// The same through a participant of the caller's (made with dds_options(f, timeout_s), so its
// deadline is the command's), for a command that asks the lab something first.
std::string call_service(services::Participant& p, const services::CommonFlags& f,
                         const std::string& topic, const std::string& service,
                         const std::string& kind, const std::string& body, double timeout_s,
                         bool show_progress);

// The `servo` report (CONTRACT.md JSON) as tables on stdout, and as PNGs in `dir`
// (servo-step-responses.png, servo-eigenvalues.png).
void print_servo_report(const nlohmann::json& report);
void print_identification_report(const nlohmann::json& report);  // modalab servo run:ID
void write_servo_plots(const nlohmann::json& report, const std::string& dir);

// The `fit` report as a table on stdout; its PNGs (<prefix>stabilization.png,
// <prefix>frf-fit.png when the report has "frfs", <prefix>automac.png) in `dir`.
void print_fit_report(const nlohmann::json& report);
void write_fit_plots(const nlohmann::json& report, const std::string& dir,
                     const std::string& prefix);
// The `reduce` report's PNGs in `dir`: reduce-hsv.png (note 3's Fig. 3) and reduce-frf.png (needs
// "frequency_response" and a model).
void write_reduce_plots(const nlohmann::json& report, const std::string& dir);
void print_reduce_report(const nlohmann::json& report);
// The fit report's modes as a UFF 55 file (what `modalab fit --uff55` writes); with
// real_normal, each complex shape as its nearest real normal mode (UFF 55 analysis type 2,
// what model reduction from modes needs).
void write_fit_modes_uff(const nlohmann::json& report, const std::string& file,
                         bool real_normal = false);

// The `synth` report (CONTRACT.md JSON) as the comparison table (mode, name, synthesis Hz,
// test Hz, error %, MAC), polynomial orders and warnings on stdout; its PNGs in `dir`
// (synth-comparison.png, synth-mac.png when the report has "mac_matrix", synth-modes.png
// when it has "geometry"). Throws std::runtime_error naming a file that cannot be written.
void print_synth_report(const nlohmann::json& report);
void write_synth_plots(const nlohmann::json& report, const std::string& dir);

// Each subcommand adds itself (commands_*.cc).
void add_runs_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                      CLI::App*& sub);
void add_export_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                        CLI::App*& sub);
void add_echo_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                      CLI::App*& sub);
void add_status_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                        CLI::App*& sub);
void add_up_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                    CLI::App*& sub);
void add_servo_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                       CLI::App*& sub);
void add_reduce_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                        CLI::App*& sub);
void add_fit_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                     CLI::App*& sub);
void add_demo_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                      CLI::App*& sub);
void add_synth_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                       CLI::App*& sub);
void add_security_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                          CLI::App*& sub);
void add_store_command(CLI::App& app, services::CommonFlags& f, std::function<int()>& fn,
                       CLI::App*& sub);

}  // namespace modalab::clients
