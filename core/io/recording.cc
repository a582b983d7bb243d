// Dispatch by source, the file interface, and the two binary camera formats (Photron mraw,
// Phantom cine). The OpenCV-backed sources are in recording_opencv.cc.
#include "core/io/recording.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <optional>
#include <stdexcept>

#include "core/data/limits.h"
#include "core/detail/format.h"
#include "core/io/recording_internal.h"

namespace modalab::core::io {

namespace {

class PosixByteFile : public ByteFile {
 public:
  PosixByteFile(int fd, std::uint64_t size) : fd_(fd), size_(size) {}
  ~PosixByteFile() override { ::close(fd_); }
  std::uint64_t size() const override { return size_; }
  bool read_at(std::uint64_t offset, std::size_t n, char* out, std::string& reason) override {
    std::size_t done = 0;
    while (done < n) {
      const ssize_t got = ::pread(fd_, out + done, n - done, static_cast<off_t>(offset + done));
      if (got < 0) {
        if (errno == EINTR) continue;
        reason = std::strerror(errno);
        return false;
      }
      if (got == 0) {
        reason = "only " + std::to_string(done) + " of " + std::to_string(n) + " bytes at offset " +
                 std::to_string(offset);
        return false;
      }
      done += static_cast<std::size_t>(got);
    }
    return true;
  }

 private:
  int fd_;
  std::uint64_t size_;
};

using core::detail::lower;

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
}

std::unique_ptr<ByteFile> open_with(const RecordingOptions& options,
                                    const std::filesystem::path& p) {
  return options.open_file ? options.open_file(p) : open_byte_file(p);
}

std::string read_all(ByteFile& file, const std::string& path) {
  std::string content(file.size(), '\0');
  std::string reason;
  if (!content.empty() && !file.read_at(0, content.size(), content.data(), reason))
    throw std::invalid_argument(path + ": cannot read: " + reason);
  return content;
}

// ---------------------------------------------------------------- Photron .cih / .cihx

// One header's fields by their .cih names, whichever of the two header kinds it came from.
struct PhotronHeader {
  std::string path;
  bool xml = false;  // names fields by their .cihx element path then
  std::function<std::optional<std::string>(const char* cih_key, const char* cihx_path)> field;

