#include "clients/modalab/camera_plot.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <filesystem>
#include <map>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <regex>
#include <stdexcept>

#include "core/detail/format.h"
#include "core/io/recording.h"
#include "core/video/magnify.h"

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
  static const std::regex described(
      R"(^camera recording (.*) \([a-z-]+, \d+ x \d+ px, .* fps, frames (\d+)\.\.)");
  std::smatch m;
  if (std::regex_search(run.description, m, described)) {
    g.recording = m[1];
    g.first_frame = std::stoll(m[2]);
  }
  return g;
}

namespace {

// The reference frame (float), or a grey canvas around the points; `required`: throw
// instead of the canvas.
core::io::Frame reference_frame(const CameraGeometry& g, bool required = false) {
  if (!g.recording.empty() && std::filesystem::exists(g.recording)) {
    try {
      auto source = core::io::open_recording(g.recording);
      if (g.first_frame > 0) source->seek(g.first_frame);
      core::io::Frame f;
      if (source->next(f)) return f;
    } catch (const std::exception& e) {
      spdlog::warn("{}: cannot read the reference frame ({})", g.recording, e.what());
    }
  } else if (!g.recording.empty() && !required) {
    spdlog::info("{} is not on this machine: drawing the shapes on a blank picture", g.recording);
  }
  if (required)
    throw std::invalid_argument(
        "the run's recording " + (g.recording.empty() ? std::string("(not named)") : g.recording) +
        " cannot be read on this machine: the video needs its reference frame");
  double w = 0, h = 0;
  for (const auto& [x, y] : g.points) {
    w = std::max(w, x + 40);
    h = std::max(h, y + 40);
  }
  core::io::Frame f;
  f.width = static_cast<int>(w);
  f.height = static_cast<int>(h);
  f.pixels.assign(static_cast<std::size_t>(f.width) * f.height, 128.0f);
  return f;
}

// 8-bit gray of `f`, intensities mapped from [lo, hi].
cv::Mat to_gray8(const core::io::Frame& f, double lo, double hi) {
  cv::Mat m(f.height, f.width, CV_32F, const_cast<float*>(f.pixels.data())), out;
  m.convertTo(out, CV_8U, hi > lo ? 255.0 / (hi - lo) : 1.0,
              hi > lo ? -255.0 * lo / (hi - lo) : 0.0);
  return out;
}

}  // namespace

// The real displacement per point (x, y) of `mode`, rotated so its largest component is
// real; empty when the shape names none of the points.
static std::vector<std::pair<std::complex<double>, std::complex<double>>> point_shapes(
    const nlohmann::json& mode, std::size_t points) {
  std::vector<std::pair<std::complex<double>, std::complex<double>>> out(points);
  std::complex<double> largest = 0;
  for (const auto& s : mode["shape"]) {
    const int node = s["node"].get<int>(), direction = std::abs(s["direction"].get<int>());
    if (node < 1 || node > static_cast<int>(points) || (direction != 1 && direction != 2)) continue;
    std::complex<double> v(s["re"].get<double>(), s["im"].get<double>());
    if (s["direction"].get<int>() < 0) v = -v;
    (direction == 1 ? out[node - 1].first : out[node - 1].second) = v;
    if (std::abs(v) > std::abs(largest)) largest = v;
  }
  if (std::abs(largest) == 0) return {};
  const std::complex<double> turn = std::conj(largest) / std::abs(largest);
  for (auto& [x, y] : out) {
    x *= turn / std::abs(largest);
    y *= turn / std::abs(largest);
  }
  return out;
}

