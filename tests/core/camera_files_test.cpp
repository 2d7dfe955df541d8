// Camera containers: the real files of ../shared/camera_files decode as their headers state, and
// files this test writes by the same layouts (Phantom .cine, Photron .mraw with .cihx or .cih)
// round-trip bit for bit; damaged or truncated ones are InputError.
#include "chutelab/core/camera_files.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "require.h"

namespace chutelab {
namespace {

namespace fs = std::filesystem;

const std::string kCameraFiles = std::string(CHUTELAB_SHARED_DIR) + "/camera_files/";

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("chutelab_camera_files_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

using Bytes = std::vector<std::uint8_t>;

void Put16(Bytes* b, std::size_t at, std::uint32_t v) {
  (*b)[at] = static_cast<std::uint8_t>(v);
  (*b)[at + 1] = static_cast<std::uint8_t>(v >> 8);
}
void Put32(Bytes* b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) (*b)[at + i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void Put64(Bytes* b, std::size_t at, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) (*b)[at + i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void WriteBytes(const fs::path& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

// Values as a big-endian bit stream, high bit first, appended from bit `*bit` of `out`.
void PackBits(const cv::Mat& image, int bits, Bytes* out, std::uint64_t* bit) {
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const std::uint32_t v = image.at<std::uint16_t>(y, x);
      for (int k = bits - 1; k >= 0; --k, ++*bit) {
        if (out->size() <= *bit / 8) out->push_back(0);
        if ((v >> k) & 1u) (*out)[*bit / 8] |= static_cast<std::uint8_t>(0x80u >> (*bit % 8));
      }
    }
  }
}

// Random frames whose values fit `bits`.
std::vector<cv::Mat> RandomFrames(int count, int width, int height, int bits, unsigned seed) {
  std::mt19937 random(seed);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < count; ++i) {
    cv::Mat frame(height, width, bits <= 8 ? CV_8UC1 : CV_16UC1);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        const std::uint32_t v = random() & ((1u << bits) - 1u);
        if (bits <= 8) {
          frame.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(v);
        } else {
          frame.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(v);
        }
      }
    }
    // The extremes at the corners, where rows and frames meet.
    if (bits > 8) {
      frame.at<std::uint16_t>(0, 0) = static_cast<std::uint16_t>((1u << bits) - 1u);
      frame.at<std::uint16_t>(height - 1, width - 1) =
          static_cast<std::uint16_t>((1u << bits) - 1u);
    }
    frames.push_back(frame);
  }
  return frames;
}

bool Identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

// A .cine by the manual's layout: CINEFILEHEADER (44), BITMAPINFOHEADER (40), SETUP (1000 bytes
// up to RealBPP), the offsets table, then each image after an 8-byte annotation block. Unpacked
// rows bottom-up, packed (10, 12 bits) top-down in a big-endian bit stream.
struct CineLayout {
  std::size_t off_image_header = 44, off_setup = 84, off_offsets = 0, first_image = 0;
  std::vector<std::size_t> image_at;
};

// `stamps` (s, one a frame): a TIME_ONLY_BLOCK (type 1002) of TIME64s after the setup.
Bytes MakeCine(const std::vector<cv::Mat>& frames, int bits, std::uint32_t rate,
               std::uint32_t cfa = 0, int first_image_no = 0, CineLayout* layout = nullptr,
               const std::vector<double>& stamps = {}) {
  const int width = frames[0].cols, height = frames[0].rows;
  const std::size_t setup_size = 1000;
  Bytes file(44 + 40 + setup_size, 0);
  file[0] = 'C';
  file[1] = 'I';
  Put16(&file, 2, 44);
  Put16(&file, 4, 2);  // raw, uninterpolated
  Put16(&file, 6, 1);
  Put32(&file, 12, static_cast<std::uint32_t>(frames.size()));
  Put32(&file, 16, static_cast<std::uint32_t>(first_image_no));
  Put32(&file, 20, static_cast<std::uint32_t>(frames.size()));
  Put32(&file, 24, 44);
  Put32(&file, 28, 84);
  // BITMAPINFOHEADER
  Put32(&file, 44, 40);
  Put32(&file, 48, static_cast<std::uint32_t>(width));
  Put32(&file, 52, static_cast<std::uint32_t>(height));
  Put16(&file, 56, 1);
  Put16(&file, 58, bits == 8 ? 8 : 16);
  Put32(&file, 60, bits == 10 ? 256 : bits == 12 ? 1024 : 0);
  const std::uint64_t frame_bytes =
      (static_cast<std::uint64_t>(width) * height * (bits == 16 ? 16 : bits) + 7) / 8;
  Put32(&file, 64, static_cast<std::uint32_t>(frame_bytes));
  // SETUP
  file[84 + 140] = 'S';
  file[84 + 141] = 'T';
  Put16(&file, 84 + 142, static_cast<std::uint32_t>(setup_size));
  Put32(&file, 84 + 768, rate);
  Put32(&file, 84 + 808, cfa);
  Put32(&file, 84 + 896, static_cast<std::uint32_t>(bits));
  if (!stamps.empty()) {  // tagged information after the setup, before the offsets table
    const std::size_t at = file.size();
    file.resize(at + 8 + 8 * stamps.size(), 0);
    Put32(&file, at, static_cast<std::uint32_t>(8 + 8 * stamps.size()));
    Put16(&file, at + 4, 1002);
    for (std::size_t i = 0; i < stamps.size(); ++i) {
      const double whole = std::floor(stamps[i]);  // seconds on a 2014 clock, as the camera's
      Put32(&file, at + 8 + 8 * i,
            static_cast<std::uint32_t>(std::llround((stamps[i] - whole) * 4294967296.0)));
      Put32(&file, at + 12 + 8 * i, static_cast<std::uint32_t>(1400000000 + whole));
    }
  }
  const std::size_t off_offsets = file.size();
  Put32(&file, 32, static_cast<std::uint32_t>(off_offsets));
  file.resize(file.size() + 8 * frames.size(), 0);
  std::vector<std::size_t> image_at;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::size_t at = file.size();
    image_at.push_back(at);
    Put64(&file, off_offsets + 8 * i, at);
    file.resize(at + 8, 0);
    Put32(&file, at, 8);
    Put32(&file, at + 4, static_cast<std::uint32_t>(frame_bytes));
    if (bits == 10 || bits == 12) {
      Bytes packed;
      std::uint64_t bit = 0;
      PackBits(frames[i], bits, &packed, &bit);
      file.insert(file.end(), packed.begin(), packed.end());
    } else {
      for (int y = height - 1; y >= 0; --y) {
        for (int x = 0; x < width; ++x) {
          if (bits == 8) {
            file.push_back(frames[i].at<std::uint8_t>(y, x));
          } else {
            const std::uint16_t v = frames[i].at<std::uint16_t>(y, x);
            file.push_back(static_cast<std::uint8_t>(v));
            file.push_back(static_cast<std::uint8_t>(v >> 8));
          }
        }
      }
    }
  }
  if (layout) {
    layout->off_offsets = off_offsets;
    layout->image_at = image_at;
  }
  return file;
}