  std::optional<std::string> get(const char* cih_key, const char* cihx_path) const {
    return field(cih_key, cihx_path);
  }
  std::string name(const char* cih_key, const char* cihx_path) const {
    return xml ? std::string(cihx_path) : std::string(cih_key);
  }
  std::string required(const char* cih_key, const char* cihx_path) const {
    auto v = get(cih_key, cihx_path);
    if (!v || v->empty())
      throw std::invalid_argument(path + ": field '" + name(cih_key, cihx_path) + "' is missing");
    return *v;
  }
  double number(const char* cih_key, const char* cihx_path, std::optional<double> fallback) const {
    auto v = get(cih_key, cihx_path);
    if (!v || v->empty()) {
      if (fallback) return *fallback;
      throw std::invalid_argument(path + ": field '" + name(cih_key, cihx_path) + "' is missing");
    }
    char* end = nullptr;
    const double x = std::strtod(v->c_str(), &end);
    if (end == v->c_str() || trim(end) != "" || !std::isfinite(x))
      throw std::invalid_argument(path + ": field '" + name(cih_key, cihx_path) + "' is '" + *v +
                                  "', not a number");
    return x;
  }
};

// The text inside <a><b><c> of `xml`, following the path "a/b/c" from the <cih> root.
std::optional<std::string> xml_field(const std::string& xml, const char* path) {
  std::size_t begin = 0, end = xml.size();
  std::string p = path;
  std::size_t pos = 0;
  while (pos <= p.size()) {
    const std::size_t slash = std::min(p.find('/', pos), p.size());
    const std::string name = p.substr(pos, slash - pos);
    const std::size_t open = xml.find("<" + name + ">", begin);
    if (open == std::string::npos || open >= end) return std::nullopt;
    const std::size_t inner = open + name.size() + 2;
    const std::size_t close = xml.find("</" + name + ">", inner);
    if (close == std::string::npos || close > end) return std::nullopt;
    begin = inner;
    end = close;
    pos = slash + 1;
  }
  return trim(xml.substr(begin, end - begin));
}

class PhotronSource : public detail::IndexedFrameSource {
 public:
  PhotronSource(RecordingInfo info, std::unique_ptr<ByteFile> raw, std::string raw_path,
                int value_shift)
      : IndexedFrameSource(std::move(info)),
        raw_(std::move(raw)),
        raw_path_(std::move(raw_path)),
        shift_(value_shift) {
    frame_bytes_ = static_cast<std::uint64_t>(info_.width) * info_.height * info_.stored_bits / 8;
    buffer_.resize(frame_bytes_);
  }
  bool next(Frame& frame) override {
    if (next_ >= info_.frame_count) return false;
    std::string reason;
    if (!raw_->read_at(static_cast<std::uint64_t>(next_) * frame_bytes_, frame_bytes_,
                       reinterpret_cast<char*>(buffer_.data()), reason))
      throw std::runtime_error(raw_path_ + ": frame " + std::to_string(next_) + ": " + reason);
    frame.width = info_.width;
    frame.height = info_.height;
    frame.index = next_++;
    const std::size_t n = static_cast<std::size_t>(info_.width) * info_.height;
    frame.pixels.resize(n);
    const unsigned char* b = buffer_.data();
    float* out = frame.pixels.data();
    if (info_.stored_bits == 8) {
      for (std::size_t i = 0; i < n; ++i) out[i] = b[i];
    } else if (info_.stored_bits == 16) {  // little-endian words
      for (std::size_t i = 0; i < n; ++i)
        out[i] = static_cast<float>((b[2 * i] | (b[2 * i + 1] << 8)) >> shift_);
    } else {  // 12-bit packed: two pixels in three bytes, most significant bits first
      for (std::size_t i = 0; i < n / 2; ++i) {
        const unsigned b0 = b[3 * i], b1 = b[3 * i + 1], b2 = b[3 * i + 2];
        out[2 * i] = static_cast<float>((b0 << 4) | (b1 >> 4));
        out[2 * i + 1] = static_cast<float>(((b1 & 0x0Fu) << 8) | b2);
      }
    }
    return true;
  }

