#include "core/video/magnify.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace modalab::core::video {

ModeMagnifier::ModeMagnifier(const io::Frame& reference, std::vector<ImagePoint> points,
                             std::vector<std::array<std::complex<double>, 2>> shape_px)
    : reference_(reference), points_(std::move(points)), shape_(std::move(shape_px)) {
  if (reference_.width < 1 || reference_.height < 1 ||
      reference_.pixels.size() != static_cast<std::size_t>(reference_.width) * reference_.height)
    throw std::invalid_argument("mode magnification: the reference frame is empty");
  if (points_.empty() || shape_.size() != points_.size())
    throw std::invalid_argument("mode magnification: " + std::to_string(points_.size()) +
                                " points and " + std::to_string(shape_.size()) + " shape values");
  double spacing = 0;  // the largest nearest-neighbour distance
  for (std::size_t i = 0; i < points_.size(); ++i) {
    double nearest = 1e300;
    for (std::size_t j = 0; j < points_.size(); ++j)
      if (j != i)
        nearest =
            std::min(nearest, std::hypot(points_[j].x - points_[i].x, points_[j].y - points_[i].y));
    if (nearest < 1e300) spacing = std::max(spacing, nearest);
  }
  const double soft = 1.0,
               reach = std::max(20.0, 3 * spacing);  // soft: no division by 0 at a point
  grid_w_ = reference_.width / step_ + 2;
  grid_h_ = reference_.height / step_ + 2;
  const std::size_t n = points_.size();
  weights_.resize(static_cast<std::size_t>(grid_w_) * grid_h_ * n);
  for (int j = 0; j < grid_h_; ++j)
    for (int i = 0; i < grid_w_; ++i) {
      float* w = weights_.data() + (static_cast<std::size_t>(j) * grid_w_ + i) * n;
      double sum = 0, nearest = 1e300;
      for (std::size_t k = 0; k < n; ++k) {
        const double d2 =
            std::pow(i * step_ - points_[k].x, 2) + std::pow(j * step_ - points_[k].y, 2);
        nearest = std::min(nearest, d2);
        w[k] = static_cast<float>(1 / ((d2 + soft * soft) * (d2 + soft * soft)));
        sum += w[k];
      }
      const double fade = std::exp(-nearest / (reach * reach));
      for (std::size_t k = 0; k < n; ++k) w[k] = static_cast<float>(w[k] / sum * fade);
    }
}

io::Frame ModeMagnifier::frame(double phase_rad) const {
  const std::size_t n = points_.size();
  const std::complex<double> turn = std::polar(1.0, phase_rad);
  std::vector<float> dx(n), dy(n);
  for (std::size_t k = 0; k < n; ++k) {
    dx[k] = static_cast<float>((shape_[k][0] * turn).real());
    dy[k] = static_cast<float>((shape_[k][1] * turn).real());
  }
  cv::Mat gx(grid_h_, grid_w_, CV_32F), gy(grid_h_, grid_w_, CV_32F), fx, fy;
  for (int j = 0; j < grid_h_; ++j)
    for (int i = 0; i < grid_w_; ++i) {
      const float* w = weights_.data() + (static_cast<std::size_t>(j) * grid_w_ + i) * n;
      float sx = 0, sy = 0;
      for (std::size_t k = 0; k < n; ++k) {
        sx += w[k] * dx[k];
        sy += w[k] * dy[k];
      }
      gx.at<float>(j, i) = sx;
      gy.at<float>(j, i) = sy;
    }
  // Grid node (i, j) is pixel (i·step, j·step): an affine resize keeps that alignment.
  const int full_w = (grid_w_ - 1) * step_ + 1, full_h = (grid_h_ - 1) * step_ + 1;
  cv::resize(gx, fx, cv::Size(full_w, full_h), 0, 0, cv::INTER_LINEAR);
  cv::resize(gy, fy, cv::Size(full_w, full_h), 0, 0, cv::INTER_LINEAR);
  const int w = reference_.width, h = reference_.height;
  cv::Mat map_x(h, w, CV_32F), map_y(h, w, CV_32F);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // The picture at x shows the reference at x - d(x).
      map_x.at<float>(y, x) = x - fx.at<float>(y, x);
      map_y.at<float>(y, x) = y - fy.at<float>(y, x);
    }
  cv::Mat ref(h, w, CV_32F, const_cast<float*>(reference_.pixels.data())), out;
  cv::remap(ref, out, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REPLICATE);
  io::Frame f;
  f.width = w;
  f.height = h;
  f.index = reference_.index;
  f.pixels.assign(out.ptr<float>(), out.ptr<float>() + static_cast<std::size_t>(w) * h);
  return f;
}

}  // namespace modalab::core::video
