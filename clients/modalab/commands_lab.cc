// modalab up, modalab demo: the lab's services on this machine, and the whole data path
// on simulated component tests without any set-up.
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "clients/modalab/camera_plot.h"
#include "clients/modalab/commands.h"
#include "core/control/servo_analysis.h"
#include "core/detail/format.h"
#include "core/io/text_file.h"
#include "core/reduction/reduce_request.h"
#include "core/sim/camera.h"
#include "core/sim/paddle.h"
#include "core/synthesis/spec_synthesis.h"
#include "services/common/child_process.h"
#include "services/common/dds.h"
#include "services/common/keystore.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "services/common/run_reader.h"

namespace modalab::clients {
namespace fs = std::filesystem;
using namespace services;

namespace {

// The services `modalab up` starts, as binaries beside this one.
const std::vector<std::string> kServices = {"modalab-ingestd", "modalab-modald", "modalab-synthd",
                                            "modalab-servod", "modalab-reduced"};

std::string sibling(const std::string& name) {
  fs::path p = fs::path(executable_dir()) / name;
  if (!fs::exists(p)) throw std::runtime_error(name + " not found beside " + executable_dir());
  return p.string();
}

}  // namespace

void add_up_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "up",
      "start every modalab service on this machine; Ctrl-C stops them.\n"
      "With --keystore DIR each service joins the secured lab as its identity of DIR\n"
      "(ingestd, modald, synthd, reduced, servod: modalab security init makes them).");
  auto store = std::make_shared<std::string>();
  {
    const char* s = std::getenv("MODALAB_STORE");
    *store = s && *s ? s : "./modalab.db";
  }
  auto log_dir = std::make_shared<std::string>();
  sub->add_option("--store", *store, "the store file (env MODALAB_STORE)")->capture_default_str();
  sub->add_option("--log-dir", *log_dir, "write each service's log to DIR/<service>.log");
  fn = [&f, store, log_dir] {
    return guarded([&] {
      std::vector<std::pair<std::string, ChildProcess>> children;
      for (const auto& name : kServices) {
        // Secured: each service joins as its own identity of the keystore (modalab-ingestd
        // as "ingestd", ...), whatever --identity the operator gave.
        auto args = dds_arguments(f, name.substr(std::string("modalab-").size()));
        args.insert(args.end(), {"--store", *store, "--log-level", f.log_level});
        std::string log = log_dir->empty() ? "" : (fs::path(*log_dir) / (name + ".log")).string();
        children.emplace_back(name, ChildProcess(sibling(name), args, log));
        spdlog::info("started {} (pid {})", name, children.back().second.pid());
      }
      spdlog::info("lab up on domain {} partition '{}', store {}; Ctrl-C stops it", f.domain,
                   f.partition, *store);
      int rc = kExitOk;
      while (!stop_requested()) {
        for (auto& [name, c] : children)
          if (auto st = c.wait(std::chrono::milliseconds(0))) {
            spdlog::error("{} exited with status {}; stopping the lab", name, *st);
            rc = kExitAnalysisFailed;
            request_stop();
          }
        wait_for_stop(std::chrono::milliseconds(200));
      }
      for (auto& [name, c] : children) {
        int st = c.terminate();
        spdlog::info("{} stopped (status {})", name, st);
      }
      return rc;
    });
  };
}

