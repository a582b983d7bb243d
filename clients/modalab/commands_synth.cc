// modalab synth SPEC.json: component mode synthesis (journal note 1), in this process or by
// modalab-synthd (--remote). Both give the same `synth` JSON; the comparison table and the
// plots are rendered from it.
#include <spdlog/spdlog.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "clients/modalab/commands.h"
#include "core/io/text_file.h"
#include "core/synthesis/spec_synthesis.h"
#include "services/common/dds.h"
#include "services/common/plot.h"
#include "services/common/process.h"
#include "services/common/rpc.h"

namespace modalab::clients {
using nlohmann::json;
using namespace services;

namespace {
double num(const json& v) { return v.is_number() ? v.get<double>() : NAN; }
}  // namespace

void print_synth_report(const json& r) {
  const json& modes = r["modes"];
  std::printf("Synthesis: %zu modes from %zu modal coordinates\n", modes.size(),
              r.value("coordinates", size_t(0)));
  if (r.contains("components")) {
    std::printf("\nComponents and the polynomial orders of their joint-point fits:\n");
    for (const auto& c : r["components"]) {
      std::printf("  %-8s %-11s %2d elastic + %d rigid modes, %d measured DOFs\n",
                  c["name"].get<std::string>().c_str(), c["boundary"].get<std::string>().c_str(),
                  c["elastic_modes"].get<int>(), c["rigid_modes"].get<int>(),
                  c.value("measured_dofs", 0));
      for (const auto& f : c["fits"])
        std::printf(
            "           joint %-6s end %s: order %d (x^%d, y^%d); condition %.3g, worst residual "
            "%.2f %%\n"
            "             (%s)\n",
            f["joint"].get<std::string>().c_str(), f["end"].get<std::string>().c_str(),
            f["order"].get<int>(), f.value("degree_x", f["order"].get<int>()),
            f.value("degree_y", f["order"].get<int>()), f["condition_number"].get<double>(),
            100 * f["max_relative_residual"].get<double>(),
            f["order_reason"].get<std::string>().c_str());
      if (c.contains("residual_flexibility"))
        std::printf("           residual flexibility (%s): up to %.3g m/N, %.3g rad/(N·m)%s\n",
                    c["residual_flexibility"].value("source", std::string()).c_str(),
                    num(c["residual_flexibility"]["max_translation_m_per_n"]),
                    num(c["residual_flexibility"]["max_rotation_rad_per_nm"]),
                    r.value("residual_flexibility_applied", false) ? "" : " (not applied)");
    }
  }
  if (r.contains("identification")) {
    const json& id = r["identification"];
    std::printf(
        "\nJoint stiffness identified from the test (%s after %d iterations; cost %.4g -> %.4g; "
        "Jacobian condition %.3g):\n",
        id["converged"].get<bool>() ? "converged" : "NOT converged", id["iterations"].get<int>(),
        num(id["initial_cost"]), num(id["final_cost"]), num(id["jacobian_condition"]));
    std::printf("  %-28s %12s %12s %9s\n", "PARAMETER", "FACTOR", "1-SIGMA", "SIGMA %");
    for (const auto& p : id["parameters"])
      std::printf("  %-28s %12.5g %12.3g %9.2f\n", p["label"].get<std::string>().c_str(),
                  num(p["factor"]), num(p["factor_std"]), 100 * num(p["relative_std"]));
    for (const auto& j : id["joints"]) {
      std::printf("  joint %-6s", j["name"].get<std::string>().c_str());
      int changed = 0;
      for (auto it = j["identified"].begin(); it != j["identified"].end(); ++it)
        if (num(j["given"][it.key()]) != num(it.value())) {
          std::printf("  %s %.5g (given %.5g)", it.key().c_str(), num(it.value()),
                      num(j["given"][it.key()]));
          ++changed;
        }
      std::printf("%s\n", changed ? "" : "  unchanged");
    }
    // The worst frequency error over the paired test modes, before and after.
    auto worst_error = [](const json& rows) {
      double w = 0;
      for (const auto& c : rows)
        if (c["error_percent"].is_number())
          w = std::max(w, std::abs(c["error_percent"].get<double>()));
      return w;
    };
    if (r.contains("comparison"))
      std::printf(
          "  worst frequency error of the paired test modes: %.2f %% at the given joints, "
          "%.2f %% at the identified ones\n",
          worst_error(id["initial_comparison"]), worst_error(r["comparison"]));
    for (const auto& w : id["warnings"])
      std::printf("  warning: %s\n", w.get<std::string>().c_str());
    std::printf("  The comparison below is at the identified joints.\n");
  }
  if (r.contains("comparison")) {
    std::printf("\nSynthesis against the test %s (pairs by MAC):\n",
                r.value("test", std::string()).c_str());
    // With a residual flexibility applied the rows also say what it did (uncorrected_*).
    const bool corrected =
        !r["comparison"].empty() && r["comparison"][0].contains("uncorrected_error_percent");
    std::printf("  %4s  %-18s %12s %10s %9s %6s%s\n", "MODE", "NAME", "SYNTHESIS Hz", "TEST Hz",
                "ERROR %", "MAC", corrected ? "   WITHOUT RESIDUAL: Hz  ERROR %" : "");
    for (const auto& c : r["comparison"]) {
      const std::string name = c.value("name", std::string());
      std::string extra;
      if (corrected && !c["uncorrected_synthesis_hz"].is_null()) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "   %14.3f %+9.2f", num(c["uncorrected_synthesis_hz"]),
                      num(c["uncorrected_error_percent"]));
        extra = buf;
      }
      if (c["synthesis_hz"].is_null())
        std::printf("  %4d  %-18s %12s %10.3f %9s %6.3f  (no synthesized mode pairs)\n",
                    c["test_mode"].get<int>(), name.c_str(), "-", num(c["test_hz"]), "-",
                    num(c["mac"]));
      else
        std::printf("  %4d  %-18s %12.3f %10.3f %+9.2f %6.3f%s\n", c["test_mode"].get<int>(),
                    name.c_str(), num(c["synthesis_hz"]), num(c["test_hz"]),
                    num(c["error_percent"]), num(c["mac"]), extra.c_str());
    }
  } else {
    std::printf("\nSynthesized modes (the spec names no test):\n  %4s %12s\n", "MODE", "Hz");
    for (size_t i = 0; i < modes.size(); ++i)
      std::printf("  %4zu %12.4f\n", i + 1, modes[i]["frequency_hz"].get<double>());
  }
  if (r.contains("fbs")) {
    const json& fb = r["fbs"];
    std::printf(
        "\nLM-FBS of the components' FRFs (from their modes): %d lines, %.3f to %.3f Hz, "
        "condition up to %.3g\n",
        fb.value("lines", 0), num(fb["band_hz"][0]), num(fb["band_hz"][1]),
        num(fb["max_condition"]));
    if (r.contains("comparison")) {
      std::printf("  %4s  %-18s %12s %10s %10s %9s\n", "MODE", "NAME", "SYNTHESIS Hz", "FBS Hz",
                  "TEST Hz", "FBS ERR %");
      for (const auto& c : r["comparison"]) {
        if (c["synthesis_hz"].is_null() || !c.contains("fbs_hz") || c["fbs_hz"].is_null()) continue;
        std::printf("  %4d  %-18s %12.3f %10.3f %10.3f %+9.2f\n", c["test_mode"].get<int>(),
                    c.value("name", std::string()).c_str(), num(c["synthesis_hz"]),
                    num(c["fbs_hz"]), num(c["test_hz"]),
                    100 * (num(c["fbs_hz"]) - num(c["test_hz"])) / num(c["test_hz"]));
      }
    } else {
      std::printf("  peaks (Hz):");
      for (const auto& p : fb["peaks_hz"]) std::printf(" %.4g", p.get<double>());
      std::printf("\n");
    }
  }
  if (r.contains("warnings") && !r["warnings"].empty()) {
    std::printf("\nWarnings:\n");
    for (const auto& w : r["warnings"]) std::printf("  - %s\n", w.get<std::string>().c_str());
  }
}

