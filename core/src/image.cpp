#include "chutelab/core/image.h"

#include <fmt/format.h>
#include <jpeglib.h>
#include <png.h>
#include <spdlog/spdlog.h>
#include <tiffio.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <csetjmp>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"
#include "chutelab/core/output.h"

// Image I/O on libpng and libtiff directly, plus a small BMP codec. OpenCV's imgcodecs is not
// used: Debian's build links GDAL, whose ~100 libraries cost every chutelab command over 100 ms
// of start-up. Library messages go to per-call handlers (never stderr), so decoding needs no
// lock and PIV workers decode in parallel.

namespace chutelab {
namespace {

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "8-bit unsigned";
    case CV_8S:
      return "8-bit signed";
    case CV_16U:
      return "16-bit unsigned";
    case CV_16S:
      return "16-bit signed";
    case CV_32S:
      return "32-bit integer";
    case CV_32F:
      return "32-bit float";
    case CV_64F:
      return "64-bit float";
    default:
      return "unknown depth";
  }
}

std::string UnsupportedDepth(const std::string& path, const std::string& depth) {
  return fmt::format("{}: {} images are not supported (8- or 16-bit unsigned only)", path, depth);
}

std::string ColourRefused(const std::string& path) {
  return path + ": colour image; convert it to a single grey channel first";
}

// "x.png: cannot decode image (libpng error: Read Error)".
std::string DecodeFailure(const std::string& path, const std::string& library_message,
                          const char* what) {
  return fmt::format("{}: {}{}", path, what,
                     library_message.empty() ? "" : " (" + library_message + ")");
}

// Interleaved RGB(A) samples as OpenCV's BGR, alpha dropped: what a colour read returns.
template <class T>
cv::Mat BgrFromInterleaved(const T* data, int rows, int cols, int channels) {
  cv::Mat bgr(rows, cols, CV_MAKETYPE(cv::DataType<T>::depth, 3));
  for (int r = 0; r < rows; ++r) {
    const T* in = data + static_cast<std::size_t>(r) * cols * channels;
    T* out = bgr.ptr<T>(r);
    for (int c = 0; c < cols; ++c, in += channels, out += 3) {
      out[0] = in[2];
      out[1] = in[1];
      out[2] = in[0];
    }
  }
  return bgr;
}

// Grey stored as interleaved channels: channel 0 when channels 0..2 are equal in every pixel
// (a 4th, alpha, is dropped as OpenCV's reader did); else a colour image, which PIV and PTV
// must not silently average.
template <class T>
cv::Mat GreyFromInterleaved(const T* data, int rows, int cols, int channels, bool colour_channels,
                            const std::string& path) {
  cv::Mat grey(rows, cols, cv::DataType<T>::type);
  for (int r = 0; r < rows; ++r) {
    const T* in = data + static_cast<std::size_t>(r) * cols * channels;
    T* out = grey.ptr<T>(r);
    for (int c = 0; c < cols; ++c, in += channels) {
      if (colour_channels && (in[0] != in[1] || in[0] != in[2])) {
        throw InputError(ColourRefused(path));
      }
      out[c] = in[0];
    }
  }
  return grey;
}

void CheckReadable(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path + ": image file not found");
  if (std::filesystem::is_directory(path)) throw InputError(path + ": is a folder, not an image");
  // A FIFO would block the read forever, a device never end it.
  if (!std::filesystem::is_regular_file(path)) {
    throw InputError(path + ": not a regular file (a FIFO or a device), not an image");
  }
}

// The most a decoded image may take: a few kilobytes of compressed PNG or TIFF can claim
// gigapixels, and the decoder would allocate them before it finds the data missing. 512 MiB is
// a 256-MP 16-bit grey or an 85-MP 16-bit RGB frame; CHUTELAB_MAX_IMAGE_BYTES raises it.
double MaxImageBytes() {
  static const double bytes = [] {
    const char* text = std::getenv("CHUTELAB_MAX_IMAGE_BYTES");
    if (text == nullptr || *text == '\0') return 512.0 * (1 << 20);
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (*end != '\0' || !(value > 0)) {
      throw InputError(
          fmt::format("CHUTELAB_MAX_IMAGE_BYTES = '{}': must be a number of bytes > 0", text));
    }
    return value;
  }();
  return bytes;
}

void CheckAllocatable(const std::string& path, int cols, int rows, int channels,
                      std::size_t bytes_each) {
  if (cols <= 0 || rows <= 0) {
    throw InputError(fmt::format("{}: cannot decode image (size {}x{} px)", path, cols, rows));
  }
  const double count = static_cast<double>(cols) * rows * channels;
  if (const std::string problem = SizeProblem(count, bytes_each); !problem.empty()) {
    throw InputError(fmt::format("{}: a {}x{} px image: {}", path, cols, rows, problem));
  }
  const double bytes = count * static_cast<double>(bytes_each);
  if (bytes > MaxImageBytes()) {
    throw InputError(fmt::format(
        "{}: a {}x{} px image of {} channels would take {:.3g} MB decoded, more than the {:.3g} "
        "MB an image may (CHUTELAB_MAX_IMAGE_BYTES)",
        path, cols, rows, channels, bytes / 1e6, MaxImageBytes() / 1e6));
  }
}

