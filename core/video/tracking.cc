#include "core/video/tracking.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <utility>

#include "core/detail/format.h"

namespace modalab::core::video {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Pixels beyond the subset that the gradient (5-point) and the cubic kernel (-1..+2) read.
constexpr int kMargin = 3;
// The B-spline region reaches this far beyond the subset at its centre shift; the recursive
// filter's boundary error decays as |z|^k = 0.268^k, so coefficients 6 px inside are exact to
// 4e-4 of the boundary's; the shift may drift kSplineDrift px before the region is redone.
constexpr int kSplineReach = 9, kSplineDrift = 1;

// Cubic B-spline weights of the coefficients at -1, 0, 1, 2 for fraction t, times the
// prefilter's gain 6 that bspline_prefilter leaves out.
inline void bspline_weights(float t, float w[4]) {
  const float u = 1 - t, t2 = t * t, t3 = t2 * t;
  w[0] = u * u * u;
  w[1] = 3 * t3 - 6 * t2 + 4;
  w[2] = -3 * t3 + 3 * t2 + 3 * t + 1;
  w[3] = t3;
}

// Cubic B-spline interpolation coefficients of `count` lines of `n` samples, in place
// (Unser's recursive filter, pole z = √3 - 2, mirror boundaries), divided by the filter's
// gain 6 (bspline_weights carries it). Line i, sample k is data[i + k * sample_stride]:
// the lines are contiguous and the loop over them is the inner one, so it vectorises.
// The hot loops run in AVX2 where the CPU has it (GCC function clones, chosen at load time);
// the default build targets baseline x86-64.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && \
    !defined(__SANITIZE_ADDRESS__)
#define MODALAB_HOT __attribute__((target_clones("avx2", "default")))
#else
#define MODALAB_HOT
#endif

MODALAB_HOT
void bspline_prefilter(float* __restrict data, int n, int count, std::ptrdiff_t sample_stride,
                       std::vector<float>& scratch) {
  constexpr float z = -0.26794919243112270f;  // √3 - 2
  constexpr int kInit = 12;                   // |z|^12 = 1.4e-7 of the first sample
  scratch.assign(static_cast<std::size_t>(count), 0.0f);
  float* __restrict init = scratch.data();
  float zk = 1;
  for (int k = 0; k < std::min(n, kInit); ++k, zk *= z) {
    const float* __restrict line = data + k * sample_stride;
    for (int i = 0; i < count; ++i) init[i] += zk * line[i];
  }
  for (int i = 0; i < count; ++i) data[i] = init[i];
  for (int k = 1; k < n; ++k) {
    float* __restrict cur = data + k * sample_stride;
    const float* __restrict prev = cur - sample_stride;
    for (int i = 0; i < count; ++i) cur[i] += z * prev[i];
  }
  float* __restrict last = data + (n - 1) * sample_stride;
  const float* __restrict before = last - sample_stride;
  for (int i = 0; i < count; ++i) last[i] = (z / (z * z - 1)) * (last[i] + z * before[i]);
  for (int k = n - 2; k >= 0; --k) {
    float* __restrict cur = data + k * sample_stride;
    const float* __restrict next = cur + sample_stride;
    for (int i = 0; i < count; ++i) cur[i] = z * (next[i] - cur[i]);
  }
}

// The n rows of `width` values (width >= n, a multiple of 8: whole vectors, the columns
// beyond n are padding) of the spline with coefficients `c` (row stride `stride`, starting
// one row and column before the subset) at the fractions whose weights are wx, wy: rows
// first (n + 3 rows), then columns.
MODALAB_HOT
void interpolate_subset(const float* c, int stride, int n, int width, const float wx[4],
                        const float wy[4], float* rows, float* out) {
  for (int j = 0; j < n + 3; ++j) {
    const float* __restrict src = c + static_cast<std::size_t>(j) * stride;
    float* __restrict dst = rows + static_cast<std::size_t>(j) * width;
    for (int k = 0; k < width; ++k)
      dst[k] = wx[0] * src[k] + wx[1] * src[k + 1] + wx[2] * src[k + 2] + wx[3] * src[k + 3];
  }
  for (int j = 0; j < n; ++j) {
    const float* __restrict r0 = rows + static_cast<std::size_t>(j) * width;
    float* __restrict dst = out + static_cast<std::size_t>(j) * width;
    for (int k = 0; k < width; ++k)
      dst[k] = wy[0] * r0[k] + wy[1] * r0[k + width] + wy[2] * r0[k + 2 * width] +
               wy[3] * r0[k + 3 * width];
  }
}

// Sums over a padded subset of m values (padding: gx = gy = tc = mask = 0), in eight float
// lanes, a reduction the compiler vectorises without reassociating:
// Σ gx·(w - t), Σ gy·(w - t) (the Gauss-Newton right-hand side).
MODALAB_HOT
void gradient_error_sums(const float* __restrict w, const float* __restrict t,
                         const float* __restrict gx, const float* __restrict gy, std::size_t m,
                         double& bx, double& by) {
  float ax[8] = {}, ay[8] = {};
  for (std::size_t i = 0; i < m; i += 8)
    for (int l = 0; l < 8; ++l) {
      const float e = w[i + l] - t[i + l];
      ax[l] += gx[i + l] * e;
      ay[l] += gy[i + l] * e;
    }
  bx = by = 0;
  for (int l = 0; l < 8; ++l) {
    bx += ax[l];
    by += ay[l];
  }
}

// The zero-normalised correlation of w with the template: tc = t - mean(t) (0 in padding),
// t_norm = Σ tc², mask 1 on the subset; w is shifted by the template's mean first so the
// float sums do not cancel.
MODALAB_HOT
double zero_normalised_correlation(const float* __restrict w, const float* __restrict tc,
                                   const float* __restrict mask, std::size_t m, float t_mean,
                                   double t_norm, double count) {
  float s1[8] = {}, s2[8] = {}, sc[8] = {};
  for (std::size_t i = 0; i < m; i += 8)
    for (int l = 0; l < 8; ++l) {
      const float d = mask[i + l] * (w[i + l] - t_mean);
      s1[l] += d;
      s2[l] += d * d;
      sc[l] += d * tc[i + l];
    }
  double sum = 0, squares = 0, cross = 0;
  for (int l = 0; l < 8; ++l) {
    sum += s1[l];
    squares += s2[l];
    cross += sc[l];
  }
  const double norm =
      squares - sum * sum / count;  // Σ (w - mean w)²; Σ tc = 0 so cross needs no mean
  if (norm <= 0 || t_norm <= 0) return 0;
  return cross / std::sqrt(norm * t_norm);
}

// Vertex (x, y) of the least-squares quadric a + bx + cy + dx² + exy + fy² through the 3 × 3
// values z[(y + 1) * 3 + x + 1], x, y in {-1, 0, 1}, each within ±0.5; (0, 0) when the quadric
// has no maximum.
inline std::pair<double, double> quadric_vertex(const double z[9]) {
  double sx = 0, sy = 0, sxy = 0, sxx = 0, syy = 0, sum = 0;
  for (int y = -1; y <= 1; ++y)
    for (int x = -1; x <= 1; ++x) {
      const double v = z[(y + 1) * 3 + x + 1];
      sum += v;
      sx += x * v;
      sy += y * v;
      sxy += x * y * v;
      sxx += x * x * v;
      syy += y * y * v;
    }
  // The stencil's normal equations in closed form.
  const double b = sx / 6, c = sy / 6, e = sxy / 4;
  const double d = sxx / 2 - sum / 3, f = syy / 2 - sum / 3;
  const double det = 4 * d * f - e * e;
  if (!(d < 0 && det > 0)) return {0.0, 0.0};
  const double x = (e * c - 2 * f * b) / det, y = (e * b - 2 * d * c) / det;
  return {std::clamp(x, -0.5, 0.5), std::clamp(y, -0.5, 0.5)};
}

struct PointState {
  int cx = 0, cy = 0;  // reference centre pixel
  // Template, template minus its mean, its gradients, and the subset mask: n rows of
  // `stride` values (stride a multiple of 8, zero beyond column n).
  std::vector<float> t, tc, gx, gy, mask;
  double h00 = 0, h01 = 0, h11 = 0;  // inverse Hessian (symmetric)
  double t_mean = 0, t_norm = 0;     // for the zero-normalised correlation
  double px = 0, py = 0;             // warm start: the last good displacement
};

}  // namespace

