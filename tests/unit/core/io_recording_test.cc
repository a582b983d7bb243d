// The camera recording readers: every format against files written here from the format's
// layout (video_test_util.h), the real recordings in ../shared/data/video, bad files and
// injected read faults.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numeric>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "core/io/recording.h"
#include "tests/unit/core/io_test_util.h"
#include "tests/unit/core/video_test_util.h"

namespace modalab::core::io {
namespace {

using modalab::core::io::testing::ScratchDir;
namespace t = modalab::test;

std::filesystem::path shared_video(const std::string& name) {
  return std::filesystem::path(MODALAB_SHARED_DATA) / "video" / name;
}

// Frames of integer values spanning 0..2^bits - 1: a ramp (both extremes) plus a per-frame
// offset, so a swapped byte, nibble or row shows.
std::vector<std::vector<std::uint16_t>> test_frames(int width, int height, int count, int bits) {
  const std::uint32_t top = (1u << bits) - 1;
  std::vector<std::vector<std::uint16_t>> frames(count, std::vector<std::uint16_t>(width * height));
  for (int k = 0; k < count; ++k)
    for (int i = 0; i < width * height; ++i)
      frames[k][i] = static_cast<std::uint16_t>(
          (static_cast<std::uint64_t>(i) * 2654435761u + k * 977u) % (top + 1));
  frames[0][0] = 0;
  frames[0][1] = static_cast<std::uint16_t>(top);
  return frames;
}

void expect_frames(FrameSource& source, const std::vector<std::vector<std::uint16_t>>& expected,
                   int shift = 0) {
  Frame f;
  for (std::size_t k = 0; k < expected.size(); ++k) {
    ASSERT_TRUE(source.next(f)) << "frame " << k;
    ASSERT_EQ(f.index, static_cast<std::int64_t>(k));
    ASSERT_EQ(f.pixels.size(), expected[k].size());
    for (std::size_t i = 0; i < f.pixels.size(); ++i)
      ASSERT_EQ(f.pixels[i], static_cast<float>(expected[k][i] >> shift))
          << "frame " << k << " pixel " << i;
  }
  EXPECT_FALSE(source.next(f));
}

TEST(PhotronReader, ReadsEightTwelvePackedAndSixteenBitThroughCihAndCihx) {
  ScratchDir dir;
  for (int bits : {8, 12, 16})
    for (bool xml : {false, true}) {
      const auto frames = test_frames(24, 6, 5, bits);
      const std::string stem =
          (dir.path() / ("rec" + std::to_string(bits) + (xml ? "x" : ""))).string();
      t::write_file(stem + ".mraw", t::pack_mraw(frames, bits));
      t::write_file(stem + (xml ? ".cihx" : ".cih"),
                    xml ? t::cihx_text(24, 6, 5, bits, 20000, 4)
                        : t::cih_text(24, 6, 5, bits, 20000, 4, bits, "Lower"));
      auto source = open_recording(stem + (xml ? ".cihx" : ".cih"));
      const RecordingInfo& info = source->info();
      SCOPED_TRACE(stem);
      EXPECT_EQ(info.format, RecordingFormat::kPhotronMraw);
      EXPECT_EQ(info.width, 24);
      EXPECT_EQ(info.height, 6);
      EXPECT_EQ(info.frame_count, 5);
      EXPECT_EQ(info.stored_bits, bits);
      EXPECT_EQ(info.save_step, 4);
      EXPECT_DOUBLE_EQ(info.record_rate_hz, 20000);
      EXPECT_DOUBLE_EQ(info.frame_rate_hz, 5000);  // saved frames: record rate / save step
      EXPECT_EQ(info.camera, "modalab test camera");
      expect_frames(*source, frames);
      // Seeking back reads the same frame again.
      source->seek(3);
      Frame f;
      ASSERT_TRUE(source->next(f));
      EXPECT_EQ(f.index, 3);
      EXPECT_EQ(f.pixels[7], frames[3][7]);
    }
}

TEST(PhotronReader, SixteenBitHigherSideIsShiftedToTheEffectiveBits) {
  ScratchDir dir;
  auto frames = test_frames(8, 4, 2, 12);
  for (auto& f : frames)
    for (auto& v : f) v = static_cast<std::uint16_t>(v << 4);  // 12 significant bits, upper side
  const std::string stem = (dir.path() / "high").string();
  t::write_file(stem + ".mraw", t::pack_mraw(frames, 16));
  t::write_file(stem + ".cih", t::cih_text(8, 4, 2, 16, 1000, 1, 12, "Higher"));
  auto source = open_recording(stem + ".cih");
  EXPECT_EQ(source->info().effective_bits, 12);
  expect_frames(*source, frames, 4);
}

TEST(PhotronReader, CihxScaleInMillimetresIsApplied) {
  ScratchDir dir;
  const std::string stem = (dir.path() / "scaled").string();
  t::write_file(stem + ".mraw", t::pack_mraw(test_frames(8, 4, 1, 8), 8));
  t::write_file(stem + ".cihx", t::cihx_text(8, 4, 1, 8, 1000, 1, "um", 47.5));
  EXPECT_NEAR(open_recording(stem + ".cihx")->info().mm_per_px, 0.0475, 1e-12);
}

TEST(PhotronReader, TheRealShowcaseRecording) {
  const auto cih = shared_video("data_showcase.cih");
  auto source = open_recording(cih.string());
  const RecordingInfo& info = source->info();
  // The header's word: 640 x 40, 75 frames, 8-bit of a 12-bit sensor, 15000 fps saving
  // every 100th frame.
  EXPECT_EQ(info.width, 640);
  EXPECT_EQ(info.height, 40);
  EXPECT_EQ(info.frame_count, 75);
  EXPECT_EQ(info.stored_bits, 8);
  EXPECT_EQ(info.save_step, 100);
  EXPECT_DOUBLE_EQ(info.record_rate_hz, 15000);
  EXPECT_DOUBLE_EQ(info.frame_rate_hz, 150);
  EXPECT_EQ(info.camera, "FASTCAM SA-Z type 2100K-M-64GB");
  EXPECT_EQ(info.mm_per_px, 0);  // the numeric unit code is not applied ...
  bool scale_note = false;       // ... and the user is told so
  for (const auto& n : info.notes)
    scale_note |= n.find("Scale Pixel Size 47.1930") != std::string::npos;
  EXPECT_TRUE(scale_note);
  // Every pixel of every frame is the file's byte (8-bit data is the pixel values, in order).
  std::ifstream raw(shared_video("data_showcase.mraw"), std::ios::binary);
  std::vector<char> bytes(640 * 40);
  Frame f;
  for (int k = 0; k < 75; ++k) {
    ASSERT_TRUE(source->next(f));
    raw.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    for (std::size_t i = 0; i < bytes.size(); i += 97)
      ASSERT_EQ(f.pixels[i], static_cast<float>(static_cast<unsigned char>(bytes[i]))) << k;
  }
  EXPECT_FALSE(source->next(f));
}

TEST(PhotronReader, BadHeadersAndDataNameTheFileAndField) {
  ScratchDir dir;
  const std::string stem = (dir.path() / "bad").string();
  const auto frames = test_frames(8, 4, 3, 8);
  t::write_file(stem + ".mraw", t::pack_mraw(frames, 8).substr(0, 8 * 4 * 3 - 5));
  t::write_file(stem + ".cih", t::cih_text(8, 4, 3, 8, 1000, 1));
  std::string e =
      modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("bad.mraw: holds 91 bytes"), std::string::npos) << e;
  EXPECT_NE(e.find("truncated raw data"), std::string::npos) << e;

