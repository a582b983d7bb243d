// modalab runs, modalab export: stored runs, from the ingest service or a store file.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/modalab/camera_plot.h"
#include "clients/modalab/commands.h"
#include "core/detail/format.h"
#include "core/io/uff.h"
#include "core/modal/test_file.h"
#include "services/common/dds.h"
#include "services/common/rpc.h"
#include "services/common/run_json.h"
#include "services/common/run_reader.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {
// A shard as the table shows it: partition@host ("(default)" for the default partition).
std::string shard_label(const Shard& s) {
  return (s.partition.empty() ? std::string("(default)") : s.partition) + "@" + s.host;
}

void print_runs_table(const std::vector<RunListing>& runs, bool with_shard) {
  int w = 3, rw = 3, sw = 5;
  for (const auto& r : runs) {
    w = std::max(w, int(r.spec.run_id.size()));
    rw = std::max(rw, int(r.spec.rig.size()));
    sw = std::max(sw, int(shard_label(r.shard).size()));
  }
  rw = std::min(rw, 24);
  // Secured labs: who described and wrote each run (the certificate subjects the ingest
  // service authenticated), joined when several.
  auto joined = [](const std::vector<std::string>& subjects) {
    std::string out;
    for (const auto& s : subjects) out += (out.empty() ? "" : "; ") + s;
    return out.empty() ? std::string("-") : out;
  };
  const bool identities = std::any_of(runs.begin(), runs.end(), [](const RunListing& r) {
    return !r.described_by.empty() || !r.written_by.empty();
  });
  if (with_shard) std::printf("%-*s  ", sw, "SHARD");
  std::printf("%-*s  %-*s  %-14s %-10s %5s %10s %9s %8s%s\n", w, "RUN", rw, "RIG", "COMPONENT",
              "TEST", "CH", "RATE Hz", "SECONDS", "BLOCKS",
              identities ? "  DESCRIBED BY / WRITTEN BY" : "");
  for (const auto& r : runs) {
    const double fs = r.spec.sample_rate_hz();
    if (with_shard) std::printf("%-*s  ", sw, shard_label(r.shard).c_str());
    std::printf("%-*s  %-*s  %-14s %-10s %5zu %10.1f %9.2f %8llu", w, r.spec.run_id.c_str(), rw,
                r.spec.rig.substr(0, size_t(rw)).c_str(), r.spec.component.substr(0, 14).c_str(),
                r.spec.test_kind.substr(0, 10).c_str(), r.spec.channels.size(), fs,
                fs > 0 ? double(r.samples) / fs : 0.0, (unsigned long long)r.blocks);
    if (identities)
      std::printf("  %s / %s", joined(r.described_by).c_str(), joined(r.written_by).c_str());
    std::printf("\n");
  }
  if (runs.empty()) std::printf("(no runs stored)\n");
}
}  // namespace

void add_runs_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "runs",
      "list stored runs: of the ingest service in --partition, of every shard of the lab\n"
      "(--all: one ingest service per stand partition), or of a store file (--store)");
  auto json_out = std::make_shared<bool>(false);
  auto all = std::make_shared<bool>(false);
  auto store = std::make_shared<std::string>();
  auto timeout = std::make_shared<double>(10);
  sub->add_flag("--json", *json_out, "one JSON document on stdout");
  sub->add_flag("--all", *all,
                "the runs of every ingest shard of the lab (every partition), each with its shard");
  sub->add_option("--store", *store, "read this store file instead of asking the ingest service")
      ->excludes("--all");
  sub->add_option("--timeout", *timeout, "seconds to wait for the ingest service")
      ->capture_default_str();
  fn = [&f, json_out, all, store, timeout] {
    return guarded([&] {
      std::vector<RunListing> runs;
      std::vector<Shard> shards;
      size_t unanswered = 0;
      if (!store->empty()) {
        runs = list_runs_store(*store);
      } else {
        Participant p(dds_options(f, *timeout));
        IngestClient ingest(p, *timeout);
        runs = *all ? ingest.list_runs_lab(&shards, &unanswered) : ingest.list_runs();
      }
      if (unanswered)
        spdlog::warn(
            "{} ingest shard(s) found did not answer within {} s: their runs are not listed",
            unanswered, *timeout);
      if (*json_out) {
        json a = json::array();
        for (auto& r : runs) a.push_back(listing_to_json(r));
        json doc{{"runs", a}};
        if (*all) {
          json s = json::array();
          for (const auto& x : shards) s.push_back(shard_to_json(x));
          doc["shards"] = s;
          doc["unanswered_shards"] = unanswered;
        }
        std::cout << doc.dump(2) << std::endl;
      } else {
        if (*all) {
          std::printf("%zu ingest shard(s):", shards.size());
          for (const auto& x : shards) std::printf(" %s", shard_label(x).c_str());
          std::printf("\n");
        }
        print_runs_table(runs, *all);
      }
      return int(kExitOk);
    });
  };
}

