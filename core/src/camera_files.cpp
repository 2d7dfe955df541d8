// Camera containers (see camera_files.h). Layouts: Vision Research's "Cine File Format Manual"
// for .cine; for Photron's undocumented .mraw, what public readers (pyMRAW) agree on and the
// real files in ../shared/camera_files show. Every size, offset and count a header gives is
// checked against the file's length before it is used, so a damaged file is one InputError and
// never an allocation larger than the file.
#include "chutelab/core/camera_files.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "chutelab/core/error.h"

namespace chutelab {

namespace fs = std::filesystem;

std::string ToString(ContainerFormat format) {
  switch (format) {
    case ContainerFormat::kCine:
      return "Phantom cine";
    case ContainerFormat::kMraw:
      return "Photron mraw";
    case ContainerFormat::kTiffPages:
      return "multi-page TIFF";
    case ContainerFormat::kImageJStack:
      return "ImageJ TIFF stack (one directory)";
  }
  return "unknown";
}

std::string ContainerInfo::FrameName(std::size_t index) const {
  return fmt::format("{}[frame {}]", path, index);
}

std::optional<std::pair<std::string, std::size_t>> ParseFrameName(const std::string& name) {
  static const std::string kOpen = "[frame ";
  const std::size_t open = name.rfind(kOpen);
  if (open == std::string::npos || open == 0 || name.back() != ']') return std::nullopt;
  const char* begin = name.data() + open + kOpen.size();
  const char* end = name.data() + name.size() - 1;
  std::size_t index = 0;
  const auto [ptr, ec] = std::from_chars(begin, end, index);
  if (ec != std::errc() || ptr != end || begin == end) return std::nullopt;
  return std::make_pair(name.substr(0, open), index);
}

void UnpackBigEndianBits(const std::uint8_t* bytes, std::size_t byte_count, std::uint64_t first_bit,
                         int bits, std::size_t count, std::uint16_t* out) {
  CHUTELAB_CHECK(bits >= 1 && bits <= 16, "packed bits");
  CHUTELAB_CHECK(first_bit + static_cast<std::uint64_t>(bits) * count <= 8 * byte_count,
                 "packed stream shorter than its values");
  const std::uint32_t mask = (1u << bits) - 1u;
  std::uint64_t bit = first_bit;
  for (std::size_t k = 0; k < count; ++k, bit += static_cast<std::uint64_t>(bits)) {
    // A value of up to 16 bits starting anywhere in a byte spans at most 3 bytes.
    const std::size_t i = static_cast<std::size_t>(bit >> 3);
    std::uint32_t window = static_cast<std::uint32_t>(bytes[i]) << 16;
    if (i + 1 < byte_count) window |= static_cast<std::uint32_t>(bytes[i + 1]) << 8;
    if (i + 2 < byte_count) window |= bytes[i + 2];
    const int shift = 24 - static_cast<int>(bit & 7u) - bits;
    out[k] = static_cast<std::uint16_t>((window >> shift) & mask);
  }
}

namespace {

std::string Lower(std::string text) {
  std::transform(text.begin(), text.end(), text.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return text;
}

std::uint64_t FileSize(const std::string& path) {
  std::error_code error;
  const auto size = fs::file_size(path, error);
  if (error) throw InputError(path + ": cannot read (" + error.message() + ")");
  return size;
}

// Reads byte ranges of one file, each checked against its length first. One per read, so
// threads never share a stream.
class Reader {
 public:
  explicit Reader(std::string path) : path_(std::move(path)), size_(FileSize(path_)) {
    stream_.open(path_, std::ios::binary);
    if (!stream_) throw InputError(path_ + ": cannot open");
  }
  std::uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

  // `what` names the part for the message ("the image offsets table", "frame 3").
  void Read(std::uint64_t offset, std::uint64_t count, void* out, const std::string& what) {
    if (offset > size_ || count > size_ - offset) {
      throw InputError(fmt::format(
          "{}: {} ({} bytes at offset {}) runs past the end of the file ({} bytes); the file "
          "is truncated or its header damaged",
          path_, what, count, offset, size_));
    }
    stream_.seekg(static_cast<std::streamoff>(offset));
    stream_.read(static_cast<char*>(out), static_cast<std::streamsize>(count));
    if (!stream_) throw InputError(fmt::format("{}: cannot read {}", path_, what));
  }

 private:
  std::string path_;
  std::uint64_t size_;
  std::ifstream stream_;
};

std::uint16_t U16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t U32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
std::int32_t I32(const std::uint8_t* p) { return static_cast<std::int32_t>(U32(p)); }
std::uint64_t U64(const std::uint8_t* p) {
  return static_cast<std::uint64_t>(U32(p)) | (static_cast<std::uint64_t>(U32(p + 4)) << 32);
}
double F64(const std::uint8_t* p) {
  const std::uint64_t bits = U64(p);
  double value;
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

// Sides beyond this are no camera's; they also keep width * height * bits far from overflow.
constexpr long long kMaxSide = 1 << 20;

void CheckSides(const std::string& path, long long width, long long height) {
  if (width < 1 || height < 1 || width > kMaxSide || height > kMaxSide) {
    throw InputError(
        fmt::format("{}: the header's image size {} x {} px is not possible", path, width, height));
  }
}

// ---------------------------------------------------------------------------------------------
// Phantom cine

// CINEFILEHEADER (44 bytes), BITMAPINFOHEADER (40 bytes) and the SETUP fields read, as offsets.
constexpr std::uint64_t kCineHeaderSize = 44;
constexpr std::uint64_t kBitmapHeaderSize = 40;
constexpr std::uint64_t kSetupMark = 140;          // "ST"
constexpr std::uint64_t kSetupLength = 142;        // WORD: the SETUP's own size
constexpr std::uint64_t kSetupFrameRate = 768;     // U32 frames per second
constexpr std::uint64_t kSetupCfa = 808;           // U32 colour filter array code
constexpr std::uint64_t kSetupRealBpp = 896;       // U32 bits the sensor recorded
constexpr std::uint64_t kSetupDFrameRate = 13472;  // double, newer files: replaces FrameRate
constexpr std::uint32_t kCinePacked10 = 256;       // biCompression of P10
constexpr std::uint32_t kCinePacked12 = 1024;      // biCompression of P12L

BayerPattern CineBayer(std::uint32_t cfa) {
  // The low byte is the filter (the high bits flag grey rows or columns of a sensor). As the
  // manual and peer readers map them for top-down frames: 3 (BAYER) GBRG, 4 (BAYERFLIP) RGGB.
  switch (cfa & 0xffu) {
    case 3:
      return BayerPattern::kGbrg;
    case 4:
      return BayerPattern::kRggb;
    default:
      return BayerPattern::kNone;
  }
}

// The frames' times from the trigger, from the tagged information blocks between the setup and
// the offsets table: a TIME_ONLY_BLOCK (type 1002) holds a TIME64 (32-bit fractions of a second,
// then seconds) per image. Only their differences are used, the first frame put at
// FirstImageNo / rate: the absolute stamps need not share TriggerTime's clock (the Flex4K file
// in ../shared/camera_files has them 5114 days apart). Empty when no block holds every image's
// time, the blocks' sizes do not fit, or the times go backwards: optional metadata, so a
// damaged block costs the stamps, not the recording.
std::vector<double> CineFrameTimes(Reader& file, double first_time_s, std::uint64_t blocks_begin,
                                   std::uint64_t blocks_end, std::uint32_t image_count) {
  // As a 32.32 fixed-point count, so differences keep the stamps' 0.23 ns resolution.
  auto time64 = [](const std::uint8_t* p) {
    return (static_cast<std::int64_t>(U32(p + 4)) << 32) | static_cast<std::int64_t>(U32(p));
  };
  std::uint64_t at = blocks_begin;
  while (blocks_end <= file.size() && at + 8 <= blocks_end) {
    std::uint8_t block[8];
    file.Read(at, 8, block, "a tagged information block");
    const std::uint64_t size = U32(block);
    if (size < 8 || size > blocks_end - at) return {};
    if (U16(block + 4) == 1002 && size >= 8 + 8 * static_cast<std::uint64_t>(image_count)) {
      std::vector<std::uint8_t> stamps(8 * static_cast<std::size_t>(image_count));
      file.Read(at + 8, stamps.size(), stamps.data(), "the frames' time stamps");
      std::vector<double> times(image_count);
      const std::int64_t t0 = time64(stamps.data());
      for (std::uint32_t i = 0; i < image_count; ++i) {
        const std::int64_t since = time64(&stamps[8 * static_cast<std::size_t>(i)]) - t0;
        times[i] = first_time_s + static_cast<double>(since) / 4294967296.0;
        if (i > 0 && !(times[i] >= times[i - 1])) return {};
      }
      return times;
    }
    at += size;
  }
  return {};
}

ContainerInfo OpenCine(const std::string& path) {
  Reader file(path);
  ContainerInfo info;
  info.format = ContainerFormat::kCine;
  info.path = info.header_path = path;
  info.file_size = file.size();

  std::array<std::uint8_t, kCineHeaderSize> header{};
  file.Read(0, header.size(), header.data(), "the file header");
  if (header[0] != 'C' || header[1] != 'I') throw InputError(path + ": not a Phantom .cine file");
  const std::uint32_t image_count = U32(&header[20]);
  const std::uint64_t off_image_header = U32(&header[24]);
  const std::uint64_t off_setup = U32(&header[28]);
  const std::uint64_t off_image_offsets = U32(&header[32]);
  info.first_frame_number = I32(&header[16]);
  if (image_count == 0) throw InputError(path + ": the header's ImageCount is 0 (no images)");

  std::array<std::uint8_t, kBitmapHeaderSize> bitmap{};
  file.Read(off_image_header, bitmap.size(), bitmap.data(), "the image header (OffImageHeader)");
  const std::uint32_t bitmap_size = U32(&bitmap[0]);
  const std::int32_t width = I32(&bitmap[4]);
  const std::int32_t height = I32(&bitmap[8]);
  const int bit_count = U16(&bitmap[14]);
  const std::uint32_t compression = U32(&bitmap[16]);
  // 40 in every cine; Windows' later versions of the header are at most 124 bytes.
  if (bitmap_size < kBitmapHeaderSize || bitmap_size > 124) {
    throw InputError(fmt::format("{}: no image header at OffImageHeader {} (biSize {})", path,
                                 off_image_header, bitmap_size));
  }
  // Phantom writes positive heights only (rows bottom-up unless packed).
  CheckSides(path, width, height);
  info.width = width;
  info.height = height;
  if (compression == 0) {
    if (bit_count != 8 && bit_count != 16) {
      throw InputError(fmt::format(
          "{}: {}-bit pixels (biBitCount); chutelab reads 8- and 16-bit grey or mosaic cines, not "
          "colour-interpolated ones",
          path, bit_count));
    }
    info.stored_bits = bit_count;
    info.bottom_up = true;
  } else if (compression == kCinePacked10 || compression == kCinePacked12) {
    info.stored_bits = compression == kCinePacked10 ? 10 : 12;
    info.packed = true;
  } else {
    throw InputError(fmt::format(
        "{}: image compression {} (biCompression) is not read; chutelab reads unpacked 8/16-bit "
        "and packed 10-bit (256) and 12-bit (1024) cines",
        path, compression));
  }

  // SETUP: the fields read lie in its first 900 bytes; newer files hold a double frame rate
  // further on, used when the setup's Length says it is there.
  const std::uint64_t setup_room = off_setup < file.size() ? file.size() - off_setup : 0;
  std::vector<std::uint8_t> setup(
      static_cast<std::size_t>(std::min<std::uint64_t>(kSetupDFrameRate + 8, setup_room)));
  if (setup.size() < kSetupRealBpp + 4) {
    throw InputError(fmt::format(
        "{}: the setup at OffSetup {} runs past the end of the file ({} bytes); the file is "
        "truncated or its header damaged",
        path, off_setup, file.size()));
  }
  file.Read(off_setup, setup.size(), setup.data(), "the setup (OffSetup)");
  if (setup[kSetupMark] != 'S' || setup[kSetupMark + 1] != 'T') {
    throw InputError(
        fmt::format("{}: no setup at OffSetup {} (its mark is not \"ST\")", path, off_setup));
  }
  const std::uint64_t setup_length = U16(&setup[kSetupLength]);
  info.frame_rate_hz = U32(&setup[kSetupFrameRate]);
  if (setup_length >= kSetupDFrameRate + 8 && setup.size() >= kSetupDFrameRate + 8) {
    const double precise = F64(&setup[kSetupDFrameRate]);
    if (std::isfinite(precise) && precise > 0) info.frame_rate_hz = precise;
  }
  info.cine_cfa = static_cast<int>(U32(&setup[kSetupCfa]));
  info.bayer = CineBayer(U32(&setup[kSetupCfa]));
  const std::uint32_t real_bpp = U32(&setup[kSetupRealBpp]);
  info.effective_bits = real_bpp >= 1 && static_cast<int>(real_bpp) <= info.stored_bits
                            ? static_cast<int>(real_bpp)
                            : info.stored_bits;

  // The offsets table: 8 bytes an image, checked against the file before it is allocated.
  const std::uint64_t table_bytes = 8 * static_cast<std::uint64_t>(image_count);
  if (off_image_offsets > file.size() || table_bytes > file.size() - off_image_offsets) {
    throw InputError(fmt::format(
        "{}: the header's ImageCount {} needs an offsets table of {} bytes at {}, past the end of "
        "the file ({} bytes); the file is truncated or its header damaged",
        path, image_count, table_bytes, off_image_offsets, file.size()));
  }
  std::vector<std::uint8_t> table(static_cast<std::size_t>(table_bytes));
  file.Read(off_image_offsets, table_bytes, table.data(), "the image offsets table");
  const std::uint64_t frame_bytes = (info.frame_bits() + 7) / 8;
  info.image_offsets.resize(image_count);
  for (std::uint32_t i = 0; i < image_count; ++i) {
    const std::uint64_t offset = U64(&table[8 * static_cast<std::size_t>(i)]);
    // An annotation block (at least its two size words) and the pixels must fit.
    if (offset > file.size() || file.size() - offset < 8 + frame_bytes) {
      throw InputError(fmt::format(
          "{}: frame {} at offset {} needs {} bytes, past the end of the file ({} bytes); the "
          "file is truncated or its offsets table damaged",
          path, i, offset, 8 + frame_bytes, file.size()));
    }
    info.image_offsets[i] = offset;
  }
  info.frames = image_count;
  const double first_time_s =
      info.frame_rate_hz > 0 ? static_cast<double>(info.first_frame_number) / info.frame_rate_hz
                             : 0.0;
  info.frame_times_s =
      CineFrameTimes(file, first_time_s, off_setup + setup_length, off_image_offsets, image_count);
  return info;
}

cv::Mat ReadCineFrame(const ContainerInfo& info, std::size_t index) {
  Reader file(info.path);
  const std::string frame = fmt::format("frame {}", index);
  const std::uint64_t offset = info.image_offsets[index];
  std::uint8_t word[4];
  // The annotation block: its size first, the image's size in its last 4 bytes.
  file.Read(offset, 4, word, frame + "'s annotation");
  const std::uint64_t annotation = U32(word);
  const std::uint64_t frame_bytes = (info.frame_bits() + 7) / 8;
  if (annotation < 8 || annotation > file.size() - offset ||
      file.size() - offset - annotation < frame_bytes) {
    throw InputError(fmt::format(
        "{}[frame {}]: annotation size {} at offset {} leaves no room for the image's {} bytes "
        "in the file ({} bytes); the file is damaged",
        info.path, index, annotation, offset, frame_bytes, file.size()));
  }
  file.Read(offset + annotation - 4, 4, word, frame + "'s image size");
  if (U32(word) < frame_bytes || U32(word) > file.size() - offset - annotation) {
    throw InputError(fmt::format(
        "{}[frame {}]: image size {} bytes, where {} x {} px at {} bits need {} and the file has "
        "{} left; the file is damaged",
        info.path, index, U32(word), info.width, info.height, info.stored_bits, frame_bytes,
        file.size() - offset - annotation));
  }
  const std::uint64_t pixels_at = offset + annotation;
  cv::Mat image(info.height, info.width, info.cv_depth() == CV_8U ? CV_8UC1 : CV_16UC1);
  if (info.packed) {
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(frame_bytes));
    file.Read(pixels_at, frame_bytes, bytes.data(), frame);
    UnpackBigEndianBits(bytes.data(), bytes.size(), 0, info.stored_bits, image.total(),
                        image.ptr<std::uint16_t>());
    return image;
  }
  file.Read(pixels_at, frame_bytes, image.data, frame);
  if (info.stored_bits == 16) {
    // Little-endian words; swapped in place where the host is not.
    std::uint16_t* p = image.ptr<std::uint16_t>();
    const std::uint8_t* b = image.data;
    for (std::size_t i = 0; i < image.total(); ++i) p[i] = U16(b + 2 * i);
  }
  if (info.bottom_up) cv::flip(image, image, 0);
  return image;
}

// ---------------------------------------------------------------------------------------------
// Photron mraw

// The header's values by name, from a .cih ("Key : value" lines) or a .cihx (XML after a short
// binary prefix).
struct PhotronHeader {
  std::optional<std::string> frames, start_frame, width, height, colour_bit, colour_type,
      effective_depth, effective_side, record_rate, file_format;
};

// The text between <tag> and </tag> in `text`, or nullopt.
std::optional<std::string> XmlSection(const std::string& text, const std::string& tag) {
  const std::string open = "<" + tag + ">", close = "</" + tag + ">";
  const std::size_t begin = text.find(open);
  if (begin == std::string::npos) return std::nullopt;
  const std::size_t end = text.find(close, begin + open.size());
  if (end == std::string::npos) return std::nullopt;
  return text.substr(begin + open.size(), end - begin - open.size());
}
std::optional<std::string> XmlValue(const std::string& text,
                                    std::initializer_list<const char*> path) {
  std::optional<std::string> section = text;
  for (const char* tag : path) {
    section = XmlSection(*section, tag);
    if (!section) return std::nullopt;
  }
  return section;
}

std::string Trim(const std::string& text) {
  const std::size_t begin = text.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  return text.substr(begin, text.find_last_not_of(" \t\r\n") - begin + 1);
}

PhotronHeader ReadPhotronHeader(const std::string& path) {
  const std::uint64_t size = FileSize(path);
  // Headers are a few kB; a larger "header" is some other file.
  if (size > (1u << 20)) throw InputError(path + ": too large for a Photron header (over 1 MB)");
  std::string text(static_cast<std::size_t>(size), '\0');
  Reader file(path);
  file.Read(0, size, text.data(), "the header");
  PhotronHeader header;
  if (Lower(fs::path(path).extension().string()) == ".cihx") {
    const auto cih = XmlSection(text, "cih");
    if (!cih) throw InputError(path + ": no <cih> element; not a Photron .cihx header");
    auto value = [&](std::initializer_list<const char*> tags) {
      auto found = XmlValue(*cih, tags);
      if (found) found = Trim(*found);
      return found;
    };
    header.frames = value({"frameInfo", "totalFrame"});
    header.start_frame = value({"frameInfo", "startFrame"});
    header.width = value({"imageDataInfo", "resolution", "width"});
    header.height = value({"imageDataInfo", "resolution", "height"});
    header.colour_bit = value({"imageDataInfo", "colorInfo", "bit"});
    header.colour_type = value({"imageDataInfo", "colorInfo", "type"});
    header.effective_depth = value({"imageDataInfo", "effectiveBit", "depth"});
    header.effective_side = value({"imageDataInfo", "effectiveBit", "side"});
    header.record_rate = value({"recordInfo", "recordRate"});
    header.file_format = value({"imageFileInfo", "fileFormat"});
    return header;
  }
  std::size_t begin = 0;
  while (begin < text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(begin, end - begin);
    begin = end + 1;
    const std::size_t colon = line.find(" : ");
    if (colon == std::string::npos) continue;
    const std::string key = Trim(line.substr(0, colon));
    const std::string value = Trim(line.substr(colon + 3));
    const std::pair<const char*, std::optional<std::string>*> keys[] = {
        {"Total Frame", &header.frames},
        {"Start Frame", &header.start_frame},
        {"Image Width", &header.width},
        {"Image Height", &header.height},
        {"Color Bit", &header.colour_bit},
        {"Color Type", &header.colour_type},
        {"EffectiveBit Depth", &header.effective_depth},
        {"EffectiveBit Side", &header.effective_side},
        {"Record Rate(fps)", &header.record_rate},
        {"File Format", &header.file_format}};
    for (const auto& [name, slot] : keys) {
      if (key == name && !*slot) *slot = value;  // the first occurrence is the recording's
    }
  }
  return header;
}

long long HeaderInteger(const std::string& path, const std::optional<std::string>& value,
                        const char* key, bool required = true, long long fallback = 0) {
  if (!value) {
    if (!required) return fallback;
    throw InputError(fmt::format("{}: no {} in the header", path, key));
  }
  long long number = 0;
  const char* end = value->data() + value->size();
  const auto [ptr, ec] = std::from_chars(value->data(), end, number);
  if (ec != std::errc() || ptr != end) {
    throw InputError(fmt::format("{}: {} '{}' is not an integer", path, key, *value));
  }
  return number;
}

// The .mraw and its header from any of the three names.
std::pair<std::string, std::string> PhotronFiles(const std::string& path) {
  const std::string ext = Lower(fs::path(path).extension().string());
  fs::path stem = path;
  stem.replace_extension();
  std::string mraw = ext == ".mraw" ? path : stem.string() + ".mraw";
  if (ext == ".cihx" || ext == ".cih") {
    if (!fs::exists(mraw)) {
      throw InputError(fmt::format("{}: the header's pixels {} are missing", path, mraw));
    }
    return {mraw, path};
  }
  for (const char* header_ext : {".cihx", ".cih", ".CIHX", ".CIH"}) {
    const std::string header = stem.string() + header_ext;
    std::error_code error;
    if (fs::is_regular_file(header, error)) return {mraw, header};
  }
  throw InputError(fmt::format("{}: no header beside it ({}.cihx or {}.cih); Photron writes one",
                               path, stem.string(), stem.string()));
}

ContainerInfo OpenMraw(const std::string& given) {
  const auto [mraw, header_path] = PhotronFiles(given);
  const PhotronHeader header = ReadPhotronHeader(header_path);
  ContainerInfo info;
  info.format = ContainerFormat::kMraw;
  info.path = mraw;
  info.header_path = header_path;
  info.file_size = FileSize(mraw);
  const std::string& h = header_path;
  if (header.file_format && Lower(*header.file_format) != "mraw") {
    throw InputError(fmt::format("{}: File Format '{}'; only MRaw pixel files are read", h,
                                 *header.file_format));
  }
  const long long frames = HeaderInteger(h, header.frames, "Total Frame (totalFrame)");
  const long long width = HeaderInteger(h, header.width, "Image Width (width)");
  const long long height = HeaderInteger(h, header.height, "Image Height (height)");
  const long long bits = HeaderInteger(h, header.colour_bit, "Color Bit (colorInfo bit)");
  CheckSides(h, width, height);
  if (bits != 8 && bits != 12 && bits != 16) {
    throw InputError(fmt::format(
        "{}: Color Bit {}; chutelab reads 8-, 12- (packed) and 16-bit grey or mosaic .mraw", h,
        bits));
  }
  info.width = static_cast<int>(width);
  info.height = static_cast<int>(height);
  info.stored_bits = static_cast<int>(bits);
  info.packed = bits == 12;
  const long long effective =
      HeaderInteger(h, header.effective_depth, "EffectiveBit Depth", false, bits);
  info.effective_bits =
      effective >= 1 && effective <= bits ? static_cast<int>(effective) : static_cast<int>(bits);
  info.first_frame_number = HeaderInteger(h, header.start_frame, "Start Frame", false, 0);
  if (header.record_rate) {
    double rate = 0;
    const char* end = header.record_rate->data() + header.record_rate->size();
    const auto [ptr, ec] = std::from_chars(header.record_rate->data(), end, rate);
    if (ec != std::errc() || ptr != end || !std::isfinite(rate) || rate < 0) {
      throw InputError(fmt::format("{}: Record Rate '{}' is not a rate", h, *header.record_rate));
    }
    info.frame_rate_hz = rate;
  }
  // Frames follow each other from byte 0 and fill the file: a header that is not the file's
  // own (another size, depth or count) is refused rather than read as shifted pixels.
  const std::uint64_t frame_bits = info.frame_bits();
  const bool fits =
      frames >= 1 && static_cast<std::uint64_t>(frames) <= 8 * info.file_size / frame_bits;
  const std::uint64_t needed = fits ? (static_cast<std::uint64_t>(frames) * frame_bits + 7) / 8 : 0;
  if (!fits || needed != info.file_size) {
    throw InputError(fmt::format(
        "{}: holds {} bytes, where the header's {} frame(s) of {} x {} px at {} bits {}; the file "
        "is truncated or the header ({}) is not its own",
        mraw, info.file_size, frames, width, height, bits,
        fits ? fmt::format("need {}", needed) : std::string("do not fit"), header_path));
  }
  info.frames = static_cast<std::size_t>(frames);
  return info;
}

cv::Mat ReadMrawFrame(const ContainerInfo& info, std::size_t index) {
  Reader file(info.path);
  const std::uint64_t first_bit = static_cast<std::uint64_t>(index) * info.frame_bits();
  const std::uint64_t begin = first_bit / 8;
  const std::uint64_t end = (first_bit + info.frame_bits() + 7) / 8;
  cv::Mat image(info.height, info.width, info.cv_depth() == CV_8U ? CV_8UC1 : CV_16UC1);
  const std::string frame = fmt::format("frame {}", index);
  if (info.packed) {
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(end - begin));
    file.Read(begin, bytes.size(), bytes.data(), frame);
    UnpackBigEndianBits(bytes.data(), bytes.size(), first_bit - 8 * begin, info.stored_bits,
                        image.total(), image.ptr<std::uint16_t>());
    return image;
  }
  file.Read(begin, end - begin, image.data, frame);
  if (info.stored_bits == 16) {
    std::uint16_t* p = image.ptr<std::uint16_t>();
    const std::uint8_t* b = image.data;
    for (std::size_t i = 0; i < image.total(); ++i) p[i] = U16(b + 2 * i);
  }
  return image;
}

// ---------------------------------------------------------------------------------------------
// Multi-page TIFF

ContainerInfo OpenTiffPages(const std::string& path, std::vector<std::uint64_t> pages,
                            const std::optional<ImageJStack>& imagej) {
  ContainerInfo info;
  info.format = ContainerFormat::kTiffPages;
  info.path = info.header_path = path;
  info.file_size = FileSize(path);
  info.frames = pages.size();
  info.image_offsets = std::move(pages);
  const cv::Mat first = ReadTiffPageAt(path, info.image_offsets[0], path + " (page 0)");
  info.width = first.cols;
  info.height = first.rows;
  info.stored_bits = info.effective_bits = first.depth() == CV_8U ? 8 : 16;
  if (imagej && imagej->frame_interval_s > 0) info.frame_rate_hz = 1 / imagej->frame_interval_s;
  return info;
}

ContainerInfo OpenImageJStack(const std::string& path, const ImageJStack& stack) {
  ContainerInfo info;
  info.format = ContainerFormat::kImageJStack;
  info.path = info.header_path = path;
  info.file_size = FileSize(path);
  info.frames = stack.images;
  info.width = stack.width;
  info.height = stack.height;
  info.stored_bits = info.effective_bits = stack.bits;
  info.big_endian = stack.big_endian;
  info.image_offsets = {stack.first_offset};
  if (stack.frame_interval_s > 0) info.frame_rate_hz = 1 / stack.frame_interval_s;
  return info;
}

cv::Mat ReadImageJFrame(const ContainerInfo& info, std::size_t index) {
  const std::uint64_t bytes = info.frame_bits() / 8;
  cv::Mat image(info.height, info.width, info.cv_depth());
  Reader file(info.path);
  file.Read(info.image_offsets[0] + index * bytes, bytes, image.data, info.FrameName(index));
  if (info.stored_bits == 16) {
    std::uint16_t* p = image.ptr<std::uint16_t>();
    const std::uint8_t* b = image.data;
    for (std::size_t i = 0; i < image.total(); ++i) {
      p[i] = info.big_endian ? static_cast<std::uint16_t>((b[2 * i] << 8) | b[2 * i + 1])
                             : U16(b + 2 * i);
    }
  }
  return image;
}

}  // namespace

std::optional<ContainerInfo> OpenContainer(const std::string& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) return std::nullopt;
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext == ".cine") return OpenCine(path);
  if (ext == ".mraw" || ext == ".cihx" || ext == ".cih") return OpenMraw(path);
  {
    // A cine under another name is still one: its first bytes say so.
    std::ifstream stream(path, std::ios::binary);
    char magic[2] = {};
    if (stream.read(magic, 2) && magic[0] == 'C' && magic[1] == 'I' &&
        FileSize(path) >= kCineHeaderSize) {
      std::uint8_t header[kCineHeaderSize];
      stream.seekg(0);
      // Headersize 44 as well, so a text file starting "CI" is not taken for one.
      if (stream.read(reinterpret_cast<char*>(header), kCineHeaderSize) && U16(header + 2) == 44) {
        return OpenCine(path);
      }
    }
  }
  std::vector<std::uint64_t> pages = TiffPageOffsets(path);
  if (pages.empty()) return std::nullopt;
  const std::optional<ImageJStack> imagej = ReadImageJStack(path);
  if (pages.size() > 1) return OpenTiffPages(path, std::move(pages), imagej);
  if (imagej && imagej->contiguous) return OpenImageJStack(path, *imagej);
  return std::nullopt;
}