const char* to_string(LostReason reason) {
  switch (reason) {
    case LostReason::kNone:
      return "tracked";
    case LostReason::kLeftFrame:
      return "its subset left the frame";
    case LostReason::kDiverged:
      return "the iteration diverged";
    case LostReason::kNotConverged:
      return "the iteration did not converge";
    case LostReason::kLowQuality:
      return "its correlation with the reference is below min_quality";
    case LostReason::kBeyondRange:
      return "its motion exceeds the method's range (1 px for sof)";
    case LostReason::kPeakAtWindowEdge:
      return "the correlation peak lies at the search window's edge";
  }
  return "?";
}

const char* to_string(TrackingMethod method) {
  switch (method) {
    case TrackingMethod::kLucasKanade:
      return "lk";
    case TrackingMethod::kSimplifiedOpticalFlow:
      return "sof";
    case TrackingMethod::kTemplateMatching:
      return "ncc";
  }
  return "?";
}

TrackingMethod tracking_method_from_string(const std::string& text) {
  if (text == "lk") return TrackingMethod::kLucasKanade;
  if (text == "sof") return TrackingMethod::kSimplifiedOpticalFlow;
  if (text == "ncc") return TrackingMethod::kTemplateMatching;
  throw std::invalid_argument("tracking method '" + text + "': one of lk, sof, ncc");
}