 private:
  std::unique_ptr<ByteFile> raw_;
  std::string raw_path_;
  int shift_;
  std::uint64_t frame_bytes_ = 0;
  std::vector<unsigned char> buffer_;
};

// ---------------------------------------------------------------- Phantom .cine

std::uint16_t le16(const std::string& b, std::size_t o) {
  return static_cast<std::uint16_t>(static_cast<unsigned char>(b[o]) |
                                    (static_cast<unsigned char>(b[o + 1]) << 8));
}
std::uint32_t le32(const std::string& b, std::size_t o) {
  return static_cast<std::uint32_t>(le16(b, o)) |
         (static_cast<std::uint32_t>(le16(b, o + 2)) << 16);
}
std::int64_t le64(const std::string& b, std::size_t o) {
  return static_cast<std::int64_t>(static_cast<std::uint64_t>(le32(b, o)) |
                                   (static_cast<std::uint64_t>(le32(b, o + 4)) << 32));
}

// BITMAPINFOHEADER.biCompression values of the cine format.
constexpr std::uint32_t kBiRgb = 0, kBiPacked10 = 256, kBiPacked12L = 1024;
// Offsets in the SETUP block (Vision Research's cine file format, packed structure).
constexpr std::size_t kSetupLength = 142, kSetupFrameRate16 = 0, kSetupFrameRate = 768,
                      kSetupRealBpp = 896, kSetupBlackLevel = 5732, kSetupWhiteLevel = 5736;

class CineSource : public detail::IndexedFrameSource {
 public:
  CineSource(RecordingInfo info, std::unique_ptr<ByteFile> file, std::vector<std::int64_t> offsets,
             std::uint32_t compression, bool bottom_up)
      : IndexedFrameSource(std::move(info)),
        file_(std::move(file)),
        offsets_(std::move(offsets)),
        compression_(compression),
        bottom_up_(bottom_up) {
    const std::uint64_t pixels = static_cast<std::uint64_t>(info_.width) * info_.height;
    image_bytes_ =
        compression_ == kBiRgb ? pixels * (info_.stored_bits / 8) : pixels * info_.stored_bits / 8;
    buffer_.resize(image_bytes_);
  }
  bool next(Frame& frame) override {
    if (next_ >= info_.frame_count) return false;
    const std::int64_t k = next_;
    auto fail = [&](const std::string& why) {
      return std::runtime_error(info_.source + ": frame " + std::to_string(k) + ": " + why);
    };
    const std::uint64_t at = static_cast<std::uint64_t>(offsets_[static_cast<std::size_t>(k)]);
    std::string head(4, '\0'), reason;
    if (!file_->read_at(at, 4, head.data(), reason)) throw fail("annotation: " + reason);
    const std::uint32_t annotation = le32(head, 0);
    if (annotation < 8)
      throw fail("annotation size " + std::to_string(annotation) + " (at least 8)");
    if (!file_->read_at(at + annotation - 4, 4, head.data(), reason))
      throw fail("image size: " + reason);
    const std::uint32_t size = le32(head, 0);
    if (size != image_bytes_)
      throw fail("image size " + std::to_string(size) + " bytes, the header (" +
                 std::to_string(info_.width) + " x " + std::to_string(info_.height) + ", " +
                 std::to_string(info_.stored_bits) + " bit) needs " + std::to_string(image_bytes_));
    if (!file_->read_at(at + annotation, image_bytes_, reinterpret_cast<char*>(buffer_.data()),
                        reason))
      throw fail("image data: " + reason);
    frame.width = info_.width;
    frame.height = info_.height;
    frame.index = next_++;
    const std::size_t w = static_cast<std::size_t>(info_.width), n = w * info_.height;
    frame.pixels.resize(n);
    float* out = frame.pixels.data();
    const unsigned char* b = buffer_.data();
    if (compression_ == kBiPacked10) {  // four pixels in five bytes, most significant first
      for (std::size_t i = 0; i < n / 4; ++i) {
        const unsigned b0 = b[5 * i], b1 = b[5 * i + 1], b2 = b[5 * i + 2], b3 = b[5 * i + 3],
                       b4 = b[5 * i + 4];
        out[4 * i] = static_cast<float>((b0 << 2) | (b1 >> 6));
        out[4 * i + 1] = static_cast<float>(((b1 & 0x3Fu) << 4) | (b2 >> 4));
        out[4 * i + 2] = static_cast<float>(((b2 & 0x0Fu) << 6) | (b3 >> 2));
        out[4 * i + 3] = static_cast<float>(((b3 & 0x03u) << 8) | b4);
      }
    } else if (compression_ == kBiPacked12L) {  // two pixels in three bytes
      for (std::size_t i = 0; i < n / 2; ++i) {
        const unsigned b0 = b[3 * i], b1 = b[3 * i + 1], b2 = b[3 * i + 2];
        out[2 * i] = static_cast<float>((b0 << 4) | (b1 >> 4));
        out[2 * i + 1] = static_cast<float>(((b1 & 0x0Fu) << 8) | b2);
      }
    } else if (info_.stored_bits == 8) {
      for (std::size_t i = 0; i < n; ++i) out[i] = b[i];
    } else {
      for (std::size_t i = 0; i < n; ++i)
        out[i] = static_cast<float>(b[2 * i] | (b[2 * i + 1] << 8));
    }
    if (bottom_up_)  // BMP rows: the last row first when biHeight > 0
      for (std::size_t r = 0; r < static_cast<std::size_t>(info_.height) / 2; ++r)
        std::swap_ranges(out + r * w, out + (r + 1) * w, out + (info_.height - 1 - r) * w);
    return true;
  }

 private:
  std::unique_ptr<ByteFile> file_;
  std::vector<std::int64_t> offsets_;
  std::uint32_t compression_;
  bool bottom_up_;
  std::uint64_t image_bytes_ = 0;
  std::vector<unsigned char> buffer_;
};

}  // namespace

