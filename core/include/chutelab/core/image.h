// Single-channel image I/O that keeps the bit depth (8- or 16-bit PNG, TIFF, BMP, Netpbm PGM),
// multipage TIFF, and image sequences from a frame-number pattern or a glob, sorted naturally.
// Colour (RGB PNG and TIFF, and the Bayer mosaic a colour high-speed camera stores) is read only
// where asked for, kept as channels; PIV and grey PTV refuse it rather than average it.
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace chutelab {

// Reads an 8- or 16-bit single-channel image (CV_8UC1 or CV_16UC1): PNG, TIFF, BMP, or Netpbm
// PGM/PPM (P2, P3, P5, P6; samples as stored, so maxval 4095 stays 0-4095). A grey image stored
// with three equal channels or a grey palette is accepted; a real colour image, a float image, a
// missing or unreadable file throws InputError naming the file.
cv::Mat ReadImage(const std::string& path);
// Every page of a (multipage) TIFF, each checked as ReadImage does.
std::vector<cv::Mat> ReadImagePages(const std::string& path);
// Where each page's directory of a TIFF starts (empty when `path` is no TIFF or libtiff cannot
// open it; a page after the first that cannot be read throws InputError), and the page
// whose directory starts at `directory_offset`, read without walking the pages before it;
// `name` is what an error names ("stack.tif (page 7)").
std::vector<std::uint64_t> TiffPageOffsets(const std::string& path);
cv::Mat ReadTiffPageAt(const std::string& path, std::uint64_t directory_offset,
                       const std::string& name, bool keep_colour = false);
// What ImageJ (and Fiji) state in a TIFF's first image description ("ImageJ=1.54f\nimages=2000
// \n...finterval=5.0E-4\n"): the image count, the frame interval (s; 0 when none is given, its
// unit is not one of s, ms, us, or the pages also run through channels or slices), and, for a stack
// ImageJ wrote with its first directory only (as it does past 4 GB), where the images lie, one
// after another from the first one's pixels.
struct ImageJStack {
  std::size_t images = 0;
  double frame_interval_s = 0;
  bool contiguous = false;  // one directory for all images; the layout below is set
  std::uint64_t first_offset = 0, image_bytes = 0;
  int width = 0, height = 0, bits = 0;  // 8 or 16, one uncompressed grey sample
  bool big_endian = false;
};
// nullopt when `path` is no TIFF or its first description is not ImageJ's. A contiguous stack
// whose images run past the end of the file, or that is compressed, colour or not 8/16-bit, is
// an InputError naming the file.
std::optional<ImageJStack> ReadImageJStack(const std::string& path);
// Writes CV_8UC1 or CV_16UC1 (PNG, TIFF, BMP by extension; 16-bit BMP is refused).
void WriteImage(const std::string& path, const cv::Mat& image);
void WriteMultipageTiff(const std::string& path, const std::vector<cv::Mat>& pages);
// Reads an image keeping its colour: an RGB(A) PNG or TIFF as CV_8UC3 or CV_16UC3 in OpenCV's
// BGR order (alpha dropped), a grey or Bayer-mosaic one as ReadImage does.
cv::Mat ReadImageKeepingColour(const std::string& path);
// Writes CV_8UC3 or CV_16UC3 (BGR) as an RGB PNG or TIFF: colour recordings, and figures (a
// calibration report's residual plot).
void WriteColourImage(const std::string& path, const cv::Mat& bgr);

// The colour filter of a single-sensor colour camera, named by its top-left 2x2 tile as camera
// makers write it (RGGB: red at (0, 0), blue at (1, 1)).
enum class BayerPattern { kNone, kRggb, kBggr, kGrbg, kGbrg };
inline constexpr std::array<std::pair<std::string_view, BayerPattern>, 5> kBayerPatternNames{
    {{"none", BayerPattern::kNone},
     {"RGGB", BayerPattern::kRggb},
     {"BGGR", BayerPattern::kBggr},
     {"GRBG", BayerPattern::kGrbg},
     {"GBRG", BayerPattern::kGbrg}}};
// A mosaic (8- or 16-bit, one channel, even sides) to BGR with OpenCV's edge-aware
// interpolation; `name` is what an error names.
cv::Mat Demosaic(const cv::Mat& raw, BayerPattern pattern, const std::string& name = "image");
// What the sensor records of a BGR scene: one channel, each pixel the filter's colour.
cv::Mat Mosaic(const cv::Mat& bgr, BayerPattern pattern);

// Throws InputError unless a and b have the same size and depth.
void CheckSameGeometry(const cv::Mat& a, const std::string& a_name, const cv::Mat& b,
                       const std::string& b_name);

// "img10.png" sorts after "img9.png".
bool NaturalLess(const std::string& a, const std::string& b);

struct ContainerInfo;  // camera_files.h

// An ordered list of frames named by a frame-number pattern ("cam1/%05d.tif", numbered from the
// first existing index, 0 or 1, until the first gap) or a glob ("cam1/*.tif"). The pattern is
// never a printf format: one %d, %5d or %05d field, "%%" a literal %, any other % is a name's.
// A single existing file that is a camera container (.cine, .mraw, multi-page TIFF; see
// camera_files.h) gives its frames, read one at a time.
class ImageSequence {
 public:
  static ImageSequence FromPattern(const std::string& pattern);
  static ImageSequence FromFiles(std::vector<std::string> files);

  std::size_t size() const;
  bool empty() const { return size() == 0; }
  // Frame `index`'s file, or for a container its name in messages ("rec.cine[frame 3]").
  std::string path(std::size_t index) const;
  // The image files; empty for a container (a name per frame could outweigh the file itself).
  const std::vector<std::string>& files() const { return files_; }
  const std::string& pattern() const { return pattern_; }

  // Reads frame `index` (`keep_colour`: as ReadImageKeepingColour); frames must all share the
  // size, depth and channels of the first one read.
  cv::Mat Read(std::size_t index, bool keep_colour = false) const;

  // The container the frames come from, or nullptr for image files.
  const ContainerInfo* container() const { return container_.get(); }
  // The recording's frame rate from the container's header; 0 when unknown.
  double frame_rate_hz() const;
  // Frame `index`'s time from the trigger, when the header gives a rate.
  std::optional<double> frame_time_s(std::size_t index) const;

 private:
  std::string pattern_;
  std::vector<std::string> files_;
  std::shared_ptr<const ContainerInfo> container_;
  mutable cv::Size size_;
  mutable int depth_ = -1;
  mutable int channels_ = 1;
};

// The time between consecutive frames to use, and where it came from. A recording that states
// its frame rate gives 1 / rate; `configured_s` (the setting `key`, 0 or `given` false when not
// set) is taken as it is when the frames state none, and refused when it differs from the
// recording's by more than 0.1 % (a wrong rate is a silent error in every velocity) unless
// `force`. Every sequence that states a rate must state the same one.
struct FrameInterval {
  double seconds = 0;  // 0: neither the setting nor the frames give one
  std::string source;  // "piv.dt_s", "the frame rate of rec.cine (2000 fps)", ...
};
FrameInterval ChooseFrameInterval(std::span<const ImageSequence* const> sequences,
                                  double configured_s, bool given, const std::string& key,
                                  bool force);

}  // namespace chutelab
