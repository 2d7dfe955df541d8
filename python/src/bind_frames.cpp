// Images and recordings: read_image, and open_frames, a lazy array over a frame source (a
// pattern, a glob, a list of files, or a camera container: .cine, .mraw, a TIFF stack) that
// reads a frame from disk only when it is indexed.
#include <fmt/format.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <opencv2/imgproc.hpp>
#include "bindings.h"
#include "chutelab/core/camera_files.h"
#include "chutelab/core/image.h"
#include "convert.h"

namespace chutelab::python {
namespace {

// A CV_8U/CV_16U Mat of one or three channels as a 2-D or 3-D array holding its buffer (no copy);
// three channels in RGB order, as NumPy users expect (the library keeps OpenCV's BGR).
py::array ArrayOfMat(cv::Mat image) {
  if (image.channels() == 3) {
    cv::Mat rgb;
    cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
    image = rgb;
  }
  std::vector<py::ssize_t> shape = {image.rows, image.cols};
  std::vector<py::ssize_t> strides = {static_cast<py::ssize_t>(image.step[0]),
                                      static_cast<py::ssize_t>(image.elemSize())};
  if (image.channels() > 1) {
    shape.push_back(image.channels());
    strides.push_back(static_cast<py::ssize_t>(image.elemSize1()));
  }
  auto* owner = new cv::Mat(image);
  py::capsule free(owner, [](void* p) { delete static_cast<cv::Mat*>(p); });
  const py::dtype type =
      image.depth() == CV_8U ? py::dtype::of<std::uint8_t>() : py::dtype::of<std::uint16_t>();
  return py::array(type, shape, strides, owner->data, free);
}

class Frames {
 public:
  Frames(ImageSequence sequence, bool colour) : sequence_(std::move(sequence)), colour_(colour) {
    if (sequence_.empty()) throw InputError(sequence_.pattern() + ": no frames");
  }

  std::size_t size() const { return sequence_.size(); }

  py::array Frame(long long index) const {
    const long long n = static_cast<long long>(size());
    if (index < 0) index += n;
    if (index < 0 || index >= n) {
      throw py::index_error(fmt::format("frame {} of {} frames", index, n));
    }
    const cv::Mat image =
        WithoutGil([&] { return sequence_.Read(static_cast<std::size_t>(index), colour_); });
    return ArrayOfMat(image);
  }

  // Frames start, start + step, ... stacked into one array (the slice's frames are read then).
  py::array Stack(const py::slice& slice) const {
    py::ssize_t start = 0, stop = 0, step = 0, count = 0;
    if (!slice.compute(static_cast<py::ssize_t>(size()), &start, &stop, &step, &count)) {
      throw py::error_already_set();
    }
    if (count == 0) throw py::index_error("an empty slice of frames");
    std::vector<cv::Mat> images(static_cast<std::size_t>(count));
    WithoutGil([&] {
      for (py::ssize_t k = 0; k < count; ++k) {
        images[static_cast<std::size_t>(k)] =
            sequence_.Read(static_cast<std::size_t>(start + k * step), colour_);
      }
      return 0;
    });
    py::array first = ArrayOfMat(images[0]);
    std::vector<py::ssize_t> shape = {count};
    for (py::ssize_t d = 0; d < first.ndim(); ++d) shape.push_back(first.shape(d));
    py::array out(first.dtype(), shape);
    const std::size_t bytes = static_cast<std::size_t>(first.nbytes());
    auto* target = static_cast<std::uint8_t*>(out.mutable_data());
    for (py::ssize_t k = 0; k < count; ++k) {
      py::array frame = k == 0 ? first : ArrayOfMat(images[static_cast<std::size_t>(k)]);
      // Frames are contiguous (ArrayOfMat of a freshly read Mat); a frame of another size is
      // refused by the sequence before this.
      std::memcpy(target + static_cast<std::size_t>(k) * bytes, frame.data(), bytes);
    }
    return out;
  }