// A .mraw (frames one after another from byte 0: 8-bit, little-endian 16-bit, or one 12-bit
// big-endian stream across frames) with its .cihx (XML after a binary prefix) or .cih.
struct MrawHeader {
  std::string frames, width, height, bit, effective = "12", rate = "5000", start = "-2";
};

std::string CihxText(const MrawHeader& h) {
  return "<?xml version='1.0' encoding='UTF-8'?>\n<cih>\n"
         "  <fileInfo><version>1.0</version></fileInfo>\n"
         "  <imageFileInfo><fileFormat>Mraw</fileFormat>\n"
         "    <resolution><width>" +
         h.width + "</width><height>" + h.height +
         "</height></resolution></imageFileInfo>\n"
         "  <imageDataInfo>\n    <resolution>\n      <width>" +
         h.width + "</width>\n      <height>" + h.height +
         "</height>\n    </resolution>\n"
         "    <colorInfo><type>Mono</type><bit>" +
         h.bit +
         "</bit></colorInfo>\n"
         "    <effectiveBit><depth>" +
         h.effective +
         "</depth><side>Lower</side></effectiveBit>\n"
         "  </imageDataInfo>\n"
         "  <frameInfo><recordedFrame>100</recordedFrame><totalFrame>" +
         h.frames + "</totalFrame><startFrame>" + h.start +
         "</startFrame></frameInfo>\n"
         "  <recordInfo><recordRate>" +
         h.rate + "</recordRate></recordInfo>\n</cih>\n";
}

std::string CihText(const MrawHeader& h) {
  return "#Camera Information Header\nDate : 2026/12/24\nRecord Rate(fps) : " + h.rate +
         "\nOriginal Total Frame : 100\nTotal Frame : " + h.frames + "\nStart Frame : " + h.start +
         "\nImage Width : " + h.width + "\nImage Height : " + h.height +
         "\nColor Type : Mono\nColor Bit : " + h.bit +
         "\nFile Format : MRaw\nEffectiveBit Depth : " + h.effective +
         "\nEffectiveBit Side : Lower\n";
}

void WriteHeader(const fs::path& path, const MrawHeader& h, bool cihx) {
  std::ofstream out(path, std::ios::binary);
  if (cihx) {
    out << "!!! This file can not be edited. !!!";
    out.write("\0\0\0\0CIHX\0\0\0\0", 12);
    out << CihxText(h);
  } else {
    out << CihText(h);
  }
}

Bytes MakeMraw(const std::vector<cv::Mat>& frames, int bits) {
  Bytes file;
  std::uint64_t bit = 0;
  for (const cv::Mat& frame : frames) {
    if (bits == 12) {
      PackBits(frame, 12, &file, &bit);
      continue;
    }
    for (int y = 0; y < frame.rows; ++y) {
      for (int x = 0; x < frame.cols; ++x) {
        if (bits == 8) {
          file.push_back(frame.at<std::uint8_t>(y, x));
        } else {
          const std::uint16_t v = frame.at<std::uint16_t>(y, x);
          file.push_back(static_cast<std::uint8_t>(v));
          file.push_back(static_cast<std::uint8_t>(v >> 8));
        }
      }
    }
  }
  return file;
}

// Opens `path` as a sequence and reads every frame: what a damaged file must survive.
void OpenAndReadAll(const std::string& path) {
  const ImageSequence sequence = ImageSequence::FromPattern(path);
  for (std::size_t i = 0; i < sequence.size(); ++i) sequence.Read(i);
}

