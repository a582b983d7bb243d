#include "clients/acquire/video_source.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "core/data/run.h"
#include "core/detail/format.h"
#include "core/io/recording.h"
#include "core/video/tracking.h"

namespace modalab::clients {
namespace {

using core::detail::number;

std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, sep)) out.push_back(item);
  return out;
}

std::vector<double> numbers(const std::string& option, const std::string& text, std::size_t count) {
  const auto parts = split(text, ',');
  if (parts.size() != count)
    throw std::invalid_argument(option + " '" + text + "': needs " + std::to_string(count) +
                                " comma-separated numbers");
  std::vector<double> out;
  for (const auto& p : parts) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(p, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || p.find_first_not_of(" \t", used) != std::string::npos || !std::isfinite(v))
      throw std::invalid_argument(option + " '" + text + "': '" + p + "' is not a number");
    out.push_back(v);
  }
  return out;
}

class TrackedRecording : public VideoSource {
 public:
  TrackedRecording(std::unique_ptr<core::io::FrameSource> recording, core::io::Frame reference,
                   std::vector<core::video::ImagePoint> points,
                   core::video::TrackingOptions options, core::data::RunSpec spec,
                   std::uint64_t frames, double scale)
      : recording_(std::move(recording)),
        reference_(std::move(reference)),
        tracker_(reference_, points, options),
        spec_(std::move(spec)),
        total_(frames),
        scale_(scale) {
    for (const auto& p : points) reports_.push_back({p.x, p.y, 0, -1, 1});
    held_.assign(2 * points.size(), 0.0f);
  }
  const core::data::RunSpec& spec() const override { return spec_; }
  std::uint64_t total_samples() const override { return total_; }
  const std::vector<PointReport>& reports() const override { return reports_; }
  double tracking_seconds() const override { return tracker_.summary().seconds; }
  std::string method() const override { return core::video::to_string(tracker_.options().method); }

  void next(std::uint32_t n, std::vector<float>& out) override {
    const std::size_t channels = held_.size();
    out.resize(channels * n);
    for (std::uint32_t i = 0; i < n; ++i, ++produced_) {
      if (produced_ == 0) {  // the reference frame itself: no displacement
        for (std::size_t c = 0; c < channels; ++c) out[c * n + i] = 0;
        continue;
      }
      if (!recording_->next(frame_))
        throw std::runtime_error(recording_->info().source + ": the recording ended after " +
                                 std::to_string(produced_) + " of " + std::to_string(total_) +
                                 " frames");
      tracker_.track(frame_, results_);
      for (std::size_t k = 0; k < results_.size(); ++k) {
        const auto& r = results_[k];
        PointReport& report = reports_[k];
        report.min_quality = std::min(report.min_quality, r.quality);
        if (r.lost) {
          if (report.lost_frames++ == 0) {
            report.first_lost = frame_.index;
            spdlog::warn(
                "point {} ({}, {}) lost in frame {}: {}{}; its samples hold the last tracked "
                "displacement while it is lost",
                k + 1, number(report.x), number(report.y), frame_.index,
                core::video::to_string(r.why),
                r.why == core::video::LostReason::kLowQuality ? " (" + number(r.quality, 3) + ")"
                                                              : "");
          }
        } else {
          held_[2 * k] = static_cast<float>(r.dx * scale_);
          held_[2 * k + 1] = static_cast<float>(r.dy * scale_);
        }
      }
      for (std::size_t c = 0; c < channels; ++c) out[c * n + i] = held_[c];
    }
  }

 private:
  std::unique_ptr<core::io::FrameSource> recording_;
  core::io::Frame reference_, frame_;
  core::video::PointTracker tracker_;
  core::data::RunSpec spec_;
  std::uint64_t total_ = 0, produced_ = 0;
  double scale_ = 1;
  std::vector<core::video::PointResult> results_;
  std::vector<PointReport> reports_;
  std::vector<float> held_;
};

}  // namespace