  t::write_file(stem + ".mraw", t::pack_mraw(frames, 8) + "extra");
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("header and size disagree"), std::string::npos) << e;

  t::write_file(stem + ".cih", t::cih_text(8, 4, 3, 10, 1000, 1));
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("bad.cih: field 'Color Bit' is 10: unsupported bit depth"), std::string::npos)
      << e;

  std::string text = t::cih_text(8, 4, 3, 8, 1000, 1);
  text.replace(text.find("Image Width : 8"), 15, "Image Width : eight");
  t::write_file(stem + ".cih", text);
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("field 'Image Width' is 'eight', not a number"), std::string::npos) << e;

  text = t::cih_text(8, 4, 3, 8, 1000, 1);
  text.erase(text.find("Total Frame"),
             text.find('\n', text.find("Total Frame")) - text.find("Total Frame") + 1);
  t::write_file(stem + ".cih", text);
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("field 'Total Frame' is missing"), std::string::npos) << e;

  text = t::cih_text(8, 4, 3, 8, 1000, 1);
  text.replace(text.find("Color Type : Mono"), 17, "Color Type : Color");
  t::write_file(stem + ".cih", text);
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("only Mono recordings"), std::string::npos) << e;

  // A header declaring a frame too large to allocate: refused before the data is looked at.
  t::write_file(stem + ".cih", t::cih_text(65536, 65536, 1, 8, 1000, 1));
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cih"); });
  EXPECT_NE(e.find("Image Width x Image Height (65536 x 65536) is 4294967296, more than the limit"),
            std::string::npos)
      << e;

  t::write_file(stem + ".cihx", t::cihx_text(8, 4, 3, 8, 1000, 1).substr(0, 200));
  e = modalab::test::error_message<std::exception>([&] { open_recording(stem + ".cihx"); });
  EXPECT_NE(e.find("no <cih> element"), std::string::npos) << e;

  e = modalab::test::error_message<std::exception>(
      [&] { open_recording((dir.path() / "missing.cih").string()); });
  EXPECT_NE(e.find("missing.cih: cannot open: No such file or directory"), std::string::npos) << e;
}