struct FileCloser {
  void operator()(std::FILE* file) const { std::fclose(file); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

File OpenForReading(const std::string& path) {
  File file(std::fopen(path.c_str(), "rb"));
  if (!file) throw InputError(path + ": cannot open image file");
  return file;
}

enum class Format { kPng, kTiff, kBmp, kNetpbm, kJpeg, kUnknown };

Format Sniff(const unsigned char* magic, std::size_t n) {
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n >= 8 && std::memcmp(magic, kPng, 8) == 0) return Format::kPng;
  // Classic TIFF (42) and BigTIFF (43), either byte order.
  if (n >= 4 && ((magic[0] == 'I' && magic[1] == 'I' && (magic[2] == 42 || magic[2] == 43) &&
                  magic[3] == 0) ||
                 (magic[0] == 'M' && magic[1] == 'M' && magic[2] == 0 &&
                  (magic[3] == 42 || magic[3] == 43)))) {
    return Format::kTiff;
  }
  if (n >= 2 && magic[0] == 'B' && magic[1] == 'M') return Format::kBmp;
  if (n >= 3 && magic[0] == 0xff && magic[1] == 0xd8 && magic[2] == 0xff) return Format::kJpeg;
  // Netpbm: P2/P5 grey, P3/P6 RGB, followed by whitespace.
  if (n >= 3 && magic[0] == 'P' &&
      (magic[1] == '2' || magic[1] == '3' || magic[1] == '5' || magic[1] == '6') &&
      std::isspace(magic[2])) {
    return Format::kNetpbm;
  }
  return Format::kUnknown;
}

// What an unknown file is, from its first bytes, for the refusal.
std::string Detected(const unsigned char* magic, std::size_t n) {
  auto starts = [&](const char* text) {
    const std::size_t k = std::strlen(text);
    return n >= k && std::memcmp(magic, text, k) == 0;
  };
  if (starts("GIF8")) return "GIF";
  if (starts("\x89HDF")) return "HDF5";
  if (starts("CI")) return "Phantom .cine: give it as a sequence (--frames, --sequence)";
  if (starts("RIFF")) return "RIFF (AVI or WebP)";
  if (n >= 2 && magic[0] == 'P' && magic[1] >= '1' && magic[1] <= '7') {
    return fmt::format("Netpbm P{} (only P2, P3, P5, P6 are read)", static_cast<char>(magic[1]));
  }
  return "unknown";
}

Format SniffFile(const std::string& path) {
  const File file = OpenForReading(path);
  unsigned char magic[8] = {};
  const std::size_t n = std::fread(magic, 1, sizeof magic, file.get());
  return Sniff(magic, n);
}

// ---------------------------------------------------------------------------------------------
// PNG

// A 100-byte file must not make us allocate the pixels a PNG header claims (up to 2^31 x 2^31).
// Deflate packs at most ~1032 bytes into one, so a header that claims more than 2000 pixels per
// byte of file is refused before decoding.
void CheckPngHeader(const std::string& path, std::uint32_t width, std::uint32_t height) {
  const double pixels = static_cast<double>(width) * height;
  const double bytes = static_cast<double>(std::filesystem::file_size(path));
  if (pixels > 2000 * bytes) {
    throw InputError(
        fmt::format("{}: the PNG header claims {}x{} px, more than the file's {} "
                    "bytes can hold (corrupt)",
                    path, width, height, bytes));
  }
}

// libpng reports errors by calling back, and the callback must not return: it longjmps to the
// setjmp in the decoding function. Nothing with a destructor lives between the two (the state
// is in this struct, owned by the caller), and the message is kept for the InputError.
struct PngCall {
  std::string message;
  std::string path;
};

void PngError(png_structp png, png_const_charp text) {
  auto* call = static_cast<PngCall*>(png_get_error_ptr(png));
  call->message.assign("libpng error: ");
  call->message.append(text ? text : "unknown", 0, 200);
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}  // e.g. "iCCP: known incorrect sRGB profile"

struct PngReadState {
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngReadState() { png_destroy_read_struct(&png, info ? &info : nullptr, nullptr); }
};

// What the header says; read before any pixel is allocated.
struct PngHeader {
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0, channels = 0;
};

struct PngDecode {
  PngCall call;
  PngReadState state;
  PngHeader header;
  cv::Mat pixels;  // after the transforms: 1 (grey) or 3 (RGB) interleaved channels
  std::vector<png_bytep> rows;
  std::string refusal;  // set when the header is refused (not a libpng error)
};

// Returns false on a libpng error (decode->call.message says which) or a refused header.
bool DecodePngPixels(std::FILE* file, PngDecode* decode) {
  decode->state.png =
      png_create_read_struct(PNG_LIBPNG_VER_STRING, &decode->call, PngError, PngWarning);
  if (decode->state.png == nullptr) return false;
  decode->state.info = png_create_info_struct(decode->state.png);
  if (decode->state.info == nullptr) return false;
  png_structp png = decode->state.png;
  png_infop info = decode->state.info;
  if (setjmp(png_jmpbuf(png))) return false;
  png_init_io(png, file);
  png_read_info(png, info);
  PngHeader& h = decode->header;
  h.width = png_get_image_width(png, info);
  h.height = png_get_image_height(png, info);
  h.bit_depth = png_get_bit_depth(png, info);
  h.color_type = png_get_color_type(png, info);
  try {
    if (h.width > static_cast<png_uint_32>(std::numeric_limits<int>::max()) ||
        h.height > static_cast<png_uint_32>(std::numeric_limits<int>::max())) {
      throw InputError(fmt::format("{}: the PNG header claims {}x{} px (corrupt)",
                                   decode->call.path, h.width, h.height));
    }
  } catch (const InputError& e) {
    decode->refusal = e.what();
    return false;
  }
  // The same transforms as OpenCV's IMREAD_UNCHANGED, then alpha dropped: palette to RGB,
  // 1/2/4-bit grey scaled to 8 bits, 16-bit samples in host order.
  if (h.color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((h.color_type & PNG_COLOR_MASK_COLOR) == 0 && h.bit_depth < 8) {
    png_set_expand_gray_1_2_4_to_8(png);
  }
  png_set_strip_alpha(png);
  if (h.bit_depth == 16 && std::endian::native == std::endian::little) png_set_swap(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  h.channels = png_get_channels(png, info);
  const int depth = png_get_bit_depth(png, info) == 16 ? CV_16U : CV_8U;
  const int cols = static_cast<int>(h.width), rows = static_cast<int>(h.height);
  try {
    CheckAllocatable(decode->call.path, cols, rows, h.channels, CV_ELEM_SIZE1(depth));
    decode->pixels.create(rows, cols, CV_MAKETYPE(depth, h.channels));
    decode->rows.resize(static_cast<std::size_t>(rows));
  } catch (const InputError& e) {
    decode->refusal = e.what();
    return false;
  }
  if (png_get_rowbytes(png, info) != decode->pixels.step[0]) {
    decode->call.message = "libpng error: unexpected row size";
    return false;
  }
  for (int r = 0; r < rows; ++r) decode->rows[r] = decode->pixels.ptr(r);
  png_read_image(png, decode->rows.data());
  png_read_end(png, nullptr);
  return true;
}

// `name` is what a colour refusal names ("x.png (page 0)" from ReadImagePages, as before);
// `keep_colour` returns an RGB file as BGR instead.
cv::Mat ReadPng(const std::string& path, const std::string& name, bool keep_colour) {
  const File file = OpenForReading(path);
  // The size check reads the header's bytes before libpng does (libpng would stop at a CRC).
  unsigned char header[24] = {};
  if (std::fread(header, 1, sizeof header, file.get()) == sizeof header) {
    auto be32 = [&](int at) {
      return (std::uint32_t{header[at]} << 24) | (std::uint32_t{header[at + 1]} << 16) |
             (std::uint32_t{header[at + 2]} << 8) | std::uint32_t{header[at + 3]};
    };
    CheckPngHeader(path, be32(16), be32(20));
  }
  std::rewind(file.get());
  PngDecode decode;
  decode.call.path = path;
  if (!DecodePngPixels(file.get(), &decode)) {
    if (!decode.refusal.empty()) throw InputError(decode.refusal);
    throw InputError(DecodeFailure(path, decode.call.message, "cannot decode image"));
  }
  const cv::Mat& pixels = decode.pixels;
  if (pixels.channels() == 1) return pixels;
  if (keep_colour) {
    return pixels.depth() == CV_16U ? BgrFromInterleaved(pixels.ptr<std::uint16_t>(), pixels.rows,
                                                         pixels.cols, pixels.channels())
                                    : BgrFromInterleaved(pixels.ptr<std::uint8_t>(), pixels.rows,
                                                         pixels.cols, pixels.channels());
  }
  if (pixels.depth() == CV_16U) {
    return GreyFromInterleaved(pixels.ptr<std::uint16_t>(), pixels.rows, pixels.cols,
                               pixels.channels(), true, name);
  }
  return GreyFromInterleaved(pixels.ptr<std::uint8_t>(), pixels.rows, pixels.cols,
                             pixels.channels(), true, name);
}

struct PngWriteState {
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngWriteState() { png_destroy_write_struct(&png, info ? &info : nullptr); }
};

struct PngEncode {
  PngCall call;
  PngWriteState state;
  std::vector<png_bytep> rows;
};

// `image` is CV_8UC1, CV_16UC1 or (figures) CV_8UC3 in OpenCV's BGR order.
bool EncodePng(std::FILE* file, const cv::Mat& image, PngEncode* encode) {
  encode->state.png =
      png_create_write_struct(PNG_LIBPNG_VER_STRING, &encode->call, PngError, PngWarning);
  if (encode->state.png == nullptr) return false;
  encode->state.info = png_create_info_struct(encode->state.png);
  if (encode->state.info == nullptr) return false;
  encode->rows.resize(static_cast<std::size_t>(image.rows));
  for (int r = 0; r < image.rows; ++r) {
    encode->rows[r] = const_cast<png_bytep>(image.ptr<png_byte>(r));
  }
  png_structp png = encode->state.png;
  png_infop info = encode->state.info;
  if (setjmp(png_jmpbuf(png))) return false;
  png_init_io(png, file);
  // OpenCV's defaults (sub filter, level 1, run-length strategy): fast, PIV frames compress
  // little more at higher levels, and the files are byte for byte what imwrite wrote (the
  // checksums in data_samples/MANIFEST.txt stay).
  png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_set_compression_level(png, 1);
  png_set_compression_strategy(png, 3 /* Z_RLE */);
  const bool colour = image.channels() == 3;
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.cols),
               static_cast<png_uint_32>(image.rows), image.depth() == CV_16U ? 16 : 8,
               colour ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  if (image.depth() == CV_16U && std::endian::native == std::endian::little) png_set_swap(png);
  if (colour) png_set_bgr(png);
  png_write_image(png, encode->rows.data());
  png_write_end(png, info);
  return true;
}

void WritePng(const std::string& path, const std::string& temp_path, const cv::Mat& image) {
  std::FILE* raw = std::fopen(temp_path.c_str(), "wb");
  if (raw == nullptr) throw IoError(path + ": cannot write image (unwritable folder)");
  const File file(raw);
  PngEncode encode;
  const cv::Mat contiguous = image.isContinuous() ? image : image.clone();
  if (!EncodePng(file.get(), contiguous, &encode) || std::fflush(file.get()) != 0 ||
      std::ferror(file.get())) {
    throw IoError(DecodeFailure(path, encode.call.message, "cannot write image"));
  }
}

// ---------------------------------------------------------------------------------------------
// TIFF

// libtiff 4.5's per-handle handlers: the first error is kept for the InputError, warnings
// (unknown tags and the like) are dropped. Returning 1 keeps the process-wide handlers (which
// print to stderr) from being called.
struct TiffCall {
  std::string message;
};

int TiffError(TIFF*, void* user_data, const char* module, const char* format, va_list args) {
  auto* call = static_cast<TiffCall*>(user_data);
  if (call->message.empty()) {
    char text[256];
    std::vsnprintf(text, sizeof text, format, args);
    call->message =
        fmt::format("libtiff error: {}{}{}", module ? module : "", module ? ": " : "", text);
  }
  return 1;
}

int TiffWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

// Messages raised where libtiff has no handle (and so no per-handle handler) are dropped too.
void SilenceTiffGlobalHandlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    TIFFSetErrorHandler(nullptr);
    TIFFSetWarningHandler(nullptr);
  });
}

