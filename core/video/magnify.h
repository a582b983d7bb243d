// Mode-shape magnification (pyIDI's, Čufar et al. 2024): the reference frame of a camera
// run warped by a mode's shape at the tracked points, so a vibration of a hundredth of a
// pixel is seen as one of several pixels.
#pragma once

#include <array>
#include <complex>
#include <vector>

#include "core/io/recording.h"
#include "core/video/tracking.h"

namespace modalab::core::video {

class ModeMagnifier {
 public:
  // `shape_px[k]` = the complex displacement (x, y) of point k, px, as it should appear at
  // its largest (the caller scales the mode). The field between the points: Shepard's
  // inverse-distance weights of power 4 (a plateau around each point, so a subset tracked
  // there sees the point's value; power 2 showed 4-6 % less), faded to zero beyond three
  // point spacings from the nearest point, so the background stays. Points on one line (a
  // beam) work, which a triangulation would not. Throws std::invalid_argument for an empty
  // reference, no points, or a shape of another length.
  ModeMagnifier(const io::Frame& reference, std::vector<ImagePoint> points,
                std::vector<std::array<std::complex<double>, 2>> shape_px);

  // The reference warped by Re(shape · e^{i phase}) (backward mapping, bicubic, borders
  // replicated): at a point, the picture is the reference moved by that displacement.
  io::Frame frame(double phase_rad) const;

 private:
  io::Frame reference_;
  std::vector<ImagePoint> points_;
  std::vector<std::array<std::complex<double>, 2>> shape_;
  int step_ = 2, grid_w_ = 0, grid_h_ = 0;
  std::vector<float> weights_;  // per grid node, per point
};

}  // namespace modalab::core::video
