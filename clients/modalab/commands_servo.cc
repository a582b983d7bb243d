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
#include <sstream>

#include "clients/modalab/commands.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/rpc.h"
#include "services/servod/servo_service.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {

std::string eig_text(const json& z) {
  char buf[96];
  const double re = z["re"], im = z["im"];
  if (std::abs(im) > 1e-9)
    std::snprintf(buf, sizeof buf, "%10.4f ± j%-10.4f (%.2f Hz)", re, std::abs(im),
                  std::hypot(re, im) / (2 * M_PI));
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
  for (size_t i = 0; i < s["input"].size(); ++i) std::printf(i ? ", %g" : "%g", s["input"][i].get<double>());
  std::printf(")\n  %-8s %14s %10s %12s %11s\n", "OUTPUT", "STEADY STATE", "RISE s", "OVERSHOOT %", "SETTLING s");
  for (size_t k = 0; k < s["outputs"].size(); ++k) {
    const json& i = s[info_key][k];
    const std::string name = s["outputs"][k];
    if (i.is_null()) {
      std::printf("  %-8s %14s\n", name.c_str(), "(no step)");
      continue;
    }
    auto num = [](const json& v) { return v.is_null() ? NAN : v.get<double>(); };
    std::printf("  %-8s %14.6g %10.4f %12.2f %11.4f\n", name.c_str(), i["steady_state"].get<double>(),
                num(i["rise_time_s"]), i["overshoot_percent"].get<double>(), num(i["settling_time_s"]));
  }
}

}  // namespace

void print_servo_report(const json& r) {
  std::printf("Servo joint: %s\n", r["model"].get<std::string>().c_str());
  for (const auto& n : r["notes"]) std::printf("  note: %s\n", n.get<std::string>().c_str());
  std::printf("\nOpen-loop eigenvalues, 1/s (conjugates once)\n");
  print_eigenvalues(r["eigenvalues"], "  ");
  const size_t n = r["eigenvalues"].size();
  std::printf("\nControllable: %s (%d of %zu states)\n", r["controllable"].get<bool>() ? "yes" : "no",
              r["controllable_dimension"].get<int>(), n);
  std::printf("\nObservability by measured outputs\n  %-28s %s\n", "OUTPUTS", "OBSERVABLE STATES");
  for (const auto& o : r["observability"]) {
    std::string names;
    for (const auto& x : o["outputs"]) names += (names.empty() ? "" : ", ") + x.get<std::string>();
    std::printf("  %-28s %d of %zu\n", names.c_str(), o["observable_states"].get<int>(), n);
  }
  if (r.contains("lqr")) {
    const json& l = r["lqr"];
    std::printf("\nLQR, Riccati residual %.1e\n  gain K (u = -K x):\n", l["residual"].get<double>());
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
    std::printf("\nKalman observer from %s, Riccati residual %.1e\n  observer eigenvalues (A - L C), 1/s:\n",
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
      p.title = std::string(closed ? "LQR closed loop: " : "open loop: ") + s["outputs"][k].get<std::string>();
      p.series.push_back({t, s[which][k].get<std::vector<double>>(), closed ? "LQR" : "", closed ? 3 : 0});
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

void add_servo_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "servo",
      "evaluate a servo joint (traction-drive parameters or a state-space model, SPEC.json per\n"
      "CONTRACT.md): eigenvalues, controllability, observability per output subset, LQR, the\n"
      "Kalman observer and LQG with \"kalman\", step responses (docs/servo.md has the keys)");
  struct Args {
    std::string spec, plot;
    bool json = false, remote = false;
    double timeout = 30;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("SPEC", a->spec, "servo spec JSON file")->required();
  sub->add_flag("--json", a->json, "one JSON document on stdout");
  sub->add_option("--plot", a->plot, "write step-response and eigenvalue PNGs into DIR");
  sub->add_flag("--remote", a->remote, "ask modalab-servod instead of analysing here");
  sub->add_option("--timeout", a->timeout, "seconds to wait for modalab-servod")->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      std::ifstream in(a->spec);
      if (!in) throw std::invalid_argument(a->spec + ": cannot read the servo spec");
      std::stringstream ss;
      ss << in.rdbuf();
      std::string result;
      if (a->remote) {
        Participant p({f.domain, f.partition, ""});
        RequestClient client(p, "servo", instance_id("modalab"));
        const auto ms = std::chrono::milliseconds(int64_t(a->timeout * 1000));
        if (!client.wait_for_service(ms))
          throw TimeoutError("no servo service answered within " + std::to_string(int(a->timeout)) + " s");
        msg::Reply r = client.call("analyse", ss.str(), ms);
        if (r.status() == msg::REPLY_BAD_REQUEST) throw std::invalid_argument(r.message());
        if (r.status() != msg::REPLY_OK) throw std::runtime_error("servo service: " + r.message());
        result = r.result_json();
      } else {
        result = analyse_servo_spec(ss.str(), a->spec);
      }
      const json report = json::parse(result);
      if (!a->plot.empty()) write_servo_plots(report, a->plot);
      if (a->json) std::cout << report.dump() << std::endl;
      else print_servo_report(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