void TrackingOptions::validate() const {
  if (subset_px < 5 || subset_px % 2 == 0 || subset_px > 255)
    throw std::invalid_argument("subset " + std::to_string(subset_px) + " px: must be odd, 5..255");
  if (max_iterations < 1 || max_iterations > 1000)
    throw std::invalid_argument("max_iterations " + std::to_string(max_iterations) +
                                ": must be 1..1000");
  if (!(convergence_px > 0 && convergence_px < 1))
    throw std::invalid_argument("convergence " + detail::number(convergence_px) +
                                " px: must be in (0, 1)");
  if (!(min_quality >= -1 && min_quality < 1))
    throw std::invalid_argument("min_quality " + detail::number(min_quality) +
                                ": must be in [-1, 1)");
  if (search_px < 1 || search_px > 512)
    throw std::invalid_argument("search " + std::to_string(search_px) + " px: must be 1..512");
}

struct PointTracker::Impl {
  TrackingOptions options;
  std::vector<ImagePoint> points;
  std::vector<PointState> state;
  int width = 0, height = 0;
  TrackingSummary summary;
  std::int64_t iterations_total = 0;
  // Scratch of one subset, rows of `stride` values.
  int stride = 0;
  std::vector<float> rows, warped;

  bool inside(int x0, int y0, int x1, int y1) const {
    return x0 >= 0 && y0 >= 0 && x1 < width && y1 < height;
  }

  // Cubic B-spline coefficients of the current frame around one point: the subset's pixels
  // shifted by (ox, oy) and kSplineReach pixels around them, clipped to the frame.
  struct SplineRegion {
    int x0 = 0, y0 = 0, nx = 0, ny = 0, ox = 0, oy = 0;
    std::vector<float> c, t, scratch;  // coefficients (row-major), a column-major copy
  } region;

  void prepare(const io::Frame& f, const PointState& s, int ox, int oy) {
    const int h = options.subset_px / 2;
    SplineRegion& g = region;
    g.ox = ox;
    g.oy = oy;
    g.x0 = std::max(0, s.cx - h + ox - kSplineReach);
    g.y0 = std::max(0, s.cy - h + oy - kSplineReach);
    const int x1 = std::min(width - 1, s.cx + h + ox + kSplineReach);
    const int y1 = std::min(height - 1, s.cy + h + oy + kSplineReach);
    g.nx = std::max(0, x1 - g.x0 + 1);
    g.ny = std::max(0, y1 - g.y0 + 1);
    if (g.nx < 4 || g.ny < 4) {
      g.nx = g.ny = 0;
      return;
    }
    // Both passes run over contiguous lines (vectorised): along x on a column-major copy,
    // then transposed back, along y.
    const std::size_t size = static_cast<std::size_t>(g.nx) * g.ny;
    g.c.resize(size + stride);  // interpolate_subset reads whole vectors past a row's end
    g.t.resize(size);
    for (int j = 0; j < g.ny; ++j) {
      const float* src = f.pixels.data() + static_cast<std::size_t>(g.y0 + j) * width + g.x0;
      for (int i = 0; i < g.nx; ++i) g.t[static_cast<std::size_t>(i) * g.ny + j] = src[i];
    }
    bspline_prefilter(g.t.data(), g.nx, g.ny, g.ny, g.scratch);
    for (int i = 0; i < g.nx; ++i)
      for (int j = 0; j < g.ny; ++j)
        g.c[static_cast<std::size_t>(j) * g.nx + i] = g.t[static_cast<std::size_t>(i) * g.ny + j];
    bspline_prefilter(g.c.data(), g.ny, g.nx, g.nx, g.scratch);
  }

