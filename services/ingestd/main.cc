// modalab-ingestd: records runs from the DDS sample topics into the store and serves
// stored runs. Thin main over IngestService.
#include <spdlog/spdlog.h>

#include "services/common/cli.h"
#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/status.h"
#include "services/ingestd/ingest_service.h"

using namespace modalab::services;

int main(int argc, char** argv) {
  CLI::App app{
      "modalab-ingestd: records acquisition runs streamed over DDS into a SQLite store,\n"
      "acknowledges every block as stored, and serves stored runs to `modalab export`\n"
      "and to analyses on other hosts.\n\n"
      "Example:  modalab-ingestd --store lab.db --domain 7"};
  // --domain/--partition are accepted before or after the subcommand.
  app.fallthrough();
  CommonFlags flags;
  add_dds_flags(app, flags);
  add_store_flag(app, flags);
  IngestOptions opt;
  app.add_option("--batch", opt.batch_max_blocks, "blocks per store transaction")
      ->capture_default_str();
  app.add_option("--batch-ms", opt.batch_max_delay_ms, "longest wait to fill a batch, ms")
      ->capture_default_str();
  bool no_fsync = false;
  app.add_flag(
      "--no-fsync", no_fsync,
      "commit without fsync (synchronous=NORMAL): survives a process crash, not a power cut");
  app.set_version_flag("--version", version());
  if (auto rc = parse_command_line(app, argc, argv)) return *rc;
  setup_logging("ingestd", flags.log_level);
  keep_freed_memory_for_reuse();
  install_stop_handlers();
  opt.store = flags.store;
  opt.fsync_every_commit = !no_fsync;
  try {
    DdsOptions dds = dds_options(flags);
    dds.service = "ingest";  // announced: clients listing every shard wait for this one
    Participant participant(dds);
    IngestService service(participant, opt);
    StatusPublisher status(participant, "modalab-ingestd", "service",
                           [&] { return service.detail_json(); });
    status.set_state("ready");
    spdlog::info("ready on domain {} partition '{}'", flags.domain, flags.partition);
    service.run();
    status.set_state("stopping");
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  }
  return kExitOk;
}