struct TiffCloser {
  void operator()(TIFF* tiff) const { TIFFClose(tiff); }
};
using Tiff = std::unique_ptr<TIFF, TiffCloser>;

Tiff OpenTiff(const std::string& path, const char* mode, TiffCall* call) {
  SilenceTiffGlobalHandlers();
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  if (options == nullptr) return nullptr;
  TIFFOpenOptionsSetErrorHandlerExtR(options, TiffError, call);
  TIFFOpenOptionsSetWarningHandlerExtR(options, TiffWarning, call);
  Tiff tiff(TIFFOpenExt(path.c_str(), mode, options));
  TIFFOpenOptionsFree(options);
  return tiff;
}

template <class T>
T TiffField(TIFF* tiff, ttag_t tag, T fallback) {
  T value = fallback;
  if (TIFFGetFieldDefaulted(tiff, tag, &value) != 1) return fallback;
  return value;
}

// The samples of the current directory, interleaved (planar images are interleaved here), in
// host byte order; strips or tiles, any compression libtiff decodes.
bool ReadTiffSamples(TIFF* tiff, int cols, int rows, int spp, int bytes_each, cv::Mat* out) {
  const bool planar = TiffField<std::uint16_t>(tiff, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG) ==
                      PLANARCONFIG_SEPARATE;
  const int planes = planar ? spp : 1;
  const int chunk_spp = planar ? 1 : spp;
  const std::size_t pixel_bytes = static_cast<std::size_t>(spp) * bytes_each;
  const std::size_t chunk_pixel_bytes = static_cast<std::size_t>(chunk_spp) * bytes_each;
  CHUTELAB_CHECK(spp >= 1 && spp <= CV_CN_MAX, "TIFF samples per pixel");
  out->create(rows, cols, CV_MAKETYPE(bytes_each == 2 ? CV_16U : CV_8U, spp));
  // Copies a decoded block (x0, y0, w x h px, `stride` bytes a row) of plane `plane`.
  auto place = [&](const std::uint8_t* block, std::size_t stride, int x0, int y0, int w, int h,
                   int plane) {
    const int copy_w = std::min(w, cols - x0), copy_h = std::min(h, rows - y0);
    for (int y = 0; y < copy_h; ++y) {
      const std::uint8_t* in = block + y * stride;
      std::uint8_t* row = out->ptr(y0 + y) + x0 * pixel_bytes;
      if (!planar) {
        std::memcpy(row, in, copy_w * pixel_bytes);
        continue;
      }
      for (int x = 0; x < copy_w; ++x) {
        std::memcpy(row + x * pixel_bytes + plane * bytes_each, in + x * chunk_pixel_bytes,
                    bytes_each);
      }
    }
  };
  if (TIFFIsTiled(tiff)) {
    const auto tile_w = TiffField<std::uint32_t>(tiff, TIFFTAG_TILEWIDTH, 0);
    const auto tile_h = TiffField<std::uint32_t>(tiff, TIFFTAG_TILELENGTH, 0);
    const tmsize_t tile_size = TIFFTileSize(tiff);
    if (tile_w == 0 || tile_h == 0 || tile_size <= 0 ||
        static_cast<double>(tile_w) * tile_h * chunk_pixel_bytes > static_cast<double>(tile_size)) {
      return false;
    }
    std::vector<std::uint8_t> block(static_cast<std::size_t>(tile_size));
    for (int plane = 0; plane < planes; ++plane) {
      for (std::uint32_t y = 0; y < static_cast<std::uint32_t>(rows); y += tile_h) {
        for (std::uint32_t x = 0; x < static_cast<std::uint32_t>(cols); x += tile_w) {
          const ttile_t index = TIFFComputeTile(tiff, x, y, 0, static_cast<tsample_t>(plane));
          if (TIFFReadEncodedTile(tiff, index, block.data(), tile_size) < 0) return false;
          place(block.data(), tile_w * chunk_pixel_bytes, static_cast<int>(x), static_cast<int>(y),
                static_cast<int>(tile_w), static_cast<int>(tile_h), plane);
        }
      }
    }
    return true;
  }
  const auto rows_per_strip = std::min<std::uint32_t>(
      TiffField<std::uint32_t>(tiff, TIFFTAG_ROWSPERSTRIP, static_cast<std::uint32_t>(rows)),
      static_cast<std::uint32_t>(rows));
  const tmsize_t strip_size = TIFFStripSize(tiff);
  const std::size_t stride = static_cast<std::size_t>(cols) * chunk_pixel_bytes;
  if (rows_per_strip == 0 || strip_size <= 0 ||
      static_cast<double>(rows_per_strip) * stride > static_cast<double>(strip_size)) {
    return false;
  }
  std::vector<std::uint8_t> block(static_cast<std::size_t>(strip_size));
  for (int plane = 0; plane < planes; ++plane) {
    for (std::uint32_t y = 0; y < static_cast<std::uint32_t>(rows); y += rows_per_strip) {
      const tstrip_t index = TIFFComputeStrip(tiff, y, static_cast<tsample_t>(plane));
      const tmsize_t n = TIFFReadEncodedStrip(tiff, index, block.data(), strip_size);
      const int strip_rows = static_cast<int>(std::min<std::uint32_t>(rows_per_strip, rows - y));
      if (n < 0 || static_cast<std::size_t>(n) < strip_rows * stride) return false;
      place(block.data(), stride, 0, static_cast<int>(y), cols, strip_rows, plane);
    }
  }
  return true;
}