  // The current frame at the subset's pixels shifted by (px, py), cubic B-spline
  // interpolation; redoes the region when the shift has drifted from its centre. False when
  // the kernel would read outside the frame.
  bool warp(const io::Frame& f, const PointState& s, double px, double py) {
    const int n = options.subset_px, h = n / 2;
    const double fxd = std::floor(px), fyd = std::floor(py);
    const int ix = static_cast<int>(fxd), iy = static_cast<int>(fyd);
    if (!inside(s.cx - h + ix - 1, s.cy - h + iy - 1, s.cx + h + ix + 2, s.cy + h + iy + 2))
      return false;
    if (region.nx == 0 || std::abs(px - region.ox) > kSplineDrift ||
        std::abs(py - region.oy) > kSplineDrift)
      prepare(f, s, static_cast<int>(std::lround(px)), static_cast<int>(std::lround(py)));
    const SplineRegion& g = region;
    const int x0 = s.cx - h + ix - 1 - g.x0, y0 = s.cy - h + iy - 1 - g.y0;
    if (x0 < 0 || y0 < 0 || x0 + n + 3 > g.nx || y0 + n + 3 > g.ny) return false;
    float wx[4], wy[4];
    bspline_weights(static_cast<float>(px - fxd), wx);
    bspline_weights(static_cast<float>(py - fyd), wy);
    interpolate_subset(g.c.data() + static_cast<std::size_t>(y0) * g.nx + x0, g.nx, n, stride, wx,
                       wy, rows.data(), warped.data());
    return true;
  }

  double zncc(const PointState& s, const float* w) const {
    const int n = options.subset_px;
    return zero_normalised_correlation(w, s.tc.data(), s.mask.data(), s.t.size(),
                                       static_cast<float>(s.t_mean), s.t_norm,
                                       static_cast<double>(n) * n);
  }

  PointResult lucas_kanade(const io::Frame& f, PointState& s) {
    PointResult out;
    double px = s.px, py = s.py;
    region.nx = 0;  // a new point: its own region
    const double start_x = px, start_y = py, limit = options.subset_px / 2.0;
    bool converged = false;
    const std::size_t m = s.t.size();
    int k = 0;
    for (; k < options.max_iterations; ++k) {
      if (!warp(f, s, px, py)) return lost(out, LostReason::kLeftFrame, k);
      double bx = 0, by = 0;
      gradient_error_sums(warped.data(), s.t.data(), s.gx.data(), s.gy.data(), m, bx, by);
      const double dx = s.h00 * bx + s.h01 * by, dy = s.h01 * bx + s.h11 * by;
      px -= dx;
      py -= dy;
      if (std::abs(px - start_x) > limit || std::abs(py - start_y) > limit)
        return lost(out, LostReason::kDiverged, k + 1);
      if (dx * dx + dy * dy < options.convergence_px * options.convergence_px) {
        converged = true;
        ++k;
        break;
      }
    }
    if (!converged) return lost(out, LostReason::kNotConverged, k);
    // The quality of the last warped subset: it is less than convergence_px from (px, py).
    out.quality = static_cast<float>(zncc(s, warped.data()));
    out.iterations = k;
    if (out.quality < options.min_quality) return lost(out, LostReason::kLowQuality, k);
    out.dx = px;
    out.dy = py;
    s.px = px;
    s.py = py;
    return out;
  }

