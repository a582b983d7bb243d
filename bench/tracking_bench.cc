// Point tracking speed and accuracy: point-frames per second of each method on 21 × 21
// subsets, one thread, on a rendered speckle recording of a vibrating beam (exact sub-pixel
// motion, 12-bit, noisy), with the RMS error against the motion the renderer applied.
// --peer-dir DIR also writes the recording as a Photron .cih + 16-bit .mraw and the points
// (points.csv: row, column per line) so bench/peers/tracking_side_by_side.sh runs pyIDI's
// Lucas-Kanade on the same file (docs/camera.md).
//
//   bench_tracking [--points 64] [--frames 2000] [--subset 21] [--peer-dir DIR]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "core/video/tracking.h"
#include "tests/unit/core/video_test_util.h"

using namespace modalab::core;
namespace t = modalab::test;

int main(int argc, char** argv) {
  int points_wanted = 64, frames = 2000, subset = 21;
  std::string peer_dir;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--points")
      points_wanted = std::stoi(value());
    else if (a == "--frames")
      frames = std::stoi(value());
    else if (a == "--subset")
      subset = std::stoi(value());
    else if (a == "--peer-dir")
      peer_dir = value();
    else {
      std::fprintf(
          stderr,
          "usage: bench_tracking [--points N] [--frames N] [--subset PX] [--peer-dir DIR]\n");
      return 2;
    }
  }
  // A beam across a 2000 fps frame: 16 points per row, as many rows as needed, 24 px apart.
  const int per_row = 16, rows = (points_wanted + per_row - 1) / per_row;
  const int width = per_row * 24 + 40, height = rows * 24 + 40;
  const double fs = 2000, f1 = 37, amplitude = 0.6;
  std::vector<video::ImagePoint> points;
  for (int k = 0; k < points_wanted; ++k)
    points.push_back({32.0 + 24 * (k % per_row), 32.0 + 24 * (k / per_row)});
  auto shape = [&](double x) { return std::sin(std::numbers::pi * x / width); };
  auto motion = [&](int k, double x, double& dx, double& dy) {
    const double q = amplitude * std::sin(2 * std::numbers::pi * f1 * k / fs);
    dx = 0.1 * q;
    dy = q * shape(x);
  };

  std::printf("rendering %d frames of %d x %d (speckles, 12-bit, noise 8 counts RMS) ...\n",
              frames + 1, width, height);
  const auto t0 = std::chrono::steady_clock::now();
  const auto image = t::speckle_image(width, height, 0.05, 1);
  std::mt19937 rng(2);
  std::vector<io::Frame> recording;
  recording.reserve(frames + 1);
  for (int k = 0; k <= frames; ++k)
    recording.push_back(t::render(
        image, [&](double x, double y, double& dx, double& dy) { motion(k, x, dx, dy); }, 8, 12,
        rng));
  std::printf("  %.1f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());

  if (!peer_dir.empty()) {
    std::filesystem::create_directories(peer_dir);
    std::vector<std::vector<std::uint16_t>> raw;
    for (const auto& f : recording) {
      std::vector<std::uint16_t> v(f.pixels.size());
      for (std::size_t i = 0; i < v.size(); ++i) v[i] = static_cast<std::uint16_t>(f.pixels[i]);
      raw.push_back(std::move(v));
    }
    t::write_file(peer_dir + "/recording.mraw", t::pack_mraw(raw, 16));
    t::write_file(peer_dir + "/recording.cih",
                  t::cih_text(width, height, frames + 1, 16, fs, 1, 12, "Lower"));
    std::ofstream csv(peer_dir + "/points.csv");
    for (const auto& p : points) csv << p.y << "," << p.x << "\n";
    std::ofstream truth(peer_dir + "/truth.csv");  // frame, then dy, dx of every point
    truth.precision(9);
    for (int k = 0; k <= frames; ++k) {
      truth << k;
      for (const auto& p : points) {
        double dx, dy;
        motion(k, std::round(p.x), dx, dy);
        truth << "," << dy << "," << dx;
      }
      truth << "\n";
    }
    std::ofstream(peer_dir + "/subset.txt") << subset << "\n";
    std::printf("peer files in %s (recording.cih/.mraw, points.csv, truth.csv)\n",
                peer_dir.c_str());
  }

  std::printf("\n%-4s %7s %7s %12s %14s %10s %10s\n", "meth", "points", "frames", "seconds",
              "point-frames/s", "RMS px", "iter/pt");
  for (video::TrackingMethod m :
       {video::TrackingMethod::kLucasKanade, video::TrackingMethod::kSimplifiedOpticalFlow,
        video::TrackingMethod::kTemplateMatching}) {
    video::TrackingOptions o;
    o.method = m;
    o.subset_px = subset;
    video::PointTracker tracker(recording[0], points, o);
    std::vector<video::PointResult> r;
    double sum = 0;
    long n = 0, lost = 0;
    for (int k = 1; k <= frames; ++k) {
      tracker.track(recording[k], r);
      for (std::size_t i = 0; i < r.size(); ++i) {
        if (r[i].lost) {
          ++lost;
          continue;
        }
        double dx, dy;
        motion(k, std::round(points[i].x), dx, dy);  // each subset moves with its centre's motion
        sum += (r[i].dx - dx) * (r[i].dx - dx) + (r[i].dy - dy) * (r[i].dy - dy);
        n += 2;
      }
    }
    const auto& s = tracker.summary();
    std::printf("%-4s %7zu %7d %12.3f %14.0f %10.4f %10.2f%s\n", video::to_string(m), points.size(),
                frames, s.seconds, s.point_frames / s.seconds, std::sqrt(sum / std::max(1L, n)),
                s.mean_iterations, lost ? ("  lost " + std::to_string(lost)).c_str() : "");
  }
  const double goal = 64 * fs;
  std::printf(
      "\ngoal: 64 points of a 2000 fps recording in real time on one core = %.0f point-frames/s\n",
      goal);
  return 0;
}