// The current directory as CV_8UC1 or CV_16UC1 (or, `keep_colour`, an RGB one as CV_8UC3 or
// CV_16UC3 BGR). `name` is what the messages name.
cv::Mat ReadTiffDirectory(TIFF* tiff, const std::string& name, const std::string& path,
                          TiffCall* call, bool keep_colour) {
  const auto cols_u = TiffField<std::uint32_t>(tiff, TIFFTAG_IMAGEWIDTH, 0);
  const auto rows_u = TiffField<std::uint32_t>(tiff, TIFFTAG_IMAGELENGTH, 0);
  const int bits = TiffField<std::uint16_t>(tiff, TIFFTAG_BITSPERSAMPLE, 1);
  const int spp = TiffField<std::uint16_t>(tiff, TIFFTAG_SAMPLESPERPIXEL, 1);
  const int format = TiffField<std::uint16_t>(tiff, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
  const int photometric =
      TiffField<std::uint16_t>(tiff, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  if (format == SAMPLEFORMAT_IEEEFP) {
    throw InputError(UnsupportedDepth(name, fmt::format("{}-bit float", bits)));
  }
  if (format == SAMPLEFORMAT_INT && (bits == 8 || bits == 16)) {
    throw InputError(UnsupportedDepth(name, DepthName(bits == 8 ? CV_8S : CV_16S)));
  }
  if (format != SAMPLEFORMAT_UINT || bits > 16 || (bits > 8 && bits != 16)) {
    throw InputError(UnsupportedDepth(name, fmt::format("{}-bit", bits)));
  }
  if (cols_u > static_cast<std::uint32_t>(std::numeric_limits<int>::max()) ||
      rows_u > static_cast<std::uint32_t>(std::numeric_limits<int>::max()) || spp < 1) {
    throw InputError(fmt::format("{}: cannot decode image (size {}x{} px, {} samples)", name,
                                 cols_u, rows_u, spp));
  }
  // Grey or RGB with a few extra samples (alpha); more than a Mat's channels can hold is a
  // damaged header (found by fuzz_image: 46766 planar samples a pixel).
  if (spp > 16) {
    throw InputError(fmt::format(
        "{}: cannot decode image ({} samples a pixel; grey or RGB(A), at most 16, are read)", name,
        spp));
  }
  const int cols = static_cast<int>(cols_u), rows = static_cast<int>(rows_u);
  CheckAllocatable(name, cols, rows, std::max(spp, 4), bits == 16 ? 2 : 1);
  // A header claiming more pixels than any codec packs into the file is corrupt (deflate and
  // LZW stay well under 10^4 bytes per byte of file); refused before allocating.
  const double file_bytes = static_cast<double>(std::filesystem::file_size(path));
  if (static_cast<double>(cols) * rows * spp * bits / 8 > 1e5 * std::max(file_bytes, 1.0)) {
    throw InputError(
        fmt::format("{}: the TIFF header claims {}x{} px, more than the file's {} "
                    "bytes can hold (corrupt)",
                    name, cols, rows, file_bytes));
  }
  auto failure = [&] {
    return InputError(DecodeFailure(name, call->message, "cannot decode image"));
  };
  const bool grey = photometric == PHOTOMETRIC_MINISBLACK || photometric == PHOTOMETRIC_MINISWHITE;
  const bool rgb = photometric == PHOTOMETRIC_RGB && spp >= 3;
  const bool palette = photometric == PHOTOMETRIC_PALETTE && spp == 1 && bits == 8;
  if ((bits == 8 || bits == 16) && (grey || rgb || palette)) {
    cv::Mat samples;
    if (!ReadTiffSamples(tiff, cols, rows, spp, bits / 8, &samples)) throw failure();
    cv::Mat image;
    if (palette) {
      std::uint16_t *red = nullptr, *green = nullptr, *blue = nullptr;
      if (TIFFGetField(tiff, TIFFTAG_COLORMAP, &red, &green, &blue) != 1 || !red || !green ||
          !blue) {
        throw InputError(name + ": cannot decode image (palette TIFF without a colour map)");
      }
      // As libtiff's RGBA reader: a map whose entries all fit 8 bits is taken as 8-bit.
      bool eight_bit_map = true;
      for (int i = 0; i < 256; ++i)
        eight_bit_map &= red[i] < 256 && green[i] < 256 && blue[i] < 256;
      const int shift = eight_bit_map ? 0 : 8;
      image.create(rows, cols, CV_8UC1);
      for (int r = 0; r < rows; ++r) {
        const std::uint8_t* in = samples.ptr<std::uint8_t>(r);
        std::uint8_t* out = image.ptr<std::uint8_t>(r);
        for (int c = 0; c < cols; ++c) {
          const int i = in[c];
          if (red[i] >> shift != green[i] >> shift || red[i] >> shift != blue[i] >> shift) {
            throw InputError(ColourRefused(name));
          }
          out[c] = static_cast<std::uint8_t>(red[i] >> shift);
        }
      }
      return image;
    }
    if (spp == 1) {
      image = samples;
    } else if (keep_colour && rgb) {
      return bits == 16 ? BgrFromInterleaved(samples.ptr<std::uint16_t>(), rows, cols, spp)
                        : BgrFromInterleaved(samples.ptr<std::uint8_t>(), rows, cols, spp);
    } else {  // RGB must be grey; a grey image's extra samples (alpha) are dropped
      image = bits == 16
                  ? GreyFromInterleaved(samples.ptr<std::uint16_t>(), rows, cols, spp, rgb, name)
                  : GreyFromInterleaved(samples.ptr<std::uint8_t>(), rows, cols, spp, rgb, name);
    }
    // Min-is-white stores 0 as white: inverted, as libtiff's RGBA reader (and so OpenCV) did
    // for 8 bits. OpenCV left 16-bit ones as stored, which read a negative.
    if (photometric == PHOTOMETRIC_MINISWHITE) cv::bitwise_not(image, image);
    return image;
  }
  if (bits == 16) {
    throw InputError(
        fmt::format("{}: 16-bit TIFF with photometric {} and {} samples is not "
                    "supported (grey or RGB only)",
                    name, photometric, spp));
  }
  // Anything else of at most 8 bits (1/2/4-bit, YCbCr, JPEG, CMYK...) through libtiff's RGBA
  // reader, then checked for grey.
  char why[1024] = {};
  if (TIFFRGBAImageOK(tiff, why) != 1) {
    throw InputError(fmt::format("{}: cannot decode image (libtiff: {})", name, why));
  }
  cv::Mat rgba(rows, cols, CV_8UC4);
  if (TIFFReadRGBAImageOriented(tiff, cols_u, rows_u, rgba.ptr<std::uint32_t>(),
                                ORIENTATION_TOPLEFT, 1) != 1) {
    throw failure();
  }
  if (keep_colour) return BgrFromInterleaved(rgba.ptr<std::uint8_t>(), rows, cols, 4);
  return GreyFromInterleaved(rgba.ptr<std::uint8_t>(), rows, cols, 4, true, name);
}

std::vector<cv::Mat> ReadTiff(const std::string& path, bool all_pages, bool keep_colour) {
  TiffCall call;
  const Tiff tiff = OpenTiff(path, "r", &call);
  if (!tiff) throw InputError(DecodeFailure(path, call.message, "cannot decode image"));
  std::vector<cv::Mat> pages;
  do {
    const std::string name = all_pages ? fmt::format("{} (page {})", path, pages.size()) : path;
    pages.push_back(ReadTiffDirectory(tiff.get(), name, path, &call, keep_colour));
  } while (all_pages && TIFFReadDirectory(tiff.get()) == 1);
  // One image was asked for: a stack must not give its first page as if it were the file.
  if (!all_pages && TIFFNumberOfDirectories(tiff.get()) > 1) {
    throw InputError(fmt::format(
        "{}: a multi-page TIFF ({} pages) where one image is read; write one file per frame", path,
        TIFFNumberOfDirectories(tiff.get())));
  }
  return pages;
}

void WriteTiff(const std::string& path, const std::string& temp_path,
               const std::vector<cv::Mat>& pages) {
  TiffCall call;
  Tiff tiff = OpenTiff(temp_path, "w", &call);
  if (!tiff) throw IoError(DecodeFailure(path, call.message, "cannot write image"));
  for (std::size_t i = 0; i < pages.size(); ++i) {
    const cv::Mat& page = pages[i];
    const int bytes = page.depth() == CV_16U ? 2 : 1;
    TIFF* t = tiff.get();
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, static_cast<std::uint32_t>(page.cols));
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, static_cast<std::uint32_t>(page.rows));
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, static_cast<std::uint16_t>(8 * bytes));
    const bool colour = page.channels() == 3;
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, static_cast<std::uint16_t>(page.channels()));
    TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, static_cast<std::uint16_t>(SAMPLEFORMAT_UINT));
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC,
                 static_cast<std::uint16_t>(colour ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK));
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, static_cast<std::uint16_t>(PLANARCONFIG_CONTIG));
    TIFFSetField(t, TIFFTAG_COMPRESSION, static_cast<std::uint16_t>(COMPRESSION_LZW));
    TIFFSetField(t, TIFFTAG_PREDICTOR, static_cast<std::uint16_t>(PREDICTOR_HORIZONTAL));
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, TIFFDefaultStripSize(t, 0));
    if (pages.size() > 1) {
      TIFFSetField(t, TIFFTAG_SUBFILETYPE, static_cast<std::uint32_t>(FILETYPE_PAGE));
      TIFFSetField(t, TIFFTAG_PAGENUMBER, static_cast<std::uint16_t>(i),
                   static_cast<std::uint16_t>(pages.size()));
    }
    // libtiff's predictor differences the row in place: a copy, not the caller's pixels (and
    // BGR turned into the file's RGB).
    std::vector<std::uint8_t> row(page.cols * page.elemSize());
    for (int r = 0; r < page.rows; ++r) {
      std::memcpy(row.data(), page.ptr(r), row.size());
      if (colour) {
        const std::size_t sample = page.elemSize1();
        for (std::size_t at = 0; at < row.size(); at += 3 * sample) {
          std::swap_ranges(row.begin() + at, row.begin() + at + sample,
                           row.begin() + at + 2 * sample);
        }
      }
      if (TIFFWriteScanline(t, row.data(), static_cast<std::uint32_t>(r), 0) != 1) {
        throw IoError(DecodeFailure(path, call.message, "cannot write image"));
      }
    }

    if (TIFFWriteDirectory(t) != 1) {
      throw IoError(DecodeFailure(path, call.message, "cannot write image"));
    }
  }
  TIFF* raw = tiff.release();
  TIFFClose(raw);  // flushes; errors there were reported through `call`
  if (!call.message.empty()) throw IoError(DecodeFailure(path, call.message, "cannot write image"));
}

