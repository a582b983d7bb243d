#include "core/sim/camera.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "core/detail/format.h"

namespace modalab::core::sim {

SpeckleImage speckle_image(int width, int height, double density, unsigned seed, double y_min,
                           double y_max) {
  if (width < 1 || height < 1 || !(density > 0))
    throw std::invalid_argument("speckle image " + std::to_string(width) + " x " +
                                std::to_string(height) + ", density " + detail::number(density) +
                                ": needs a size and a positive density");
  SpeckleImage image;
  image.width = width;
  image.height = height;
  std::mt19937 rng(seed);
  if (y_max < 0) y_max = height + 10;
  std::uniform_real_distribution<double> ux(-10, width + 10), uy(y_min, y_max), ur(1.2, 2.4),
      ua(600, 1200);
  const int n = static_cast<int>(density * (width + 20) * (y_max - y_min));
  for (int k = 0; k < n; ++k) image.speckles.push_back({ux(rng), uy(rng), ur(rng), ua(rng)});
  return image;
}

io::Frame render_speckles(const SpeckleImage& image, const Displacement& field, double noise_counts,
                          int bits, std::mt19937& rng) {
  io::Frame f;
  f.width = image.width;
  f.height = image.height;
  std::vector<double> acc(static_cast<std::size_t>(image.width) * image.height, image.background);
  std::vector<double> ex, ey;
  for (const Speckle& s : image.speckles) {
    double dx = 0, dy = 0;
    if (field) field(s.x, s.y, dx, dy);
    const double cx = s.x + dx, cy = s.y + dy, reach = 4 * s.r + 1;
    const int x0 = std::max(0, static_cast<int>(std::floor(cx - reach)));
    const int x1 = std::min(image.width - 1, static_cast<int>(std::ceil(cx + reach)));
    const int y0 = std::max(0, static_cast<int>(std::floor(cy - reach)));
    const int y1 = std::min(image.height - 1, static_cast<int>(std::ceil(cy + reach)));
    if (x1 < x0 || y1 < y0) continue;
    // ∫ exp(-(u - c)² / r²) du over [p - ½, p + ½] = (√π r / 2) [erf((p + ½ - c)/r) - erf((p - ½ -
    // c)/r)]
    const double k = std::sqrt(std::numbers::pi) * s.r / 2;
    ex.assign(static_cast<std::size_t>(x1 - x0 + 1), 0);
    ey.assign(static_cast<std::size_t>(y1 - y0 + 1), 0);
    for (int x = x0; x <= x1; ++x)
      ex[x - x0] = k * (std::erf((x + 0.5 - cx) / s.r) - std::erf((x - 0.5 - cx) / s.r));
    for (int y = y0; y <= y1; ++y)
      ey[y - y0] = k * (std::erf((y + 0.5 - cy) / s.r) - std::erf((y - 0.5 - cy) / s.r));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x)
        acc[static_cast<std::size_t>(y) * image.width + x] += s.a * ex[x - x0] * ey[y - y0];
  }
  f.pixels.resize(acc.size());
  std::normal_distribution<double> noise(0, noise_counts > 0 ? noise_counts : 1);
  const double top = bits > 0 ? std::ldexp(1.0, bits) - 1 : 0;
  for (std::size_t i = 0; i < acc.size(); ++i) {
    double v = acc[i];
    if (bits > 0) {
      if (noise_counts > 0) v += noise(rng);
      v = std::clamp(std::round(v), 0.0, top);
    }
    f.pixels[i] = static_cast<float>(v);
  }
  return f;
}

void CantileverCameraOptions::validate() const {
  if (width < 120 || height < 40)
    throw std::invalid_argument("cantilever camera " + std::to_string(width) + " x " +
                                std::to_string(height) + " px: at least 120 x 40");
  if (!(frame_rate_hz > 0) || frames < 2)
    throw std::invalid_argument("cantilever camera: frame rate " + detail::number(frame_rate_hz) +
                                " Hz and " + std::to_string(frames) +
                                " frames: need a positive rate and at least 2 frames");
  if (!(f1_hz > 0) || f1_hz * 6.267 >= 0.4 * frame_rate_hz)
    throw std::invalid_argument("cantilever camera: f1 " + detail::number(f1_hz) +
                                " Hz puts its second mode (" + detail::number(6.267 * f1_hz) +
                                " Hz) above 0.4 x the frame rate");
  if (!(zeta >= 0 && zeta < 1))
    throw std::invalid_argument("cantilever camera: zeta " + detail::number(zeta));
}

