// For the recording and tracking tests: rendered speckle frames with known motion
// (core/sim/camera.h) and writers of the camera file formats written from their layouts
// (not from the readers), including the variants and damage the readers must refuse.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>
#include <fstream>
#include <functional>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "core/io/recording.h"
#include "core/sim/camera.h"
#include "tests/support/error_message.h"

namespace modalab::test {

// The renderer is core/sim/camera.h's (speckle_image, render_speckles).
using core::sim::Displacement;
using core::sim::speckle_image;
inline core::io::Frame render(const core::sim::SpeckleImage& image, const Displacement& field,
                              double noise_counts, int bits, std::mt19937& rng) {
  return core::sim::render_speckles(image, field, noise_counts, bits, rng);
}

inline Displacement rigid(double dx, double dy) {
  return [dx, dy](double, double, double& ox, double& oy) {
    ox = dx;
    oy = dy;
  };
}

// ---------------------------------------------------------------- writers

inline void put16(std::string& b, std::uint16_t v) {
  b.push_back(static_cast<char>(v & 0xFF));
  b.push_back(static_cast<char>(v >> 8));
}
inline void put32(std::string& b, std::uint32_t v) {
  put16(b, static_cast<std::uint16_t>(v & 0xFFFF));
  put16(b, static_cast<std::uint16_t>(v >> 16));
}
inline void set32(std::string& b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}

// Integer pixel values of `frames` packed as `bits` (8, 12 packed big-end first, 16 LE).
inline std::string pack_mraw(const std::vector<std::vector<std::uint16_t>>& frames, int bits) {
  std::string out;
  for (const auto& f : frames) {
    if (bits == 8) {
      for (auto v : f) out.push_back(static_cast<char>(v));
    } else if (bits == 16) {
      for (auto v : f) put16(out, v);
    } else {
      for (std::size_t i = 0; i + 1 < f.size(); i += 2) {
        out.push_back(static_cast<char>(f[i] >> 4));
        out.push_back(static_cast<char>(((f[i] & 0xF) << 4) | (f[i + 1] >> 8)));
        out.push_back(static_cast<char>(f[i + 1] & 0xFF));
      }
    }
  }
  return out;
}

inline void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary)
      .write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// A .cih text header as Photron's software writes it (the fields the reader needs and a few
// it ignores).
inline std::string cih_text(int width, int height, long frames, int bits, double record_rate,
                            int save_step, int effective_bits = 12,
                            const std::string& side = "Lower") {
  return "#Camera Information Header\nDate : 2026/12/22\nCamera Type : modalab test camera\n"
         "Record Rate(fps) : " +
         std::to_string(static_cast<long>(record_rate)) +
         "\nTotal Frame : " + std::to_string(frames) +
         "\nSave Step : " + std::to_string(save_step) + "\nImage Width : " + std::to_string(width) +
         "\nImage Height : " + std::to_string(height) +
         "\nColor Type : Mono\nColor Bit : " + std::to_string(bits) +
         "\nFile Format : MRaw\n"
         "EffectiveBit Depth : " +
         std::to_string(effective_bits) + "\nEffectiveBit Side : " + side +
         "\nPartition Number: 1\nComment Text : \n\nEND\n";
}

// A .cihx: Photron's binary preamble, then the XML.
inline std::string cihx_text(int width, int height, long frames, int bits, double record_rate,
                             int save_step, const std::string& scale_unit = "",
                             double pixel_size = 0) {
  std::string x =
      std::string("\xEF\xBB\xBF!!! This file can not be edited. !!!\r\nCIHX\r\n", 48) +
      "<?xml version='1.0' encoding='UTF-8'?>\n<cih>\n"
      "  <imageFileInfo><fileFormat>Mraw</fileFormat><resolution><width>0</width><height>0</height>"
      "</resolution></imageFileInfo>\n  <imageDataInfo>\n    <resolution><width>" +
      std::to_string(width) + "</width><height>" + std::to_string(height) +
      "</height></resolution>\n    <colorInfo><type>Mono</type><bit>" + std::to_string(bits) +
      "</bit></colorInfo>\n    <effectiveBit><depth>12</depth><side>Lower</side></effectiveBit>\n"
      "  </imageDataInfo>\n  <frameInfo><totalFrame>" +
      std::to_string(frames) + "</totalFrame><skipFrame>" + std::to_string(save_step) +
      "</skipFrame></frameInfo>\n"
      "  <recordInfo><recordRate>" +
      std::to_string(static_cast<long>(record_rate)) +
      "</recordRate></recordInfo>\n  <deviceInfo><deviceName>modalab test "
      "camera</deviceName></deviceInfo>\n";
  if (!scale_unit.empty())
    x += "  <plugin><calibration><distanceUnit>" + scale_unit +
         "</distanceUnit><scaleMode>1</scaleMode><sizeOfPixel>" + std::to_string(pixel_size) +
         "</sizeOfPixel></calibration></plugin>\n";
  return x + "</cih>\n";
}