  PointResult simplified_flow(const io::Frame& f, PointState& s) {
    PointResult out;
    out.iterations = 1;
    const int n = options.subset_px, h = n / 2;
    double bx = 0, by = 0;
    for (int j = 0; j < n; ++j) {
      const float* src =
          f.pixels.data() + static_cast<std::size_t>(s.cy - h + j) * width + (s.cx - h);
      const std::size_t row = static_cast<std::size_t>(j) * stride;
      for (int c = 0; c < n; ++c) {
        const float e = s.t[row + c] - src[c];
        warped[row + c] = src[c];
        bx += s.gx[row + c] * e;
        by += s.gy[row + c] * e;
      }
    }
    const double dx = s.h00 * bx + s.h01 * by, dy = s.h01 * bx + s.h11 * by;
    out.quality = static_cast<float>(zncc(s, warped.data()));
    // One linearised step is only meaningful for motions well below a pixel.
    if (out.quality < options.min_quality) return lost(out, LostReason::kLowQuality, 1);
    if (std::hypot(dx, dy) > 1.0) return lost(out, LostReason::kBeyondRange, 1);
    out.dx = dx;
    out.dy = dy;
    return out;
  }

  PointResult template_match(const io::Frame& f, PointState& s) {
    PointResult out;
    const int n = options.subset_px, h = n / 2, r = options.search_px;
    cv::Mat frame(height, width, CV_32F, const_cast<float*>(f.pixels.data()));
    cv::Mat templ(n, n, CV_32F, s.t.data(), static_cast<std::size_t>(stride) * sizeof(float));
    int ox = static_cast<int>(std::lround(s.px)), oy = static_cast<int>(std::lround(s.py));
    for (int attempt = 0; attempt < 2; ++attempt) {
      // Window of candidate shifts ox ± r, clipped to the frame.
      const int x0 = std::max(0, s.cx - h + ox - r), y0 = std::max(0, s.cy - h + oy - r);
      const int x1 = std::min(width - 1, s.cx + h + ox + r),
                y1 = std::min(height - 1, s.cy + h + oy + r);
      if (x1 - x0 + 1 < n || y1 - y0 + 1 < n) return lost(out, LostReason::kLeftFrame, 0);
      cv::Mat score;
      cv::matchTemplate(frame(cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1)), templ, score,
                        cv::TM_CCOEFF_NORMED);
      cv::Point peak;
      double best = 0;
      cv::minMaxLoc(score, nullptr, &best, nullptr, &peak);
      const bool edge =
          peak.x == 0 || peak.y == 0 || peak.x == score.cols - 1 || peak.y == score.rows - 1;
      const int sx = x0 + peak.x - (s.cx - h), sy = y0 + peak.y - (s.cy - h);
      if (edge) {  // the peak may lie beyond the window: look again around it, once
        if (attempt == 0 && (sx != ox || sy != oy)) {
          ox = sx;
          oy = sy;
          continue;
        }
        return lost(out, LostReason::kPeakAtWindowEdge, 0);
      }
      // The vertex of a quadric fitted to the 3 × 3 correlations around the peak, on their
      // logarithms where all are positive (a 2D Gaussian: a speckle's correlation peak is
      // close to one). The cross term matters: fitting x and y separately through the peak
      // row and column biases x by up to 0.1 px when the true peak is half a pixel off in y.
      double z[9];
      bool positive = true;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          z[(dy + 1) * 3 + dx + 1] = score.at<float>(peak.y + dy, peak.x + dx);
          positive &= z[(dy + 1) * 3 + dx + 1] > 0;
        }
      if (positive)
        for (double& v : z) v = std::log(v);
      const auto [fx, fy] = quadric_vertex(z);
      out.quality = static_cast<float>(best);
      if (best < options.min_quality) return lost(out, LostReason::kLowQuality, 0);
      out.dx = sx + std::clamp(fx, -0.5, 0.5);
      out.dy = sy + std::clamp(fy, -0.5, 0.5);
      s.px = out.dx;
      s.py = out.dy;
      return out;
    }
    return lost(out, LostReason::kPeakAtWindowEdge, 0);
  }

  static PointResult lost(PointResult out, LostReason why, int iterations) {
    out.lost = true;
    out.why = why;
    out.dx = out.dy = kNaN;
    out.iterations = iterations;
    return out;
  }
};