void write_photron(const std::string& cih_path, int width, int height, double frame_rate_hz,
                   int bits, const std::function<bool(io::Frame&)>& next_frame) {
  if (bits != 8 && bits != 12 && bits != 16)
    throw std::invalid_argument(cih_path + ": bits " + std::to_string(bits) + ": 8, 12 or 16");
  if ((bits == 12 && (static_cast<long>(width) * height) % 2) || width < 1 || height < 1)
    throw std::invalid_argument(cih_path + ": " + std::to_string(width) + " x " +
                                std::to_string(height) + " px cannot be written as " +
                                std::to_string(bits) + "-bit mraw");
  std::filesystem::path raw = cih_path;
  raw.replace_extension(".mraw");
  std::ofstream out(raw, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error(raw.string() + ": cannot write");
  io::Frame f;
  std::string bytes;
  long count = 0;
  const double top = std::ldexp(1.0, bits) - 1;
  while (next_frame(f)) {
    if (f.width != width || f.height != height)
      throw std::invalid_argument(cih_path + ": frame " + std::to_string(count) + " is " +
                                  std::to_string(f.width) + " x " + std::to_string(f.height) +
                                  ", not " + std::to_string(width) + " x " +
                                  std::to_string(height));
    bytes.clear();
    auto value = [&](std::size_t i) {
      return static_cast<unsigned>(
          std::clamp(std::round(static_cast<double>(f.pixels[i])), 0.0, top));
    };
    const std::size_t n = f.pixels.size();
    if (bits == 8) {
      for (std::size_t i = 0; i < n; ++i) bytes.push_back(static_cast<char>(value(i)));
    } else if (bits == 16) {
      for (std::size_t i = 0; i < n; ++i) {
        bytes.push_back(static_cast<char>(value(i) & 0xFF));
        bytes.push_back(static_cast<char>(value(i) >> 8));
      }
    } else {
      for (std::size_t i = 0; i + 1 < n; i += 2) {
        const unsigned a = value(i), b = value(i + 1);
        bytes.push_back(static_cast<char>(a >> 4));
        bytes.push_back(static_cast<char>(((a & 0xF) << 4) | (b >> 8)));
        bytes.push_back(static_cast<char>(b & 0xFF));
      }
    }
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    ++count;
  }
  out.close();
  if (!out) throw std::runtime_error(raw.string() + ": write failed");
  std::ofstream header(cih_path, std::ios::trunc);
  header
      << "#Camera Information Header\nCamera Type : modalab simulated camera\nRecord Rate(fps) : "
      << detail::precise(frame_rate_hz) << "\nShutter Speed(s) : 1/"
      << detail::precise(frame_rate_hz) << "\nTotal Frame : " << count
      << "\nStart Frame : 0\nSave Step : 1\nImage Width : " << width
      << "\nImage Height : " << height << "\nColor Type : Mono\nColor Bit : " << bits
      << "\nFile Format : MRaw\nEffectiveBit Depth : " << (bits == 8 ? 8 : 12)
      << "\nEffectiveBit Side : Lower\nComment Text : written by modalab\n\nEND\n";
  if (!header) throw std::runtime_error(cih_path + ": write failed");
}

CantileverRecording write_cantilever_recording(const std::string& cih_path,
                                               const CantileverCameraOptions& o,
                                               const std::function<void(double)>& progress) {
  o.validate();
  // Clamped-free Euler-Bernoulli beam: βL = 1.8751 and 4.6941, f2 / f1 = (β2 / β1)².
  constexpr double kBeta1 = 1.8751040687, kBeta2 = 4.6940911330;
  const double x_clamp = 15, length = o.width - 30;
  auto shape = [&](double x, double beta_l) {
    const double xi = std::clamp((x - x_clamp) / length, 0.0, 1.0), b = beta_l * xi;
    const double sigma =
        (std::cosh(beta_l) + std::cos(beta_l)) / (std::sinh(beta_l) + std::sin(beta_l));
    return 0.5 * ((std::cosh(b) - std::cos(b)) - sigma * (std::sinh(b) - std::sin(b)));
  };
  const double tip1 = shape(x_clamp + length, kBeta1), tip2 = shape(x_clamp + length, kBeta2);
  const double f1 = o.f1_hz, f2 = o.f1_hz * (kBeta2 / kBeta1) * (kBeta2 / kBeta1);
  const SpeckleImage image = speckle_image(o.width, o.height, 0.05, o.seed, 5, o.height - 5);
  std::mt19937 rng(o.seed + 1);
  int k = 0;
  write_photron(cih_path, o.width, o.height, o.frame_rate_hz, 12, [&](io::Frame& f) {
    if (k >= o.frames) return false;
    const double t = k / o.frame_rate_hz;
    auto decay = [&](double f_hz, double amplitude) {
      if (k == 0) return 0.0;  // the reference frame: at rest, then released
      const double w = 2 * std::numbers::pi * f_hz;
      return amplitude * std::exp(-o.zeta * w * t) *
             std::cos(w * std::sqrt(1 - o.zeta * o.zeta) * t);
    };
    const double q1 = decay(f1, o.tip1_px / tip1), q2 = decay(f2, o.tip2_px / tip2);
    f = render_speckles(
        image,
        [&](double x, double, double& dx, double& dy) {
          dx = 0;
          dy = q1 * shape(x, kBeta1) + q2 * shape(x, kBeta2);
        },
        o.noise_counts, 12, rng);
    if (progress && k % 50 == 0) progress(static_cast<double>(k) / o.frames);
    ++k;
    return true;
  });
  const double step = std::floor((o.width - 60) / 9.0);
  CantileverRecording r;
  r.frequencies_hz = {f1, f2};
  r.grid = std::to_string(45) + "," + std::to_string(o.height / 2) + "," +
           std::to_string(45 + 9 * static_cast<int>(step)) + "," + std::to_string(o.height / 2) +
           "," + std::to_string(static_cast<int>(step));
  return r;
}

}  // namespace modalab::core::sim