std::unique_ptr<VideoSource> open_video_source(const VideoRequest& r) {
  const int given = !r.points.empty() + !r.grid.empty() + !r.features.empty();
  if (given != 1)
    throw std::invalid_argument("give exactly one of --points, --grid and --features");
  if ((r.device >= 0) == !r.source.empty())
    throw std::invalid_argument("give a recording (SOURCE) or --device N, not both or neither");
  if (r.scale_mm_per_px < 0 || !std::isfinite(r.scale_mm_per_px))
    throw std::invalid_argument("--scale " + number(r.scale_mm_per_px) +
                                ": must be a positive mm per pixel");
  if (!r.test_kind.empty()) core::data::validate_test_kind(r.test_kind, "--test-kind");
  core::video::TrackingOptions options;
  options.method = core::video::tracking_method_from_string(r.method);
  options.subset_px = r.subset_px;
  options.validate();

  core::io::RecordingOptions ro;
  ro.fps = r.fps;
  auto recording =
      r.device >= 0 ? core::io::open_camera(r.device, ro) : core::io::open_recording(r.source, ro);
  const core::io::RecordingInfo& info = recording->info();
  for (const auto& note : info.notes) spdlog::info("{}: {}", info.source, note);

  std::int64_t first = 0, last = info.frame_count - 1;
  if (!r.frames.empty()) {
    const auto colon = r.frames.find(':');
    const auto bounds =
        colon == std::string::npos
            ? std::vector<double>{}
            : numbers("--frames", r.frames.substr(0, colon) + "," + r.frames.substr(colon + 1), 2);
    if (bounds.size() != 2 || bounds[0] < 0 || bounds[1] < bounds[0] + 1 ||
        bounds[0] != std::floor(bounds[0]) || bounds[1] != std::floor(bounds[1]))
      throw std::invalid_argument("--frames '" + r.frames +
                                  "': needs FIRST:LAST, whole frame numbers, LAST > FIRST");
    first = static_cast<std::int64_t>(bounds[0]);
    last = static_cast<std::int64_t>(bounds[1]);
    if (info.frame_count >= 0 && last >= info.frame_count)
      throw std::invalid_argument("--frames '" + r.frames + "': " + info.source +
                                  " has frames 0.." + std::to_string(info.frame_count - 1));
  } else if (info.frame_count < 0) {
    throw std::invalid_argument(
        info.source + ": a live camera needs --frames 0:LAST (how many frames to record)");
  }
  if (last < first + 1)
    throw std::invalid_argument(info.source + ": fewer than two frames to track");
  if (first > 0) recording->seek(first);
  core::io::Frame reference;
  if (!recording->next(reference))
    throw std::invalid_argument(info.source + ": no frame " + std::to_string(first));

  std::vector<core::video::ImagePoint> points;
  if (!r.points.empty()) {
    for (const auto& item : split(r.points, ';')) {
      if (item.find_first_not_of(" \t") == std::string::npos) continue;
      const auto xy = numbers("--points", item, 2);
      points.push_back({xy[0], xy[1]});
    }
    if (points.empty()) throw std::invalid_argument("--points '" + r.points + "': no point");
  } else if (!r.grid.empty()) {
    const auto g = numbers("--grid", r.grid, 5);
    points = core::video::grid_points({g[0], g[1], g[2], g[3]}, g[4], info.width, info.height,
                                      r.subset_px);
  } else {
    const auto f = numbers("--features", r.features, 5);
    if (f[4] < 1 || f[4] != std::floor(f[4]))
      throw std::invalid_argument("--features '" + r.features +
                                  "': N must be a whole number of points");
    points = core::video::good_features(reference, {f[0], f[1], f[2], f[3]}, static_cast<int>(f[4]),
                                        r.subset_px);
  }
  if (points.size() > 4096)
    throw std::invalid_argument(std::to_string(points.size()) +
                                " points: at most 4096 (8192 channels) per run");

  const double scale = r.scale_mm_per_px > 0 ? r.scale_mm_per_px
                       : info.mm_per_px > 0  ? info.mm_per_px
                                             : 1.0;
  const std::string unit = r.scale_mm_per_px > 0 || info.mm_per_px > 0 ? "mm" : "px";
  core::data::RunSpec spec;
  spec.rig = "camera" + (info.camera.empty() ? std::string() : " " + info.camera);
  spec.test_kind = r.test_kind.empty() ? "ambient" : r.test_kind;
  std::ostringstream description;
  description << "camera recording " << info.source << " (" << core::io::to_string(info.format)
              << ", " << info.width << " x " << info.height << " px, " << number(info.frame_rate_hz)
              << " fps, frames " << first << ".." << last << "), "
              << core::video::to_string(options.method) << " tracking, " << options.subset_px
              << " px subsets, " << points.size() << " points, "
              << (unit == "mm" ? number(scale) + " mm/px" : std::string("pixels"));
  spec.description = description.str();
  for (std::size_t k = 0; k < points.size(); ++k)
    for (int axis = 1; axis <= 2; ++axis) {
      core::data::ChannelSpec c;
      c.index = static_cast<std::uint32_t>(spec.channels.size());
      // The point's reference position in the name: the run's geometry (docs/formats.md).
      c.name = "p" + std::to_string(k + 1) + (axis == 1 ? "+X" : "+Y") + " @ " +
               number(points[k].x) + "," + number(points[k].y);
      c.kind = core::data::ChannelKind::kDisplacement;
      c.node = static_cast<std::int32_t>(k + 1);
      c.direction = axis;
      c.unit = unit;
      c.sample_rate_hz = info.frame_rate_hz;
      spec.channels.push_back(c);
    }
  spdlog::info("{}: {} points tracked by {} on {} px subsets, frames {}..{} at {} fps", info.source,
               points.size(), core::video::to_string(options.method), options.subset_px, first,
               last, number(info.frame_rate_hz));
  return std::make_unique<TrackedRecording>(std::move(recording), std::move(reference),
                                            std::move(points), options, std::move(spec),
                                            static_cast<std::uint64_t>(last - first + 1), scale);
}

}  // namespace modalab::clients
