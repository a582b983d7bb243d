#include "services/common/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace modalab::services {
namespace {

const cv::Scalar kPalette[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                               {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127},
                               {34, 189, 188},  {207, 190, 23}};  // BGR, matplotlib's tab10
const cv::Scalar kInk{30, 30, 30}, kGrid{225, 225, 225}, kGridMinor{242, 242, 242},
    kWhite{255, 255, 255};
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

std::string fmt_tick(double v) {
  char buf[32];
  const double a = std::abs(v);
  if (v == 0) return "0";
  if (a >= 1e4 || a < 1e-3)
    std::snprintf(buf, sizeof buf, "%.1e", v);
  else
    std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

void text(cv::Mat& img, const std::string& s, cv::Point p, double scale = 0.42, int thick = 1,
          bool right = false, bool center = false) {
  int base = 0;
  cv::Size sz = cv::getTextSize(s, kFont, scale, thick, &base);
  if (right) p.x -= sz.width;
  if (center) p.x -= sz.width / 2;
  cv::putText(img, s, p, kFont, scale, kInk, thick, cv::LINE_AA);
}

}  // namespace

void FigureOptions::validate() const {
  if (width < 200 || width > 10000)
    throw std::invalid_argument("plot: width must be 200..10000 px");
  if (panel_height < 80 || panel_height > 4000)
    throw std::invalid_argument("plot: panel height must be 80..4000 px");
}

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!(hi > lo)) return {lo};
  const double raw = (hi - lo) / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  // The round step (1, 2, 5 or 10 × 10^k) nearest to the raw step, on a log scale.
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (std::abs(std::log(m * mag / raw)) < std::abs(std::log(step / raw))) step = m * mag;
  std::vector<double> t;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step)
    t.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
  return t;
}

std::vector<double> log_ticks(double lo, double hi, int max_decades) {
  std::vector<double> t;
  if (!(lo > 0) || !(hi > lo) || !std::isfinite(hi)) return t;
  // A hair of slack so that a range ending exactly on a decade keeps it.
  const double a = std::log10(lo) - 1e-9, b = std::log10(hi) + 1e-9;
  const int k0 = int(std::ceil(a)), k1 = int(std::floor(b));
  const int decades = k1 - k0 + 1;
  if (decades >= 2) {
    const int step =
        std::max(1, (decades + std::max(1, max_decades) - 1) / std::max(1, max_decades));
    for (int k = k0; k <= k1; k += step) t.push_back(std::pow(10.0, k));
    return t;
  }
  for (int k = int(std::floor(a)); k <= int(std::ceil(b)); ++k)
    for (double m : {1.0, 2.0, 5.0}) {
      const double v = m * std::pow(10.0, k), lv = std::log10(v);
      if (lv >= a && lv <= b) t.push_back(v);
    }
  return t;
}

