// modalab-acquire: the acquisition client. Streams a file (UFF 58/58b time histories or
// CSV), a camera recording's tracked points or a simulated rig into DDS and returns once the
// ingest service has stored every block (CONTRACT.md "modalab-acquire").
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/acquire/streamer.h"
#include "clients/acquire/video_source.h"
#include "core/data/run.h"
#include "core/sim/rig.h"
#include "services/common/cli.h"
#include "services/common/dds.h"
#include "services/common/process.h"
#include "services/common/status.h"

using namespace modalab;
using namespace modalab::services;

int main(int argc, char** argv) {
  CLI::App app{
      "modalab-acquire: streams a component test into the lab over DDS.\n"
      "Keeps every block until modalab-ingestd acknowledges it as stored, re-sends after a\n"
      "restart of either side, and exits 0 once everything is stored (5 after --timeout s\n"
      "without any acknowledgement, 3 on bad input).\n\n"
      "Examples:\n"
      "  modalab-acquire replay hammer.uff --run r17\n"
      "  modalab-acquire replay decay.uff --run r19 --test-kind free_decay\n"
      "  modalab-acquire simulate lumped3 --run r18 --seconds 60 --fs 2048 --noise 5\n"
      "  modalab-acquire simulate traction-drive --run j1 --seconds 10 --realtime\n"
      "  modalab-acquire video beam.cih --run cam1 --grid 40,20,600,20,40 --test-kind free_decay\n"
      "  modalab-acquire video frames/img_%05d.png --fps 5000 --run cam2 --features 0,0,639,79,32"};
  app.require_subcommand(1);
  // --domain/--partition are accepted before or after the subcommand.
  app.fallthrough();
  CommonFlags flags;
  add_dds_flags(app, flags);
  clients::StreamerOptions so;
  so.source_id = host_name();
  bool json_out = false, quiet = false;
  auto common = [&](CLI::App* c) {
    c->add_option("--run", so.run_id, "run id to record under (letters, digits, . _ -)")
        ->required();
    c->add_flag("--realtime", so.realtime, "pace the blocks at the sample rate");
    c->add_option("--block-ms", so.block_ms, "milliseconds of samples per block (10..100)")
        ->capture_default_str();
    c->add_option("--window", so.window_blocks, "most unacknowledged blocks kept in memory")
        ->capture_default_str();
    c->add_option("--timeout", so.timeout_s, "seconds without acknowledgement before exit 5")
        ->capture_default_str();
    c->add_option("--source", so.source_id,
                  "this client's id; keep it across restarts to resume a run (default: host name)")
        ->capture_default_str();
    c->add_flag("--json", json_out, "print a JSON summary on stdout");
    c->add_flag("--quiet", quiet, "no progress lines");
  };
  std::string file, test_kind;
  auto* replay = app.add_subcommand("replay", "stream a UFF 58/58b or CSV time-history file");
  replay->add_option("FILE", file, "UFF (.uff/.unv) or CSV (.csv) time histories")->required();
  replay
      ->add_option(
          "--test-kind", test_kind,
          "what the test was, stored with the run (a UFF file cannot say; default the\n"
          "CSV header's test_kind, else replay): free_decay lets era fit it from the release")
      ->check(CLI::IsMember(core::data::known_test_kinds()));
  common(replay);
  std::string rig;
  double seconds = 10, fs = 2048, noise = 0;
  uint64_t seed = 1;
  std::string rig_help = "built-in rig name or JSON rig file (docs/rigs.md):";
  for (auto& r : core::sim::builtin_rigs()) rig_help += "\n  " + r;
  auto* sim = app.add_subcommand("simulate", "stream a simulated test rig (exact ZOH simulation)");
  sim->add_option("RIG", rig, rig_help)->required();
  sim->add_option("--seconds", seconds, "test length, s")->capture_default_str();
  sim->add_option("--fs", fs, "sample rate, Hz")->capture_default_str();
  sim->add_option("--noise", noise, "sensor noise, % of each channel's RMS")->capture_default_str();
  sim->add_option("--seed", seed, "random seed (same seed, same samples)")->capture_default_str();
  common(sim);
  clients::VideoRequest video_request;
  auto* video = app.add_subcommand(
      "video",
      "track points in a camera recording and stream their displacements: two channels per\n"
      "point (node = its index, +X to the right, +Y downward), relative to the first frame,\n"
      "in pixels (mm with --scale or the header's scale); lost points are reported and hold\n"
      "their last tracked value");
  video->add_option(
      "SOURCE", video_request.source,
      "Photron .cih/.cihx (+ .mraw), Phantom .cine, an image pattern (img_%05d.png) or folder\n"
      "of PNG/TIFF (--fps required), or a video file (AVI, MP4)");
  video->add_option("--device", video_request.device,
                    "a live camera (OpenCV index) instead of SOURCE");
  video->add_option("--points", video_request.points,
                    "the points, \"X,Y;X,Y;...\" (px, x right, y down)");
  video->add_option("--grid", video_request.grid, "points on a grid: X0,Y0,X1,Y1,STEP (px)");
  video->add_option("--features", video_request.features,
                    "the N strongest corners (Shi-Tomasi) in a region: X0,Y0,X1,Y1,N");
  video
      ->add_option("--method", video_request.method,
                   "lk: Lucas-Kanade, sub-pixel (default); sof: simplified optical flow, motions\n"
                   "well below a pixel, fastest; ncc: correlation search, large motions")
      ->check(CLI::IsMember({"lk", "sof", "ncc"}));
  video->add_option("--subset", video_request.subset_px, "subset size, px (odd)")
      ->capture_default_str();
  video->add_option("--scale", video_request.scale_mm_per_px,
                    "mm per pixel (default: the header's, else pixels)");
  video->add_option("--fps", video_request.fps,
                    "frame rate, Hz (image sequences; overrides a video's)");
  video->add_option("--frames", video_request.frames,
                    "FIRST:LAST frames (0-based, inclusive; default all)");
  video
      ->add_option("--test-kind", video_request.test_kind,
                   "what the test was (default ambient): free_decay, ...")
      ->check(CLI::IsMember(core::data::known_test_kinds()));
  common(video);
  app.set_version_flag("--version", version());
  if (auto rc = parse_command_line(app, argc, argv)) return *rc;
  setup_logging("acquire", quiet ? "warn" : flags.log_level);
  install_stop_handlers();
  so.progress = !quiet;

  std::unique_ptr<clients::BlockSource> source;
  clients::VideoSource* camera = nullptr;
  try {
    if (video->parsed()) {
      auto v = clients::open_video_source(video_request);
      camera = v.get();
      source = std::move(v);
    } else {
      source = replay->parsed() ? clients::open_file_source(file, so.run_id, test_kind)
                                : clients::open_rig_source(rig, seconds, fs, noise, seed);
    }
    so.validate();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  }
  // The streaming loop kicks the watchdog; a Fast DDS 2.9 writer wedged by a vanished
  // reader cannot stop this client from exiting 5 (services::Watchdog).
  Watchdog watchdog(std::chrono::milliseconds(int64_t((so.timeout_s + 10) * 1000)),
                    std::chrono::seconds(10), kExitTimeout, "modalab-acquire run " + so.run_id);
  so.heartbeat = [&watchdog] { watchdog.kick(); };
  try {
    Participant participant(dds_options(flags));
    StatusPublisher status(participant, "modalab-acquire", "client");
    status.set_state("busy");
    clients::StreamSummary s = clients::stream_run(participant, *source, so);
    if (json_out) {
      nlohmann::json j{
          {"run_id", so.run_id},
          {"source", so.source_id},
          {"exit_code", s.exit_code},
          {"message", s.message},
          {"blocks_sent", s.blocks},
          {"samples", s.samples},
          {"resent", s.resent},
          {"skipped_on_resume", s.skipped_on_resume},
          {"duplicates_at_ingest", s.duplicates_at_ingest},
          {"stored_through", s.stored_through},
          {"seconds", s.seconds},
          {"megabytes", s.megabytes},
          {"max_pending", s.max_pending},
          {"max_lag_s", s.max_lag_s},
          {"window_full", s.window_full},
          {"block_samples", std::lround(source->spec().sample_rate_hz() * so.block_ms / 1000)}};
      if (camera) {
        nlohmann::json points = nlohmann::json::array();
        for (const auto& p : camera->reports())
          points.push_back({{"x", p.x},
                            {"y", p.y},
                            {"lost_frames", p.lost_frames},
                            {"first_lost_frame", p.first_lost},
                            {"min_quality", p.min_quality}});
        j["tracking"] = {{"method", camera->method()},
                         {"seconds", camera->tracking_seconds()},
                         {"points", points}};
      }
      std::cout << j.dump() << std::endl;
    }
    if (camera) {
      long lost_points = 0, lost_frames = 0;
      for (const auto& p : camera->reports()) {
        lost_points += p.lost_frames > 0;
        lost_frames += p.lost_frames;
      }
      if (lost_points > 0)
        spdlog::warn(
            "{} of {} points were lost in {} point-frames in all (--json lists them per point)",
            lost_points, camera->reports().size(), lost_frames);
    }
    if (s.exit_code == 0)
      spdlog::info("{}", s.message);
    else
      spdlog::error("{}", s.message);
    watchdog.finishing(s.exit_code);  // deleting the DDS entities must not hang either
    return s.exit_code;
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return kExitAnalysisFailed;
  }
}