namespace {
// One panel per mode: the shape value against the coordinate along the geometry's longest
// extent, one line per component and row of nodes (nodes sharing the coordinate along the
// second-longest extent, to 1 mm), rows coloured alike across components.
std::vector<Panel> mode_panels(const json& r, const std::vector<int>& which,
                               const std::vector<std::string>& titles) {
  struct Node {
    std::string component;
    Eigen::Vector3d x;
  };
  std::map<std::pair<std::string, int>, Node> nodes;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (const auto& g : r["geometry"]) {
    const Eigen::Vector3d x(g["x"].get<double>(), g["y"].get<double>(), g["z"].get<double>());
    nodes[{g["component"].get<std::string>(), g["node"].get<int>()}] = {g["component"], x};
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
  if (nodes.empty()) return {};
  const Eigen::Vector3d ext = hi - lo;
  int along = 0, across = 1;
  for (int k = 0; k < 3; ++k)
    if (ext(k) > ext(along)) along = k;
  across = along == 0 ? 1 : 0;
  for (int k = 0; k < 3; ++k)
    if (k != along && ext(k) > ext(across)) across = k;
  const char* axis = "xyz";
  std::map<long, int> row_color;  // row coordinate (mm) → colour
  for (const auto& [key, n] : nodes) row_color.emplace(std::lround(n.x(across) * 1000), 0);
  int next = 0;
  for (auto& [mm, c] : row_color) c = next++;
  const bool rows = row_color.size() <= 10;  // else one marker series per component
  std::vector<Panel> panels;
  for (size_t p = 0; p < which.size(); ++p) {
    const json& shape = r["modes"][which[p]]["shape"];
    // (component, row) → points (along, value)
    std::map<std::pair<std::string, long>, std::vector<std::pair<double, double>>> lines;
    for (const auto& s : shape) {
      const auto it = nodes.find({s["component"].get<std::string>(), s["node"].get<int>()});
      if (it == nodes.end()) continue;
      const long row = rows ? std::lround(it->second.x(across) * 1000) : 0;
      lines[{it->second.component, row}].push_back(
          {it->second.x(along), (s["direction"].get<int>() < 0 ? -1 : 1) * s["re"].get<double>()});
    }
    Panel panel;
    panel.title = titles[p];
    panel.ylabel = "shape";
    std::map<long, bool> labelled;
    for (auto& [key, pts] : lines) {
      std::sort(pts.begin(), pts.end());
      Series s;
      for (const auto& [x, y] : pts) {
        s.x.push_back(x);
        s.y.push_back(y);
      }
      if (rows) {
        s.color = row_color[key.second];
        if (!labelled[key.second]) {
          char lb[48];
          std::snprintf(lb, sizeof lb, "%c = %.3f m", axis[across], key.second / 1000.0);
          s.label = lb;
        }
        labelled[key.second] = true;
      } else {
        s.markers = true;
        s.label = key.first;
      }
      panel.series.push_back(s);
    }
    panels.push_back(panel);
  }
  if (!panels.empty())
    panels.back().xlabel = std::string(1, axis[along]) +
                           " of the measured node, m (each line a row of nodes "
                           "at equal " +
                           axis[across] + ", per component)";
  return panels;
}

// Mode shapes on the geometry: the trace lines (UFF 82) of every component, undeformed in
// grey and deformed in the component's colour, in an oblique view (the largest extent to
// the right, the smallest up, the middle one receding at 30°), one panel per mode. The
// deformation is the real part of the shape along each measured axis, scaled so that the
// largest displacement is 12 % of the structure's extent; trace nodes without a measured
// DOF stay where they are.
std::vector<Panel> trace_line_panels(const json& r, const std::vector<int>& which,
                                     const std::vector<std::string>& titles) {
  if (!r.contains("trace_lines") || r["trace_lines"].empty()) return {};
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (const auto& t : r["trace_lines"])
    for (const auto& pt : t["points"]) {
      const Eigen::Vector3d x(pt["x"].get<double>(), pt["y"].get<double>(), pt["z"].get<double>());
      lo = lo.cwiseMin(x);
      hi = hi.cwiseMax(x);
    }
  const Eigen::Vector3d ext = hi - lo;
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3, [&](int a, int b) { return ext(a) > ext(b); });
  const int right = order[0], depth = order[1], up = order[2];
  const double c30 = 0.5 * std::cos(std::numbers::pi / 6),
               s30 = 0.5 * std::sin(std::numbers::pi / 6);
  auto project = [&](const Eigen::Vector3d& x) {
    return std::pair<double, double>{x(right) + c30 * x(depth), x(up) + s30 * x(depth)};
  };
  std::map<std::string, int> colour;
  for (const auto& t : r["trace_lines"]) colour.emplace(t["component"].get<std::string>(), 0);
  int next = 0;
  for (auto& [name, c] : colour) c = next++ % 7;  // palette 7 is the grey
  const double extent = std::max(ext.maxCoeff(), 1e-9);
  std::vector<Panel> panels;
  for (size_t p = 0; p < which.size(); ++p) {
    // (component, node) -> displacement vector of this mode
    std::map<std::pair<std::string, int>, Eigen::Vector3d> disp;
    double largest = 0;
    for (const auto& d : r["modes"][which[p]]["shape"]) {
      const int dir = d["direction"].get<int>();
      const int axis = std::abs(dir) - 1;
      if (axis < 0 || axis > 2) continue;  // rotations are not drawn
      auto& v = disp.try_emplace({d["component"].get<std::string>(), d["node"].get<int>()},
                                 Eigen::Vector3d::Zero())
                    .first->second;
      v(axis) += (dir < 0 ? -1 : 1) * d["re"].get<double>();
      largest = std::max(largest, v.norm());
    }
    const double scale = largest > 0 ? 0.12 * extent / largest : 0;
    Panel panel;
    panel.title = titles[p];
    std::map<std::string, bool> labelled;
    for (const auto& t : r["trace_lines"]) {
      const std::string comp = t["component"].get<std::string>();
      Series rest, moved;
      rest.color = 7;
      moved.color = colour[comp];
      for (const auto& pt : t["points"]) {
        const Eigen::Vector3d x(pt["x"].get<double>(), pt["y"].get<double>(),
                                pt["z"].get<double>());
        const auto it = disp.find({comp, pt["node"].get<int>()});
        const Eigen::Vector3d u =
            it == disp.end() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(scale * it->second);
        const auto [x0, y0] = project(x);
        const auto [x1, y1] = project(x + u);
        rest.x.push_back(x0);
        rest.y.push_back(y0);
        moved.x.push_back(x1);
        moved.y.push_back(y1);
      }
      if (!labelled[comp]) moved.label = comp;
      labelled[comp] = true;
      panel.series.push_back(std::move(rest));
      panel.series.push_back(std::move(moved));
    }
    panels.push_back(std::move(panel));
  }
  const char* axis = "xyz";
  if (!panels.empty())
    panels.back().xlabel = std::string(1, axis[right]) + " (m), " + axis[depth] +
                           " receding at 30 deg; grey: undeformed trace lines (UFF 82)";
  return panels;
}
}  // namespace