void write_png(const std::string& file, const std::vector<Panel>& panels, const FigureOptions& o) {
  o.validate();
  const int top = o.title.empty() ? 10 : 40;
  const int H = top + int(panels.size()) * o.panel_height + 10;
  cv::Mat img(H, o.width, CV_8UC3, kWhite);
  if (!o.title.empty()) text(img, o.title, {o.width / 2, 26}, 0.65, 1, false, true);
  const int left = 90, right = 20;
  for (size_t k = 0; k < panels.size(); ++k) {
    const Panel& p = panels[k];
    const int y0 = top + int(k) * o.panel_height + 22, y1 = top + int(k + 1) * o.panel_height - 34;
    const int x0 = left, x1 = o.width - right;
    // Data range.
    double xlo = INFINITY, xhi = -INFINITY, ylo = INFINITY, yhi = -INFINITY;
    auto yval = [&](double y) { return p.log_y ? (y > 0 ? std::log10(y) : NAN) : y; };
    auto xval = [&](double x) { return p.log_x ? (x > 0 ? std::log10(x) : NAN) : x; };
    double olo = INFINITY, ohi = -INFINITY;  // the overlay series' own range
    auto oval = [](const Series& s, double y) {
      return s.log_overlay ? (y > 0 ? std::log10(y) : NAN) : y;
    };
    for (const auto& s : p.series)
      for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
        if (s.overlay) {
          const double y = oval(s, s.y[i]), x = xval(s.x[i]);
          if (std::isfinite(y) && std::isfinite(x)) {
            olo = std::min(olo, y), ohi = std::max(ohi, y);
            xlo = std::min(xlo, x), xhi = std::max(xhi, x);  // it spans the x axis too
          }
          continue;
        }
        const double y = yval(s.y[i]), x = xval(s.x[i]);
        if (!std::isfinite(x) || !std::isfinite(y)) continue;
        xlo = std::min(xlo, x);
        xhi = std::max(xhi, x);
        ylo = std::min(ylo, y);
        yhi = std::max(yhi, y);
      }
    if (!std::isfinite(xlo)) xlo = 0, xhi = 1;
    if (!std::isfinite(ylo)) ylo = 0, yhi = 1;
    if (xhi == xlo) xhi = xlo + 1;
    if (yhi == ylo) ylo -= 1, yhi += 1;
    const double pad = 0.05 * (yhi - ylo);
    ylo -= pad;
    yhi += pad;
    if (std::isfinite(p.y_min) && std::isfinite(p.y_max) && p.y_min < p.y_max)
      ylo = yval(p.y_min), yhi = yval(p.y_max);
    if (!(ohi > olo)) ohi = olo + 1;
    auto X = [&](double x) { return int(std::lround(x0 + (x - xlo) / (xhi - xlo) * (x1 - x0))); };
    auto Y = [&](double y) { return int(std::lround(y1 - (y - ylo) / (yhi - ylo) * (y1 - y0))); };
    if (p.log_x) {
      // Light lines at 2..9 × 10^k, labelled lines at the log_ticks.
      for (int k = int(std::floor(xlo)); k <= int(std::ceil(xhi)); ++k)
        for (int m = 2; m <= 9; ++m) {
          const double t = k + std::log10(double(m));
          if (t > xlo && t < xhi) cv::line(img, {X(t), y0}, {X(t), y1}, kGridMinor, 1);
        }
      for (double v : log_ticks(std::pow(10.0, xlo), std::pow(10.0, xhi))) {
        const double t = std::log10(v);
        cv::line(img, {X(t), y0}, {X(t), y1}, kGrid, 1);
        text(img, fmt_tick(v), {X(t), y1 + 15}, 0.38, 1, false, true);
      }
    } else {
      for (double t : nice_ticks(xlo, xhi, 10)) {
        cv::line(img, {X(t), y0}, {X(t), y1}, kGrid, 1);
        text(img, fmt_tick(t), {X(t), y1 + 15}, 0.38, 1, false, true);
      }
    }
    for (double t : nice_ticks(ylo, yhi, 4)) {
      cv::line(img, {x0, Y(t)}, {x1, Y(t)}, kGrid, 1);
      text(img, p.log_y ? fmt_tick(std::pow(10.0, t)) : fmt_tick(t), {x0 - 6, Y(t) + 4}, 0.38, 1,
           true);
    }
    cv::rectangle(img, {x0, y0}, {x1, y1}, kInk, 1);
    text(img, p.title, {x0, y0 - 6}, 0.45);
    if (!p.xlabel.empty()) text(img, p.xlabel, {(x0 + x1) / 2, y1 + 30}, 0.4, 1, false, true);
    if (!p.ylabel.empty()) text(img, p.ylabel, {8, (y0 + y1) / 2}, 0.38);
    int next = 0, legend_x = x1 - 8;
    for (const auto& s : p.series) {
      const cv::Scalar c = kPalette[size_t(s.color >= 0 ? s.color : next++) % std::size(kPalette)];
      // An overlay's values mapped onto the panel's y range.
      auto value = [&](double y) {
        if (!s.overlay) return yval(y);
        return ylo + (oval(s, y) - olo) / (ohi - olo) * (yhi - ylo);
      };
      if (s.markers) {
        for (size_t i = 0; i < std::min(s.x.size(), s.y.size()); ++i) {
          const double yv = value(s.y[i]);
          const double xv = xval(s.x[i]);
          if (!std::isfinite(xv) || !std::isfinite(yv)) continue;
          const cv::Point q{X(xv), Y(yv)};
          switch (s.marker) {
            case Marker::kCircle:
              cv::circle(img, q, 4, c, 2, cv::LINE_AA);
              break;
            case Marker::kDot:
              cv::circle(img, q, 2, c, cv::FILLED, cv::LINE_AA);
              break;
            case Marker::kCross:
              cv::line(img, q + cv::Point(-3, -3), q + cv::Point(3, 3), c, 1, cv::LINE_AA);
              cv::line(img, q + cv::Point(-3, 3), q + cv::Point(3, -3), c, 1, cv::LINE_AA);
              break;
            case Marker::kPlus:
              cv::line(img, q + cv::Point(-4, 0), q + cv::Point(4, 0), c, 1, cv::LINE_AA);
              cv::line(img, q + cv::Point(0, -4), q + cv::Point(0, 4), c, 1, cv::LINE_AA);
              break;
            case Marker::kSquare:
              cv::rectangle(img, q + cv::Point(-3, -3), q + cv::Point(3, 3), c, 1);
              break;
          }
        }
      }
      std::vector<cv::Point> pts;
      // Many more points than pixels: draw the min/max envelope per pixel column.
      const size_t n = std::min(s.x.size(), s.y.size());
      pts.reserve(std::min<size_t>(n, size_t(4 * (x1 - x0))));
      int col = INT32_MIN, ymin = 0, ymax = 0;
      auto flush = [&] {
        if (col == INT32_MIN) return;
        pts.push_back({col, ymin});
        if (ymax != ymin) pts.push_back({col, ymax});
      };
      for (size_t i = 0; i < n; ++i) {
        const double yv = value(s.y[i]);
        const double xv = xval(s.x[i]);
        if (!std::isfinite(xv) || !std::isfinite(yv)) continue;
        const int cx = X(xv), cy = std::clamp(Y(yv), y0, y1);
        if (cx != col) {
          flush();
          col = cx;
          ymin = ymax = cy;
        } else {
          ymin = std::min(ymin, cy);
          ymax = std::max(ymax, cy);
        }
      }
      flush();
      if (!s.markers && pts.size() > 1) cv::polylines(img, pts, false, c, 1, cv::LINE_AA);
      if (!s.label.empty()) {
        int base = 0;
        const int w = cv::getTextSize(s.label, kFont, 0.4, 1, &base).width;
        legend_x -= w;
        cv::putText(img, s.label, {legend_x, y0 + 14}, kFont, 0.4, c, 1, cv::LINE_AA);
        legend_x -= 14;
      }
    }
  }
  if (!cv::imwrite(file, img)) throw std::runtime_error(file + ": could not write the PNG");
}