// A file whose reads fail from byte `fail_from` on, as a failing disk does.
class FailingFile : public ByteFile {
 public:
  FailingFile(std::unique_ptr<ByteFile> inner, std::uint64_t fail_from)
      : inner_(std::move(inner)), fail_from_(fail_from) {}
  std::uint64_t size() const override { return inner_->size(); }
  bool read_at(std::uint64_t offset, std::size_t n, char* out, std::string& reason) override {
    if (offset + n > fail_from_) {
      reason = "Input/output error";
      return false;
    }
    return inner_->read_at(offset, n, out, reason);
  }

 private:
  std::unique_ptr<ByteFile> inner_;
  std::uint64_t fail_from_;
};

TEST(PhotronReader, AReadErrorMidRecordingNamesTheFrameAndKeepsTheFramesBefore) {
  ScratchDir dir;
  const std::string stem = (dir.path() / "faulty").string();
  const auto frames = test_frames(8, 4, 6, 16);
  t::write_file(stem + ".mraw", t::pack_mraw(frames, 16));
  t::write_file(stem + ".cih", t::cih_text(8, 4, 6, 16, 1000, 1));
  RecordingOptions options;
  options.open_file = [](const std::filesystem::path& p) -> std::unique_ptr<ByteFile> {
    auto inner = open_byte_file(p);
    if (p.extension() != ".mraw") return inner;
    return std::make_unique<FailingFile>(std::move(inner), 3 * 8 * 4 * 2 + 10);  // inside frame 3
  };
  auto source = open_recording(stem + ".cih", options);
  Frame f;
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(source->next(f));
  const std::string e = modalab::test::error_message<std::exception>([&] { source->next(f); });
  EXPECT_NE(e.find("faulty.mraw: frame 3: Input/output error"), std::string::npos) << e;
}

TEST(CineReader, ReadsEightSixteenAndBothPackedFormats) {
  ScratchDir dir;
  struct Case {
    int bit_count;
    std::uint32_t compression;
    int bits;
  };
  for (const Case c : {Case{8, 0, 8}, Case{16, 0, 12}, Case{16, 256, 10}, Case{16, 1024, 12}}) {
    SCOPED_TRACE(std::to_string(c.bit_count) + "/" + std::to_string(c.compression));
    const auto frames = test_frames(16, 6, 4, c.bits);
    const std::string path = (dir.path() / ("r" + std::to_string(c.compression) + "_" +
                                            std::to_string(c.bit_count) + ".cine"))
                                 .string();
    t::write_file(path, t::cine_bytes(16, 6, frames, c.bit_count, c.compression, 2500, c.bits));
    auto source = open_recording(path);
    const RecordingInfo& info = source->info();
    EXPECT_EQ(info.format, RecordingFormat::kPhantomCine);
    EXPECT_EQ(info.width, 16);
    EXPECT_EQ(info.height, 6);
    EXPECT_EQ(info.frame_count, 4);
    EXPECT_DOUBLE_EQ(info.frame_rate_hz, 2500);
    EXPECT_EQ(info.effective_bits, c.bits);
    expect_frames(*source, frames);  // rows come back top-down
  }
}

