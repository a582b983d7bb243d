// modalab reduce MODEL: Hankel singular values, component costs, the note's test-data
// indices and a reduced model, in this process or by modalab-reduced (--remote).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "clients/modalab/commands.h"
#include "core/io/text_file.h"
#include "core/reduction/reduce_request.h"
#include "core/reduction/resonance_indices.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/result_finder.h"
#include "services/common/rpc.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

// The joint (actuator-structure-sensor) vs the structure's own indices, with the ranks.
static void print_channel_dynamics(const json& c) {
  auto models = [](const json& m) {
    if (m.is_null()) return std::string("none");
    std::string s;
    for (const auto& d : m) s += (s.empty() ? "" : "; ") + d.get<std::string>();
    return s;
  };
  std::printf("\nActuator and sensor dynamics removed (actuator: %s; sensor: %s)\n",
              models(c["actuator_model"]).c_str(), models(c["sensor_model"]).c_str());
  std::printf("  %4s %10s | %12s %12s %5s | %12s %12s %5s\n", "MODE", "Hz", "JOINT GAMMA",
              "JOINT COST", "RANK", "STRUCT GAMMA", "STRUCT COST", "RANK");
  for (const auto& m : c["modes"]) {
    const json& j = m["joint"];
    const json& s = m["structure"];
    if (j.is_null())
      std::printf("  %4d %10.4f | %12s %12s %5s |", m["mode"].get<int>(),
                  m["frequency_hz"].get<double>(), "-", "-", "-");
    else
      std::printf("  %4d %10.4f | %12.6g %12.6g %5d |", m["mode"].get<int>(),
                  m["frequency_hz"].get<double>(), j["hsv"].get<double>(), j["cost"].get<double>(),
                  m["rank_joint"].get<int>());
    std::printf(" %12.6g %12.6g %5d\n", s["hsv"].get<double>(), s["cost"].get<double>(),
                m["rank_structure"].get<int>());
  }
  std::printf("  ranking by %s %s\n", c["ranking"].get<std::string>().c_str(),
              c["ranking_changed"].get<bool>()
                  ? "CHANGES when the actuator/sensor dynamics are removed"
                  : "is the same with and without the actuator/sensor dynamics");
  if (c["joint_hankel_singular_values"].is_array()) {
    const auto& h = c["joint_hankel_singular_values"];
    std::printf("  exact HSVs of the series connection S*G*A (%zu stable states):\n", h.size());
    for (size_t i = 0; i < h.size(); ++i)
      std::printf("%s%11.5g%s", i % 7 == 0 ? "  " : " ", h[i].get<double>(),
                  (i % 7 == 6 || i + 1 == h.size()) ? "\n" : "");
  }
}