void add_export_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "export",
      "write a stored run to a UFF 58/58b or CSV file, or plot it (PNG); a camera run's\n"
      "mode shape as a magnified video over its picture (--mode N with mp4 or png)");
  struct Args {
    std::string run, format = "uff58", out, store, modes, fit;
    int mode = 0;
    double magnify = 5;
    double timeout = 30;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("RUN", a->run, "run id")->required();
  sub->add_option(
         "--format", a->format,
         "uff58 (ASCII), uff58b (binary), csv, png (a plot; with --mode the video's frames),\n"
         "or mp4 (with --mode)")
      ->check(CLI::IsMember({"uff58", "uff58b", "csv", "png", "mp4"}))
      ->capture_default_str();
  sub->add_option("--mode", a->mode,
                  "a camera run: mode N (1-based) of --modes or --fit, magnified over the picture");
  sub->add_option("--magnify", a->magnify, "the point moving most moves this many pixels")
      ->capture_default_str();
  sub->add_option("--modes", a->modes, "the modes: a UFF 55 file (modalab fit --uff55)");
  sub->add_option("--fit", a->fit,
                  "the modes: a stored fit result (fit-N, or N), read with --store");
  sub->add_option("-o,--output", a->out, "output file")->required();
  sub->add_option("--store", a->store, "read this store file instead of asking the ingest service");
  sub->add_option("--timeout", a->timeout, "seconds of silence from the service before exit 5")
      ->capture_default_str();
  sub->add_flag("--json", a->json, "print a JSON summary on stdout");
  fn = [&f, a] {
    return guarded([&] {
      const bool tty = isatty(2);
      double last = -1;
      auto last_t = std::chrono::steady_clock::now() - std::chrono::seconds(10);
      ProgressFn progress = [&](double x) {
        // A line per 5 % on a terminal; in a log, a line per second and the last one.
        const auto now = std::chrono::steady_clock::now();
        if (tty ? (x - last < 0.05 && x < 1) : (now - last_t < std::chrono::seconds(1) && x < 1))
          return;
        last = x;
        last_t = now;
        if (tty)
          std::fprintf(stderr, "\rexport %s: %5.1f %%", a->run.c_str(), 100 * x);
        else
          spdlog::info("export {}: {:.1f} %", a->run, 100 * x);
      };
      core::io::TimeHistory th;
      if (!a->store.empty()) {
        th = read_run_store(a->store, a->run, progress);
      } else {
        Participant p(dds_options(f, a->timeout));
        th = IngestClient(p, a->timeout).read_run(a->run, progress);
      }
      if (tty) std::fprintf(stderr, "\n");
      if (a->mode > 0 || a->format == "mp4") {
        if (a->mode < 1)
          throw std::invalid_argument("--format mp4 needs --mode N (and --modes FILE or --fit ID)");
        if (a->modes.empty() == a->fit.empty())
          throw std::invalid_argument(
              "--mode needs the modes: --modes FILE (UFF 55) or --fit ID (with --store)");
        const auto geometry = camera_geometry(th.spec);
        if (!geometry)
          throw std::invalid_argument(
              "run " + a->run + " is not a camera run (modalab-acquire video): no mode video");
        json modes;
        if (!a->modes.empty()) {
          modes = json::parse(
              core::modal::modal_model_to_json(
                  core::modal::load_test_file(a->modes, {core::modal::TestFile::Kind::kModes})
                      .modes)
                  .dump())["modes"];
        } else {
          if (a->store.empty())
            throw std::invalid_argument("--fit needs --store PATH (the store the fit is in)");
          const std::string id = a->fit.find_first_not_of("0123456789") == std::string::npos
                                     ? "fit-" + a->fit
                                     : a->fit;
          modes = json::parse(read_result_store(a->store, id))["modes"];
        }
        if (a->mode > static_cast<int>(modes.size()))
          throw std::invalid_argument("--mode " + std::to_string(a->mode) + ": the modes have " +
                                      std::to_string(modes.size()));
        write_mode_animation(modes[static_cast<std::size_t>(a->mode - 1)], *geometry, a->magnify,
                             a->out, a->format);
        if (a->json)
          std::cout << json{{"run_id", a->run},
                            {"file", a->out},
                            {"format", a->format},
                            {"mode", a->mode},
                            {"magnify_px", a->magnify}}
                           .dump()
                    << std::endl;
        else
          std::printf("%s: mode %d magnified to %s px -> %s (%s)\n", a->run.c_str(), a->mode,
                      core::detail::number(a->magnify).c_str(), a->out.c_str(), a->format.c_str());
        return int(kExitOk);
      }
      write_time_history(th, a->format, a->out);
      const size_t n = th.samples.empty() ? 0 : th.samples[0].size();
      if (a->json)
        std::cout << json{{"run_id", a->run},
                          {"file", a->out},
                          {"format", a->format},
                          {"channels", th.samples.size()},
                          {"samples", n}}
                         .dump()
                  << std::endl;
      else
        std::printf("%s: %zu channels x %zu samples -> %s (%s)\n", a->run.c_str(),
                    th.samples.size(), n, a->out.c_str(), a->format.c_str());
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