void write_matrix_png(const std::string& file, const std::vector<std::vector<double>>& values,
                      const std::vector<std::string>& row_labels,
                      const std::vector<std::string>& col_labels, const std::string& title,
                      const std::string& row_axis, const std::string& col_axis) {
  const size_t rows = values.size(), cols = rows ? values[0].size() : 0;
  if (row_labels.size() != rows || col_labels.size() != cols)
    throw std::invalid_argument("plot: a " + std::to_string(rows) + "x" + std::to_string(cols) +
                                " matrix needs as many row and column labels");
  for (const auto& r : values)
    if (r.size() != cols) throw std::invalid_argument("plot: matrix rows differ in length");
  const int cell = std::clamp(int(640 / std::max<size_t>({rows, cols, 1})), 18, 64);
  const int left = 110, top = 70, W = left + int(cols) * cell + 30, H = top + int(rows) * cell + 60;
  cv::Mat img(H, std::max(W, 360), CV_8UC3, kWhite);
  text(img, title, {img.cols / 2, 26}, 0.6, 1, false, true);
  if (!col_axis.empty())
    text(img, col_axis, {left + int(cols) * cell / 2, 50}, 0.42, 1, false, true);
  if (!row_axis.empty()) text(img, row_axis, {8, top - 8}, 0.42);
  for (size_t i = 0; i < rows; ++i) {
    text(img, row_labels[i], {left - 6, top + int(i) * cell + cell / 2 + 4}, 0.38, 1, true);
    for (size_t j = 0; j < cols; ++j) {
      const double v = std::clamp(std::isfinite(values[i][j]) ? values[i][j] : 0.0, 0.0, 1.0);
      const int g = int(std::lround(255 * (1 - v)));
      const cv::Point a(left + int(j) * cell, top + int(i) * cell);
      cv::rectangle(img, a, a + cv::Point(cell, cell), cv::Scalar(g, g, g), cv::FILLED);
      cv::rectangle(img, a, a + cv::Point(cell, cell), kGrid, 1);
      if (cell >= 30) {
        char buf[16];
        std::snprintf(buf, sizeof buf, "%.2f", values[i][j]);
        int base = 0;
        const cv::Size sz = cv::getTextSize(buf, kFont, 0.36, 1, &base);
        cv::putText(img, buf, a + cv::Point((cell - sz.width) / 2, cell / 2 + 4), kFont, 0.36,
                    g < 128 ? kWhite : kInk, 1, cv::LINE_AA);
      }
    }
  }
  for (size_t j = 0; j < cols; ++j)
    text(img, col_labels[j], {left + int(j) * cell + cell / 2, top + int(rows) * cell + 16}, 0.38,
         1, false, true);
  if (!cv::imwrite(file, img)) throw std::runtime_error(file + ": could not write the PNG");
}

}  // namespace modalab::services
