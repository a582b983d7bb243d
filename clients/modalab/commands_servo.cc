// modalab servo SPEC.json: the servo-joint evaluation (journal note 2), in this process or
// by modalab-servod (--remote). Both give the same `servo` JSON; tables and plots are
// rendered from it.
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "clients/modalab/commands.h"
#include "core/control/servo_analysis.h"
#include "core/control/traction_drive_identification.h"
#include "core/io/text_file.h"
#include "core/modal/test_file.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/rpc.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {

std::string eig_text(const json& z) {
  char buf[96];
  const double re = z["re"], im = z["im"];
  if (std::abs(im) > 1e-9)
    std::snprintf(buf, sizeof buf, "%10.4f ± j%-10.4f (%.2f Hz)", re, std::abs(im),
                  std::hypot(re, im) / (2 * std::numbers::pi));
  else
    std::snprintf(buf, sizeof buf, "%10.4f", std::abs(re) < 1e-9 ? 0.0 : re);
  return buf;
}

void print_eigenvalues(const json& list, const char* indent) {
  for (const auto& z : list)
    if (z["im"].get<double>() >= -1e-9) std::printf("%s%s\n", indent, eig_text(z).c_str());
}

// Rise, overshoot and settling per output of a closed-loop step (`info_key` in "step").
void print_step_table(const json& s, const char* info_key, const std::string& title) {
  std::printf("\n%s of input (", title.c_str());
  for (size_t i = 0; i < s["input"].size(); ++i)
    std::printf(i ? ", %g" : "%g", s["input"][i].get<double>());
  std::printf(")\n  %-8s %14s %10s %12s %11s\n", "OUTPUT", "STEADY STATE", "RISE s", "OVERSHOOT %",
              "SETTLING s");
  for (size_t k = 0; k < s["outputs"].size(); ++k) {
    const json& i = s[info_key][k];
    const std::string name = s["outputs"][k];
    if (i.is_null()) {
      std::printf("  %-8s %14s\n", name.c_str(), "(no step)");
      continue;
    }
    auto num = [](const json& v) { return v.is_null() ? NAN : v.get<double>(); };
    std::printf("  %-8s %14.6g %10.4f %12.2f %11.4f\n", name.c_str(),
                i["steady_state"].get<double>(), num(i["rise_time_s"]),
                i["overshoot_percent"].get<double>(), num(i["settling_time_s"]));
  }
}

}  // namespace

void print_servo_report(const json& r) {
  std::printf("Servo joint: %s\n", r["model"].get<std::string>().c_str());
  for (const auto& n : r["notes"]) std::printf("  note: %s\n", n.get<std::string>().c_str());
  std::printf("\nOpen-loop eigenvalues, 1/s (conjugates once)\n");
  print_eigenvalues(r["eigenvalues"], "  ");
  const size_t n = r["eigenvalues"].size();
  std::printf("\nControllable: %s (%d of %zu states)\n",
              r["controllable"].get<bool>() ? "yes" : "no", r["controllable_dimension"].get<int>(),
              n);
  std::printf("\nObservability by measured outputs\n  %-28s %s\n", "OUTPUTS", "OBSERVABLE STATES");
  for (const auto& o : r["observability"]) {
    std::string names;
    for (const auto& x : o["outputs"]) names += (names.empty() ? "" : ", ") + x.get<std::string>();
    std::printf("  %-28s %d of %zu\n", names.c_str(), o["observable_states"].get<int>(), n);
  }
  if (r.contains("lqr")) {
    const json& l = r["lqr"];
    std::printf("\nLQR, Riccati residual %.1e\n  gain K (u = -K x):\n",
                l["residual"].get<double>());
    for (const auto& row : l["gain"]) {
      std::printf("   ");
      for (const auto& v : row) std::printf(" %11.4g", v.get<double>());
      std::printf("\n");
    }
    std::printf("  closed-loop eigenvalues, 1/s:\n");
    print_eigenvalues(l["closed_loop_eigenvalues"], "    ");
    print_step_table(r["step"], "closed_loop_info", "Closed-loop (LQR) step");
  }
  if (r.contains("kalman")) {
    const json& k = r["kalman"];
    std::string names;
    for (const auto& x : k["outputs"]) names += (names.empty() ? "" : ", ") + x.get<std::string>();
    std::printf(
        "\nKalman observer from %s, Riccati residual %.1e\n  observer eigenvalues (A - L C), "
        "1/s:\n",
        names.c_str(), k["residual"].get<double>());
    print_eigenvalues(k["observer_eigenvalues"], "    ");
    if (r.contains("lqg")) {
      std::printf("  LQG closed loop (u = -K x_hat): the LQR eigenvalues and the observer's\n");
      print_step_table(r["step"], "lqg_info", "LQG step, observer from " + names);
    }
  }
}