PointTracker::PointTracker(const io::Frame& reference, std::vector<ImagePoint> points,
                           const TrackingOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.validate();
  if (reference.width <= 0 || reference.height <= 0 ||
      reference.pixels.size() != static_cast<std::size_t>(reference.width) * reference.height)
    throw std::invalid_argument("reference frame: empty or its pixels do not match its size");
  if (points.empty()) throw std::invalid_argument("no points to track");
  Impl& m = *impl_;
  m.options = options;
  m.points = std::move(points);
  m.width = reference.width;
  m.height = reference.height;
  const int n = options.subset_px, h = n / 2;
  m.stride = (n + 7) / 8 * 8;
  m.rows.resize(static_cast<std::size_t>(n + 3) * m.stride);
  m.warped.resize(static_cast<std::size_t>(n) * m.stride);
  for (std::size_t i = 0; i < m.points.size(); ++i) {
    const ImagePoint& p = m.points[i];
    PointState s;
    if (!std::isfinite(p.x) || !std::isfinite(p.y))
      throw std::invalid_argument("point " + std::to_string(i + 1) +
                                  ": coordinates are not finite");
    s.cx = static_cast<int>(std::lround(p.x));
    s.cy = static_cast<int>(std::lround(p.y));
    if (!m.inside(s.cx - h - kMargin, s.cy - h - kMargin, s.cx + h + kMargin, s.cy + h + kMargin))
      throw std::invalid_argument("point " + std::to_string(i + 1) + " (" + detail::number(p.x) +
                                  ", " + detail::number(p.y) + "): its " + std::to_string(n) +
                                  " px subset (+" + std::to_string(kMargin) +
                                  " px margin) leaves the " + std::to_string(m.width) + " x " +
                                  std::to_string(m.height) + " frame");
    const std::size_t count = static_cast<std::size_t>(n) * n,
                      padded = static_cast<std::size_t>(n) * m.stride;
    for (auto* v : {&s.t, &s.tc, &s.gx, &s.gy, &s.mask}) v->assign(padded, 0.0f);
    double hxx = 0, hxy = 0, hyy = 0, sum = 0;
    for (int j = 0; j < n; ++j)
      for (int c = 0; c < n; ++c) {
        const int x = s.cx - h + c, y = s.cy - h + j;
        const std::size_t k = static_cast<std::size_t>(j) * m.stride + c;
        s.t[k] = reference.at(x, y);
        s.mask[k] = 1;
        // Fourth-order central differences.
        s.gx[k] = static_cast<float>((reference.at(x - 2, y) - 8.0 * reference.at(x - 1, y) +
                                      8.0 * reference.at(x + 1, y) - reference.at(x + 2, y)) /
                                     12.0);
        s.gy[k] = static_cast<float>((reference.at(x, y - 2) - 8.0 * reference.at(x, y - 1) +
                                      8.0 * reference.at(x, y + 1) - reference.at(x, y + 2)) /
                                     12.0);
        hxx += static_cast<double>(s.gx[k]) * s.gx[k];
        hxy += static_cast<double>(s.gx[k]) * s.gy[k];
        hyy += static_cast<double>(s.gy[k]) * s.gy[k];
        sum += s.t[k];
      }
    s.t_mean = sum / count;
    for (std::size_t k = 0; k < padded; ++k) {
      s.tc[k] = s.mask[k] * static_cast<float>(s.t[k] - s.t_mean);
      s.t_norm += static_cast<double>(s.tc[k]) * s.tc[k];
    }
    const double det = hxx * hyy - hxy * hxy;
    // A subset without texture in both directions cannot be tracked in both: refuse it
    // rather than return noise (the smaller eigenvalue of the structure tensor ~ 0).
    const double trace = hxx + hyy;
    if (!(det > 1e-6 * trace * trace) || trace <= 0)
      throw std::invalid_argument(
          "point " + std::to_string(i + 1) + " (" + detail::number(p.x) + ", " +
          detail::number(p.y) +
          "): its subset has no texture in both directions "
          "(structure tensor singular); choose a textured point or a larger subset");
    s.h00 = hyy / det;
    s.h11 = hxx / det;
    s.h01 = -hxy / det;
    m.state.push_back(std::move(s));
  }
}

PointTracker::~PointTracker() = default;

