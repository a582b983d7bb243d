// modalab: the lab client. Thin wiring of subcommands (CONTRACT.md "modalab subcommands");
// each lives in its own commands_*.cc.
#include <spdlog/spdlog.h>

#include "clients/modalab/commands.h"
#include "services/common/process.h"
#include "services/common/status.h"

using namespace modalab;
using namespace modalab::services;

int main(int argc, char** argv) {
  CLI::App app{
      "modalab: the lab client. Lists and exports stored runs, watches any modalab topic,\n"
      "and starts the lab's services on this machine.\n\n"
      "Start here:  modalab demo        (the whole lab on this machine, no set-up)\n"
      "             modalab up          (start every service; then stream with modalab-acquire)\n"
      "             modalab runs        (what is stored)\n"
      "             modalab echo acks   (watch a topic)"};
  app.require_subcommand(1);
  // --domain/--partition are accepted before or after the subcommand.
  app.fallthrough();
  CommonFlags flags;
  add_dds_flags(app, flags);
  app.set_version_flag("--version", version());
  clients::Commands cmds(app, flags);
  if (auto rc = parse_command_line(app, argc, argv)) return *rc;
  setup_logging("modalab", flags.log_level);
  install_stop_handlers();
  return cmds.run();
}