  py::tuple Shape() const {
    const py::array first = Frame(0);
    py::list shape;
    shape.append(size());
    for (py::ssize_t d = 0; d < first.ndim(); ++d) shape.append(first.shape(d));
    return py::tuple(shape);
  }

  py::object FrameRate() const {
    const double rate = sequence_.frame_rate_hz();
    return rate > 0 ? py::object(py::float_(rate)) : py::none();
  }

  py::object Time(long long index) const {
    const long long n = static_cast<long long>(size());
    if (index < 0) index += n;
    if (index < 0 || index >= n) {
      throw py::index_error(fmt::format("frame {} of {} frames", index, n));
    }
    const std::optional<double> t = sequence_.frame_time_s(static_cast<std::size_t>(index));
    return t ? py::object(py::float_(*t)) : py::none();
  }

  std::string Source() const {
    if (const ContainerInfo* c = sequence_.container()) return ToString(c->format);
    return "image files";
  }

  std::string Describe() const {
    if (const ContainerInfo* c = sequence_.container()) return DescribeContainer(*c);
    return fmt::format("{}: {} image files", sequence_.pattern(), size());
  }

  std::string Path(long long index) const {
    const long long n = static_cast<long long>(size());
    if (index < 0) index += n;
    if (index < 0 || index >= n) {
      throw py::index_error(fmt::format("frame {} of {} frames", index, n));
    }
    return sequence_.path(static_cast<std::size_t>(index));
  }

 private:
  ImageSequence sequence_;
  bool colour_;
};

Frames OpenFrames(const std::variant<std::string, std::vector<std::string>>& source, bool colour) {
  if (const auto* files = std::get_if<std::vector<std::string>>(&source)) {
    return Frames(ImageSequence::FromFiles(*files), colour);
  }
  return Frames(ImageSequence::FromPattern(std::get<std::string>(source)), colour);
}

}  // namespace

void BindFrames(py::module_& m) {
  m.def(
      "read_image", [](const std::string& path) { return ArrayOfMat(ReadImage(path)); },
      py::arg("path"),
      "An 8- or 16-bit grey image (PNG, TIFF, BMP, PGM) as a 2-D uint8 or uint16 array.");

  py::class_<Frames>(m, "Frames",
                     "Frames of a recording, read from disk when indexed: frames[k] is a 2-D "
                     "uint8 or uint16 array (H, W, 3 in RGB order with colour=True), "
                     "frames[a:b] the frames stacked; values as stored (10- or 12-bit in the "
                     "low bits).")
      .def("__len__", &Frames::size)
      .def("__getitem__", &Frames::Frame, py::arg("index"))
      .def("__getitem__", &Frames::Stack, py::arg("slice"))
      .def_property_readonly("shape", &Frames::Shape,
                             "(frames, height, width[, 3]); reads the first frame")
      .def_property_readonly("frame_rate_hz", &Frames::FrameRate,
                             "the rate the recording states (Hz), or None")
      .def("time", &Frames::Time, py::arg("index"),
           "frame `index`'s time from the trigger (s) when the recording states a rate, or None")
      .def("path", &Frames::Path, py::arg("index"),
           "frame `index`'s file, or its name in a container (\"rec.cine[frame 3]\")")
      .def_property_readonly("source", &Frames::Source,
                             "\"Phantom cine\", \"Photron mraw\", \"multi-page TIFF\", ... or "
                             "\"image files\"")
      .def("describe", &Frames::Describe, "what `chutelab info` prints for the recording")
      .def("__repr__", [](const Frames& f) {
        return fmt::format("<chutelab.Frames: {} frames, {}>", f.size(), f.Source());
      });

  m.def("open_frames", &OpenFrames, py::arg("source"), py::kw_only(), py::arg("colour") = false,
        "The frames of a recording as a lazy array: `source` a frame-number pattern "
        "('cam1/%05d.tif'), a glob, a list of files, or one camera container (.cine, .mraw or "
        "its .cih/.cihx, a multi-page TIFF or ImageJ stack). ValueError naming the file when "
        "it cannot be read.");
}

}  // namespace chutelab::python