std::unique_ptr<ByteFile> open_byte_file(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::invalid_argument(path.string() + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || S_ISDIR(st.st_mode)) {
    const std::string why = S_ISDIR(st.st_mode) ? "it is a directory" : std::strerror(errno);
    ::close(fd);
    throw std::invalid_argument(path.string() + ": cannot open: " + why);
  }
  return std::make_unique<PosixByteFile>(fd, static_cast<std::uint64_t>(st.st_size));
}

const char* to_string(RecordingFormat format) {
  switch (format) {
    case RecordingFormat::kPhotronMraw:
      return "photron-mraw";
    case RecordingFormat::kPhantomCine:
      return "phantom-cine";
    case RecordingFormat::kImageSequence:
      return "image-sequence";
    case RecordingFormat::kVideoFile:
      return "video";
    case RecordingFormat::kLiveCamera:
      return "camera";
  }
  return "?";
}

void RecordingOptions::validate() const {
  if (!(fps >= 0) || !std::isfinite(fps))
    throw std::invalid_argument("fps " + core::detail::number(fps) +
                                ": must be a positive frame rate (Hz)");
}

namespace detail {

void IndexedFrameSource::seek(std::int64_t index) {
  if (index < 0 || (info_.frame_count >= 0 && index > info_.frame_count))
    throw std::out_of_range(info_.source + ": frame " + std::to_string(index) + " is beyond the " +
                            std::to_string(info_.frame_count) + " frames");
  next_ = index;
}

std::unique_ptr<FrameSource> open_photron(const std::string& header_path,
                                          const RecordingOptions& options) {
  const std::string text = read_all(*open_with(options, header_path), header_path);
  const bool xml = lower(std::filesystem::path(header_path).extension().string()) == ".cihx";
  PhotronHeader h{header_path, xml, {}};
  std::string body;
  if (xml) {
    const auto b = text.find("<cih>"), e = text.rfind("</cih>");
    if (b == std::string::npos || e == std::string::npos || e < b)
      throw std::invalid_argument(header_path + ": no <cih> element: not a .cihx header");
    body = text.substr(b + 5, e - b - 5);
    h.field = [&body](const char*, const char* p) { return xml_field(body, p); };
  } else {
    if (text.rfind("#Camera Information Header", 0) != 0 &&
        text.find("Image Width") == std::string::npos)
      throw std::invalid_argument(header_path +
                                  ": not a Photron .cih header (no '#Camera Information Header')");
    h.field = [&text](const char* key, const char*) -> std::optional<std::string> {
      std::size_t pos = 0;
      while (pos < text.size()) {
        const std::size_t eol = std::min(text.find('\n', pos), text.size());
        const std::string line = text.substr(pos, eol - pos);
        const std::size_t colon = line.find(':');
        if (colon != std::string::npos && trim(line.substr(0, colon)) == key)
          return trim(line.substr(colon + 1));
        pos = eol + 1;
      }
      return std::nullopt;
    };
  }

  RecordingInfo info;
  info.source = header_path;
  info.format = RecordingFormat::kPhotronMraw;
  info.camera = h.get("Camera Type", "deviceInfo/deviceName").value_or("");
  const std::string file_format = h.get("File Format", "imageFileInfo/fileFormat").value_or("MRaw");
  if (lower(file_format) != "mraw")
    throw std::invalid_argument(
        header_path + ": field 'File Format' is '" + file_format +
        "': only MRaw data is read here (open the saved images themselves)");
  const std::string color = h.get("Color Type", "imageDataInfo/colorInfo/type").value_or("Mono");
  if (lower(color) != "mono")
    throw std::invalid_argument(header_path + ": field 'Color Type' is '" + color +
                                "': only Mono recordings are supported");
  const double width = h.number("Image Width", "imageDataInfo/resolution/width", std::nullopt);
  const double height = h.number("Image Height", "imageDataInfo/resolution/height", std::nullopt);
  const double frames = h.number("Total Frame", "frameInfo/totalFrame", std::nullopt);
  const double bits = h.number("Color Bit", "imageDataInfo/colorInfo/bit", std::nullopt);
  const double effective = h.number("EffectiveBit Depth", "imageDataInfo/effectiveBit/depth", bits);
  const std::string side =
      h.get("EffectiveBit Side", "imageDataInfo/effectiveBit/side").value_or("Lower");
  info.record_rate_hz = h.number("Record Rate(fps)", "recordInfo/recordRate", std::nullopt);
  const double step = h.number("Save Step", "frameInfo/skipFrame", 1.0);
  auto whole = [&](double v, const std::string& name, double lo, double hi) {
    if (!(v >= lo && v <= hi) || v != std::floor(v))
      throw std::invalid_argument(header_path + ": field '" + name + "' is " +
                                  core::detail::number(v) + ": must be a whole number in " +
                                  core::detail::number(lo) + ".." + core::detail::number(hi));
    return static_cast<std::int64_t>(v);
  };
  info.width = static_cast<int>(
      whole(width, h.name("Image Width", "imageDataInfo/resolution/width"), 1, 65536));
  info.height = static_cast<int>(
      whole(height, h.name("Image Height", "imageDataInfo/resolution/height"), 1, 65536));
  data::check_limit(header_path + ": Image Width x Image Height (" + std::to_string(info.width) +
                        " x " + std::to_string(info.height) + ")",
                    static_cast<std::size_t>(info.width) * info.height, data::kMaxFramePixels);
  info.frame_count = whole(frames, h.name("Total Frame", "frameInfo/totalFrame"), 0, 1e12);
  info.save_step =
      static_cast<int>(whole(step, h.name("Save Step", "frameInfo/skipFrame"), 1, 1e9));
  if (!(info.record_rate_hz > 0))
    throw std::invalid_argument(header_path + ": field '" +
                                h.name("Record Rate(fps)", "recordInfo/recordRate") + "' is " +
                                core::detail::number(info.record_rate_hz) + ": must be positive");
  info.frame_rate_hz = info.record_rate_hz / info.save_step;
  info.stored_bits = static_cast<int>(bits);
  if (bits != 8 && bits != 12 && bits != 16)
    throw std::invalid_argument(
        header_path + ": field '" + h.name("Color Bit", "imageDataInfo/colorInfo/bit") + "' is " +
        core::detail::number(bits) + ": unsupported bit depth (8, 12 packed or 16 are read)");
  if (info.stored_bits == 12 && (static_cast<std::int64_t>(info.width) * info.height) % 2 != 0)
    throw std::invalid_argument(header_path +
                                ": 12-bit packed data needs an even number of pixels per frame, "
                                "not " +
                                std::to_string(info.width) + " x " + std::to_string(info.height));
  info.effective_bits = static_cast<int>(std::min(bits, effective));
  int shift = 0;
  if (info.stored_bits == 16 && lower(side) == "higher") shift = 16 - info.effective_bits;

  // The scale: a .cihx states its unit in words; a .cih's numeric 'Scale Unit' code is not
  // documented, so it is reported, not applied.
  if (xml) {
    const std::string unit = lower(h.get("", "plugin/calibration/distanceUnit").value_or(""));
    const auto size = h.get("", "plugin/calibration/sizeOfPixel");
    const double mode = h.number("", "plugin/calibration/scaleMode", 0.0);
    const double factor = unit == "mm"                   ? 1
                          : unit == "um" || unit == "µm" ? 1e-3
                          : unit == "cm"                 ? 10
                          : unit == "m"                  ? 1000
                                                         : 0;
    if (mode != 0 && size && factor > 0)
      info.mm_per_px = std::strtod(size->c_str(), nullptr) * factor;
    else if (mode != 0)
      info.notes.push_back("scale mode " + core::detail::number(mode) + " with unit '" + unit +
                           "' not applied: give --scale");
  } else if (auto size = h.get("Scale Pixel Size", nullptr);
             size && h.get("Scale Method", nullptr).value_or("0") != "0") {
    info.notes.push_back("header scale (Scale Pixel Size " + *size + ", Scale Unit " +
                         h.get("Scale Unit", nullptr).value_or("?") +
                         ") not applied: the unit code is not documented; give --scale");
  }
  if (info.stored_bits == 8 && effective > 8)
    info.notes.push_back("8-bit data of a " + core::detail::number(effective) + "-bit sensor (" +
                         side + " bits kept by the camera software)");

  std::filesystem::path raw = header_path;
  raw.replace_extension(".mraw");
  if (!std::filesystem::exists(raw)) {
    std::filesystem::path upper = header_path;
    upper.replace_extension(".MRAW");
    if (std::filesystem::exists(upper)) raw = upper;
  }
  auto data = open_with(options, raw);
  const std::uint64_t frame_bytes =
      static_cast<std::uint64_t>(info.width) * info.height * info.stored_bits / 8;
  const std::uint64_t needed = frame_bytes * static_cast<std::uint64_t>(info.frame_count);
  if (data->size() != needed)
    throw std::invalid_argument(
        raw.string() + ": holds " + std::to_string(data->size()) +
        " bytes, the header (Total Frame " + std::to_string(info.frame_count) + " x " +
        std::to_string(info.width) + " x " + std::to_string(info.height) + " x " +
        std::to_string(info.stored_bits) + " bit) needs " + std::to_string(needed) +
        (data->size() < needed ? ": truncated raw data" : ": header and size disagree"));
  if (options.fps > 0) info.frame_rate_hz = options.fps;
  return std::make_unique<PhotronSource>(std::move(info), std::move(data), raw.string(), shift);
}

std::unique_ptr<FrameSource> open_cine(const std::string& path, const RecordingOptions& options) {
  auto file = open_with(options, path);
  const std::uint64_t size = file->size();
  auto read = [&](std::uint64_t offset, std::size_t n, const char* what) {
    if (offset + n > size)  // before allocating: a damaged count cannot make us allocate
      throw std::invalid_argument(path + ": " + what + " at offset " + std::to_string(offset) +
                                  " (+" + std::to_string(n) + " bytes) lies beyond the file's " +
                                  std::to_string(size) + " bytes");
    std::string b(n, '\0'), reason;
    if (!file->read_at(offset, n, b.data(), reason))
      throw std::invalid_argument(path + ": cannot read the " + what + ": " + reason);
    return b;
  };
  const std::string fh = read(0, 44, "file header");
  if (fh[0] != 'C' || fh[1] != 'I')
    throw std::invalid_argument(path + ": not a cine file (Type is not 'CI')");
  const std::uint16_t compression = le16(fh, 4);
  if (compression != 0)
    throw std::invalid_argument(path + ": field 'Compression' is " + std::to_string(compression) +
                                (compression == 1 ? " (JPEG)" : " (uninterpolated colour)") +
                                ": only gray images (0) are supported");
  const std::uint32_t image_count = le32(fh, 20);
  const std::uint32_t off_bih = le32(fh, 24), off_setup = le32(fh, 28), off_offsets = le32(fh, 32);
  const std::string bih = read(off_bih, 40, "bitmap header (OffImageHeader)");
  const std::int32_t width = static_cast<std::int32_t>(le32(bih, 4));
  const std::int32_t height_signed = static_cast<std::int32_t>(le32(bih, 8));
  const std::uint16_t bit_count = le16(bih, 14);
  const std::uint32_t bi_compression = le32(bih, 16);
  if (width <= 0 || height_signed == 0 || std::abs(static_cast<long>(height_signed)) > 65536 ||
      width > 65536)
    throw std::invalid_argument(path + ": bitmap header size " + std::to_string(width) + " x " +
                                std::to_string(height_signed) + " is not an image size");
  if (bit_count != 8 && bit_count != 16)
    throw std::invalid_argument(
        path + ": field 'biBitCount' is " + std::to_string(bit_count) +
        ": unsupported bit depth (8 or 16-bit gray are read; 24/48 are colour)");
  if (bi_compression != kBiRgb && bi_compression != kBiPacked10 && bi_compression != kBiPacked12L)
    throw std::invalid_argument(
        path + ": field 'biCompression' is " + std::to_string(bi_compression) +
        ": unsupported (0 plain, 256 10-bit packed, 1024 12-bit packed are read)");
  const std::string setup_head = read(off_setup, kSetupLength + 2, "setup (OffSetup)");
  const std::uint16_t setup_length = le16(setup_head, kSetupLength);
  auto setup_u32 = [&](std::size_t field, const char* name) -> std::optional<std::uint32_t> {
    if (field + 4 > setup_length) return std::nullopt;
    return le32(read(off_setup + field, 4, name), 0);
  };

  data::check_limit(path + ": biWidth x biHeight (" + std::to_string(width) + " x " +
                        std::to_string(height_signed) + ")",
                    static_cast<std::size_t>(width) *
                        static_cast<std::size_t>(std::abs(static_cast<long>(height_signed))),
                    data::kMaxFramePixels);
  RecordingInfo info;
  info.source = path;
  info.format = RecordingFormat::kPhantomCine;
  info.width = width;
  info.height = std::abs(height_signed);
  info.frame_count = image_count;
  info.stored_bits = bi_compression == kBiPacked10    ? 10
                     : bi_compression == kBiPacked12L ? 12
                                                      : bit_count;
  const auto real_bpp = setup_u32(kSetupRealBpp, "setup RealBPP");
  info.effective_bits =
      real_bpp && *real_bpp > 0 && *real_bpp <= 16 ? static_cast<int>(*real_bpp) : info.stored_bits;
  info.effective_bits = std::min(info.effective_bits, info.stored_bits == 8 ? 8 : 16);
  const auto rate = setup_u32(kSetupFrameRate, "setup FrameRate");
  info.frame_rate_hz = rate ? *rate : le16(setup_head, kSetupFrameRate16);
  if (options.fps > 0) info.frame_rate_hz = options.fps;
  if (!(info.frame_rate_hz > 0))
    throw std::invalid_argument(path + ": field 'FrameRate' is 0: give --fps");
  info.record_rate_hz = info.frame_rate_hz;
  const std::uint64_t pixels = static_cast<std::uint64_t>(info.width) * info.height;
  if ((bi_compression == kBiPacked10 && pixels % 4) ||
      (bi_compression == kBiPacked12L && pixels % 2))
    throw std::invalid_argument(path + ": packed data needs whole groups of pixels, not " +
                                std::to_string(info.width) + " x " + std::to_string(info.height));
  if (bi_compression == kBiPacked10)
    info.notes.push_back(
        "10-bit packed codes are the camera's companded values, tracked as stored "
        "(not linearised to 12 bit)");
  if (const auto black = setup_u32(kSetupBlackLevel, "setup BlackLevel"),
      white = setup_u32(kSetupWhiteLevel, "setup WhiteLevel");
      black && white && (*black != 0 || *white != 0))
    info.notes.push_back("black/white levels " + std::to_string(*black) + "/" +
                         std::to_string(*white) + " not applied (values as stored)");

  const std::string table = read(off_offsets, static_cast<std::size_t>(image_count) * 8,
                                 "image offsets (OffImageOffsets)");
  std::vector<std::int64_t> offsets(image_count);
  for (std::uint32_t k = 0; k < image_count; ++k) {
    offsets[k] = le64(table, 8 * static_cast<std::size_t>(k));
    if (offsets[k] < 0 || static_cast<std::uint64_t>(offsets[k]) + 8 > size)
      throw std::invalid_argument(path + ": image " + std::to_string(k) + " offset " +
                                  std::to_string(offsets[k]) + " lies beyond the file's " +
                                  std::to_string(size) + " bytes: truncated");
  }
  return std::make_unique<CineSource>(std::move(info), std::move(file), std::move(offsets),
                                      bi_compression, height_signed > 0);
}

}  // namespace detail

std::unique_ptr<FrameSource> open_recording(const std::string& source,
                                            const RecordingOptions& options) {
  options.validate();
  if (source.empty()) throw std::invalid_argument("recording source: empty");
  const std::string ext = lower(std::filesystem::path(source).extension().string());
  if (ext == ".cih" || ext == ".cihx") return detail::open_photron(source, options);
  if (ext == ".cine") return detail::open_cine(source, options);
  if (source.find('%') != std::string::npos || std::filesystem::is_directory(source))
    return detail::open_image_sequence(source, options);
  return detail::open_video_file(source, options);
}

}  // namespace modalab::core::io