TEST(CineReader, TheRealSmallCine) {
  auto source = open_recording(shared_video("data_small_cine.cine").string());
  const RecordingInfo& info = source->info();
  EXPECT_EQ(info.width, 256);
  EXPECT_EQ(info.height, 32);
  EXPECT_EQ(info.frame_count, 235);
  EXPECT_EQ(info.stored_bits, 10);  // biCompression 256: 10-bit packed
  EXPECT_EQ(info.effective_bits, 10);
  EXPECT_DOUBLE_EQ(info.frame_rate_hz, 100);
  ASSERT_FALSE(info.notes.empty());
  // Decoded right, neighbouring pixels correlate (a wrong unpacking gives noise) and all
  // values are 10-bit codes.
  Frame f;
  int frames = 0, blank = 0;
  while (source->next(f)) {
    ++frames;
    const auto [lo, hi] = std::minmax_element(f.pixels.begin(), f.pixels.end());
    if (*hi - *lo < 8) {  // the recording's last frame is blank (5 distinct byte values)
      ++blank;
      continue;
    }
    double sxy = 0, sxx = 0,
           mean = std::accumulate(f.pixels.begin(), f.pixels.end(), 0.0) / f.pixels.size();
    for (int y = 0; y < f.height; ++y)
      for (int x = 0; x + 1 < f.width; ++x) {
        const double a = f.at(x, y) - mean, b = f.at(x + 1, y) - mean;
        sxy += a * b;
        sxx += a * a;
        ASSERT_LE(f.at(x, y), 1023);
      }
    ASSERT_GT(sxy / sxx, 0.8) << "frame " << f.index;
  }
  EXPECT_EQ(frames, 235);
  EXPECT_LE(blank, 1);
}

TEST(CineReader, BadFilesNameTheField) {
  ScratchDir dir;
  const auto frames = test_frames(16, 6, 3, 8);
  const std::string good = t::cine_bytes(16, 6, frames, 8, 0, 1000, 8);
  const std::string path = (dir.path() / "bad.cine").string();
  auto with = [&](std::string bytes) {
    t::write_file(path, bytes);
    return modalab::test::error_message<std::exception>([&] {
      auto s = open_recording(path);
      Frame f;
      while (s->next(f)) {
      }
    });
  };
  std::string b = good;
  b[0] = 'X';
  EXPECT_NE(with(b).find("not a cine file"), std::string::npos);
  b = good;
  b[44 + 14] = 24;  // biBitCount
  EXPECT_NE(with(b).find("field 'biBitCount' is 24: unsupported bit depth"), std::string::npos)
      << with(b);
  b = good;
  b[4] = 1;  // Compression: JPEG
  EXPECT_NE(with(b).find("field 'Compression' is 1 (JPEG)"), std::string::npos) << with(b);
  b = good;
  b[44 + 16] = 7;  // biCompression
  EXPECT_NE(with(b).find("field 'biCompression' is 7"), std::string::npos) << with(b);
  std::string e = with(good.substr(0, good.size() - 20));
  EXPECT_NE(e.find("bad.cine: frame 2: image data: only"), std::string::npos) << e;
  b = good;
  t::set32(b, 44 + 4, 60000);  // biWidth
  t::set32(b, 44 + 8, 60000);  // biHeight
  e = with(b);
  EXPECT_NE(e.find("biWidth x biHeight (60000 x 60000) is 3600000000, more than the limit"),
            std::string::npos)
      << e;
  b = good;
  t::set32(b, 20, 0xFFFFFFF0u);  // ImageCount: the offset table would be 32 GB
  e = with(b);
  EXPECT_NE(e.find("image offsets (OffImageOffsets)"), std::string::npos) << e;
  e = with(good.substr(0, 84 + 5740 + 8));
  EXPECT_NE(e.find("image offsets (OffImageOffsets) at offset 5824"), std::string::npos) << e;
  b = good;
  t::set32(b, 84 + 5740 + 24 + 4, 77);  // frame 0's ImageSize
  e = with(b);
  EXPECT_NE(e.find("frame 0: image size 77 bytes, the header (16 x 6, 8 bit) needs 96"),
            std::string::npos)
      << e;
}