// The InputError message OpenAndReadAll gives, or "" when it read everything.
std::string ErrorOf(const std::string& path) {
  try {
    OpenAndReadAll(path);
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

// ---------------------------------------------------------------------------------------------

TEST(UnpackBigEndianBitsTest, ValuesAcrossByteRowAndFrameBoundaries) {
  for (const int bits : {10, 12}) {
    // 7 values a "row", 3 rows, packed as one stream starting at every bit of a byte.
    const cv::Mat values = RandomFrames(1, 7, 3, bits, 11 + bits)[0];
    for (std::uint64_t first = 0; first < 8; ++first) {
      Bytes packed;
      std::uint64_t bit = first;
      PackBits(values, bits, &packed, &bit);
      std::vector<std::uint16_t> out(values.total());
      UnpackBigEndianBits(packed.data(), packed.size(), first, bits, out.size(), out.data());
      const cv::Mat got(values.rows, values.cols, CV_16UC1, out.data());
      EXPECT_TRUE(Identical(got, values)) << bits << " bits from bit " << first;
    }
  }
  // The peers' layouts, by hand: 12-bit 0xABC 0xDEF is AB CD EF; 10-bit 0x3FF 0 0 0x155 is
  // FF C0 00 01 55.
  const Bytes twelve = {0xab, 0xcd, 0xef};
  std::uint16_t out[4];
  UnpackBigEndianBits(twelve.data(), twelve.size(), 0, 12, 2, out);
  EXPECT_EQ(out[0], 0xabc);
  EXPECT_EQ(out[1], 0xdef);
  const Bytes ten = {0xff, 0xc0, 0x00, 0x01, 0x55};
  UnpackBigEndianBits(ten.data(), ten.size(), 0, 10, 4, out);
  EXPECT_EQ(out[0], 0x3ff);
  EXPECT_EQ(out[1], 0);
  EXPECT_EQ(out[2], 0);
  EXPECT_EQ(out[3], 0x155);
}

TEST(CineTest, WrittenFilesRoundTripBitForBit) {
  const fs::path dir = TempDir("cine_round_trip");
  struct Case {
    int bits, width, height;
  };
  // Odd widths where the packing lets a row end inside a byte.
  for (const Case c : {Case{8, 8, 5}, Case{16, 6, 4}, Case{10, 7, 3}, Case{12, 5, 3},
                       Case{10, 8, 2}, Case{12, 16, 4}}) {
    const auto frames = RandomFrames(3, c.width, c.height, c.bits, 100 + c.bits + c.width);
    const fs::path path =
        dir / ("rec" + std::to_string(c.bits) + "_" + std::to_string(c.width) + ".cine");
    WriteBytes(path, MakeCine(frames, c.bits, 2000, 0, -10));
    const ImageSequence sequence = ImageSequence::FromPattern(path.string());
    ASSERT_NE(sequence.container(), nullptr);
    const ContainerInfo& info = *sequence.container();
    EXPECT_EQ(info.format, ContainerFormat::kCine);
    ASSERT_EQ(sequence.size(), 3u);
    EXPECT_EQ(info.width, c.width);
    EXPECT_EQ(info.height, c.height);
    EXPECT_EQ(info.effective_bits, c.bits);
    EXPECT_EQ(info.packed, c.bits == 10 || c.bits == 12);
    EXPECT_DOUBLE_EQ(sequence.frame_rate_hz(), 2000);
    ASSERT_TRUE(sequence.frame_time_s(1).has_value());
    EXPECT_DOUBLE_EQ(*sequence.frame_time_s(1), -9.0 / 2000);
    EXPECT_EQ(sequence.path(2), path.string() + "[frame 2]");
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_TRUE(Identical(sequence.Read(i), frames[i])) << path << " frame " << i;
    }
  }
}

TEST(CineTest, BayerFilterIsNamed) {
  const fs::path dir = TempDir("cine_bayer");
  const auto frames = RandomFrames(1, 4, 4, 12, 3);
  WriteBytes(dir / "bayer.cine", MakeCine(frames, 12, 100, 3));
  const auto info = OpenContainer((dir / "bayer.cine").string());
  ASSERT_TRUE(info.has_value());
  EXPECT_EQ(info->bayer, BayerPattern::kGbrg);
  EXPECT_EQ(ReadContainerFrame(*info, 0).channels(), 1);
}

TEST(CineTest, DamagedHeadersAndTruncatedFilesAreInputErrors) {
  const fs::path dir = TempDir("cine_damaged");
  const auto frames = RandomFrames(2, 7, 3, 10, 5);
  CineLayout layout;
  const Bytes good = MakeCine(frames, 10, 1000, 0, 0, &layout);
  const fs::path path = dir / "damaged.cine";
  WriteBytes(path, good);
  ASSERT_EQ(ErrorOf(path.string()), "");
  const std::uint32_t past_end = static_cast<std::uint32_t>(good.size() + 1);
  struct Field {
    const char* name;
    std::size_t at;
  };
  const std::vector<Field> fields = {{"ImageCount", 20},
                                     {"OffImageHeader", 24},
                                     {"OffSetup", 28},
                                     {"OffImageOffsets", 32},
                                     {"biSize", 44},
                                     {"biWidth", 48},
                                     {"biHeight", 52},
                                     {"biCompression", 60},
                                     {"offset of image 1", layout.off_offsets + 8},
                                     {"annotation size of image 0", layout.image_at[0]},
                                     {"image size of image 1", layout.image_at[1] + 4}};
  for (const Field& field : fields) {
    for (const std::uint32_t value : {0u, 0xffffffffu, 0x80000000u, past_end}) {
      Bytes bad = good;
      Put32(&bad, field.at, value);
      if (field.name == std::string("offset of image 1")) Put64(&bad, field.at, value);
      WriteBytes(path, bad);
      const std::string error = ErrorOf(path.string());
      EXPECT_NE(error, "") << field.name << " = " << value << " read without complaint";
      EXPECT_NE(error.find(path.string()), std::string::npos) << error;
      EXPECT_EQ(error.find('\n'), std::string::npos) << error;
    }
  }
  // biBitCount of an unpacked cine.
  const Bytes good16 = MakeCine(RandomFrames(1, 4, 2, 16, 6), 16, 1000);
  for (const std::uint32_t value : {0u, 0xffffu, 24u, 12u}) {
    Bytes bad = good16;
    Put16(&bad, 58, value);
    WriteBytes(path, bad);
    EXPECT_NE(ErrorOf(path.string()), "") << "biBitCount " << value;
  }
  // Cut anywhere: the header, the setup, the table, an annotation, the pixels.
  for (std::size_t size = 0; size < good.size(); size += size < 200 ? 7 : 61) {
    WriteBytes(path, Bytes(good.begin(), good.begin() + static_cast<long>(size)));
    EXPECT_NE(ErrorOf(path.string()), "") << "cut at " << size << " of " << good.size();
  }
  // The last frame's final byte names the frame.
  WriteBytes(path, Bytes(good.begin(), good.end() - 1));
  EXPECT_NE(ErrorOf(path.string()).find("frame 1"), std::string::npos) << ErrorOf(path.string());
}

TEST(MrawTest, WrittenFilesRoundTripBitForBitWithCihxAndCih) {
  const fs::path dir = TempDir("mraw_round_trip");
  for (const int bits : {8, 12, 16}) {
    for (const bool cihx : {true, false}) {
      // 5 x 3: an odd pixel count, so 12-bit frames start and end inside a byte.
      const auto frames = RandomFrames(4, 5, 3, bits, 200 + bits + cihx);
      const std::string stem = (dir / ("rec" + std::to_string(bits) + (cihx ? "x" : ""))).string();
      WriteBytes(stem + ".mraw", MakeMraw(frames, bits));
      MrawHeader header{"4", "5", "3", std::to_string(bits)};
      header.effective = std::to_string(bits);
      WriteHeader(stem + (cihx ? ".cihx" : ".cih"), header, cihx);
      for (const std::string& given : {stem + ".mraw", stem + (cihx ? ".cihx" : ".cih")}) {
        const ImageSequence sequence = ImageSequence::FromPattern(given);
        ASSERT_NE(sequence.container(), nullptr) << given;
        EXPECT_EQ(sequence.container()->format, ContainerFormat::kMraw);
        EXPECT_EQ(sequence.container()->path, stem + ".mraw");
        ASSERT_EQ(sequence.size(), 4u);
        EXPECT_EQ(sequence.container()->effective_bits, bits);
        EXPECT_DOUBLE_EQ(sequence.frame_rate_hz(), 5000);
        EXPECT_DOUBLE_EQ(*sequence.frame_time_s(0), -2.0 / 5000);
        for (std::size_t i = 0; i < 4; ++i) {
          EXPECT_TRUE(Identical(sequence.Read(i), frames[i])) << given << " frame " << i;
        }
      }
    }
  }
}

TEST(MrawTest, DamagedHeadersTruncatedAndMissingFilesAreInputErrors) {
  const fs::path dir = TempDir("mraw_damaged");
  const std::string stem = (dir / "rec").string();
  const auto frames = RandomFrames(3, 5, 3, 12, 9);
  const Bytes good = MakeMraw(frames, 12);
  WriteBytes(stem + ".mraw", good);
  const MrawHeader base{"3", "5", "3", "12"};
  for (const bool cihx : {true, false}) {
    const std::string header_path = stem + (cihx ? ".cihx" : ".cih");
    WriteHeader(header_path, base, cihx);
    EXPECT_EQ(ErrorOf(stem + ".mraw"), "");
    const std::vector<std::pair<std::string, std::function<void(MrawHeader*, std::string)>>>
        fields = {{"frames", [](MrawHeader* h, std::string v) { h->frames = v; }},
                  {"width", [](MrawHeader* h, std::string v) { h->width = v; }},
                  {"height", [](MrawHeader* h, std::string v) { h->height = v; }},
                  {"bit", [](MrawHeader* h, std::string v) { h->bit = v; }},
                  {"rate", [](MrawHeader* h, std::string v) { h->rate = v; }}};
    for (const auto& [name, set] : fields) {
      for (const std::string value : {"0", "-1", "2147483648", "4", "x"}) {
        // Any rate of 0 or more is one; only a negative or malformed one is refused.
        if (name == "rate" && value != "-1" && value != "x") continue;
        MrawHeader header = base;
        set(&header, value);
        WriteHeader(header_path, header, cihx);
        const std::string error = ErrorOf(stem + ".mraw");
        EXPECT_NE(error, "") << (cihx ? "cihx " : "cih ") << name << " = " << value;
        EXPECT_EQ(error.find('\n'), std::string::npos) << error;
      }
    }
    WriteHeader(header_path, base, cihx);
    // Truncated pixels: every cut shorter than the header's frames.
    for (std::size_t size = 0; size < good.size(); size += 5) {
      WriteBytes(stem + ".mraw", Bytes(good.begin(), good.begin() + static_cast<long>(size)));
      EXPECT_NE(ErrorOf(stem + ".mraw"), "") << "cut at " << size;
    }
    WriteBytes(stem + ".mraw", good);
    fs::remove(header_path);
  }
  // No header beside the .mraw, no .mraw beside the header.
  EXPECT_NE(ErrorOf(stem + ".mraw").find("no header"), std::string::npos);
  WriteHeader(stem + ".cih", base, false);
  fs::remove(stem + ".mraw");
  EXPECT_NE(ErrorOf(stem + ".cih").find("missing"), std::string::npos);
  // Not a cihx at all.
  WriteBytes(stem + ".mraw", good);
  fs::remove(stem + ".cih");
  WriteBytes(stem + ".cihx", Bytes(100, 0xff));
  EXPECT_NE(ErrorOf(stem + ".mraw").find("<cih>"), std::string::npos);
}

TEST(ContainerSequenceTest, MultipageTiffIsAContainerASinglePageIsNot) {
  const fs::path dir = TempDir("tiff_pages");
  const auto frames = RandomFrames(3, 6, 4, 16, 21);
  WriteMultipageTiff((dir / "stack.tif").string(), frames);
  const ImageSequence stack = ImageSequence::FromPattern((dir / "stack.tif").string());
  ASSERT_NE(stack.container(), nullptr);
  EXPECT_EQ(stack.container()->format, ContainerFormat::kTiffPages);
  ASSERT_EQ(stack.size(), 3u);
  EXPECT_DOUBLE_EQ(stack.frame_rate_hz(), 0);
  EXPECT_FALSE(stack.frame_time_s(0).has_value());
  // Any order: each page is found by its directory's offset, not by walking from the first.
  for (std::size_t i : {2, 0, 1}) EXPECT_TRUE(Identical(stack.Read(i), frames[i])) << i;

  // Cut short, the stack is refused rather than read as fewer frames.
  const auto size = fs::file_size(dir / "stack.tif");
  for (const double part : {0.3, 0.6, 0.9}) {
    fs::copy_file(dir / "stack.tif", dir / "cut.tif", fs::copy_options::overwrite_existing);
    fs::resize_file(dir / "cut.tif", static_cast<std::uintmax_t>(part * size));
    const std::string error = ErrorOf((dir / "cut.tif").string());
    EXPECT_NE(error, "") << "cut at " << part;
  }

  WriteImage((dir / "one.tif").string(), frames[0]);
  const ImageSequence one = ImageSequence::FromPattern((dir / "one.tif").string());
  EXPECT_EQ(one.container(), nullptr);
  EXPECT_EQ(one.files(), std::vector<std::string>{(dir / "one.tif").string()});
}

// A TIFF as ImageJ lays one out: the 8-byte header, the directories, the description, then the
// images one after another. `all_directories` false: the first directory only, as ImageJ writes
// a stack past 4 GB (other readers see one image). Byte order little- or big-endian.
void WriteImageJTiff(const fs::path& path, const std::vector<cv::Mat>& frames,
                     const std::string& description, bool all_directories, bool big_endian) {
  const int bits = frames[0].depth() == CV_8U ? 8 : 16;
  const std::uint32_t width = static_cast<std::uint32_t>(frames[0].cols);
  const std::uint32_t height = static_cast<std::uint32_t>(frames[0].rows);
  const std::uint32_t image_bytes = width * height * static_cast<std::uint32_t>(bits / 8);
  const std::size_t directories = all_directories ? frames.size() : 1;
  constexpr int kEntries = 10;
  const std::size_t directory_bytes = 2 + 12 * kEntries + 4;
  const std::size_t text_at = 8 + directories * directory_bytes;
  const std::size_t data_at = text_at + description.size() + 1;
  Bytes b(data_at + frames.size() * image_bytes, 0);
  auto put = [&](std::size_t at, std::uint32_t v, int size) {
    for (int i = 0; i < size; ++i) {
      const int shift = 8 * (big_endian ? size - 1 - i : i);
      b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> shift);
    }
  };
  b[0] = b[1] = big_endian ? 'M' : 'I';
  put(2, 42, 2);
  put(4, 8, 4);
  for (std::size_t d = 0; d < directories; ++d) {
    const std::size_t at = 8 + d * directory_bytes;
    put(at, kEntries, 2);
    int k = 0;
    // A SHORT's value sits in the first two bytes of the entry's value field.
    auto entry = [&](std::uint32_t tag, std::uint32_t type, std::uint32_t count,
                     std::uint32_t value) {
      const std::size_t e = at + 2 + 12 * static_cast<std::size_t>(k++);
      put(e, tag, 2);
      put(e + 2, type, 2);
      put(e + 4, count, 4);
      put(e + 8, value, type == 3 ? 2 : 4);
    };
    entry(256, 4, 1, width);
    entry(257, 4, 1, height);
    entry(258, 3, 1, static_cast<std::uint32_t>(bits));
    entry(259, 3, 1, 1);  // no compression
    entry(262, 3, 1, 1);  // min-is-black
    entry(270, 2, static_cast<std::uint32_t>(description.size() + 1),
          static_cast<std::uint32_t>(text_at));
    entry(273, 4, 1, static_cast<std::uint32_t>(data_at + d * image_bytes));
    entry(277, 3, 1, 1);
    entry(278, 4, 1, height);
    entry(279, 4, 1, image_bytes);
    put(at + 2 + 12 * kEntries,
        d + 1 < directories ? static_cast<std::uint32_t>(at + directory_bytes) : 0, 4);
  }
  std::memcpy(b.data() + text_at, description.data(), description.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const std::size_t at = data_at + f * image_bytes;
    for (std::size_t i = 0; i < frames[f].total(); ++i) {
      if (bits == 8) {
        b[at + i] = frames[f].data[i];
      } else {
        put(at + 2 * i, reinterpret_cast<const std::uint16_t*>(frames[f].data)[i], 2);
      }
    }
  }
  WriteBytes(path, b);
}