// ---------------------------------------------------------------------------------------------
// BMP: uncompressed (BI_RGB) 1/4/8-bit palette and 24/32-bit BGR, bottom-up or top-down.

std::uint32_t Le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) |
         (std::uint32_t{p[3]} << 24);
}
std::uint16_t Le16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
void PutLe32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void PutLe16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}

cv::Mat ReadBmp(const std::string& path, const std::string& name) {
  const File file = OpenForReading(path);
  const auto file_size = static_cast<double>(std::filesystem::file_size(path));
  auto corrupt = [&](const std::string& why) {
    return InputError(fmt::format("{}: cannot decode image (BMP: {})", path, why));
  };
  std::uint8_t header[14 + 40] = {};
  if (std::fread(header, 1, 14 + 4, file.get()) != 14 + 4) throw corrupt("truncated header");
  const std::uint32_t data_offset = Le32(header + 10);
  const std::uint32_t info_size = Le32(header + 14);
  std::int64_t width = 0, height = 0;
  int bits = 0;
  std::uint32_t compression = 0, colours_used = 0;
  if (info_size == 12) {  // OS/2 BITMAPCOREHEADER
    if (std::fread(header + 18, 1, 8, file.get()) != 8) throw corrupt("truncated header");
    width = Le16(header + 18);
    height = static_cast<std::int16_t>(Le16(header + 20));
    bits = Le16(header + 24);
  } else if (info_size >= 40 && info_size <= 256) {
    if (std::fread(header + 18, 1, 36, file.get()) != 36) throw corrupt("truncated header");
    width = static_cast<std::int32_t>(Le32(header + 18));
    height = static_cast<std::int32_t>(Le32(header + 22));
    bits = Le16(header + 28);
    compression = Le32(header + 30);
    colours_used = Le32(header + 46);
  } else {
    throw corrupt(fmt::format("unknown header size {}", info_size));
  }
  const bool top_down = height < 0;
  if (top_down) height = -height;
  if (width <= 0 || height <= 0 || width > std::numeric_limits<int>::max() ||
      height > std::numeric_limits<int>::max()) {
    throw corrupt(fmt::format("size {}x{} px", width, height));
  }
  const bool bitfields_32 = compression == 3 && bits == 32;  // BGRX with the usual masks
  if (compression != 0 && !bitfields_32) {
    throw corrupt(fmt::format("compression {} is not supported (uncompressed only)", compression));
  }
  if (bits != 1 && bits != 4 && bits != 8 && bits != 24 && bits != 32) {
    throw corrupt(fmt::format("{} bits per pixel is not supported", bits));
  }
  const int cols = static_cast<int>(width), rows = static_cast<int>(height);
  CheckAllocatable(path, cols, rows, 1, 1);
  const double stride = std::floor((static_cast<double>(cols) * bits + 31) / 32) * 4;
  if (data_offset + stride * rows > file_size) throw corrupt("truncated pixel data");
  // The palette follows the info header: 4 bytes an entry (3 in the OS/2 form).
  std::vector<std::uint8_t> palette;
  if (bits <= 8) {
    const int entry = info_size == 12 ? 3 : 4;
    std::uint32_t count =
        colours_used == 0 || colours_used > (1u << bits) ? (1u << bits) : colours_used;
    const double palette_at = 14.0 + info_size;
    if (palette_at + static_cast<double>(count) * entry > data_offset) {
      count = data_offset > palette_at
                  ? static_cast<std::uint32_t>((data_offset - palette_at) / entry)
                  : 0;
    }
    palette.assign(static_cast<std::size_t>(1u << bits) * 3, 0);  // missing entries are black
    std::vector<std::uint8_t> raw(static_cast<std::size_t>(count) * entry);
    if (std::fseek(file.get(), static_cast<long>(palette_at), SEEK_SET) != 0 ||
        std::fread(raw.data(), 1, raw.size(), file.get()) != raw.size()) {
      throw corrupt("truncated palette");
    }
    for (std::uint32_t i = 0; i < count; ++i) std::memcpy(&palette[i * 3], &raw[i * entry], 3);
  }
  std::vector<std::uint8_t> row(static_cast<std::size_t>(stride));
  cv::Mat image(rows, cols, CV_8UC1);
  if (std::fseek(file.get(), static_cast<long>(data_offset), SEEK_SET) != 0) {
    throw corrupt("truncated pixel data");
  }
  for (int r = 0; r < rows; ++r) {
    if (std::fread(row.data(), 1, row.size(), file.get()) != row.size()) {
      throw corrupt("truncated pixel data");
    }
    std::uint8_t* out = image.ptr<std::uint8_t>(top_down ? r : rows - 1 - r);
    for (int c = 0; c < cols; ++c) {
      const std::uint8_t* bgr;
      if (bits <= 8) {
        const int per_byte = 8 / bits;
        const int shift = 8 - bits * (c % per_byte + 1);
        const int index = (row[c / per_byte] >> shift) & ((1 << bits) - 1);
        bgr = &palette[static_cast<std::size_t>(index) * 3];
      } else {
        bgr = &row[static_cast<std::size_t>(c) * (bits / 8)];
      }
      if (bgr[0] != bgr[1] || bgr[0] != bgr[2]) throw InputError(ColourRefused(name));
      out[c] = bgr[0];
    }
  }
  return image;
}

// 8-bit grey: a 256-entry grey palette, bottom-up rows.
void WriteBmp(const std::string& path, const std::string& temp_path, const cv::Mat& image) {
  const std::uint32_t stride = (static_cast<std::uint32_t>(image.cols) + 3) & ~3u;
  const std::uint32_t offset = 14 + 40 + 256 * 4;
  std::vector<std::uint8_t> head(offset, 0);
  head[0] = 'B';
  head[1] = 'M';
  PutLe32(&head[2], offset + stride * static_cast<std::uint32_t>(image.rows));
  PutLe32(&head[10], offset);
  PutLe32(&head[14], 40);
  PutLe32(&head[18], static_cast<std::uint32_t>(image.cols));
  PutLe32(&head[22], static_cast<std::uint32_t>(image.rows));
  PutLe16(&head[26], 1);
  PutLe16(&head[28], 8);
  PutLe32(&head[34], stride * static_cast<std::uint32_t>(image.rows));
  PutLe32(&head[46], 256);
  for (int i = 0; i < 256; ++i) {
    head[54 + 4 * i] = head[55 + 4 * i] = head[56 + 4 * i] = static_cast<std::uint8_t>(i);
  }
  std::FILE* raw = std::fopen(temp_path.c_str(), "wb");
  if (raw == nullptr) throw IoError(path + ": cannot write image (unwritable folder)");
  const File file(raw);
  bool ok = std::fwrite(head.data(), 1, head.size(), file.get()) == head.size();
  std::vector<std::uint8_t> row(stride, 0);
  for (int r = image.rows - 1; r >= 0 && ok; --r) {
    std::memcpy(row.data(), image.ptr<std::uint8_t>(r), static_cast<std::size_t>(image.cols));
    ok = std::fwrite(row.data(), 1, row.size(), file.get()) == row.size();
  }
  if (!ok || std::fflush(file.get()) != 0) throw IoError(path + ": cannot write image");
}

