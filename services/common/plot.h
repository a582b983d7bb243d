// PNG figures with OpenCV: stacked line plots with labelled axes. The one plotting path
// every service and client uses (time histories now; stabilization diagrams, FRF fits,
// step responses later).
#pragma once

#include <string>
#include <vector>

namespace modalab::services {

struct Series {
  std::vector<double> x, y;
  std::string label;
  int color = -1;  // index into the palette; -1: next
  bool markers = false;  // circles at the points instead of a line (eigenvalue planes)
};

struct Panel {
  std::string title, xlabel, ylabel;
  std::vector<Series> series;
  bool log_y = false;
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

// "Nice" axis ticks covering [lo, hi]: about `target` round values (1, 2, 5 × 10^k).
std::vector<double> nice_ticks(double lo, double hi, int target = 6);

}  // namespace modalab::services