// A cine that stamps every frame: the stamps' intervals give each frame's time (the first at
// its number / rate), a dropped frame is told, and a damaged or backwards block is ignored.
TEST(CineTest, FrameTimeStampsGiveEachFramesTimeAndTellADroppedFrame) {
  const fs::path dir = TempDir("cine_stamps");
  const auto frames = RandomFrames(4, 6, 4, 8, 9);
  // 1000 fps, frame 2 dropped by the camera: 3 ms between the second and third images.
  const std::vector<double> stamps = {0.25, 0.251, 0.253, 0.254};
  WriteBytes(dir / "stamped.cine", MakeCine(frames, 8, 1000, 0, -5, nullptr, stamps));
  const ImageSequence sequence = ImageSequence::FromPattern((dir / "stamped.cine").string());
  ASSERT_NE(sequence.container(), nullptr);
  const ContainerInfo& info = *sequence.container();
  ASSERT_EQ(info.frame_times_s.size(), 4u);
  EXPECT_NEAR(*sequence.frame_time_s(0), -0.005, 1e-9);
  EXPECT_NEAR(*sequence.frame_time_s(2), -0.005 + 0.003, 1e-8);
  const std::string irregular = IrregularIntervals(info);
  EXPECT_NE(irregular.find("1 of 3 intervals"), std::string::npos) << irregular;
  EXPECT_NE(irregular.find("frames 1 and 2"), std::string::npos) << irregular;
  EXPECT_NE(DescribeContainer(info).find("time stamps"), std::string::npos);
  EXPECT_TRUE(Identical(sequence.Read(3), frames[3]));

  // Regular stamps: nothing to tell.
  WriteBytes(dir / "regular.cine",
             MakeCine(frames, 8, 1000, 0, 0, nullptr, {0.1, 0.101, 0.102, 0.103}));
  const ImageSequence regular = ImageSequence::FromPattern((dir / "regular.cine").string());
  EXPECT_EQ(IrregularIntervals(*regular.container()), "");
  EXPECT_NEAR(*regular.frame_time_s(3), 0.003, 1e-8);

  // Backwards stamps, or a block whose size does not fit: no stamps, frames by number / rate.
  WriteBytes(dir / "backwards.cine",
             MakeCine(frames, 8, 1000, 0, 0, nullptr, {0.1, 0.099, 0.102, 0.103}));
  const ImageSequence backwards = ImageSequence::FromPattern((dir / "backwards.cine").string());
  EXPECT_TRUE(backwards.container()->frame_times_s.empty());
  EXPECT_NEAR(*backwards.frame_time_s(3), 0.003, 1e-12);
  Bytes damaged = MakeCine(frames, 8, 1000, 0, 0, nullptr, {0.1, 0.101, 0.102, 0.103});
  Put32(&damaged, 84 + 1000, 3);  // the block's size
  WriteBytes(dir / "damaged.cine", damaged);
  const ImageSequence cut = ImageSequence::FromPattern((dir / "damaged.cine").string());
  EXPECT_TRUE(cut.container()->frame_times_s.empty());
  EXPECT_TRUE(Identical(cut.Read(1), frames[1]));
}