// ---------------------------------------------------------------------------------------------
// Netpbm (PGM, PPM)

// P5 / P6: binary samples, one byte each up to maxval 255, else two, big-endian; P2 / P3: the
// same as decimal text. Samples are kept as stored (a 12-bit camera's maxval 4095 stays 0-4095
// in a 16-bit image, as its PNG would). Every size is checked against the file before use.
cv::Mat ReadNetpbm(const std::string& path, const std::string& name, bool keep_colour) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open image file");
  const auto file_bytes = static_cast<double>(std::filesystem::file_size(path));
  auto fail = [&](const std::string& why) {
    return InputError(fmt::format("{}: cannot decode image (Netpbm: {})", path, why));
  };
  char kind[2] = {};
  in.read(kind, 2);
  const bool plain = kind[1] == '2' || kind[1] == '3';
  const int channels = kind[1] == '3' || kind[1] == '6' ? 3 : 1;
  // Header fields: decimal numbers between whitespace and '#' comments (to the end of a line).
  auto field = [&](const char* what) {
    int c = in.get();
    while (c != EOF && (std::isspace(c) || c == '#')) {
      if (c == '#') {
        while (c != EOF && c != '\n' && c != '\r') c = in.get();
      }
      c = in.get();
    }
    std::uint64_t value = 0;
    int digits = 0;
    while (c != EOF && std::isdigit(c) && digits < 12) {
      value = 10 * value + static_cast<std::uint64_t>(c - '0');
      ++digits;
      c = in.get();
    }
    if (digits == 0 || digits == 12 || (c != EOF && !std::isspace(c) && c != '#')) {
      throw fail(fmt::format("no valid {} in the header", what));
    }
    if (c == '#') in.unget();
    return value;
  };
  const std::uint64_t cols = field("width"), rows = field("height"), maxval = field("maxval");
  if (cols == 0 || rows == 0 || cols > (1u << 30) || rows > (1u << 30)) {
    throw fail(fmt::format("size {}x{} px", cols, rows));
  }
  if (maxval == 0 || maxval > 65535) throw fail(fmt::format("maxval {} (1 to 65535)", maxval));
  const int bytes = maxval > 255 ? 2 : 1;
  const double samples = static_cast<double>(cols) * static_cast<double>(rows) * channels;
  // A binary file holds every sample; a plain one at least two characters a sample.
  if (samples * (plain ? 2 : bytes) > file_bytes) {
    throw fail(fmt::format("a {}x{} px image needs more than the file's {} bytes (truncated)", cols,
                           rows, file_bytes));
  }
  CheckAllocatable(path, static_cast<int>(cols), static_cast<int>(rows), channels,
                   static_cast<std::size_t>(bytes));
  cv::Mat pixels(static_cast<int>(rows), static_cast<int>(cols),
                 CV_MAKETYPE(bytes == 2 ? CV_16U : CV_8U, channels));
  const std::size_t count = static_cast<std::size_t>(samples);
  if (plain) {
    for (std::size_t i = 0; i < count; ++i) {
      std::uint64_t v = 0;
      if (!(in >> v) || v > maxval) {
        throw fail(fmt::format("sample {} of {} missing or above maxval {}", i, count, maxval));
      }
      if (bytes == 2) {
        pixels.ptr<std::uint16_t>()[i] = static_cast<std::uint16_t>(v);
      } else {
        pixels.ptr<std::uint8_t>()[i] = static_cast<std::uint8_t>(v);
      }
    }
  } else {
    in.read(reinterpret_cast<char*>(pixels.data), static_cast<std::streamsize>(count * bytes));
    if (static_cast<std::size_t>(in.gcount()) != count * bytes) {
      throw fail(
          fmt::format("{} of {} pixel bytes present (truncated)", in.gcount(), count * bytes));
    }
    if (bytes == 2) {  // big-endian on disk
      std::uint16_t* p = pixels.ptr<std::uint16_t>();
      for (std::size_t i = 0; i < count; ++i)
        p[i] = static_cast<std::uint16_t>((p[i] >> 8) | (p[i] << 8));
    }
    const std::uint16_t top = static_cast<std::uint16_t>(maxval);
    bool above = false;
    if (bytes == 2) {
      const std::uint16_t* p = pixels.ptr<std::uint16_t>();
      for (std::size_t i = 0; i < count && !above; ++i) above = p[i] > top;
    } else if (maxval < 255) {
      const std::uint8_t* p = pixels.ptr<std::uint8_t>();
      for (std::size_t i = 0; i < count && !above; ++i) above = p[i] > top;
    }
    if (above) throw fail(fmt::format("a sample above maxval {}", maxval));
  }
  if (channels == 1) return pixels;
  const int r = pixels.rows, c = pixels.cols;
  if (keep_colour) {
    return bytes == 2 ? BgrFromInterleaved(pixels.ptr<std::uint16_t>(), r, c, 3)
                      : BgrFromInterleaved(pixels.ptr<std::uint8_t>(), r, c, 3);
  }
  return bytes == 2 ? GreyFromInterleaved(pixels.ptr<std::uint16_t>(), r, c, 3, true, name)
                    : GreyFromInterleaved(pixels.ptr<std::uint8_t>(), r, c, 3, true, name);
}

// ---------------------------------------------------------------------------------------------
// JPEG (libjpeg): read, with one warning a process, since its compression moves sub-pixel
// positions (bench/RESULTS.md measures by how much).

// libjpeg's error_exit must not return: it longjmps back to DecodeJpegPixels, whose frame holds
// nothing with a destructor (what it fills lives in the caller's JpegDecode).
struct JpegError {
  jpeg_error_mgr manager;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {};
};

void JpegErrorExit(j_common_ptr info) {
  auto* error = reinterpret_cast<JpegError*>(info->err);
  (*info->err->format_message)(info, error->message);
  std::longjmp(error->jump, 1);
}

void JpegSilent(j_common_ptr, int) {}

void WarnJpegOnce(const std::string& path) {
  static std::once_flag once;
  std::call_once(once, [&] {
    spdlog::warn(
        "{}: JPEG is lossy, and its 8 x 8 block compression moves particle images: sub-pixel "
        "displacements lose accuracy (measured on a 0-2 px PIV sweep: RMS error 0.009 px "
        "lossless, 0.011 px at quality 95, 0.017 at 85, 0.025 at 75; bench/RESULTS.md). Record "
        "or export lossless (TIFF, PNG) where it matters",
        path);
  });
}

struct JpegDecode {
  jpeg_decompress_struct info{};
  JpegError error;
  bool created = false;
  double max_pixels = 0;  // more is refused before any pixel is decoded
  std::string refusal;
  cv::Mat pixels;
  ~JpegDecode() {
    if (created) jpeg_destroy_decompress(&info);
  }
};

