// A simulated high-speed camera: analytic speckle patterns rendered with exact sub-pixel
// motion, and a speckled cantilever in free decay written as a Photron recording (the
// demo's camera step, the camera tests).
//
// The pattern is Gaussian speckles a·exp(-|x - c|² / r²) on a background. A pixel's value is
// the pattern integrated exactly over the pixel's square (erf, separable), as a sensor
// integrates light; then Gaussian read noise and quantisation to the camera's bits. A moved
// frame moves each speckle's centre by the displacement field at that centre: sub-pixel
// motion is exact and involves no interpolation (the trackers' B-spline is not the model
// that made the data).
#pragma once

#include <functional>
#include <random>
#include <string>
#include <vector>

#include "core/io/recording.h"

namespace modalab::core::sim {

struct Speckle {
  double x, y, r, a;  // centre (px), radius (px), amplitude (counts)
};

struct SpeckleImage {
  int width = 0, height = 0;
  double background = 300;  // counts
  std::vector<Speckle> speckles;
};

// Speckles at `density` per px² over the frame and a 10 px border (rows y_min..y_max when
// y_max >= 0: a strip), radius 1.2-2.4 px, amplitude 600-1200 counts (a 12-bit scale).
SpeckleImage speckle_image(int width, int height, double density, unsigned seed, double y_min = -10,
                           double y_max = -1);

// The displacement (px) of the material at (x, y).
using Displacement = std::function<void(double x, double y, double& dx, double& dy)>;

// One frame: every speckle displaced by `field` at its centre (none when empty), integrated
// over pixels, read noise `noise_counts` RMS, quantised to `bits` and clamped to
// 0..2^bits - 1 (bits 0: neither noise nor quantisation, the exact values).
io::Frame render_speckles(const SpeckleImage& image, const Displacement& field, double noise_counts,
                          int bits, std::mt19937& rng);

struct CantileverCameraOptions {
  int width = 330, height = 60;  // px; the beam spans x = 15..315, the whole height
  double frame_rate_hz = 1000;
  int frames = 1000;   // frame 0 is at rest (the reference)
  double f1_hz = 23;   // first bending mode; the second is 6.267 × (clamped-free beam)
  double zeta = 0.01;  // both modes
  double tip1_px = 0.8, tip2_px = 0.25;  // initial tip amplitudes of the two modes
  double noise_counts = 8;               // read noise, counts RMS of the 12-bit sensor
  unsigned seed = 19;
  void validate() const;  // throws std::invalid_argument naming the field
};

struct CantileverRecording {
  std::vector<double> frequencies_hz;  // the two modes, exact
  std::string grid;                    // "X0,Y0,X1,Y1,STEP": 10 points along the beam's axis
};

// Renders the cantilever in free decay and writes it as `cih_path` + the .mraw beside it
// (Photron, 12-bit packed), frame by frame. `progress(fraction)` when given.
CantileverRecording write_cantilever_recording(const std::string& cih_path,
                                               const CantileverCameraOptions& options,
                                               const std::function<void(double)>& progress = {});

// Writes frames as a Photron .cih header and .mraw (8, 12 packed or 16-bit) frame by frame:
// `next_frame` fills the next frame and returns false after the last. The header records
// width, height, frame rate (save step 1), the frame count and the bits.
void write_photron(const std::string& cih_path, int width, int height, double frame_rate_hz,
                   int bits, const std::function<bool(io::Frame&)>& next_frame);

}  // namespace modalab::core::sim