TEST(ContainerSequenceTest, ImageJStacksInOneDirectoryAndImageJsFrameInterval) {
  const fs::path dir = TempDir("imagej");
  for (const int bits : {8, 16}) {
    for (const bool big_endian : {false, true}) {
      const auto frames = RandomFrames(5, 7, 3, bits, 40 + bits + big_endian);
      const fs::path path = dir / "contiguous.tif";
      WriteImageJTiff(path, frames, "ImageJ=1.54f\nimages=5\nframes=5\nfinterval=5.0E-4\n", false,
                      big_endian);
      const ImageSequence stack = ImageSequence::FromPattern(path.string());
      ASSERT_NE(stack.container(), nullptr) << bits << " " << big_endian;
      EXPECT_EQ(stack.container()->format, ContainerFormat::kImageJStack);
      ASSERT_EQ(stack.size(), 5u);
      EXPECT_DOUBLE_EQ(stack.frame_rate_hz(), 2000);
      for (std::size_t i : {4, 0, 2, 1, 3}) {
        EXPECT_TRUE(Identical(stack.Read(i), frames[i])) << bits << " " << big_endian << " " << i;
      }
      // Other readers see the first image.
      EXPECT_TRUE(Identical(ReadImage(path.string()), frames[0]));
    }
  }
  const auto frames = RandomFrames(4, 6, 5, 16, 7);
  // Every directory written (ImageJ below 4 GB): pages as always, the rate from finterval, its
  // unit from tunit.
  WriteImageJTiff(dir / "pages.tif", frames, "ImageJ=1.54f\nimages=4\nfinterval=0.25\ntunit=ms\n",
                  true, false);
  const ImageSequence pages = ImageSequence::FromPattern((dir / "pages.tif").string());
  ASSERT_NE(pages.container(), nullptr);
  EXPECT_EQ(pages.container()->format, ContainerFormat::kTiffPages);
  EXPECT_DOUBLE_EQ(pages.frame_rate_hz(), 4000);
  EXPECT_TRUE(Identical(pages.Read(3), frames[3]));
  // A hyperstack's pages step through slices before time, and an unknown unit: no rate.
  for (const std::string& text :
       {std::string("ImageJ=1.54f\nimages=4\nslices=2\nframes=2\n"
                    "finterval=0.001\n"),
        std::string("ImageJ=1.54f\nimages=4\nfinterval=2\ntunit=min\n")}) {
    WriteImageJTiff(dir / "hyper.tif", frames, text, true, false);
    EXPECT_DOUBLE_EQ(ImageSequence::FromPattern((dir / "hyper.tif").string()).frame_rate_hz(), 0)
        << text;
  }
  // A contiguous stack that claims more images than the file holds, or is cut short: refused
  // with one line naming the file, never read short.
  WriteImageJTiff(dir / "claims.tif", frames, "ImageJ=1.54f\nimages=9\n", false, false);
  std::string error = ErrorOf((dir / "claims.tif").string());
  EXPECT_NE(error.find("claims.tif"), std::string::npos) << error;
  EXPECT_NE(error.find("past the end"), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  WriteImageJTiff(dir / "cut.tif", frames, "ImageJ=1.54f\nimages=4\n", false, false);
  fs::resize_file(dir / "cut.tif", fs::file_size(dir / "cut.tif") - 1);
  EXPECT_NE(ErrorOf((dir / "cut.tif").string()), "");
  // An ImageJ description on a single image: one image, no container.
  WriteImageJTiff(dir / "one.tif", {frames[0]}, "ImageJ=1.54f\n", false, false);
  EXPECT_EQ(ImageSequence::FromPattern((dir / "one.tif").string()).container(), nullptr);
}

// ---------------------------------------------------------------------------------------------
// The real files

bool HaveCameraFiles() { return fs::exists(kCameraFiles + "README.md"); }

// The largest value of a frame.
double MaxOf(const cv::Mat& frame) {
  double max = 0;
  cv::minMaxLoc(frame, nullptr, &max);
  return max;
}

TEST(RealCameraFilesTest, PhantomFlex4kCine) {
  CHUTELAB_REQUIRE(HaveCameraFiles(), kCameraFiles);
  const ImageSequence sequence = ImageSequence::FromPattern(kCameraFiles + "chart1.cine");
  ASSERT_NE(sequence.container(), nullptr);
  const ContainerInfo& info = *sequence.container();
  EXPECT_EQ(sequence.size(), 1u);
  EXPECT_EQ(info.width, 2048);
  EXPECT_EQ(info.height, 1080);
  EXPECT_EQ(info.stored_bits, 10);
  EXPECT_TRUE(info.packed);
  EXPECT_EQ(info.effective_bits, 10);
  EXPECT_EQ(info.cine_cfa, 3);
  EXPECT_EQ(info.bayer, BayerPattern::kGbrg);
  EXPECT_DOUBLE_EQ(sequence.frame_rate_hz(), 25);
  const cv::Mat frame = sequence.Read(0);
  EXPECT_EQ(frame.type(), CV_16UC1);
  EXPECT_EQ(frame.size(), cv::Size(2048, 1080));
  EXPECT_LE(MaxOf(frame), 1023);
  EXPECT_GT(cv::mean(frame)[0], 10);  // an exposed chart, not zeros
  // Demosaiced by the filter the header names, the colour chart is upright with its colours:
  // the third row's blue patch is blue and its yellow one yellow; the bottom row's white patch
  // is far brighter than the top-left dark-skin one (read upside down, it would be grey rows at
  // the top). Patch centres measured on the decoded frame; measured (B, G, R): blue 533 437 337,
  // yellow 572 982 980, white 1007 1006 1007, dark skin 348 462 507.
  const cv::Mat bgr = Demosaic(frame, info.bayer);
  ASSERT_EQ(bgr.type(), CV_16UC3);
  auto patch = [&](int x, int y) { return cv::mean(bgr(cv::Rect(x - 30, y - 30, 60, 60))); };
  const cv::Scalar blue = patch(260, 660), yellow = patch(1260, 660);
  const cv::Scalar white = patch(280, 960), dark_skin = patch(200, 120);
  std::printf(
      "chart1 patches (B, G, R): blue %.0f %.0f %.0f, yellow %.0f %.0f %.0f, white %.0f "
      "%.0f %.0f, dark skin %.0f %.0f %.0f\n",
      blue[0], blue[1], blue[2], yellow[0], yellow[1], yellow[2], white[0], white[1], white[2],
      dark_skin[0], dark_skin[1], dark_skin[2]);
  EXPECT_GT(blue[0], 1.2 * blue[2]);
  EXPECT_GT(yellow[2], 1.2 * yellow[0]);
  EXPECT_GT(yellow[1], 1.2 * yellow[0]);
  EXPECT_GT(white[1], 1.5 * dark_skin[1]);
}

TEST(RealCameraFilesTest, PhotronBeam16BitMraw) {
  CHUTELAB_REQUIRE(HaveCameraFiles(), kCameraFiles);
  const ImageSequence sequence = ImageSequence::FromPattern(kCameraFiles + "beam.mraw");
  ASSERT_NE(sequence.container(), nullptr);
  const ContainerInfo& info = *sequence.container();
  EXPECT_EQ(info.header_path, kCameraFiles + "beam.cihx");
  EXPECT_EQ(sequence.size(), 4u);
  EXPECT_EQ(info.width, 1024);
  EXPECT_EQ(info.height, 80);
  EXPECT_EQ(info.stored_bits, 16);
  EXPECT_EQ(info.effective_bits, 12);
  EXPECT_DOUBLE_EQ(sequence.frame_rate_hz(), 50000);
  for (std::size_t i = 0; i < sequence.size(); ++i) {
    const cv::Mat frame = sequence.Read(i);
    EXPECT_EQ(frame.type(), CV_16UC1);
    EXPECT_LE(MaxOf(frame), 4095) << "frame " << i;  // little-endian words, 12 bits
    EXPECT_GT(MaxOf(frame), 255) << "frame " << i;
  }
}

TEST(RealCameraFilesTest, PhotronBall12BitPackedMrawHasItsFloorAtTheBottom) {
  CHUTELAB_REQUIRE(HaveCameraFiles(), kCameraFiles);
  const ImageSequence sequence = ImageSequence::FromPattern(kCameraFiles + "ball_12bit.mraw");
  ASSERT_NE(sequence.container(), nullptr);
  const ContainerInfo& info = *sequence.container();
  EXPECT_EQ(sequence.size(), 15u);
  EXPECT_EQ(info.width, 384);
  EXPECT_EQ(info.height, 384);
  EXPECT_EQ(info.stored_bits, 12);
  EXPECT_TRUE(info.packed);
  EXPECT_EQ(info.effective_bits, 12);
  EXPECT_DOUBLE_EQ(sequence.frame_rate_hz(), 30000);
  for (std::size_t i = 0; i < sequence.size(); ++i) {
    EXPECT_LE(MaxOf(sequence.Read(i)), 4095) << "frame " << i;
  }
  // Row means of the first frame: the backdrop is bright (saturated, 4095), the floor a dark
  // band in the bottom tenth when rows are read top-down (measured: 4095, 4093, 1555).
  const cv::Mat frame = sequence.Read(0);
  cv::Mat rows;
  cv::reduce(frame, rows, 1, cv::REDUCE_AVG, CV_64F);
  const double top = cv::mean(rows.rowRange(0, 38))[0];
  const double middle = cv::mean(rows.rowRange(173, 211))[0];
  const double bottom = cv::mean(rows.rowRange(346, 384))[0];
  std::printf("ball_12bit frame 0 row means: top tenth %.1f, middle %.1f, bottom tenth %.1f\n", top,
              middle, bottom);
  EXPECT_GT(top, 4000);
  EXPECT_GT(middle, 4000);
  EXPECT_LT(bottom, 0.6 * top);
}

// Read from several threads at once (as PIV's and PTV's workers do): each read opens its own
// stream, so every frame is what a read alone gives.
TEST(RealCameraFilesTest, ReadsFromSeveralThreadsGiveTheFramesReadAlone) {
  CHUTELAB_REQUIRE(HaveCameraFiles(), kCameraFiles);
  const ImageSequence sequence = ImageSequence::FromPattern(kCameraFiles + "ball_12bit.mraw");
  std::vector<cv::Mat> alone(sequence.size()), together(sequence.size());
  for (std::size_t i = 0; i < sequence.size(); ++i) alone[i] = sequence.Read(i);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (std::size_t i = static_cast<std::size_t>(t); i < sequence.size(); i += 4) {
        together[i] = sequence.Read(i);
      }
    });
  }
  for (auto& thread : threads) thread.join();
  for (std::size_t i = 0; i < sequence.size(); ++i) {
    EXPECT_TRUE(Identical(alone[i], together[i])) << "frame " << i;
  }
}

