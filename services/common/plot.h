// PNG figures with OpenCV: stacked line plots with labelled axes. The one plotting path
// every service and client uses (time histories now; stabilization diagrams, FRF fits,
// step responses later).
#pragma once

#include <cmath>
#include <string>
#include <vector>

namespace modalab::services {

enum class Marker { kCircle, kDot, kCross, kPlus, kSquare };

struct Series {
  std::vector<double> x, y;
  std::string label;
  int color = -1;        // index into the palette; -1: next
  bool markers = false;  // markers at the points instead of a line (eigenvalue planes)
  Marker marker = Marker::kCircle;
  // Drawn against its own, unlabelled y scale stretched over the panel's height (log10 of
  // y when log_overlay): a mode indicator function behind a stabilization diagram.
  bool overlay = false;
  bool log_overlay = true;
};

struct Panel {
  std::string title, xlabel, ylabel;
  std::vector<Series> series;
  bool log_y = false;
  // Logarithmic x axis (x > 0; other points are skipped): ticks at the decades (log_ticks).
  bool log_x = false;
  // A fixed y range (both finite, lo < hi) instead of the data's.
  double y_min = NAN, y_max = NAN;
};

struct FigureOptions {
  int width = 1400;
  int panel_height = 220;
  std::string title;
  void validate() const;  // throws std::invalid_argument
};

// Writes the panels stacked vertically into a PNG. Non-finite points are skipped.
// Throws std::runtime_error naming the file when it cannot be written.
void write_png(const std::string& file, const std::vector<Panel>& panels,
               const FigureOptions& options = {});

// A matrix as a grey-scale heat map with its values printed in the cells (a MAC matrix):
// 0 white .. 1 black. Rows labelled by row_labels (top to bottom), columns by col_labels.
// Throws std::invalid_argument when label counts differ from the matrix, runtime_error
// naming the file when it cannot be written.
void write_matrix_png(const std::string& file, const std::vector<std::vector<double>>& values,
                      const std::vector<std::string>& row_labels,
                      const std::vector<std::string>& col_labels, const std::string& title,
                      const std::string& row_axis, const std::string& col_axis);

// "Nice" axis ticks covering [lo, hi]: about `target` round values (1, 2, 5 × 10^k).
std::vector<double> nice_ticks(double lo, double hi, int target = 6);

// Ticks of a logarithmic axis over [lo, hi] (axis values, 0 < lo < hi), ascending: every
// decade 10^k inside; when fewer than two decades fall inside, also 2·10^k and 5·10^k; when
// more than `max_decades` do, every second (third, ...) decade. Empty for a bad range.
std::vector<double> log_ticks(double lo, double hi, int max_decades = 12);

}  // namespace modalab::services