void print_reduce_report(const json& r) {
  const auto& hsv = r["hankel_singular_values"];
  const auto& res = r["resonance_indices"];
  if (r["states"].is_null()) {
    std::printf("Measured FRFs: %d inputs, %d outputs; method %s\n", r["inputs"].get<int>(),
                r["outputs"].get<int>(), r["method"].get<std::string>().c_str());
  } else {
    std::printf("Model: %d states, %d inputs, %d outputs; method %s\n", r["states"].get<int>(),
                r["inputs"].get<int>(), r["outputs"].get<int>(),
                r["method"].get<std::string>().c_str());
    if (r.value("source", "") == "uff55" || r.value("source", "") == "fit")
      std::printf("  from %d %s modes, force at %s, %s at %s\n", r["modes"].get<int>(),
                  r.value("source", "") == "fit" ? r.value("fit_result", "fit").c_str() : "UFF 55",
                  r["actuator"].get<std::string>().c_str(),
                  r["output_quantity"].get<std::string>().c_str(),
                  r["sensor"].get<std::string>().c_str());
    std::printf("\nHankel singular values, exact (square-root method), %zu stable states:\n",
                hsv.size());
    for (size_t i = 0; i < hsv.size(); ++i)
      std::printf("%s%11.5g%s", i % 7 == 0 ? "  " : " ", hsv[i].get<double>(),
                  (i % 7 == 6 || i + 1 == hsv.size()) ? "\n" : "");
  }
  std::printf(
      "\nFrom the resonances, as journal note 3 reads them off test data (one index per\n"
      "mode; gamma = 0.5 |H(jw)| (Eq. 2), cost = gamma sqrt(2 zeta w) (Eq. 4)):\n");
  std::printf("  %4s %10s %9s %14s %14s %14s\n", "MODE", "Hz", "ZETA", "|H(jw)|", "GAMMA", "COST");
  for (size_t i = 0; i < res.size(); ++i)
    std::printf("  %4zu %10.4f %9.5f %14.6g %14.6g %14.6g\n", i + 1,
                res[i]["frequency_hz"].get<double>(), res[i]["damping_ratio"].get<double>(),
                res[i]["peak_norm"].get<double>(), res[i]["hsv"].get<double>(),
                res[i]["cost"].get<double>());
  if (r.contains("rejected_peaks") && !r["rejected_peaks"].empty()) {
    std::printf("  Peaks of |H| not taken as resonances:\n");
    for (const auto& p : r["rejected_peaks"])
      std::printf("  %10.4f Hz  |H| %.4g, apparent zeta %.4f: %s\n",
                  p["frequency_hz"].get<double>(), p["peak_norm"].get<double>(),
                  p["apparent_damping_ratio"].get<double>(),
                  p["reason"].get<std::string>().c_str());
  }
  if (r["unstable_states_kept"].get<int>() > 0)
    std::printf("  (%d rigid-body/unstable states kept unreduced)\n",
                r["unstable_states_kept"].get<int>());
  if (r.contains("channel_dynamics")) print_channel_dynamics(r["channel_dynamics"]);
  auto show = [](const json& v) {
    return v.is_null() ? std::string("-") : std::to_string(v.get<double>());
  };
  if (r["model"].is_null()) {
    std::string kept;
    for (const auto& k : r["kept_modes"]) kept += " " + std::to_string(k.get<int>());
    std::printf("\nKeep %d states: modes%s (bound from the resonance HSVs %s)\n%s\n",
                r["order"].get<int>(), kept.c_str(), show(r["error_bound"]).c_str(),
                r["note"].get<std::string>().c_str());
    return;
  }
  std::printf("\nReduced to %d states: a-priori bound %s, H-infinity error on the grid %s",
              r["order"].get<int>(), show(r["error_bound"]).c_str(), show(r["hinf_error"]).c_str());
  if (!r["hinf_frequency_hz"].is_null())
    std::printf(" (at %.4g Hz)", r["hinf_frequency_hz"].get<double>());
  std::printf("\n");
}

void write_reduce_plots(const json& r, const std::string& dir) {
  std::filesystem::create_directories(dir);
  // The note's Fig. 3: HSV against the state number nr, exact and from the resonances
  // (each mode's γ counted for both of its states), sorted descending.
  Panel p;
  p.title =
      "Hankel singular values: exact (square-root method) vs from the resonances (note 3, Eq. 2)";
  p.xlabel = "state number nr";
  p.ylabel = "HSV";
  p.log_y = true;
  if (r.contains("hankel_singular_values") && r["hankel_singular_values"].is_array()) {
    Series ex;
    ex.label = "exact";
    ex.color = 0;
    ex.markers = true;
    ex.marker = Marker::kCircle;
    const auto h = r["hankel_singular_values"].get<std::vector<double>>();
    for (size_t i = 0; i < h.size(); ++i) {
      ex.x.push_back(double(i + 1));
      ex.y.push_back(h[i]);
    }
    p.series.push_back(ex);
  }
  std::vector<double> g = r["hankel_singular_values_from_resonances"].get<std::vector<double>>();
  std::sort(g.begin(), g.end(), std::greater<>());
  Series td;
  td.label = "from the resonances";
  td.color = 3;
  td.markers = true;
  td.marker = Marker::kCross;
  for (size_t i = 0; i < g.size(); ++i)
    for (int k = 0; k < 2; ++k) {
      td.x.push_back(double(2 * i + k + 1));
      td.y.push_back(g[i]);
    }
  p.series.push_back(td);
  FigureOptions fo;
  fo.title = "reduce: Hankel singular values per state";
  fo.panel_height = 420;
  write_png(dir + "/reduce-hsv.png", {p}, fo);
  if (r["model"].is_null() || !r.contains("frequency_response")) return;
  const json& fr = r["frequency_response"];
  const auto f = fr["frequency_hz"].get<std::vector<double>>();
  Panel q;
  q.title = "largest singular value of G(jw): full vs reduced (" +
            std::to_string(r["order"].get<int>()) + " states)";
  q.xlabel = "frequency, Hz";
  q.ylabel = "|G|";
  q.log_y = true;
  q.log_x = true;
  q.series.push_back({f, fr["full"].get<std::vector<double>>(), "full", 0});
  q.series.push_back({f, fr["reduced"].get<std::vector<double>>(), "reduced", 3});
  fo.title = "reduce: frequency response on a log-spaced grid";
  write_png(dir + "/reduce-frf.png", {q}, fo);
}