TEST(RealCameraFilesTest, PhotronCihTextHeader) {
  CHUTELAB_REQUIRE(HaveCameraFiles(), kCameraFiles);
  // The header comes alone; pixels of the size it states (zeros) make it a recording.
  const fs::path dir = TempDir("cih_alone");
  fs::copy_file(kCameraFiles + "sample_60k_16bit.cih", dir / "sample.cih");
  EXPECT_NE(ErrorOf((dir / "sample.cih").string()).find("missing"), std::string::npos);
  { std::ofstream((dir / "sample.mraw").string(), std::ios::binary); }
  fs::resize_file(dir / "sample.mraw", 12ull * 896 * 368 * 2);
  const auto info = OpenContainer((dir / "sample.mraw").string());
  ASSERT_TRUE(info.has_value());
  EXPECT_EQ(info->frames, 12u);
  EXPECT_EQ(info->width, 896);
  EXPECT_EQ(info->height, 368);
  EXPECT_EQ(info->stored_bits, 16);
  EXPECT_EQ(info->effective_bits, 12);
  EXPECT_DOUBLE_EQ(info->frame_rate_hz, 60000);
  EXPECT_EQ(info->first_frame_number, 49300);
  // One byte short is a truncated recording.
  fs::resize_file(dir / "sample.mraw", 12ull * 896 * 368 * 2 - 1);
  EXPECT_THROW(OpenContainer((dir / "sample.mraw").string()), InputError);
}