void PointTracker::track(const io::Frame& frame, std::vector<PointResult>& results) {
  Impl& m = *impl_;
  if (frame.width != m.width || frame.height != m.height ||
      frame.pixels.size() != static_cast<std::size_t>(m.width) * m.height)
    throw std::invalid_argument("frame " + std::to_string(frame.index) + ": size " +
                                std::to_string(frame.width) + " x " + std::to_string(frame.height) +
                                " differs from the reference's " + std::to_string(m.width) + " x " +
                                std::to_string(m.height));
  const auto t0 = std::chrono::steady_clock::now();
  results.resize(m.state.size());
  for (std::size_t i = 0; i < m.state.size(); ++i) {
    PointState& s = m.state[i];
    switch (m.options.method) {
      case TrackingMethod::kLucasKanade:
        results[i] = m.lucas_kanade(frame, s);
        break;
      case TrackingMethod::kSimplifiedOpticalFlow:
        results[i] = m.simplified_flow(frame, s);
        break;
      case TrackingMethod::kTemplateMatching:
        results[i] = m.template_match(frame, s);
        break;
    }
    const PointResult& r = results[i];
    m.iterations_total += r.iterations;
    if (r.lost) ++m.summary.lost_point_frames;
    m.summary.min_quality = std::min(m.summary.min_quality, static_cast<double>(r.quality));
  }
  ++m.summary.frames;
  m.summary.point_frames += static_cast<std::int64_t>(m.state.size());
  m.summary.mean_iterations = static_cast<double>(m.iterations_total) / m.summary.point_frames;
  m.summary.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

const std::vector<ImagePoint>& PointTracker::points() const { return impl_->points; }
const TrackingOptions& PointTracker::options() const { return impl_->options; }
const TrackingSummary& PointTracker::summary() const { return impl_->summary; }

std::vector<ImagePoint> grid_points(const std::array<double, 4>& region, double step, int width,
                                    int height, int subset_px) {
  const auto [x0, y0, x1, y1] = region;
  if (!(step > 0) || !std::isfinite(step))
    throw std::invalid_argument("grid step " + detail::number(step) + " px: must be positive");
  if (!(x1 >= x0 && y1 >= y0) || !std::isfinite(x0 + y0 + x1 + y1))
    throw std::invalid_argument("grid region " + detail::number(x0) + "," + detail::number(y0) +
                                "," + detail::number(x1) + "," + detail::number(y1) +
                                ": needs X0 <= X1 and Y0 <= Y1");
  const int h = subset_px / 2;
  std::vector<ImagePoint> out;
  for (double y = y0; y <= y1 + 1e-9; y += step)
    for (double x = x0; x <= x1 + 1e-9; x += step) {
      const long cx = std::lround(x), cy = std::lround(y);
      if (cx - h - kMargin >= 0 && cy - h - kMargin >= 0 && cx + h + kMargin < width &&
          cy + h + kMargin < height)
        out.push_back({x, y});
    }
  if (out.empty())
    throw std::invalid_argument("grid region " + detail::number(x0) + "," + detail::number(y0) +
                                "," + detail::number(x1) + "," + detail::number(y1) +
                                ": no point's " + std::to_string(subset_px) +
                                " px subset fits in the " + std::to_string(width) + " x " +
                                std::to_string(height) + " frame");
  return out;
}

std::vector<ImagePoint> good_features(const io::Frame& reference,
                                      const std::array<double, 4>& region, int count,
                                      int subset_px) {
  if (count < 1)
    throw std::invalid_argument("feature count " + std::to_string(count) + ": must be at least 1");
  const int h = subset_px / 2, edge = h + kMargin;
  const int x0 = std::max(edge, static_cast<int>(std::ceil(region[0])));
  const int y0 = std::max(edge, static_cast<int>(std::ceil(region[1])));
  const int x1 = std::min(reference.width - 1 - edge, static_cast<int>(std::floor(region[2])));
  const int y1 = std::min(reference.height - 1 - edge, static_cast<int>(std::floor(region[3])));
  if (x1 < x0 || y1 < y0)
    throw std::invalid_argument("feature region " + detail::number(region[0]) + "," +
                                detail::number(region[1]) + "," + detail::number(region[2]) + "," +
                                detail::number(region[3]) + ": no room for a " +
                                std::to_string(subset_px) + " px subset inside the frame");
  cv::Mat image(reference.height, reference.width, CV_32F,
                const_cast<float*>(reference.pixels.data()));
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(image(cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1)), corners, count, 0.01,
                          std::max(1, subset_px / 2));
  std::vector<ImagePoint> out;
  for (const auto& c : corners) out.push_back({std::round(c.x) + x0, std::round(c.y) + y0});
  if (out.empty())
    throw std::invalid_argument("feature region " + detail::number(region[0]) + "," +
                                detail::number(region[1]) + "," + detail::number(region[2]) + "," +
                                detail::number(region[3]) +
                                ": no corners (the region has no trackable texture)");
  return out;
}

}  // namespace modalab::core::video
