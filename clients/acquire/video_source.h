// `modalab-acquire video`: a camera recording (or a live camera) as a run of displacement
// channels, tracked frame by frame as the streamer asks for samples (CONTRACT.md
// "modalab-acquire", docs/camera.md).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "clients/acquire/streamer.h"

namespace modalab::clients {

struct VideoRequest {
  std::string source;    // recording path or pattern; empty with device >= 0
  int device = -1;       // live camera index
  std::string points;    // "X,Y;X,Y;..." (px)
  std::string grid;      // "X0,Y0,X1,Y1,STEP"
  std::string features;  // "X0,Y0,X1,Y1,N"
  std::string method = "lk";
  int subset_px = 21;
  double scale_mm_per_px = 0;  // 0: the header's scale, else pixels
  double fps = 0;              // 0: the recording's
  std::string frames;          // "FIRST:LAST" (0-based, inclusive); "" all
  std::string test_kind;       // "" : ambient
};

// Per point, how tracking went (the streamed samples of a lost frame hold the point's last
// good displacement; these figures say where).
struct PointReport {
  double x = 0, y = 0;  // reference position, px
  std::int64_t lost_frames = 0;
  std::int64_t first_lost = -1;  // frame index of the first lost frame
  float min_quality = 1;
};

class VideoSource : public BlockSource {
 public:
  virtual const std::vector<PointReport>& reports() const = 0;
  virtual double tracking_seconds() const = 0;
  virtual std::string method() const = 0;
};

// Opens the recording, chooses the points on its first frame (of --frames) and prepares
// the tracker. Throws std::invalid_argument naming the option or the file's field.
std::unique_ptr<VideoSource> open_video_source(const VideoRequest& request);

}  // namespace modalab::clients