// The frame interval a recording states (issue 32, timing from the file): taken when dt is not
// set, a set one within 0.1 % kept, one further off refused naming both unless forced; image
// files state none; cameras at different rates are refused.
TEST(FrameIntervalTest, ARecordingsRateGivesDtAndADisagreeingSettingIsRefused) {
  const fs::path dir = TempDir("chutelab_frame_interval");
  const std::vector<cv::Mat> frames = RandomFrames(2, 6, 4, 16, 7);
  auto write = [&](const std::string& stem, const std::string& rate) {
    MrawHeader h{"2", "6", "4", "16"};
    h.rate = rate;
    WriteBytes(dir / (stem + ".mraw"), MakeMraw(frames, 16));
    WriteHeader(dir / (stem + ".cihx"), h, true);
    return ImageSequence::FromPattern((dir / (stem + ".mraw")).string());
  };
  const ImageSequence at2000 = write("a", "2000"), also2000 = write("b", "2000");
  const ImageSequence at5000 = write("c", "5000");
  const ImageSequence* one[] = {&at2000};
  FrameInterval taken = ChooseFrameInterval(one, 0, false, "ptv.tracking.dt_s", false);
  EXPECT_DOUBLE_EQ(taken.seconds, 1.0 / 2000);
  EXPECT_NE(taken.source.find("a.mraw (2000 fps)"), std::string::npos) << taken.source;
  const FrameInterval close = ChooseFrameInterval(one, 0.0005002, true, "piv.dt_s", false);
  EXPECT_DOUBLE_EQ(close.seconds, 0.0005002);
  EXPECT_NE(close.source.find("agrees"), std::string::npos) << close.source;
  try {
    ChooseFrameInterval(one, 0.001, true, "piv.dt_s", false);
    ADD_FAILURE() << "a dt twice the recording's was taken";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("piv.dt_s = 0.001 s"), std::string::npos) << message;
    EXPECT_NE(message.find("0.0005 s"), std::string::npos) << message;
  }
  const FrameInterval forced = ChooseFrameInterval(one, 0.001, true, "piv.dt_s", true);
  EXPECT_DOUBLE_EQ(forced.seconds, 0.001);
  EXPECT_NE(forced.source.find("forced"), std::string::npos) << forced.source;
  const ImageSequence* same[] = {&at2000, &also2000};
  EXPECT_DOUBLE_EQ(ChooseFrameInterval(same, 0, false, "k", false).seconds, 1.0 / 2000);
  const ImageSequence* mixed[] = {&at2000, &at5000};
  EXPECT_THROW(ChooseFrameInterval(mixed, 0, false, "k", false), InputError);
  // Image files state no rate: the setting as it is, or none.
  WriteImage((dir / "f0.png").string(), frames[0]);
  WriteImage((dir / "f1.png").string(), frames[1]);
  const ImageSequence files = ImageSequence::FromPattern((dir / "f%d.png").string());
  const ImageSequence* pngs[] = {&files};
  EXPECT_DOUBLE_EQ(ChooseFrameInterval(pngs, 0.001, true, "piv.dt_s", false).seconds, 0.001);
  EXPECT_EQ(ChooseFrameInterval(pngs, 0, false, "piv.dt_s", false).seconds, 0);
}

}  // namespace
}  // namespace chutelab