bool DecodeJpegPixels(std::FILE* file, JpegDecode* state) {
  state->info.err = jpeg_std_error(&state->error.manager);
  state->error.manager.error_exit = JpegErrorExit;
  state->error.manager.emit_message = JpegSilent;
  if (setjmp(state->error.jump)) return false;
  jpeg_create_decompress(&state->info);
  state->created = true;
  jpeg_stdio_src(&state->info, file);
  jpeg_read_header(&state->info, TRUE);
  state->info.out_color_space = state->info.num_components == 1 ? JCS_GRAYSCALE : JCS_RGB;
  if (static_cast<double>(state->info.image_width) * state->info.image_height > state->max_pixels) {
    state->refusal = fmt::format("the JPEG header claims {}x{} px, more than the file can hold",
                                 state->info.image_width, state->info.image_height);
    return false;
  }
  jpeg_start_decompress(&state->info);
  const int components = state->info.output_components;
  if (components != 1 && components != 3) {
    state->refusal = fmt::format("JPEG with {} components", components);
    return false;
  }
  state->pixels.create(static_cast<int>(state->info.output_height),
                       static_cast<int>(state->info.output_width),
                       components == 1 ? CV_8UC1 : CV_8UC3);
  while (state->info.output_scanline < state->info.output_height) {
    JSAMPROW row = state->pixels.ptr<JSAMPLE>(static_cast<int>(state->info.output_scanline));
    jpeg_read_scanlines(&state->info, &row, 1);
  }
  jpeg_finish_decompress(&state->info);
  return true;
}

cv::Mat ReadJpeg(const std::string& path, const std::string& name, bool keep_colour) {
  const File file = OpenForReading(path);
  JpegDecode state;
  // 2000 pixels a byte is more than any JPEG's compression (as for PNG).
  state.max_pixels = 2000 * static_cast<double>(std::filesystem::file_size(path));
  if (!DecodeJpegPixels(file.get(), &state)) {
    throw InputError(fmt::format("{}: cannot decode image (JPEG: {})", name,
                                 state.refusal.empty() ? state.error.message : state.refusal));
  }
  WarnJpegOnce(name);
  const cv::Mat& pixels = state.pixels;
  if (pixels.channels() == 1) return pixels;
  if (keep_colour)
    return BgrFromInterleaved(pixels.ptr<std::uint8_t>(), pixels.rows, pixels.cols, 3);
  return GreyFromInterleaved(pixels.ptr<std::uint8_t>(), pixels.rows, pixels.cols, 3, true, name);
}

std::vector<cv::Mat> Decode(const std::string& path, bool all_pages, bool keep_colour = false) {
  CheckReadable(path);
  const std::string page_name = all_pages ? path + " (page 0)" : path;
  switch (SniffFile(path)) {
    case Format::kPng:
      return {ReadPng(path, page_name, keep_colour)};
    case Format::kTiff:
      return ReadTiff(path, all_pages, keep_colour);
    case Format::kBmp:
      return {ReadBmp(path, page_name)};
    case Format::kNetpbm:
      return {ReadNetpbm(path, page_name, keep_colour)};
    case Format::kJpeg:
      return {ReadJpeg(path, page_name, keep_colour)};
    case Format::kUnknown:
      break;
  }
  const File file = OpenForReading(path);
  unsigned char magic[8] = {};
  const std::size_t n = std::fread(magic, 1, sizeof magic, file.get());
  std::string what = n == 0 ? "an empty file" : Detected(magic, n);
  if (what == "unknown") {
    what = "unknown format, first bytes";
    for (std::size_t i = 0; i < n; ++i) what += fmt::format(" {:02x}", magic[i]);
  } else if (n > 0) {
    what = "a " + what + " file";
  }
  throw InputError(fmt::format(
      "{}: cannot decode image ({}); chutelab reads PNG, TIFF (also multi-page), BMP, Netpbm "
      "PGM/PPM (P2, P3, P5, P6), 8 or 16 bit, and JPEG (with a warning)",
      path, what));
}

std::string LowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext;
}

}  // namespace

cv::Mat ReadImage(const std::string& path) { return Decode(path, false).front(); }

std::vector<cv::Mat> ReadImagePages(const std::string& path) { return Decode(path, true); }

std::vector<std::uint64_t> TiffPageOffsets(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error) || SniffFile(path) != Format::kTiff) return {};
  TiffCall call;
  const Tiff tiff = OpenTiff(path, "r", &call);
  if (!tiff) return {};  // ReadImage says why, as it did before stacks were sequences
  // Reading a directory reads its tags only, not the pixels; libtiff refuses IFD loops.
  std::vector<std::uint64_t> offsets;
  do {
    offsets.push_back(TIFFCurrentDirOffset(tiff.get()));
  } while (TIFFReadDirectory(tiff.get()) == 1);
  // A next page named but unreadable is a damaged stack, not its end.
  if (TIFFLastDirectory(tiff.get()) != 1 || !call.message.empty()) {
    throw InputError(DecodeFailure(fmt::format("{} (page {})", path, offsets.size()), call.message,
                                   "cannot read this page's directory"));
  }
  return offsets;
}

cv::Mat ReadTiffPageAt(const std::string& path, std::uint64_t directory_offset,
                       const std::string& name, bool keep_colour) {
  CheckReadable(path);
  TiffCall call;
  const Tiff tiff = OpenTiff(path, "r", &call);
  if (!tiff) throw InputError(DecodeFailure(path, call.message, "cannot decode image"));
  if (TIFFSetSubDirectory(tiff.get(), directory_offset) != 1) {
    throw InputError(DecodeFailure(name, call.message, "cannot read this page"));
  }
  return ReadTiffDirectory(tiff.get(), name, path, &call, keep_colour);
}

std::optional<ImageJStack> ReadImageJStack(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error) || SniffFile(path) != Format::kTiff) {
    return std::nullopt;
  }
  TiffCall call;
  const Tiff tiff = OpenTiff(path, "r", &call);
  if (!tiff) return std::nullopt;
  char* text = nullptr;
  if (TIFFGetField(tiff.get(), TIFFTAG_IMAGEDESCRIPTION, &text) != 1 || text == nullptr ||
      std::string_view(text).substr(0, 7) != "ImageJ=") {
    return std::nullopt;
  }
  // "key=value" lines.
  std::map<std::string, std::string> keys;
  std::istringstream lines{std::string(text)};
  for (std::string line; std::getline(lines, line);) {
    const std::size_t equals = line.find('=');
    if (equals != std::string::npos) keys[line.substr(0, equals)] = line.substr(equals + 1);
  }
  auto number = [&](const std::string& key) {
    const auto found = keys.find(key);
    if (found == keys.end()) return 0.0;
    char* end = nullptr;
    const double v = std::strtod(found->second.c_str(), &end);
    return end != found->second.c_str() && std::isfinite(v) && v > 0 ? v : 0.0;
  };
  ImageJStack stack;
  const double images = number("images");
  stack.images = images >= 1 && images < 1e9 ? static_cast<std::size_t>(images) : 1;
  // ImageJ's time unit is "sec" unless a tunit says otherwise.
  const auto unit = keys.find("tunit");
  const std::string tunit = unit == keys.end() ? "sec" : unit->second;
  const double scale = tunit == "sec" || tunit == "s" || tunit == "second"        ? 1.0
                       : tunit == "ms" || tunit == "msec"                         ? 1e-3
                       : tunit == "us" || tunit == "usec" || tunit == "\xC2\xB5s" ? 1e-6
                                                                                  : 0.0;
  // A hyperstack's pages run through channels and slices before time: the interval is then
  // not the pages'.
  const bool time_series = number("channels") <= 1 && number("slices") <= 1;
  stack.frame_interval_s = time_series ? number("finterval") * scale : 0.0;
  if (stack.images < 2 || TIFFLastDirectory(tiff.get()) != 1) return stack;
  // One directory for several images: ImageJ's contiguous layout.
  const std::string name = path + " (ImageJ stack of " + std::to_string(stack.images) + ")";
  const int bits = TiffField<std::uint16_t>(tiff.get(), TIFFTAG_BITSPERSAMPLE, 1);
  const int spp = TiffField<std::uint16_t>(tiff.get(), TIFFTAG_SAMPLESPERPIXEL, 1);
  const int compression = TiffField<std::uint16_t>(tiff.get(), TIFFTAG_COMPRESSION, 1);
  const int format = TiffField<std::uint16_t>(tiff.get(), TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
  if ((bits != 8 && bits != 16) || spp != 1 || compression != COMPRESSION_NONE ||
      format != SAMPLEFORMAT_UINT || TIFFIsTiled(tiff.get())) {
    throw InputError(fmt::format(
        "{}: only uncompressed 8- or 16-bit grey images are read from a stack in one directory "
        "({}-bit, {} samples, compression {})",
        name, bits, spp, compression));
  }
  stack.width = static_cast<int>(TiffField<std::uint32_t>(tiff.get(), TIFFTAG_IMAGEWIDTH, 0));
  stack.height = static_cast<int>(TiffField<std::uint32_t>(tiff.get(), TIFFTAG_IMAGELENGTH, 0));
  stack.bits = bits;
  stack.big_endian = TIFFIsBigEndian(tiff.get()) != 0;
  stack.image_bytes = static_cast<std::uint64_t>(stack.width) *
                      static_cast<std::uint64_t>(stack.height) *
                      static_cast<std::uint64_t>(bits / 8);
  // The first image's strips must follow each other: the rest are laid out the same way.
  const tstrip_t strips = TIFFNumberOfStrips(tiff.get());
  toff_t* offsets = nullptr;
  toff_t* counts = nullptr;
  if (stack.image_bytes == 0 || strips == 0 ||
      TIFFGetField(tiff.get(), TIFFTAG_STRIPOFFSETS, &offsets) != 1 ||
      TIFFGetField(tiff.get(), TIFFTAG_STRIPBYTECOUNTS, &counts) != 1 || !offsets || !counts) {
    throw InputError(name + ": cannot read the first image's strips");
  }
  std::uint64_t total = 0;
  for (tstrip_t i = 0; i < strips; ++i) {
    if (offsets[i] != offsets[0] + total) {
      throw InputError(name + ": the first image's strips are not contiguous");
    }
    total += counts[i];
  }
  if (total != stack.image_bytes) {
    throw InputError(fmt::format("{}: the first image holds {} bytes, {} x {} at {} bits needs {}",
                                 name, total, stack.width, stack.height, bits, stack.image_bytes));
  }
  stack.first_offset = offsets[0];
  const auto size = std::filesystem::file_size(path, error);
  const double needed = static_cast<double>(stack.first_offset) +
                        static_cast<double>(stack.images) * static_cast<double>(stack.image_bytes);
  if (error || needed > static_cast<double>(size)) {
    throw InputError(fmt::format(
        "{}: {} images of {} bytes from offset {} run past the end of the file ({} bytes); the "
        "file is truncated or its description damaged",
        name, stack.images, stack.image_bytes, stack.first_offset, error ? 0 : size));
  }
  stack.contiguous = true;
  return stack;
}