TEST(ImageSequenceReader, PatternAndFolderOfEightAndSixteenBitImages) {
  ScratchDir dir;
  for (int bits : {8, 16}) {
    const auto frames = test_frames(20, 10, 4, bits);
    const auto folder = dir.path() / ("png" + std::to_string(bits));
    std::filesystem::create_directories(folder);
    for (int k = 0; k < 4; ++k) {
      cv::Mat m(10, 20, bits == 8 ? CV_8U : CV_16U);
      for (int i = 0; i < 200; ++i) {
        if (bits == 8)
          m.at<std::uint8_t>(i / 20, i % 20) = static_cast<std::uint8_t>(frames[k][i]);
        else
          m.at<std::uint16_t>(i / 20, i % 20) = frames[k][i];
      }
      char name[64];
      std::snprintf(name, sizeof name, "frame_%05d.%s", k + 1, k % 2 ? "tif" : "png");
      ASSERT_TRUE(cv::imwrite((folder / name).string(), m));
    }
    RecordingOptions options;
    options.fps = 500;
    // Index 1 first (there is no frame_00000).
    auto pattern = open_recording((folder / "frame_%05d.png").string(), options);
    EXPECT_EQ(pattern->info().frame_count, 1);  // .png only at odd positions: 1 and then 2 is .tif
    auto source = open_recording(folder.string(), options);
    EXPECT_EQ(source->info().format, RecordingFormat::kImageSequence);
    EXPECT_EQ(source->info().frame_count, 4);
    EXPECT_EQ(source->info().stored_bits, bits);
    EXPECT_DOUBLE_EQ(source->info().frame_rate_hz, 500);
    expect_frames(*source, frames);
  }
  const std::string e = modalab::test::error_message<std::exception>(
      [&] { open_recording((dir.path() / "png8").string()); });
  EXPECT_NE(e.find("an image sequence has no frame rate: give --fps"), std::string::npos) << e;
  RecordingOptions options;
  options.fps = 10;
  std::filesystem::create_directories(dir.path() / "empty");
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              open_recording((dir.path() / "empty").string(), options);
            }).find("holds no PNG or TIFF"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              open_recording((dir.path() / "none_%04d.png").string(), options);
            }).find("no file matches the pattern"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              open_recording((dir.path() / "bad_%s.png").string(), options);
            }).find("not a printf pattern"),
            std::string::npos);
  // A damaged image mid-sequence names the file and frame.
  t::write_file((dir.path() / "png8" / "frame_00003.png").string(), "not a png");
  auto source = open_recording((dir.path() / "png8").string(), options);
  Frame f;
  ASSERT_TRUE(source->next(f));
  ASSERT_TRUE(source->next(f));
  const std::string damaged =
      modalab::test::error_message<std::exception>([&] { source->next(f); });
  EXPECT_NE(damaged.find("frame_00003.png: frame 2: not an image OpenCV decodes"),
            std::string::npos)
      << damaged;
}

TEST(VideoFileReader, LosslessAviRoundTripAndItsFrameRate) {
  ScratchDir dir;
  const std::string path = (dir.path() / "clip.avi").string();
  const auto frames = test_frames(32, 16, 6, 8);
  {
    cv::VideoWriter writer(path, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 240.0,
                           cv::Size(32, 16), false);
    ASSERT_TRUE(writer.isOpened()) << "OpenCV's FFmpeg cannot write FFV1";
    for (const auto& fr : frames) {
      cv::Mat m(16, 32, CV_8U);
      for (int i = 0; i < 512; ++i)
        m.at<std::uint8_t>(i / 32, i % 32) = static_cast<std::uint8_t>(fr[i]);
      writer.write(m);
    }
  }
  auto source = open_recording(path);
  EXPECT_EQ(source->info().format, RecordingFormat::kVideoFile);
  EXPECT_EQ(source->info().width, 32);
  EXPECT_EQ(source->info().height, 16);
  EXPECT_DOUBLE_EQ(source->info().frame_rate_hz, 240);
  expect_frames(*source, frames);  // FFV1 is lossless
  RecordingOptions options;
  options.fps = 1000;
  EXPECT_DOUBLE_EQ(open_recording(path, options)->info().frame_rate_hz, 1000);
  t::write_file((dir.path() / "junk.avi").string(), "RIFF junk");
  const std::string e = modalab::test::error_message<std::exception>(
      [&] { open_recording((dir.path() / "junk.avi").string()); });
  EXPECT_NE(e.find("junk.avi: not a recording modalab reads"), std::string::npos) << e;
}

TEST(CameraReader, AMissingDeviceIsAClearError) {
  const std::string e = modalab::test::error_message<std::exception>([] { open_camera(57); });
  EXPECT_NE(e.find("camera 57 cannot be opened"), std::string::npos) << e;
  EXPECT_NE(modalab::test::error_message<std::exception>([] {
              open_camera(-1);
            }).find("must be 0 or more"),
            std::string::npos);
}

}  // namespace
}  // namespace modalab::core::io