void write_servo_plots(const json& r, const std::string& dir) {
  std::filesystem::create_directories(dir);
  const json& s = r["step"];
  const std::vector<double> t = s["t"].get<std::vector<double>>();
  std::vector<Panel> panels;
  // Open and closed loop in panels of their own: the open-loop angles ramp (free
  // integrators) and would flatten the closed-loop curves on a shared axis.
  for (const char* which : {"open_loop", "closed_loop"}) {
    if (!s.contains(which)) continue;
    const bool closed = std::string(which) == "closed_loop";
    for (size_t k = 0; k < s["outputs"].size(); ++k) {
      Panel p;
      p.title = std::string(closed ? "LQR closed loop: " : "open loop: ") +
                s["outputs"][k].get<std::string>();
      p.series.push_back(
          {t, s[which][k].get<std::vector<double>>(), closed ? "LQR" : "", closed ? 3 : 0});
      if (closed && s.contains("lqg")) {
        p.title = "closed loop: " + s["outputs"][k].get<std::string>();
        p.series.push_back({t, s["lqg"][k].get<std::vector<double>>(), "LQG (observer)", 1});
      }
      panels.push_back(p);
    }
  }
  panels.back().xlabel = "time, s";
  FigureOptions fo;
  fo.title = "servo joint " + r["model"].get<std::string>() + ": unit step of the inputs";
  write_png(dir + "/servo-step-responses.png", panels, fo);
  Panel plane;
  plane.title = "eigenvalues (1/s): real part vs imaginary part";
  plane.xlabel = "Re";
  plane.ylabel = "Im";
  Series ol, cl;
  ol.label = "open loop";
  ol.markers = true;
  ol.color = 0;
  for (const auto& z : r["eigenvalues"]) {
    ol.x.push_back(z["re"]);
    ol.y.push_back(z["im"]);
  }
  plane.series.push_back(ol);
  if (r.contains("lqr")) {
    cl.label = "LQR closed loop";
    cl.markers = true;
    cl.color = 3;
    for (const auto& z : r["lqr"]["closed_loop_eigenvalues"]) {
      cl.x.push_back(z["re"]);
      cl.y.push_back(z["im"]);
    }
    plane.series.push_back(cl);
  }
  if (r.contains("kalman")) {
    Series ob;
    ob.label = "Kalman observer";
    ob.markers = true;
    ob.color = 1;
    ob.marker = Marker::kCross;
    for (const auto& z : r["kalman"]["observer_eigenvalues"]) {
      ob.x.push_back(z["re"]);
      ob.y.push_back(z["im"]);
    }
    plane.series.push_back(ob);
  }
  FigureOptions po;
  po.panel_height = 600;
  po.width = 900;
  write_png(dir + "/servo-eigenvalues.png", {plane}, po);
}