void add_demo_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "demo",
      "the whole lab on this machine: simulated component tests streamed over DDS, stored,\n"
      "fitted (modal identification), synthesized (the paddle), reduced, and servo analysed;\n"
      "exported and plotted, and the traction-drive joint evaluated and identified from its test;\n"
      "tables on stdout, files in --out");
  auto out = std::make_shared<std::string>("./modalab-demo");
  auto seconds = std::make_shared<double>(20);
  auto secure = std::make_shared<bool>(false);
  sub->add_option("--out", *out, "output folder")->capture_default_str();
  sub->add_option("--seconds", *seconds, "length of each simulated test, s")->capture_default_str();
  sub->add_flag(
      "--secure", *secure,
      "run the lab secured (DDS Security): a keystore in OUT/keystore (modalab security init),\n"
      "every service as its identity, the tests streamed by a 'stand' (acquire), the rest as "
      "'operator'");
  fn = [&f, out, seconds, secure] {
    return guarded([&] {
      fs::create_directories(*out);
      const fs::path dir = fs::canonical(*out);
      const fs::path store = dir / "demo.db";
      for (auto ext : {"", "-wal", "-shm"}) fs::remove(store.string() + ext);
      // A partition of its own, so the demo neither sees nor disturbs a running lab.
      const std::string partition =
          f.partition.empty() ? "modalab-demo-" + std::to_string(getpid()) : f.partition;
      std::printf("modalab demo: store %s, domain %d, partition %s\n\n", store.c_str(), f.domain,
                  partition.c_str());
      // The demo's lab is its own, on its own partition; secured, with a keystore of its own.
      CommonFlags lab = f;
      lab.partition = partition;
      lab.keystore.clear();
      if (*secure) {
        const fs::path keystore = dir / "keystore";
        fs::remove_all(keystore);
        security::KeystoreOptions ko;
        ko.lab = "modalab-demo";
        ko.days = 7;
        security::init_keystore(keystore, ko);
        security::add_identity(keystore, "stand", security::Role::kAcquire, {partition});
        lab.keystore = keystore.string();
        std::printf(
            "secured: keystore %s (identities ingestd, modald, servod, stand, operator; "
            "AES-GCM)\n\n",
            keystore.c_str());
      }
      auto args_as = [&](const std::string& identity, bool with_store) {
        auto a = dds_arguments(lab, identity);
        if (with_store) a.insert(a.end(), {"--store", store.string()});
        return a;
      };
      const auto args = args_as("stand", false);
      ChildProcess ingest(sibling("modalab-ingestd"), args_as("ingestd", true),
                          (dir / "ingestd.log").string());
      // The modal service reads the runs from the same store and stores its results there.
      ChildProcess modald(sibling("modalab-modald"), args_as("modald", true),
                          (dir / "modald.log").string());
      // The servo service identifies the joint from its streamed run (step 7), the same way.
      ChildProcess servod(sibling("modalab-servod"), args_as("servod", true),
                          (dir / "servod.log").string());
      lab.identity = "operator";  // what this process joins as

      struct Test {
        std::string run, rig;
        double seconds, fs, noise;
        std::string what;
      };
      const std::vector<Test> tests = {
          {"demo-lumped3-random", "lumped3", *seconds, 2048, 2, "3-mass structure, shaker random"},
          {"demo-impact3-hammer", "impact3", *seconds, 2048, 1, "3-mass structure, impact hammer"},
          {"demo-decay3-release", "decay3", std::min(*seconds, 4.0), 2048, 1,
           "3-mass structure, free decay"},
          {"demo-traction-drive", "traction-drive", std::min(*seconds, 10.0), 2048, 1,
           "traction-drive joint, random motor torques"},
      };
      std::printf("1. streaming %zu simulated tests through modalab-acquire -> modalab-ingestd\n",
                  tests.size());
      for (const auto& t : tests) {
        auto a = args;
        a.insert(a.end(),
                 {"simulate", t.rig, "--run", t.run, "--seconds", core::detail::precise(t.seconds),
                  "--fs", core::detail::precise(t.fs), "--noise", core::detail::precise(t.noise)});
        const auto t0 = std::chrono::steady_clock::now();
        ChildProcess acq(sibling("modalab-acquire"), a,
                         (dir / ("acquire-" + t.run + ".log")).string());
        auto st = acq.wait(std::chrono::minutes(5));
        const double el =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (!st || *st != 0) {
          std::printf("   %-22s FAILED (status %d), see %s\n", t.run.c_str(), st.value_or(-1),
                      (dir / ("acquire-" + t.run + ".log")).c_str());
          return int(kExitAnalysisFailed);
        }
        std::printf("   %-22s %-44s stored in %.1f s\n", t.run.c_str(), t.what.c_str(), el);
      }
      std::printf("\n2. stored runs (modalab runs)\n");
      Participant p(dds_options(lab));
      IngestClient ingest_client(p, 30);
      auto runs = ingest_client.list_runs();
      std::printf("   %-22s %-15s %4s %8s %8s %7s\n", "RUN", "RIG", "CH", "RATE Hz", "SECONDS",
                  "BLOCKS");
      for (const auto& r : runs)
        std::printf("   %-22s %-15s %4zu %8.0f %8.2f %7llu\n", r.spec.run_id.c_str(),
                    r.spec.rig.c_str(), r.spec.channels.size(), r.spec.sample_rate_hz(),
                    double(r.samples) / r.spec.sample_rate_hz(), (unsigned long long)r.blocks);
      std::printf("\n3. exported over DDS (modalab export)\n");
      for (const auto& t : tests) {
        auto th = ingest_client.read_run(t.run);
        for (auto [fmt, ext] :
             {std::pair{"uff58b", ".uff"}, std::pair{"csv", ".csv"}, std::pair{"png", ".png"}}) {
          const fs::path file = dir / (t.run + ext);
          write_time_history(th, fmt, file.string());
          std::printf("   %-22s %-7s %s (%.1f MB)\n", t.run.c_str(), fmt, file.c_str(),
                      double(fs::file_size(file)) / 1e6);
        }
      }
      std::printf("\n4. modal identification by modalab-modald (modalab fit run:ID)\n");
      {
        RequestClient modal(p, "modal", instance_id("modalab-demo"));
        if (!modal.wait_for_service(std::chrono::seconds(30)))
          throw TimeoutError("modalab-modald did not come up within 30 s (see " +
                             (dir / "modald.log").string() + ")");
        struct Fit {
          std::string run, method, why;
        };
        for (const Fit& fit :
             {Fit{"demo-lumped3-random", "polymax", "shaker random, force measured"},
              Fit{"demo-lumped3-random", "ssi", "the same run, output-only"},
              Fit{"demo-impact3-hammer", "polymax", "impact hammer"},
              Fit{"demo-decay3-release", "era", "free decay"}}) {
          nlohmann::json body{{"run_id", fit.run},
                              {"method", fit.method},
                              {"band_hz", {10, 400}},
                              {"include_frfs", true}};
          msg::Reply r = modal.call("fit", body.dump(), std::chrono::seconds(120));
          std::printf("\n   %s, %s (%s):\n", fit.run.c_str(), fit.method.c_str(), fit.why.c_str());
          if (r.status() != msg::REPLY_OK) {
            std::printf("   FAILED: %s\n", r.message().c_str());
            return int(kExitAnalysisFailed);
          }
          const nlohmann::json report = nlohmann::json::parse(r.result_json());
          print_fit_report(report);
          write_fit_plots(report, dir.string(), fit.run + "-" + fit.method + "-");
          if (fit.run == "demo-impact3-hammer")
            write_fit_modes_uff(report, (dir / "impact3-modes.uff").string(), true);
        }
        std::printf("\n   plots: %s/<run>-<method>-stabilization.png, -frf-fit.png, -automac.png\n",
                    dir.c_str());
      }
      std::printf(
          "\n5. component mode synthesis: the paddle of journal note 1 from its component tests"
          " (modalab synth)\n\n");
      {
        const auto paddle = core::sim::write_paddle_case(dir / "paddle");
        auto synthesize = [](const std::filesystem::path& spec) {
          return core::synthesis::spec_synthesis_json(core::synthesis::synthesize_spec_text(
              core::io::read_text_file(spec, "the demo's synthesis spec"), spec.parent_path(),
              spec.string(), {}));
        };
        const nlohmann::json report = synthesize(paddle.spec);
        print_synth_report(report);
        write_synth_plots(report, (dir / "paddle").string());
        std::printf(
            "\n   joint stiffness from the A + B test: the hinges' EIy stated twice too stiff,"
            " identified back (spec_ab_identify.json)\n");
        print_synth_report(synthesize(paddle.spec_ab_identify));
        std::printf("\n   component tests, specs and plots: %s/paddle/\n", dir.c_str());
      }
      std::printf(
          "\n6. model reduction of the identified modes (the impact fit as UFF 55, force and "
          "sensor at\n"
          "   node 3 +Z; journal note 3) (modalab reduce)\n\n");
      {
        core::reduction::ReduceRequest q;
        q.model_file = (dir / "impact3-modes.uff").string();
        q.actuator = "3:+Z";
        q.sensor = "3:+Z";
        q.output = "acceleration";
        q.order = 4;
        q.method = "balanced";
        q.include_response = true;
        const nlohmann::json report =
            nlohmann::json::parse(core::reduction::reduce_model(q, q.model_file));
        print_reduce_report(report);
        write_reduce_plots(report, dir.string());
        std::printf("\n   plots: %s/reduce-hsv.png (the note's Fig. 3), reduce-frf.png\n",
                    dir.c_str());
      }
      std::printf(
          "\n7. servo joint: the traction-drive joint of journal note 2 (modalab servo)\n\n");
      // The note's parameters and LQR weights; modalab-servod answers the same request.
      const std::string spec = R"({"model": "traction-drive", "parameters": {
          "J1": 0.28e-3, "J2": 0.49e-3, "J3": 0.21e-3, "J4": 0.70e-3, "J51": 5.6e-3,
          "J52": 2.8e-3, "J6": 3.5e-3, "b1": 21e-6, "b2": 28e-6, "b3": 21e-6, "b4": 21e-6,
          "b51": 21e-6, "b6": 21e-6, "nR": 30, "n1": 3.75, "K": 210.0},
          "lqr": {"Q": [0, 0, 0, 0, 1, 0, 1, 0], "R": [0.05, 0.05]},
          "kalman": {"outputs": ["psi", "phi"], "W": [4.8828e-8, 4.8828e-8],
                     "V": [9.5748e-11, 9.5748e-11]}})";
      // Kalman weights: the rig's 0.01 N·m RMS disturbance torques held over 1/2048 s
      // samples, (0.01)²/2048 (N·m)²·s, and 4096-count encoders, (2π/4096)²/12/2048 rad²·s.
      const nlohmann::json report =
          nlohmann::json::parse(core::control::analyse_servo_spec(spec, "demo servo spec"));
      print_servo_report(report);
      write_servo_plots(report, dir.string());
      std::ofstream(dir / "servo-report.json") << report.dump(2) << "\n";
      // The note's closed-loop figure (-0.59 ± j0.59 twice) follows when its motor torques
      // are in ounce-inches (1 oz·in = 7.0615518e-3 N·m, docs/servo.md): R_u = 0.05 per
      // (oz·in)² is 0.05 / 7.0615518e-3² per (N·m)².
      {
        std::string note_units = spec;
        const double r_si = 0.05 / (7.0615518e-3 * 7.0615518e-3);
        note_units.replace(
            note_units.find("[0.05, 0.05]"), 12,
            "[" + core::detail::precise(r_si) + ", " + core::detail::precise(r_si) + "]");
        const auto r2 =
            nlohmann::json::parse(core::control::analyse_servo_spec(note_units, "demo servo spec"));
        std::printf(
            "\n   with the note's torque unit (oz·in; R_u = 0.05 per (oz·in)^2 = %.1f per "
            "(N·m)^2),\n"
            "   closed-loop eigenvalues, 1/s:\n",
            r_si);
        for (const auto& z : r2["lqr"]["closed_loop_eigenvalues"])
          if (z["im"].get<double>() >= 0)
            std::printf("     %10.4f ± j%.4f\n", z["re"].get<double>(), z["im"].get<double>());
      }
      std::printf("\n   plots: %s/servo-step-responses.png, servo-eigenvalues.png\n", dir.c_str());

      std::printf(
          "\n8. the joint identified from its streamed test by modalab-servod (modalab servo "
          "run:%s)\n\n",
          "demo-traction-drive");
      {
        const CommonFlags& demo_flags = lab;
        const nlohmann::json id = nlohmann::json::parse(
            call_service(demo_flags, "servo", "servo service (modalab-servod)", "identify",
                         nlohmann::json{{"run_id", "demo-traction-drive"}}.dump(), 300, false));
        print_identification_report(id);
        std::ofstream(dir / "servo-identification.json") << id.dump(2) << "\n";
      }

      std::printf(
          "\n9. a camera measurement: a speckled cantilever filmed at 1000 fps (rendered, 12-bit, "
          "noisy),\n"
          "   tracked and streamed by modalab-acquire video, fitted by modalab-modald (era)\n\n");
      {
        core::sim::CantileverCameraOptions co;
        fs::create_directories(dir / "camera");
        const std::string cih = (dir / "camera" / "cantilever.cih").string();
        const auto t0 = std::chrono::steady_clock::now();
        const auto recording = core::sim::write_cantilever_recording(cih, co);
        std::printf("   recording %s: %d x %d px, %d frames (%.1f s to render)\n", cih.c_str(),
                    co.width, co.height, co.frames,
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        auto a = args;
        a.insert(a.end(), {"video", cih, "--run", "demo-camera-cantilever", "--grid",
                           recording.grid, "--test-kind", "free_decay"});
        ChildProcess acq(sibling("modalab-acquire"), a,
                         (dir / "acquire-demo-camera-cantilever.log").string());
        const auto st = acq.wait(std::chrono::minutes(5));
        if (!st || *st != 0) {
          std::printf("   acquire video FAILED (status %d), see %s\n", st.value_or(-1),
                      (dir / "acquire-demo-camera-cantilever.log").c_str());
          return int(kExitAnalysisFailed);
        }
        std::printf(
            "   demo-camera-cantilever: 10 points tracked (Lucas-Kanade, 21 px subsets) -> 20 "
            "channels stored\n");
        RequestClient modal(p, "modal", instance_id("modalab-demo"));
        nlohmann::json body{
            {"run_id", "demo-camera-cantilever"}, {"method", "era"}, {"band_hz", {5, 300}}};
        msg::Reply r = modal.call("fit", body.dump(), std::chrono::seconds(120));
        if (r.status() != msg::REPLY_OK) {
          std::printf("   FAILED: %s\n", r.message().c_str());
          return int(kExitAnalysisFailed);
        }
        const nlohmann::json report = nlohmann::json::parse(r.result_json());
        std::printf("\n   %-6s %12s %12s %9s\n", "mode", "exact Hz", "camera Hz", "error %");
        for (std::size_t m = 0; m < recording.frequencies_hz.size(); ++m) {
          const double exact = recording.frequencies_hz[m];
          double best = 0;
          for (const auto& mode : report["modes"])
            if (best == 0 ||
                std::abs(mode["frequency_hz"].get<double>() - exact) < std::abs(best - exact))
              best = mode["frequency_hz"].get<double>();
          std::printf("   %-6zu %12.3f %12.3f %9.3f\n", m + 1, exact, best,
                      100 * (best - exact) / exact);
        }
        for (const auto& run : ingest_client.list_runs())
          if (run.spec.run_id == "demo-camera-cantilever")
            if (const auto geometry = camera_geometry(run.spec))
              write_camera_mode_plots(report, *geometry, dir.string(), "demo-camera-cantilever-");
        std::printf(
            "\n   plots: %s/demo-camera-cantilever-camera-mode-<K>.png (the shapes over the first "
            "frame)\n",
            dir.c_str());
      }

      const int st_servo = servod.terminate();
      const int st_modal = modald.terminate();
      const int st = ingest.terminate();
      std::printf(
          "\nmodalab-servod, modalab-modald and modalab-ingestd stopped (status %d, %d, %d). Logs "
          "and files in %s\n",
          st_servo, st_modal, st, dir.c_str());
      return st == 0 && st_modal == 0 && st_servo == 0 ? int(kExitOk) : int(kExitAnalysisFailed);
    });
  };
}

}  // namespace modalab::clients