// A Phantom .cine from the Vision Research layout: CINEFILEHEADER (44 bytes),
// BITMAPINFOHEADER (40), SETUP (`setup_length` bytes, FrameRate at 768, RealBPP at 896),
// the image offset table (int64 per image), then per image an 8-byte annotation
// (AnnotationSize, ImageSize) and the pixels, rows bottom-up. bi_compression 0 (8/16-bit),
// 256 (10-bit packed, 4 pixels in 5 bytes, most significant bits first) or 1024 (12-bit packed).
inline std::string cine_bytes(int width, int height,
                              const std::vector<std::vector<std::uint16_t>>& frames, int bit_count,
                              std::uint32_t bi_compression, std::uint32_t frame_rate,
                              int real_bpp) {
  const std::uint32_t setup_length = 5740, off_bih = 44, off_setup = 84;
  const std::uint32_t off_offsets = off_setup + setup_length;
  std::string b;
  b += "CI";
  put16(b, 44);                                         // Headersize
  put16(b, 0);                                          // Compression: gray
  put16(b, 1);                                          // Version
  put32(b, 0);                                          // FirstMovieImage
  put32(b, static_cast<std::uint32_t>(frames.size()));  // TotalImageCount
  put32(b, 0);                                          // FirstImageNo
  put32(b, static_cast<std::uint32_t>(frames.size()));  // ImageCount
  put32(b, off_bih);
  put32(b, off_setup);
  put32(b, off_offsets);
  put32(b, 0);
  put32(b, 0);  // TriggerTime
  const std::uint64_t pixels = static_cast<std::uint64_t>(width) * height;
  const std::uint32_t image_bytes =
      static_cast<std::uint32_t>(bi_compression == 256    ? pixels * 10 / 8
                                 : bi_compression == 1024 ? pixels * 12 / 8
                                                          : pixels * bit_count / 8);
  put32(b, 40);
  put32(b, static_cast<std::uint32_t>(width));
  put32(b, static_cast<std::uint32_t>(height));  // positive: bottom-up
  put16(b, 1);
  put16(b, static_cast<std::uint16_t>(bit_count));
  put32(b, bi_compression);
  put32(b, image_bytes);
  put32(b, 0);
  put32(b, 0);
  put32(b, 0);
  put32(b, 0);
  std::string setup(setup_length, '\0');
  setup[142] = static_cast<char>(setup_length & 0xFF);
  setup[143] = static_cast<char>(setup_length >> 8);
  set32(setup, 768, frame_rate);
  set32(setup, 896, static_cast<std::uint32_t>(real_bpp));
  b += setup;
  const std::uint64_t first = off_offsets + 8 * frames.size();
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const std::uint64_t at = first + k * (8 + image_bytes);
    put32(b, static_cast<std::uint32_t>(at & 0xFFFFFFFF));
    put32(b, static_cast<std::uint32_t>(at >> 32));
  }
  for (const auto& f : frames) {
    put32(b, 8);
    put32(b, image_bytes);
    std::vector<std::uint16_t> rows(f.size());  // bottom-up
    for (int r = 0; r < height; ++r)
      std::copy(f.begin() + static_cast<long>(r) * width,
                f.begin() + static_cast<long>(r + 1) * width,
                rows.begin() + static_cast<long>(height - 1 - r) * width);
    if (bi_compression == 256) {
      for (std::size_t i = 0; i + 3 < rows.size(); i += 4) {
        const std::uint64_t v = (static_cast<std::uint64_t>(rows[i]) << 30) |
                                (static_cast<std::uint64_t>(rows[i + 1]) << 20) |
                                (static_cast<std::uint64_t>(rows[i + 2]) << 10) | rows[i + 3];
        for (int s = 4; s >= 0; --s) b.push_back(static_cast<char>((v >> (8 * s)) & 0xFF));
      }
    } else if (bi_compression == 1024) {
      b += pack_mraw({rows}, 12);
    } else if (bit_count == 8) {
      for (auto v : rows) b.push_back(static_cast<char>(v));
    } else {
      for (auto v : rows) put16(b, v);
    }
  }
  return b;
}

}  // namespace modalab::test