void write_synth_plots(const json& r, const std::string& dir) {
  std::filesystem::create_directories(dir);
  // The comparison table as a picture: frequencies, error and MAC per test mode.
  std::vector<Panel> panels;
  if (r.contains("comparison")) {
    Series test{{}, {}, "test", 0, true, Marker::kCircle},
        synth{{}, {}, "synthesis", 3, true, Marker::kCross};
    Series err{{}, {}, "error %", 3, true, Marker::kSquare},
        mac{{}, {}, "MAC", 2, true, Marker::kSquare};
    for (const auto& c : r["comparison"]) {
      const double m = c["test_mode"].get<int>();
      test.x.push_back(m);
      test.y.push_back(num(c["test_hz"]));
      synth.x.push_back(m);
      synth.y.push_back(num(c["synthesis_hz"]));
      err.x.push_back(m);
      err.y.push_back(num(c["error_percent"]));
      mac.x.push_back(m);
      mac.y.push_back(num(c["mac"]));
    }
    Panel f{"natural frequency per test mode: synthesis vs test", "", "Hz", {test, synth}};
    f.log_y = true;
    Panel e{"frequency error of the synthesis, 100 (synthesis - test) / test", "", "%", {err}};
    Panel m{"MAC of each pair", "test mode", "MAC", {mac}};
    m.y_min = 0;
    m.y_max = 1.05;
    panels = {f, e, m};
  } else {
    Series s{{}, {}, "synthesis", 3, true, Marker::kCross};
    for (size_t i = 0; i < r["modes"].size(); ++i) {
      s.x.push_back(double(i + 1));
      s.y.push_back(r["modes"][i]["frequency_hz"].get<double>());
    }
    Panel f{"synthesized natural frequencies (no test named in the spec)", "mode", "Hz", {s}};
    f.log_y = true;
    panels = {f};
  }
  FigureOptions fo;
  fo.title = "component mode synthesis";
  write_png(dir + "/synth-comparison.png", panels, fo);

  if (r.contains("mac_matrix") && !r["mac_matrix"]["values"].empty()) {
    const json& mm = r["mac_matrix"];
    std::vector<std::string> rows, cols;
    char buf[64];
    for (size_t i = 0; i < mm["test_hz"].size(); ++i) {
      std::snprintf(buf, sizeof buf, "T%zu %.2f", i + 1, mm["test_hz"][i].get<double>());
      rows.push_back(buf);
    }
    for (size_t k = 0; k < mm["synthesis_hz"].size(); ++k) {
      std::snprintf(buf, sizeof buf, "S%zu %.2f", k + 1, mm["synthesis_hz"][k].get<double>());
      cols.push_back(buf);
    }
    write_matrix_png(dir + "/synth-mac.png", mm["values"].get<std::vector<std::vector<double>>>(),
                     rows, cols, "MAC: test modes vs synthesized modes (Hz)", "test", "synthesis");
  }

  // Mode shapes: the paired modes in test order, else the first eight.
  std::vector<int> which;
  std::vector<std::string> titles;
  char buf[256];
  if (r.contains("comparison")) {
    for (const auto& c : r["comparison"]) {
      if (c["synthesis_mode"].is_null()) continue;
      const int k = c["synthesis_mode"].get<int>() - 1;
      which.push_back(k);
      std::snprintf(buf, sizeof buf, "synthesis mode %d, %.3f Hz: test %s %.3f Hz, MAC %.3f", k + 1,
                    num(c["synthesis_hz"]), c.value("name", std::string()).c_str(),
                    num(c["test_hz"]), num(c["mac"]));
      titles.push_back(buf);
    }
  } else {
    for (int k = 0; k < std::min<int>(8, int(r["modes"].size())); ++k) {
      which.push_back(k);
      std::snprintf(buf, sizeof buf, "synthesis mode %d, %.3f Hz", k + 1,
                    r["modes"][k]["frequency_hz"].get<double>());
      titles.push_back(buf);
    }
  }
  if (r.contains("geometry")) {
    auto figure = [&](const std::vector<Panel>& panels, const char* file, const char* title,
                      int height) {
      if (panels.empty()) return;
      FigureOptions o;
      o.title = title;
      o.panel_height = height;
      write_png(dir + "/" + file, panels, o);
    };
    figure(mode_panels(r, which, titles), "synth-modes.png",
           "synthesized mode shapes at the measured nodes (M-normalised, measured axis)", 180);
    figure(trace_line_panels(r, which, titles), "synth-geometry.png",
           "synthesized mode shapes on the geometry's trace lines (oblique view, exaggerated)",
           260);
  }
}