// The identification of a joint run (identify_joint_json): parameters start → identified
// with their uncertainty, the eigenvalues of both models, how the numerics went.
void print_identification_report(const json& r) {
  const json& s = r["summary"];
  std::printf("Traction-drive joint identified from run %s (%d samples at %g Hz, %s)\n",
              r["run_id"].get<std::string>().c_str(), s["samples"].get<int>(),
              s["sample_rate_hz"].get<double>(),
              s["used_encoders"].get<bool>() ? "tachometers, roller torques and encoders"
                                             : "tachometers and roller torques");
  std::printf("\n  %-8s %12s %12s %11s %7s  %s\n", "PARAM", "START", "IDENTIFIED", "1-SIGMA",
              "SIGMA%", "UNIT");
  for (const auto& v : r["parameters"]) {
    const double val = v["value"], sd = v["std"];
    std::printf("  %-8s %12.5g %12.5g %11.3g %7.3f  %s\n", v["name"].get<std::string>().c_str(),
                v["start"].get<double>(), val, sd, val != 0 ? 100 * sd / std::abs(val) : 0.0,
                v["unit"].get<std::string>().c_str());
  }
  std::printf("\n  eigenvalues, 1/s (conjugates once)\n  %-40s %s\n", "START MODEL", "IDENTIFIED");
  const json& a = r["start_eigenvalues"];
  const json& b = r["eigenvalues"];
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i)
    if (b[i]["im"].get<double>() >= -1e-9)
      std::printf("  %-40s %s\n", eig_text(a[i]).c_str(), eig_text(b[i]).c_str());
  std::printf("\n  residuals (one-step-ahead prediction errors)\n");
  for (const auto& g : r["residuals"])
    std::printf("    %-14s rms %.3g %s, noise level %.3g\n", g["group"].get<std::string>().c_str(),
                g["innovation_rms"].get<double>(), g["unit"].get<std::string>().c_str(),
                g["noise_std"].get<double>());
  std::printf("\n  %s after %d iterations in %d rounds, %.2f s; innovation autocorrelation %.3f\n",
              s["converged"].get<bool>() ? "converged" : "NOT converged",
              s["iterations"].get<int>(), s["rounds"].get<int>(), s["seconds"].get<double>(),
              s["innovation_autocorrelation"].get<double>());
  for (const auto& w : r["warnings"]) std::printf("  warning: %s\n", w.get<std::string>().c_str());
  if (r.contains("result_id"))
    std::printf("  stored as %s\n", r["result_id"].get<std::string>().c_str());
}

void add_servo_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "servo",
      "evaluate a servo joint (journal note 2). SOURCE is a servo spec (traction-drive parameters\n"
      "or a state-space model, per CONTRACT.md): eigenvalues, controllability, observability per\n"
      "output subset, LQR, the Kalman observer and LQG with \"kalman\", step responses\n"
      "(docs/servo.md has the keys). Or SOURCE is a joint test to identify the joint from (grey\n"
      "box: equivalent inertias, damping and K with their uncertainties): run:ID, a stored run\n"
      "identified by modalab-servod, or a UFF 58 / CSV time-history file of the same channels.\n"
      "Examples:\n"
      "  modalab servo examples/traction-drive.json --plot out\n"
      "  modalab-acquire simulate traction-drive --run j1 --seconds 10 && modalab servo run:j1");
  struct Args {
    std::string spec, plot;
    bool json = false, remote = false, encoders = false;
    double timeout = 30;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("SOURCE", a->spec,
                  "servo spec JSON file, run:ID, or a joint test file (.uff/.csv)")
      ->required();
  sub->add_flag("--json", a->json, "one JSON document on stdout");
  sub->add_option("--plot", a->plot, "write step-response and eigenvalue PNGs into DIR (specs)");
  sub->add_flag("--remote", a->remote,
                "ask modalab-servod instead of analysing here (specs; run:ID always is)");
  sub->add_flag("--encoders", a->encoders, "identification: use the encoder angles as outputs too");
  sub->add_option("--timeout", a->timeout, "seconds to wait for modalab-servod")
      ->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      const std::string& source = a->spec;
      const bool run = source.rfind("run:", 0) == 0;
      const std::string ext = std::filesystem::path(source).extension().string();
      const bool test_file = ext == ".uff" || ext == ".unv" || ext == ".uff58" || ext == ".csv";
      auto ask_service = [&](const std::string& kind, const std::string& body) {
        return call_service(f, "servo", "servo service (modalab-servod)", kind, body, a->timeout,
                            !a->json);
      };
      if (run || test_file) {
        json body = {{"use_encoders", a->encoders}};
        json report;
        if (run) {
          body["run_id"] = source.substr(4);
          report = json::parse(ask_service("identify", body.dump()));
        } else {
          const core::io::TimeHistory th =
              core::modal::load_test_file(source, {core::modal::TestFile::Kind::kTimeHistory})
                  .time_history;
          report = core::control::identify_joint_json(th, source, body);
        }
        if (a->json)
          std::cout << report.dump() << std::endl;
        else
          print_identification_report(report);
        return int(kExitOk);
      }
      const std::string spec = core::io::read_text_file(source, "the servo spec");
      const std::string result = a->remote ? ask_service("analyse", spec)
                                           : core::control::analyse_servo_spec(spec, source);
      const json report = json::parse(result);
      if (!a->plot.empty()) write_servo_plots(report, a->plot);
      if (a->json)
        std::cout << report.dump() << std::endl;
      else
        print_servo_report(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
