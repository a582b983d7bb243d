#include "clients/modalab/camera_plot.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <filesystem>
#include <map>
#include <regex>
#include <stdexcept>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/detail/format.h"
#include "core/io/recording.h"

namespace modalab::clients {

std::optional<CameraGeometry> camera_geometry(const core::data::RunSpec& run) {
  static const std::regex name(R"(^p(\d+)\+([XY]) @ ([-0-9.eE+]+),([-0-9.eE+]+)$)");
  std::map<int, std::pair<double, double>> by_node;
  for (const auto& c : run.channels) {
    std::smatch m;
    if (!std::regex_match(c.name, m, name)) return std::nullopt;
    by_node[std::stoi(m[1])] = {std::stod(m[3]), std::stod(m[4])};
  }
  if (by_node.empty()) return std::nullopt;
  CameraGeometry g;
  for (const auto& [node, xy] : by_node) g.points.push_back(xy);
  static const std::regex described(R"(^camera recording (.*) \([a-z-]+, \d+ x \d+ px, .* fps, frames (\d+)\.\.)");
  std::smatch m;
  if (std::regex_search(run.description, m, described)) {
    g.recording = m[1];
    g.first_frame = std::stoll(m[2]);
  }
  return g;
}

namespace {

// The reference frame as an 8-bit gray picture, or a grey canvas around the points.
cv::Mat reference_picture(const CameraGeometry& g) {
  if (!g.recording.empty() && std::filesystem::exists(g.recording)) {
    try {
      auto source = core::io::open_recording(g.recording);
      if (g.first_frame > 0) source->seek(g.first_frame);
      core::io::Frame f;
      if (source->next(f)) {
        cv::Mat m(f.height, f.width, CV_32F, f.pixels.data()), out;
        cv::normalize(m, out, 0, 255, cv::NORM_MINMAX);
        out.convertTo(out, CV_8U);
        return out.clone();
      }
    } catch (const std::exception& e) {
      spdlog::warn("{}: cannot read the reference frame ({}); drawing on a blank picture", g.recording, e.what());
    }
  } else if (!g.recording.empty()) {
    spdlog::info("{} is not on this machine: drawing the shapes on a blank picture", g.recording);
  }
  double w = 0, h = 0;
  for (const auto& [x, y] : g.points) {
    w = std::max(w, x + 40);
    h = std::max(h, y + 40);
  }
  return cv::Mat(static_cast<int>(h), static_cast<int>(w), CV_8U, cv::Scalar(128));
}

}  // namespace

std::vector<std::string> write_camera_mode_plots(const nlohmann::json& report, const CameraGeometry& g,
                                                 const std::string& dir, const std::string& prefix) {
  std::filesystem::create_directories(dir);
  const cv::Mat gray = reference_picture(g);
  // Scale small frames up so the picture is at least 900 px wide.
  const int scale = std::max(1, static_cast<int>(std::ceil(900.0 / gray.cols)));
  cv::Mat base;
  cv::resize(gray, base, {}, scale, scale, cv::INTER_NEAREST);
  cv::cvtColor(base, base, cv::COLOR_GRAY2BGR);
  const int title = 46;
  std::vector<std::string> files;
  int k = 0;
  for (const auto& mode : report["modes"]) {
    ++k;
    // The shape per point: x from direction 1, y from direction 2 (node = point index).
    std::vector<std::complex<double>> sx(g.points.size()), sy(g.points.size());
    std::complex<double> largest = 0;
    for (const auto& s : mode["shape"]) {
      const int node = s["node"].get<int>(), direction = std::abs(s["direction"].get<int>());
      if (node < 1 || node > static_cast<int>(g.points.size()) || (direction != 1 && direction != 2)) continue;
      const std::complex<double> v(s["re"].get<double>(), s["im"].get<double>());
      (direction == 1 ? sx : sy)[node - 1] = s["direction"].get<int>() < 0 ? -v : v;
      if (std::abs(v) > std::abs(largest)) largest = v;
    }
    if (std::abs(largest) == 0) continue;
    const std::complex<double> turn = std::conj(largest) / std::abs(largest);
    // Magnified so the largest displacement is 12 % of the picture's smaller side.
    const double magnify = 0.12 * std::min(base.cols, base.rows) / std::abs(largest);
    cv::Mat picture(base.rows + title, base.cols, CV_8UC3, cv::Scalar(255, 255, 255));
    base.copyTo(picture(cv::Rect(0, title, base.cols, base.rows)));
    std::vector<cv::Point> rest, moved;
    for (std::size_t i = 0; i < g.points.size(); ++i) {
      const double x = (g.points[i].first + 0.5) * scale, y = (g.points[i].second + 0.5) * scale + title;
      const double dx = (sx[i] * turn).real() * magnify, dy = (sy[i] * turn).real() * magnify;
      rest.emplace_back(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
      moved.emplace_back(static_cast<int>(std::lround(x + dx)), static_cast<int>(std::lround(y + dy)));
    }
    cv::polylines(picture, rest, false, cv::Scalar(60, 180, 60), 1, cv::LINE_AA);
    cv::polylines(picture, moved, false, cv::Scalar(30, 30, 220), 2, cv::LINE_AA);
    for (std::size_t i = 0; i < rest.size(); ++i) {
      cv::circle(picture, rest[i], 4, cv::Scalar(60, 180, 60), cv::FILLED, cv::LINE_AA);
      if (cv::norm(moved[i] - rest[i]) > 3)
        cv::arrowedLine(picture, rest[i], moved[i], cv::Scalar(30, 30, 220), 1, cv::LINE_AA, 0, 0.2);
    }
    const std::string text = "mode " + std::to_string(k) + ": " +
                             core::detail::number(mode["frequency_hz"].get<double>(), 5) + " Hz, damping " +
                             core::detail::number(100 * mode["damping_ratio"].get<double>(), 3) +
                             " %   (red: the shape, magnified; green: at rest)";
    cv::putText(picture, text, {10, 30}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    const std::string file = (std::filesystem::path(dir) / (prefix + "camera-mode-" + std::to_string(k) + ".png")).string();
    if (!cv::imwrite(file, picture)) throw std::runtime_error(file + ": cannot write the picture");
    files.push_back(file);
  }
  return files;
}

}  // namespace modalab::clients