cv::Mat ReadContainerFrame(const ContainerInfo& info, std::size_t index, bool keep_colour) {
  if (index >= info.frames) {
    throw InputError(
        fmt::format("{}: frame {} requested, the recording has {}", info.path, index, info.frames));
  }
  switch (info.format) {
    case ContainerFormat::kCine:
      return ReadCineFrame(info, index);
    case ContainerFormat::kMraw:
      return ReadMrawFrame(info, index);
    case ContainerFormat::kTiffPages:
      return ReadTiffPageAt(info.path, info.image_offsets[index],
                            fmt::format("{} (page {})", info.path, index), keep_colour);
    case ContainerFormat::kImageJStack:
      return ReadImageJFrame(info, index);
  }
  CHUTELAB_CHECK(false, "container format");
}

std::string IrregularIntervals(const ContainerInfo& info) {
  const std::vector<double>& t = info.frame_times_s;
  if (t.size() < 2 || info.frame_rate_hz <= 0) return "";
  const double period = 1 / info.frame_rate_hz;
  std::size_t off = 0, first = 0;
  for (std::size_t i = 1; i < t.size(); ++i) {
    if (std::abs((t[i] - t[i - 1]) / period - 1) > 0.01 && off++ == 0) first = i;
  }
  if (off == 0) return "";
  return fmt::format(
      "{} of {} intervals more than 1 % off 1 / rate (first: frames {} and {}, {:.6g} s apart "
      "where the rate gives {:.6g} s)",
      off, t.size() - 1, first - 1, first, t[first] - t[first - 1], period);
}

