// Displacements of points in a camera recording, relative to the first (reference) frame:
// the measurement a high-speed camera gives instead of accelerometers.
//
// Units: pixels, x to the right and y downward, origin at the centre of the top-left pixel
// (the contract's image coordinates). A point's subset is the square of subset_px × subset_px
// pixels centred on the reference pixel nearest to it.
//
// Methods (TrackingMethod):
//  - kLucasKanade: inverse-compositional Gauss-Newton on the subset, translation only,
//    cubic B-spline interpolation of the current frame (prefiltered around each point),
//    warm-started from the previous frame. Sub-pixel; any motion the warm start brings
//    within about half a speckle.
//  - kSimplifiedOpticalFlow: one gradient step per frame from the reference position
//    (no interpolation): d = H^-1 Σ ∇T (T - I). Fast; only for motions well below a pixel.
//  - kTemplateMatching: zero-normalised cross-correlation over a search window around the
//    previous position, peak refined by a Gaussian through it and its neighbours along x and
//    along y. Large motions; sub-pixel accuracy of a few hundredths of a pixel.
//
// Every point of every frame has a quality figure (the zero-normalised cross-correlation of
// the reference subset and the current one at the tracked position, 1 = identical up to
// brightness and contrast) and a lost flag: a point is lost in a frame when its subset
// leaves the image, its iteration does not converge, or its quality is below min_quality.
// A lost point's displacement is NaN in that frame, never a stale or diverged value.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/io/recording.h"

namespace modalab::core::video {

enum class TrackingMethod { kLucasKanade, kSimplifiedOpticalFlow, kTemplateMatching };
const char* to_string(TrackingMethod method);  // "lk", "sof", "ncc"
// Accepts "lk", "sof", "ncc"; throws std::invalid_argument naming the text.
TrackingMethod tracking_method_from_string(const std::string& text);

struct ImagePoint {
  double x = 0, y = 0;  // pixels
};

struct TrackingOptions {
  TrackingMethod method = TrackingMethod::kLucasKanade;
  int subset_px = 21;            // odd, >= 5
  int max_iterations = 20;       // Lucas-Kanade Gauss-Newton steps per frame
  double convergence_px = 1e-4;  // LK stops when a step is shorter than this
  // Zero-normalised correlation below this: lost. Unrelated speckle subsets of 21 px
  // correlate up to 0.6 somewhere in a ±40 px search (measured); genuine matches on noisy
  // 12-bit frames stay above 0.95.
  double min_quality = 0.75;
  int search_px = 8;  // NCC: the window is ± this around the previous position
  // Throws std::invalid_argument naming the field and value.
  void validate() const;
};

enum class LostReason {
  kNone,
  kLeftFrame,         // the subset (or its interpolation kernel) left the frame
  kDiverged,          // LK moved more than half a subset in one frame
  kNotConverged,      // LK: max_iterations steps without a step below convergence_px
  kLowQuality,        // correlation with the reference below min_quality
  kBeyondRange,       // SOF: more than 1 px, beyond its linearisation
  kPeakAtWindowEdge,  // NCC: the best match is at the search window's edge, twice
};
const char* to_string(LostReason reason);  // a phrase: "its subset left the frame"

struct PointResult {
  double dx = 0, dy = 0;  // displacement from the reference position, px (NaN when lost)
  float quality = 0;      // zero-normalised correlation at the tracked position
  bool lost = false;
  LostReason why = LostReason::kNone;
  int iterations = 0;  // LK steps taken (SOF 1, NCC 0)
};

struct TrackingSummary {
  std::int64_t frames = 0;
  std::int64_t point_frames = 0;
  std::int64_t lost_point_frames = 0;
  double mean_iterations = 0;  // LK
  double min_quality = 1;
  double seconds = 0;  // in track() only
};

class PointTracker {
 public:
  // `reference` is the frame displacements are measured from. Throws std::invalid_argument
  // when a point's subset does not fit inside the reference frame ("point 3 (2.0, 5.0): its
  // 21 px subset leaves the 640 x 40 frame") or options are invalid.
  PointTracker(const io::Frame& reference, std::vector<ImagePoint> points,
               const TrackingOptions& options);
  ~PointTracker();
  PointTracker(const PointTracker&) = delete;
  PointTracker& operator=(const PointTracker&) = delete;

  // Tracks every point in `frame` (same size as the reference); results[i] is point i.
  void track(const io::Frame& frame, std::vector<PointResult>& results);

  const std::vector<ImagePoint>& points() const;
  const TrackingOptions& options() const;
  const TrackingSummary& summary() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Points on a grid: x0, x0 + step, ... <= x1 (likewise y), inside [x0, x1] × [y0, y1], px;
// only those whose subset fits in a width × height frame. Throws std::invalid_argument for
// an empty region or step <= 0.
std::vector<ImagePoint> grid_points(const std::array<double, 4>& region, double step, int width,
                                    int height, int subset_px);

// Up to `count` Shi-Tomasi corners of `reference` inside region {x0, y0, x1, y1}, strongest
// first, at least subset_px / 2 apart, each with its subset inside the frame. Throws
// std::invalid_argument when the region holds no trackable texture.
std::vector<ImagePoint> good_features(const io::Frame& reference,
                                      const std::array<double, 4>& region, int count,
                                      int subset_px);

}  // namespace modalab::core::video