void add_synth_command(CLI::App& app, CommonFlags& f, std::function<int()>& fn, CLI::App*& sub) {
  sub = app.add_subcommand(
      "synth",
      "component mode synthesis (journal note 1): a structure's modes from its components'\n"
      "measured modes and joint elements (SPEC.json per CONTRACT.md), compared with a test.\n"
      "The spec may also carry, per component, \"residual_flexibility\" (the truncated modes'\n"
      "compliance at the joints) and, at the top, \"identify\": [{\"joints\": [\"J1\", \"J2\"],\n"
      "\"quantity\": \"EIy\"}] to fit joint stiffness factors to the test first, with their\n"
      "1-sigma (docs/formats.md). Try it: modalab demo --out DIR, then\n"
      "  modalab synth DIR/paddle/spec_ab_identify.json --plot DIR/plots");
  struct Args {
    std::string spec, plot;
    bool json = false, remote = false, fbs = false;
    double timeout = 60;
  };
  auto a = std::make_shared<Args>();
  sub->add_option("SPEC", a->spec,
                  "synthesis spec JSON file (its UFF file names relative to its folder)")
      ->required();
  sub->add_flag("--json", a->json, "one JSON document on stdout");
  sub->add_option("--plot", a->plot,
                  "write synth-comparison.png, synth-mac.png, synth-modes.png and (with trace "
                  "lines) synth-geometry.png into DIR");
  sub->add_flag("--remote", a->remote, "ask modalab-synthd instead of synthesizing here");
  sub->add_flag("--fbs", a->fbs,
                "also couple the components' FRFs (synthesised from their modes) by LM-FBS and "
                "compare the peaks (docs/synthesis.md)");
  sub->add_option("--timeout", a->timeout, "seconds of silence from modalab-synthd")
      ->capture_default_str();
  fn = [&f, a] {
    return guarded([&] {
      const std::string spec_text = core::io::read_text_file(a->spec, "the synthesis spec");
      // Relative file names in the spec are relative to its folder, absolute for the service.
      const std::filesystem::path base =
          std::filesystem::absolute(std::filesystem::path(a->spec)).parent_path();
      json report;
      if (a->remote) {
        const json spec = json::parse(spec_text, nullptr, false);
        if (spec.is_discarded() || !spec.is_object())
          throw std::invalid_argument(a->spec + ": the spec is not a JSON object");
        const json body{
            {"spec", spec}, {"base_dir", base.string()}, {"where", a->spec}, {"fbs", a->fbs}};
        report = json::parse(call_service(f, "synth", "synthesis service (modalab-synthd)", "synth",
                                          body.dump(), a->timeout, !a->json));
      } else {
        core::synthesis::SpecSynthesisOptions options;
        options.fbs = a->fbs;
        report = core::synthesis::spec_synthesis_json(core::synthesis::synthesize_spec_text(
            spec_text, base, a->spec, options, [&](float fr, const std::string& s) {
              if (!a->json) spdlog::info("{:3.0f} % {}", 100 * fr, s);
            }));
      }
      if (!a->plot.empty()) write_synth_plots(report, a->plot);
      if (a->json)
        std::cout << report.dump() << std::endl;
      else
        print_synth_report(report);
      return int(kExitOk);
    });
  };
}

}  // namespace modalab::clients