void write_mode_animation(const nlohmann::json& mode, const CameraGeometry& g, double magnify_px,
                          const std::string& file, const std::string& format) {
  if (!(magnify_px > 0) || !std::isfinite(magnify_px))
    throw std::invalid_argument("--magnify " + core::detail::number(magnify_px) +
                                ": must be a positive number of pixels");
  const auto shapes = point_shapes(mode, g.points.size());
  if (shapes.empty())
    throw std::invalid_argument("the mode's shape has no value at the run's points");
  const core::io::Frame reference = reference_frame(g, true);
  std::vector<core::video::ImagePoint> points;
  std::vector<std::array<std::complex<double>, 2>> shape;
  for (std::size_t k = 0; k < g.points.size(); ++k) {
    points.push_back({g.points[k].first, g.points[k].second});
    shape.push_back({magnify_px * shapes[k].first, magnify_px * shapes[k].second});
  }
  const core::video::ModeMagnifier magnifier(reference, points, shape);
  const auto [lo, hi] = std::minmax_element(reference.pixels.begin(), reference.pixels.end());
  // Small frames are scaled up (codecs and viewers handle tiny videos badly); even sizes.
  const int scale = std::max(1, static_cast<int>(std::ceil(640.0 / reference.width)));
  const cv::Size size((reference.width * scale) / 2 * 2, (reference.height * scale) / 2 * 2);
  constexpr int kPhases = 32;
  std::vector<cv::Mat> frames;
  for (int q = 0; q < kPhases; ++q) {
    cv::Mat big;
    cv::resize(to_gray8(magnifier.frame(2 * std::numbers::pi * q / kPhases), *lo, *hi), big, size,
               0, 0, cv::INTER_CUBIC);
    frames.push_back(big);
  }
  const std::filesystem::path out(file);
  if (!out.parent_path().empty()) std::filesystem::create_directories(out.parent_path());
  if (format == "mp4") {
    cv::VideoWriter writer(file, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 30.0,
                           size, false);
    if (!writer.isOpened())
      throw std::runtime_error(file + ": cannot write an MP4 (OpenCV/FFmpeg)");
    for (int loop = 0; loop < 4; ++loop)
      for (const auto& f : frames) writer.write(f);
  } else {
    for (int q = 0; q < kPhases; ++q) {
      char suffix[16];
      std::snprintf(suffix, sizeof suffix, "-%02d.png", q);
      const std::string name = (out.parent_path() / out.stem()).string() + suffix;
      if (!cv::imwrite(name, frames[static_cast<std::size_t>(q)]))
        throw std::runtime_error(name + ": cannot write the picture");
    }
  }
}

std::vector<std::string> write_camera_mode_plots(const nlohmann::json& report,
                                                 const CameraGeometry& g, const std::string& dir,
                                                 const std::string& prefix) {
  std::filesystem::create_directories(dir);
  const core::io::Frame reference = reference_frame(g);
  const auto [lo, hi] = std::minmax_element(reference.pixels.begin(), reference.pixels.end());
  const cv::Mat gray = to_gray8(reference, *lo, *hi);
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
    const auto shapes = point_shapes(mode, g.points.size());
    if (shapes.empty()) continue;
    // Magnified so the largest displacement is 12 % of the picture's smaller side.
    const double magnify = 0.12 * std::min(base.cols, base.rows);
    cv::Mat picture(base.rows + title, base.cols, CV_8UC3, cv::Scalar(255, 255, 255));
    base.copyTo(picture(cv::Rect(0, title, base.cols, base.rows)));
    std::vector<cv::Point> rest, moved;
    for (std::size_t i = 0; i < g.points.size(); ++i) {
      const double x = (g.points[i].first + 0.5) * scale,
                   y = (g.points[i].second + 0.5) * scale + title;
      const double dx = shapes[i].first.real() * magnify, dy = shapes[i].second.real() * magnify;
      rest.emplace_back(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
      moved.emplace_back(static_cast<int>(std::lround(x + dx)),
                         static_cast<int>(std::lround(y + dy)));
    }
    cv::polylines(picture, rest, false, cv::Scalar(60, 180, 60), 1, cv::LINE_AA);
    cv::polylines(picture, moved, false, cv::Scalar(30, 30, 220), 2, cv::LINE_AA);
    for (std::size_t i = 0; i < rest.size(); ++i) {
      cv::circle(picture, rest[i], 4, cv::Scalar(60, 180, 60), cv::FILLED, cv::LINE_AA);
      if (cv::norm(moved[i] - rest[i]) > 3)
        cv::arrowedLine(picture, rest[i], moved[i], cv::Scalar(30, 30, 220), 1, cv::LINE_AA, 0,
                        0.2);
    }
    const std::string text = "mode " + std::to_string(k) + ": " +
                             core::detail::number(mode["frequency_hz"].get<double>(), 5) +
                             " Hz, damping " +
                             core::detail::number(100 * mode["damping_ratio"].get<double>(), 3) +
                             " %   (red: the shape, magnified; green: at rest)";
    cv::putText(picture, text, {10, 30}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    const std::string file =
        (std::filesystem::path(dir) / (prefix + "camera-mode-" + std::to_string(k) + ".png"))
            .string();
    if (!cv::imwrite(file, picture)) throw std::runtime_error(file + ": cannot write the picture");
    files.push_back(file);
  }
  return files;
}

}  // namespace modalab::clients
