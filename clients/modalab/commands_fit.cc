// modalab fit SOURCE: modal identification of a time-history file in this process, or of a
// stored run (run:ID) by modalab-modald, with a table of the modes, --json, PNG plots
// (stabilization diagram over the mode indicator, measured vs synthesized FRFs, AutoMAC)
// and UFF 55 export of the modes.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "clients/modalab/camera_plot.h"
#include "clients/modalab/commands.h"
#include "core/io/time_history.h"
#include "core/io/uff.h"
#include "core/modal/fit.h"
#include "core/modal/test_file.h"
#include "core/modal/uff_modes.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "services/common/run_reader.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {

std::string dof_name(const json& s) {
  return std::to_string(s["node"].get<int>()) +
         core::data::direction_to_string(s["direction"].get<int>());
}

}  // namespace

void print_fit_report(const json& r) {
  std::printf("Modal fit (%s) of %s: band %.4g-%.4g Hz, orders %d-%d, %ld samples at %g Hz",
              r["method"].get<std::string>().c_str(),
              r.contains("run_id") ? ("run " + r["run_id"].get<std::string>()).c_str() : "the file",
              r["band_hz"][0].get<double>(), r["band_hz"][1].get<double>(),
              r["orders"][0].get<int>(), r["orders"][1].get<int>(), r["samples_used"].get<long>(),
              r["sample_rate_hz"].get<double>());
  if (r["averages"].get<int>() > 0) std::printf(", %d averages", r["averages"].get<int>());
  const bool lines = r.contains("segment") && !r["segment"]["frequency_resolution_hz"].is_null();
  if (lines)
    std::printf("\nSegments of %ld samples, lines every %.4g Hz (%s)",
                r["segment"]["length"].get<long>(),
                r["segment"]["frequency_resolution_hz"].get<double>(),
                r["segment"]["reason"].get<std::string>().c_str());
  std::printf("\n\n  %4s %11s %10s %10s %7s %8s %12s %7s%s\n", "MODE", "Hz", "DAMPING %", "+-Hz",
              "MPC", "MPD deg", "+-DAMPING %", "POLES", lines ? "  LINES" : "");
  for (const auto& m : r["modes"]) {
    auto val = [&](const char* k) {
      return !m.contains(k) || m[k].is_null() ? NAN : m[k].get<double>();
    };
    std::printf("  %4d %11.4f %10.4f %10.4f %7.4f %8.3f %12.4f %7d", m["mode"].get<int>(),
                val("frequency_hz"), 100 * val("damping_ratio"), val("frequency_std_hz"),
                val("mpc"), val("mpd"), 100 * val("damping_std"), m["cluster_size"].get<int>());
    if (lines) std::printf(" %6.1f", val("half_power_lines"));
    std::printf("\n");
  }
  if (r["modes"].empty()) std::printf("  (no modes found)\n");
  if (!r["fit_error_percent"].is_null())
    std::printf(
        "\nSynthesized vs measured FRFs: %.3g %% error (Frobenius, in band), mean FRAC %.4f\n",
        r["fit_error_percent"].get<double>(), r["mean_frac"].get<double>());
  std::printf(
      "Uncertainty (+-) is one standard deviation of the cluster of stable poles the mode was\n"
      "selected from (POLES of them, over the model orders).\n");
  if (lines)
    std::printf(
        "LINES: frequency lines across the mode's half-power band 2*zeta*f; below %.0f, window\n"
        "leakage biases the damping high.\n",
        core::modal::kMinHalfPowerLines);
  for (const auto& w : r["warnings"]) std::printf("warning: %s\n", w.get<std::string>().c_str());
  if (r.contains("result_id"))
    std::printf("Stored as %s.\n", r["result_id"].get<std::string>().c_str());
}