// How long `reduce fit:N` waits in all for the lab's modalab-modald to say whether they hold
// the fit, after the discovery horizon: they answer lookups at once, so this only bounds an
// instance that never does (an older modald that loses the election for a request kind it
// does not know).
constexpr double kLookupTimeout = 5;  // s

void add_reduce_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "reduce",
      "reduce a state-space model (JSON per CONTRACT.md), UFF 55 modes with --actuator/--sensor,\n"
      "or UFF 58 FRFs: Hankel singular values, component costs, the test-data indices of journal\n"
      "note 3, and a truncated model");
  struct Args {
    std::string model, plot, band, actuator_model, sensor_model;
    core::reduction::ReduceRequest q;
    bool json = false, remote = false;
    double timeout = 60;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("MODEL", a->model,
                  "state-space model JSON file {\"A\", \"B\", \"C\", \"D\"}, UFF 55 modes, UFF 58 "
                  "FRFs, or fit:N (a\n"
                  "fit stored by modalab-modald, found in the store of whichever analysis host "
                  "holds it;\n"
                  "fit:N@WHERE (a host, or the instance or store the error names) when several "
                  "stores hold\n"
                  "a different fit N; needs "
                  "--actuator/--sensor)")
      ->required();
  sub->add_option("--actuator", a->q.actuator,
                  "UFF 55: force input DOF NODE:DIR (DIR 1..6 or X..RZ, e.g. 12:+Z)");
  sub->add_option("--sensor", a->q.sensor, "UFF 55: sensor DOF NODE:DIR");
  sub->add_option("--output", a->q.output, "UFF 55: what the sensor measures")
      ->check(CLI::IsMember({"displacement", "velocity", "acceleration"}))
      ->capture_default_str();
  sub->add_option("--band", a->band, "UFF 58: resonance search band F1:F2 (Hz)");
  sub->add_option("--actuator-model", a->actuator_model,
                  "actuator dynamics JSON {\"num\", \"den\"} or {\"A\", \"B\", \"C\", \"D\"} (or "
                  "{\"channels\": [...]}):\n"
                  "report the structure's own indices beside the joint ones (docs/reduction.md)");
  sub->add_option("--sensor-model", a->sensor_model, "sensor dynamics JSON, as --actuator-model");
  sub->add_option("--plot", a->plot, "write reduce-hsv.png and reduce-frf.png into DIR");
  auto* order = sub->add_option("--order", a->q.order, "states to keep");
  sub->add_option("--tolerance", a->q.tolerance,
                  "keep the fewest states with a-priori H-infinity bound <= E")
      ->excludes(order);
  sub->add_option("--method", a->q.method,
                  "balanced, balancing-free, cost (modal, by component cost) or modal (by HSV)")
      ->check(CLI::IsMember({"balanced", "balancing-free", "cost", "modal"}))
      ->capture_default_str();
  sub->add_flag("--json", a->json, "one JSON document on stdout");
  sub->add_flag("--remote", a->remote, "ask modalab-reduced instead of computing here");
  sub->add_option("--timeout", a->timeout, "seconds of silence from modalab-reduced")
      ->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      if (!a->band.empty()) {
        const size_t c = a->band.find(':');
        try {
          if (c == std::string::npos) throw std::invalid_argument("");
          a->q.band_hz[0] = std::stod(a->band.substr(0, c));
          a->q.band_hz[1] = std::stod(a->band.substr(c + 1));
        } catch (const std::logic_error&) {
          throw std::invalid_argument("--band '" + a->band + "' is not F1:F2 (Hz)");
        }
      }
      a->q.include_response = !a->plot.empty();
      auto read_text = [](const std::string& file, const std::string& option) {
        return core::io::read_text_file(file, "the " + option + " file");
      };
      if (!a->actuator_model.empty()) {
        a->q.actuator_model_name = "--actuator-model " + a->actuator_model;
        a->q.actuator_model_json = read_text(a->actuator_model, "--actuator-model");
      }
      if (!a->sensor_model.empty()) {
        a->q.sensor_model_name = "--sensor-model " + a->sensor_model;
        a->q.sensor_model_json = read_text(a->sensor_model, "--sensor-model");
      }
      std::string result;
      json stored_by;  // where a stored fit was found, when another store than reduced's
      const bool stored_fit = a->model.rfind("fit:", 0) == 0;
      if (a->remote || stored_fit) {
        std::string where, n;
        if (stored_fit) {
          // fit:N is the stored result fit-N; fit:ID names a result id in full; @WHERE picks
          // the store of that host (or instance, or store file) when several stores number a
          // different fit N.
          n = a->model.substr(4);
          if (const size_t at = n.find('@'); at != std::string::npos)
            where = n.substr(at + 1), n = n.substr(0, at);
          if (n.empty() || a->model.back() == '@')
            throw std::invalid_argument("MODEL '" + a->model +
                                        "' is not fit:N or fit:N@WHERE (the stored result fit-N)");
          a->q.fit_result = n.find_first_not_of("0123456789") == std::string::npos ? "fit-" + n : n;
        } else {
          // The client reads the file and sends its content as data: state-space JSON as
          // is, UFF 55 modes as the fit JSON's modes, UFF 58 FRFs as numbers; so the
          // service needs no access to the file, binary UFF 58b works, and the values the
          // service computes from are the ones the local path reads (JSON keeps doubles
          // exactly).
          const std::string text = read_text(a->model, "MODEL");
          if (core::reduction::is_state_space_json(text)) {
            a->q.model_json = text;
          } else {
            const core::reduction::ReductionInput in =
                core::reduction::read_reduction_input(a->model);
            if (in.kind == core::reduction::ReductionInput::Kind::kModes) {
              a->q.modes_json = core::modal::modal_model_to_json(in.modes).dump();
              a->q.modes_source = a->model;
            } else {
              a->q.frfs_json = core::signal::frf_set_to_json(in.frfs).dump();
              a->q.frfs_source = a->model;
            }
          }
        }
        a->q.validate();  // a bad file or flag costs no join
        // One participant for the whole command: its deadline is --timeout's.
        services::Participant p(services::dds_options(f, a->timeout));
        std::string lab_asked;
        if (stored_fit) {
          // Wherever it is stored: every modalab-modald of the lab answers for its store
          // (bounded: modalab-reduced must be left most of --timeout). Found nowhere, or no
          // modald running: modalab-reduced reads its own store.
          const std::string& id = a->q.fit_result;
          size_t asked = 0;
          std::vector<services::FoundResult> found;
          try {
            found = services::find_result_lab(p, "modal", id, std::min(a->timeout, kLookupTimeout),
                                              &asked);
          } catch (const services::TimeoutError& e) {
            // Announced but silent: modalab-reduced's store may still hold it.
            spdlog::warn("{}: no modalab-modald answered the lookup ({})", id, e.what());
            lab_asked = "no modalab-modald answered";
          }
          if (const auto* fit = services::choose_result(
                  found, id, where, "fit:" + n + "@HOST (or @INSTANCE, @STORE)", f.partition)) {
            if (fit->kind != "fit")
              throw std::invalid_argument("result '" + id + "' is a '" + fit->kind +
                                          "' result, not a fit (modal modes)");
            a->q.modes_json = fit->document;
            a->q.modes_source = id;
            stored_by = services::shard_to_json(fit->stored_by);
            spdlog::info("{} found in the store {} on {}", id, fit->stored_by.store,
                         fit->stored_by.host);
          } else if (asked > 0) {
            lab_asked = std::to_string(asked) + " modalab-modald answered";
          }
        }
        try {
          result =
              call_service(p, f, "reduce", "reduction service (modalab-reduced)", "reduce",
                           core::reduction::reduce_request_body(a->q).dump(), a->timeout, !a->json);
        } catch (const std::invalid_argument& e) {
          // Not in modalab-reduced's store either (its messages for that): say that the
          // lab's stores were asked too. Any other bad request is only itself.
          const std::string m = e.what(), id = a->q.fit_result;
          const bool not_found = m.find("result '" + id + "' is not in the store") == 0 ||
                                 m.find(id + ": cannot read modalab-reduced's store") == 0 ||
                                 m.find(id + ": modalab-reduced was started without") == 0;
          if (lab_asked.empty() || !not_found) throw;
          throw std::invalid_argument(m + "; nor in any store of the lab (" + lab_asked + ")");
        }
      } else {
        a->q.model_file = a->model;
        result = core::reduction::reduce_model(a->q, a->model);
      }
      json report = json::parse(result);
      if (!stored_by.is_null()) report["fit_stored_by"] = stored_by;
      if (!a->plot.empty()) write_reduce_plots(report, a->plot);
      if (a->json)
        std::cout << report.dump() << std::endl;
      else
        print_reduce_report(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