cv::Mat ReadImageKeepingColour(const std::string& path) {
  return Decode(path, false, true).front();
}

namespace {
// OpenCV names a Bayer conversion by the second row's first two pixels, so RGGB is "BG".
int DemosaicCode(BayerPattern pattern) {
  switch (pattern) {
    case BayerPattern::kRggb:
      return cv::COLOR_BayerBG2BGR_EA;
    case BayerPattern::kBggr:
      return cv::COLOR_BayerRG2BGR_EA;
    case BayerPattern::kGrbg:
      return cv::COLOR_BayerGB2BGR_EA;
    case BayerPattern::kGbrg:
      return cv::COLOR_BayerGR2BGR_EA;
    case BayerPattern::kNone:
      break;
  }
  throw InputError("demosaic: no Bayer pattern given");
}

// Which BGR channel the sensor samples at (row, col) of `pattern`'s 2x2 tile.
int BayerChannel(BayerPattern pattern, int row, int col) {
  static constexpr int kTiles[4][2][2] = {
      {{2, 1}, {1, 0}},  // RGGB
      {{0, 1}, {1, 2}},  // BGGR
      {{1, 2}, {0, 1}},  // GRBG
      {{1, 0}, {2, 1}},  // GBRG
  };
  return kTiles[static_cast<int>(pattern) - 1][row & 1][col & 1];
}
}  // namespace

cv::Mat Demosaic(const cv::Mat& raw, BayerPattern pattern, const std::string& name) {
  if (raw.empty() || raw.channels() != 1 || (raw.depth() != CV_8U && raw.depth() != CV_16U)) {
    throw InputError(name + ": a Bayer mosaic must be an 8- or 16-bit single-channel image");
  }
  if (raw.cols < 4 || raw.rows < 4 || raw.cols % 2 != 0 || raw.rows % 2 != 0) {
    throw InputError(
        fmt::format("{}: a Bayer mosaic of {}x{} px; it needs even sides of at least "
                    "4 px",
                    name, raw.cols, raw.rows));
  }
  cv::Mat bgr;
  cv::cvtColor(raw, bgr, DemosaicCode(pattern));
  return bgr;
}

cv::Mat Mosaic(const cv::Mat& bgr, BayerPattern pattern) {
  if (pattern == BayerPattern::kNone) throw InputError("mosaic: no Bayer pattern given");
  if (bgr.channels() != 3) throw InputError("mosaic: a 3-channel image is needed");
  cv::Mat raw(bgr.size(), CV_MAKETYPE(bgr.depth(), 1));
  std::vector<cv::Mat> planes;
  cv::split(bgr, planes);
  for (int row = 0; row < bgr.rows; ++row) {
    for (int col = 0; col < bgr.cols; ++col) {
      const cv::Mat& plane = planes[static_cast<std::size_t>(BayerChannel(pattern, row, col))];
      if (bgr.depth() == CV_16U) {
        raw.at<std::uint16_t>(row, col) = plane.at<std::uint16_t>(row, col);
      } else {
        raw.at<std::uint8_t>(row, col) = plane.at<std::uint8_t>(row, col);
      }
    }
  }
  return raw;
}

namespace {
void CheckWritable(const std::string& path, const cv::Mat& image) {
  if (image.empty()) throw InputError(path + ": refusing to write an empty image");
  if (image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw InputError(
        fmt::format("{}: only 8- or 16-bit single-channel images can be written", path));
  }
  if (LowerExtension(path) == ".bmp" && image.depth() == CV_16U) {
    throw InputError(path + ": BMP cannot hold 16-bit images; use PNG or TIFF");
  }
}
}  // namespace

void WriteImage(const std::string& path, const cv::Mat& image) {
  CheckWritable(path, image);
  const std::string ext = LowerExtension(path);
  AtomicFile target(path);
  if (ext == ".png") {
    WritePng(path, target.temp_path(), image);
  } else if (ext == ".tif" || ext == ".tiff") {
    WriteTiff(path, target.temp_path(), {image});
  } else if (ext == ".bmp") {
    WriteBmp(path, target.temp_path(), image);
  } else {
    throw IoError(path + ": cannot write image (unknown extension; use .png, .tif or .bmp)");
  }
  target.Commit();
}

void WriteColourImage(const std::string& path, const cv::Mat& bgr) {
  if (bgr.empty() || (bgr.type() != CV_8UC3 && bgr.type() != CV_16UC3)) {
    throw InputError(path + ": only 8- or 16-bit 3-channel (BGR) images can be written in colour");
  }
  const std::string ext = LowerExtension(path);
  AtomicFile target(path);
  if (ext == ".png") {
    WritePng(path, target.temp_path(), bgr);
  } else if (ext == ".tif" || ext == ".tiff") {
    WriteTiff(path, target.temp_path(), {bgr});
  } else {
    throw IoError(path + ": cannot write a colour image (unknown extension; use .png or .tif)");
  }
  target.Commit();
}

void WriteMultipageTiff(const std::string& path, const std::vector<cv::Mat>& pages) {
  if (pages.empty()) throw InputError(path + ": no pages to write");
  for (const auto& page : pages) CheckWritable(path, page);
  AtomicFile target(path);
  WriteTiff(path, target.temp_path(), pages);
  target.Commit();
}

void CheckSameGeometry(const cv::Mat& a, const std::string& a_name, const cv::Mat& b,
                       const std::string& b_name) {
  if (a.size() != b.size()) {
    throw InputError(fmt::format("{}: size {}x{} differs from {} ({}x{})", b_name, b.cols, b.rows,
                                 a_name, a.cols, a.rows));
  }
  if (a.depth() != b.depth()) {
    throw InputError(fmt::format("{}: {} differs from {} ({})", b_name, DepthName(b.depth()),
                                 a_name, DepthName(a.depth())));
  }
}

}  // namespace chutelab