void write_fit_plots(const json& r, const std::string& dir, const std::string& prefix) {
  std::filesystem::create_directories(dir);
  // 1. Stabilization diagram: every pole at its order, marker by status, over the indicator.
  Panel p;
  p.title = "stabilization diagram (" + r["method"].get<std::string>() +
            "): o new, + frequency, x frequency+damping, * stable (all criteria); grey: " +
            r["indicator"]["name"].get<std::string>();
  p.xlabel = "frequency, Hz";
  p.ylabel = "order";
  Series by_status[4];
  const Marker markers[4] = {Marker::kCircle, Marker::kPlus, Marker::kCross, Marker::kDot};
  const int colors[4] = {7, 1, 4, 2};
  for (int s = 0; s < 4; ++s) {
    by_status[s].markers = true;
    by_status[s].marker = markers[s];
    by_status[s].color = colors[s];
  }
  Series chosen;
  chosen.markers = true;
  chosen.marker = Marker::kSquare;
  chosen.color = 3;
  chosen.label = "selected";
  for (const auto& q : r["stabilization"]["poles"]) {
    if (!q["physical"].get<bool>()) continue;
    Series& s = by_status[std::clamp(q["status"].get<int>(), 0, 3)];
    s.x.push_back(q["frequency_hz"]);
    s.y.push_back(q["order"]);
    if (q["selected"].get<bool>()) {
      chosen.x.push_back(q["frequency_hz"]);
      chosen.y.push_back(q["order"]);
    }
  }
  Series mif;
  mif.overlay = true;
  mif.color = 7;
  mif.x = r["indicator"]["frequency_hz"].get<std::vector<double>>();
  mif.y = r["indicator"]["value"].get<std::vector<double>>();
  p.series.push_back(mif);
  for (auto& s : by_status) p.series.push_back(s);
  p.series.push_back(chosen);
  p.y_min = 0;
  p.y_max = r["orders"][1].get<double>() + 1;
  FigureOptions fo;
  fo.panel_height = 560;
  fo.title = "modal fit: " + std::to_string(r["modes"].size()) + " modes";
  write_png(dir + "/" + prefix + "stabilization.png", {p}, fo);
  // 2. Measured vs synthesized FRFs (up to 6).
  if (r.contains("frfs")) {
    std::vector<Panel> panels;
    const auto f = r["frfs"]["frequency_hz"].get<std::vector<double>>();
    for (const auto& c : r["frfs"]["columns"]) {
      if (panels.size() == 6) break;
      Panel q;
      q.title = "|H| response " + dof_name(c["output"]) + " / force " + dof_name(c["input"]) +
                ": measured (blue), synthesized from the modes (orange)";
      q.log_y = true;
      q.series.push_back({f, c["measured"].get<std::vector<double>>(), "measured", 0});
      q.series.push_back({f, c["synthesized"].get<std::vector<double>>(), "synthesized", 1});
      panels.push_back(q);
    }
    if (!panels.empty()) {
      panels.back().xlabel = "frequency, Hz";
      FigureOptions ff;
      ff.title = "FRF fit: " +
                 (r["fit_error_percent"].is_null()
                      ? std::string("-")
                      : std::to_string(r["fit_error_percent"].get<double>())) +
                 " % error";
      write_png(dir + "/" + prefix + "frf-fit.png", panels, ff);
    }
  }
  // 3. AutoMAC of the identified modes.
  const auto& modes = r["modes"];
  if (!modes.empty() && !modes[0]["shape"].empty()) {
    Eigen::MatrixXcd phi(long(modes[0]["shape"].size()), long(modes.size()));
    std::vector<std::string> labels;
    for (size_t k = 0; k < modes.size(); ++k) {
      for (size_t i = 0; i < modes[k]["shape"].size(); ++i)
        phi(long(i), long(k)) = {modes[k]["shape"][i]["re"].get<double>(),
                                 modes[k]["shape"][i]["im"].get<double>()};
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.1f", modes[k]["frequency_hz"].get<double>());
      labels.push_back(buf);
    }
    const Eigen::MatrixXd mac = core::modal::auto_mac(phi);
    std::vector<std::vector<double>> v(size_t(mac.rows()), std::vector<double>(size_t(mac.cols())));
    for (long i = 0; i < mac.rows(); ++i)
      for (long j = 0; j < mac.cols(); ++j) v[size_t(i)][size_t(j)] = mac(i, j);
    write_matrix_png(dir + "/" + prefix + "automac.png", v, labels, labels,
                     "AutoMAC of the identified modes", "Hz", "Hz");
  }
}