std::string DescribeContainer(const ContainerInfo& info) {
  std::string out = fmt::format("{}: {}", info.path, ToString(info.format));
  if (info.header_path != info.path) out += fmt::format(" (header {})", info.header_path);
  out += "\n";
  out += fmt::format("  frames      {}", info.frames);
  if (info.format == ContainerFormat::kCine || info.format == ContainerFormat::kMraw) {
    out += fmt::format(" (numbers {} to {} from the trigger)", info.first_frame_number,
                       info.first_frame_number + static_cast<long long>(info.frames) - 1);
  }
  out += "\n";
  out += fmt::format("  size        {} x {} px\n", info.width, info.height);
  out += fmt::format("  bit depth   {}", info.effective_bits);
  if (info.packed) {
    out += fmt::format(" (stored packed {}-bit)", info.stored_bits);
  } else if (info.stored_bits != info.effective_bits) {
    out += fmt::format(" (stored {}-bit)", info.stored_bits);
  }
  if (info.bayer != BayerPattern::kNone) {
    for (const auto& [name, pattern] : kBayerPatternNames) {
      if (pattern == info.bayer) out += fmt::format(", {} Bayer mosaic", name);
    }
  }
  out += "\n";
  if (info.frame_rate_hz > 0) {
    out += fmt::format("  frame rate  {:g} fps\n", info.frame_rate_hz);
    // Milliseconds for the short recordings high-speed cameras make.
    auto duration = [](double s) {
      return std::abs(s) < 1 ? fmt::format("{:.4g} ms", 1e3 * s) : fmt::format("{:.4g} s", s);
    };
    const bool stamped = !info.frame_times_s.empty();
    const double span = stamped ? info.frame_times_s.back() - info.frame_times_s.front()
                                : static_cast<double>(info.frames - 1) / info.frame_rate_hz;
    out += fmt::format("  time span   {}", duration(span));
    if (info.format == ContainerFormat::kCine || info.format == ContainerFormat::kMraw) {
      const double first = stamped
                               ? info.frame_times_s.front()
                               : static_cast<double>(info.first_frame_number) / info.frame_rate_hz;
      out += fmt::format(" (first frame {} from the trigger)", duration(first));
    } else {
      out += " (ImageJ's frame interval)";
    }
    out += "\n";
    if (stamped) {
      const std::string irregular = IrregularIntervals(info);
      out += fmt::format("  time stamps every frame's, {}\n",
                         irregular.empty() ? "intervals within 1 % of 1 / rate" : irregular);
    }
  } else {
    out += "  frame rate  unknown\n";
  }
  return out;
}

}  // namespace chutelab