// The fit JSON's modes as UFF 55 (with the run's nodes unknown: no dataset 15).
void write_fit_modes_uff(const json& r, const std::string& file, bool real_normal) {
  core::modal::ModalModel m = core::modal::modal_model_from_json(r, "the fit report");
  if (real_normal)
    for (core::modal::Mode& mode : m.modes) {
      // The nearest real normal mode: the shape turned onto its best real line (the
      // principal direction of its components in the complex plane), magnitudes kept.
      Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
      for (Eigen::Index i = 0; i < mode.shape.size(); ++i) {
        const Eigen::Vector2d v(mode.shape(i).real(), mode.shape(i).imag());
        c += v * v.transpose();
      }
      const Eigen::Vector2d d =
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(c).eigenvectors().col(1);
      const std::complex<double> turn = std::conj(std::complex<double>(d(0), d(1)));
      for (Eigen::Index i = 0; i < mode.shape.size(); ++i) {
        const std::complex<double> z = mode.shape(i) * turn;
        mode.shape(i) = std::abs(z) * (z.real() < 0 ? -1.0 : 1.0);
      }
    }
  core::io::write_uff(file, core::modal::uff_from_modal_model(m, {}));
}

void add_fit_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "fit",
      "identify vibration modes: of a time-history file (UFF 58/58b or CSV) or an FRF file (UFF "
      "58,\n"
      "function type 4: polymax) in this process, or\n"
      "of a stored run (run:ID) by modalab-modald. Methods: polymax (pLSCF + LSFD, needs a force\n"
      "channel), ssi (SSI-COV, output-only), era (free decay, or the FRFs' impulse responses).\n"
      "Examples:\n"
      "  modalab fit hammer.uff --method polymax --band 5:400 --plot out/\n"
      "  modalab fit run:r17 --method ssi --order 2:80 --json\n"
      "  modalab fit decay.uff --method era --test-kind free_decay");
  struct Args {
    std::string source, plot, uff55, method = "polymax", band, order, test_kind;
    std::vector<double> frequencies;
    std::vector<int> channels;
    double start = 0, duration = 0, timeout = 120;
    int segment = 0, block_rows = 0;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sub->add_option(
         "SOURCE", a->source,
         "a UFF 58/58b or CSV time-history file, a UFF 58 FRF file, or run:ID (a stored run)")
      ->required();
  sub->add_option("--method", a->method, "polymax, ssi or era")
      ->check(CLI::IsMember({"polymax", "plscf", "ssi", "ssi-cov", "era"}))
      ->capture_default_str();
  sub->add_option("--band", a->band,
                  "F1:F2, the analysis band in Hz (default 0 to 0.4 x sample rate)");
  sub->add_option("--order", a->order,
                  "N1:N2, the model orders swept (default polymax 2:40, ssi/era 2:80)");
  sub->add_option("--frequencies", a->frequencies,
                  "select the stable poles nearest these Hz instead of automatically");
  sub->add_option("--channels", a->channels, "channel indices to use (default all)");
  sub->add_option("--start", a->start, "start of the time window, s");
  sub->add_option("--duration", a->duration, "length of the time window, s (default to the end)");
  sub->add_option("--segment", a->segment, "Welch segment length in samples (default automatic)");
  sub->add_option("--block-rows", a->block_rows, "SSI/ERA block rows (default 40)");
  sub->add_option(
         "--test-kind", a->test_kind,
         "what the test was, overriding the run's (a UFF file cannot say): free_decay makes era\n"
         "fit the decay from the release on (the default for era on responses only), impact\n"
         "makes polymax segment per hit")
      ->check(CLI::IsMember(core::data::known_test_kinds()));
  sub->add_option("--plot", a->plot, "write stabilization, FRF-fit and AutoMAC PNGs into DIR");
  sub->add_option("--uff55", a->uff55, "write the modes as UFF 55 into FILE");
  sub->add_flag("--json", a->json, "one JSON document on stdout (the fit JSON of CONTRACT.md)");
  sub->add_option("--timeout", a->timeout, "seconds of silence from modalab-modald (run:ID)")
      ->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      json body{{"method", a->method}, {"include_frfs", !a->plot.empty()}};
      auto range = [](const std::string& text, const char* what) {
        const auto colon = text.find(':');
        if (colon == std::string::npos)
          throw std::invalid_argument(std::string(what) + " '" + text + "' must be A:B");
        try {
          return std::pair(std::stod(text.substr(0, colon)), std::stod(text.substr(colon + 1)));
        } catch (const std::exception&) {
          throw std::invalid_argument(std::string(what) + " '" + text +
                                      "' must be two numbers A:B");
        }
      };
      if (!a->band.empty()) {
        auto [lo, hi] = range(a->band, "--band");
        body["band_hz"] = {lo, hi};
      }
      if (!a->order.empty()) {
        auto [lo, hi] = range(a->order, "--order");
        body["orders"] = {int(lo), int(hi)};
      }
      if (!a->frequencies.empty()) body["frequencies_hz"] = a->frequencies;
      if (!a->channels.empty()) body["channels"] = a->channels;
      body["start_s"] = a->start;
      body["duration_s"] = a->duration;
      body["segment_length"] = a->segment;
      body["block_rows"] = a->block_rows;
      if (!a->test_kind.empty()) body["test_kind"] = a->test_kind;
      const core::modal::FitOptions options = core::modal::fit_options_from_json(body);
      json report;
      if (a->source.rfind("run:", 0) == 0) {
        body["run_id"] = a->source.substr(4);
        report =
            json::parse(call_service(f, "modal", "modal identification service (modalab-modald)",
                                     "fit", body.dump(), a->timeout, !a->json));
      } else {
        auto progress = [&](double fr, const std::string& stage) {
          if (!a->json) spdlog::info("{:3.0f} % {}", 100 * fr, stage);
        };
        using Kind = core::modal::TestFile::Kind;
        const core::modal::TestFile file =
            core::modal::load_test_file(a->source, {Kind::kFrfs, Kind::kTimeHistory});
        if (file.kind == Kind::kFrfs) {
          // Measured FRFs (UFF 58 function type 4): pLSCF + LSFD straight on them.
          const auto result = core::modal::fit_frfs(file.frfs, options, a->source, progress);
          report = core::modal::fit_result_json(result, !a->plot.empty());
        } else {
          core::io::TimeHistorySource samples(file.time_history);
          report = core::modal::fit_result_json(
              core::modal::fit_modes(samples, options, file.time_history.spec.run_id, progress),
              !a->plot.empty(), file.time_history.spec.run_id);
        }
        report["source"] = a->source;
      }
      if (!a->plot.empty()) {
        write_fit_plots(report, a->plot, "");
        // A camera run: its shapes over the picture too.
        if (a->source.rfind("run:", 0) == 0) {
          Participant p(dds_options(f, a->timeout));
          for (const auto& run : IngestClient(p, a->timeout).list_runs())
            if (run.spec.run_id == a->source.substr(4))
              if (const auto geometry = camera_geometry(run.spec))
                for (const auto& file : write_camera_mode_plots(report, *geometry, a->plot, ""))
                  if (!a->json) spdlog::info("wrote {}", file);
        }
      }
      if (!a->uff55.empty()) write_fit_modes_uff(report, a->uff55);
      report.erase("frfs");
      if (a->json)
        std::cout << report.dump() << std::endl;
      else
        print_fit_report(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
