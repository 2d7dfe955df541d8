// chutelab.detect, ptv, bed_height, Tracks: the PTV engine as `chutelab ptv` and `chutelab
// bedheight` run it, on NumPy arrays or files, with the results in memory.
#include <pybind11/stl.h>

#include <fmt/format.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bindings.h"
#include "camera.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/ptv/bed_height.h"
#include "chutelab/ptv/pipeline.h"
#include "chutelab/ptv/tracks_io.h"
#include "convert.h"

namespace chutelab::python {

namespace {

// The columns of the ptv_tracks product (tracks/...), sorted by id then frame.
struct Tracks {
  std::vector<std::int64_t> id, frame;
  std::vector<double> x, y, z, u, v, w, ax, ay, az;  // velocity columns empty if not known
  std::vector<float> residual_px;
  std::vector<std::int32_t> cameras;  // per point; empty if not known
  double dt_s = 0;
  std::vector<std::pair<std::size_t, std::size_t>> ranges;  // [begin, end) of each track
};

// The product's particles/... columns.
struct Particles {
  std::vector<std::int64_t> frame;
  std::vector<double> x, y, z;
  std::vector<float> residual_px;
  std::vector<std::int32_t> cameras;
};

// RunPtv's results kept in memory, in the order the TrackWriter spools them.
class MemorySink : public ptv::TrackSink {
 public:
  MemorySink(Tracks* tracks, Particles* particles) : tracks_(tracks), particles_(particles) {}
  void AddTrack(const ptv::Track& track) override {
    Tracks& t = *tracks_;
    t.ranges.emplace_back(t.id.size(), t.id.size() + track.points.size());
    for (const ptv::TrackPoint& p : track.points) {
      t.id.push_back(track.id);
      t.frame.push_back(p.frame);
      t.x.push_back(p.position.x());
      t.y.push_back(p.position.y());
      t.z.push_back(p.position.z());
      t.u.push_back(p.velocity.x());
      t.v.push_back(p.velocity.y());
      t.w.push_back(p.velocity.z());
      t.ax.push_back(p.acceleration.x());
      t.ay.push_back(p.acceleration.y());
      t.az.push_back(p.acceleration.z());
      t.residual_px.push_back(p.residual_px);
      t.cameras.push_back(p.cameras);
    }
  }
  void AddParticles(const std::vector<ptv::FrameParticle>& particles) override {
    Particles& q = *particles_;
    for (const ptv::FrameParticle& p : particles) {
      q.frame.push_back(p.frame);
      q.x.push_back(p.world.x());
      q.y.push_back(p.world.y());
      q.z.push_back(p.world.z());
      q.residual_px.push_back(p.residual_px);
      q.cameras.push_back(p.cameras);
    }
  }

 private:
  Tracks* tracks_;
  Particles* particles_;
};

struct PtvResult {
  std::shared_ptr<Tracks> tracks = std::make_shared<Tracks>();
  Particles particles;
  ptv::PtvSummary summary;
};

struct BedHeight {
  ptv::BedHeightMap map;
};

// Tracks from a product file, as `chutelab bedheight --tracks` reads it.
std::shared_ptr<Tracks> LoadTracks(const std::string& path) {
  ptv::TrackSet set = ptv::ReadTracks(path);
  auto t = std::make_shared<Tracks>();
  t->id = std::move(set.id);
  t->frame = std::move(set.frame);
  t->x = std::move(set.x);
  t->y = std::move(set.y);
  t->z = std::move(set.z);
  t->cameras = std::move(set.cameras);
  t->dt_s = set.dt_s;
  t->ranges = std::move(set.ranges);
  return t;
}

// Tracks from arrays, checked as ReadTracks checks a file.
std::shared_ptr<Tracks> MakeTracks(std::vector<std::int64_t> id, std::vector<std::int64_t> frame,
                                   std::vector<double> x, std::vector<double> y,
                                   std::vector<double> z, double dt_s,
                                   std::vector<std::int32_t> cameras) {
  const std::size_t n = id.size();
  if (frame.size() != n || x.size() != n || y.size() != n || z.size() != n) {
    throw InputError("Tracks: id, frame, x, y, z differ in length");
  }
  if (!cameras.empty() && cameras.size() != n) {
    throw InputError("Tracks: cameras must be empty or one per point");
  }
  if (!(dt_s >= 0)) throw InputError(fmt::format("Tracks: dt_s = {}: must be >= 0 s", dt_s));
  auto t = std::make_shared<Tracks>();
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(z[i])) {
      throw InputError(fmt::format("Tracks: track {} frame {} (row {}) has a non-finite position",
                                   id[i], frame[i], i));
    }
    if (i > 0 && id[i] == id[i - 1] && frame[i] <= frame[i - 1]) {
      throw InputError(fmt::format("Tracks: track {} is not sorted by frame (row {})", id[i], i));
    }
    if (i > 0 && id[i] < id[i - 1]) {
      throw InputError(fmt::format("Tracks: tracks are not sorted by id (row {})", i));
    }
    if (i == 0 || id[i] != id[i - 1]) t->ranges.emplace_back(i, i);
    t->ranges.back().second = i + 1;
  }
  t->id = std::move(id);
  t->frame = std::move(frame);
  t->x = std::move(x);
  t->y = std::move(y);
  t->z = std::move(z);
  t->cameras = std::move(cameras);
  t->dt_s = dt_s;
  return t;
}

// The `ptv` section from keyword arguments, read as the command reads it.
ptv::PtvOptions PtvOptionsFrom(const py::dict& kwargs) {
  return OptionsFromKwargs<ptv::PtvOptions>("ptv", kwargs, ptv::ReadPtvOptions);
}

py::dict Detect(const py::array& image, const std::optional<py::array>& background,
                const std::optional<py::array>& mask, const py::kwargs& kwargs) {
  py::dict section;
  section["detection"] = kwargs;
  const ptv::DetectionOptions options = PtvOptionsFrom(section).detection;
  const cv::Mat view = ImageView(image, "image");
  const cv::Mat back = background ? ImageView(*background, "background") : cv::Mat();
  const cv::Mat roi = mask ? ImageView(*mask, "mask") : cv::Mat();
  const std::vector<ptv::Particle2D> found =
      WithoutGil([&] { return ptv::DetectParticles(view, options, back, roi); });
  const py::ssize_t n = static_cast<py::ssize_t>(found.size());
  py::array_t<float> x(n), y(n), peak(n), intensity(n);
  py::array_t<std::int32_t> area(n);
  py::array_t<bool> clipped(n), split(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    const ptv::Particle2D& p = found[i];
    x.mutable_at(i) = p.x;
    y.mutable_at(i) = p.y;
    peak.mutable_at(i) = p.peak;
    intensity.mutable_at(i) = p.intensity;
    area.mutable_at(i) = p.area_px;
    clipped.mutable_at(i) = p.clipped;
    split.mutable_at(i) = p.split;
  }
  py::dict d;
  d["x"] = x;
  d["y"] = y;
  d["peak"] = peak;
  d["intensity"] = intensity;
  d["area_px"] = area;
  d["clipped"] = clipped;
  d["split"] = split;
  return d;
}

// One camera's frames: a pattern or glob, a list of paths, a list of 2-D arrays or a 3-D array
// (views kept alive in `arrays`; every frame of one size and type, as ImageSequence::Read asks).
void SetFrames(const py::object& frames, const std::string& name, ptv::PtvCamera* camera,
               std::vector<py::array>* arrays) {
  if (py::isinstance<py::str>(frames)) {
    camera->frames = ImageSequence::FromPattern(frames.cast<std::string>());
    return;
  }
  const bool stack = py::isinstance<py::array>(frames);
  if (!stack && !py::isinstance<py::list>(frames) && !py::isinstance<py::tuple>(frames)) {
    throw InputError(name +
                     ": a pattern or glob, a list of paths, a list of 2-D arrays or a 3-D array");
  }
  const py::sequence items = frames.cast<py::sequence>();
  if (!stack && items.size() > 0 && py::isinstance<py::str>(items[0])) {
    camera->frames = ImageSequence::FromFiles(frames.cast<std::vector<std::string>>());
    return;
  }
  if (stack && frames.cast<py::array>().ndim() != 3) {
    throw InputError(
        fmt::format("{}: a 3-D array (frame, y, x) is needed, this one has {} "
                    "dimensions",
                    name, frames.cast<py::array>().ndim()));
  }
  for (std::size_t k = 0; k < items.size(); ++k) {
    const std::string frame = fmt::format("{}[{}]", name, k);
    arrays->push_back(items[k].cast<py::array>());
    camera->images.push_back(ImageView(arrays->back(), frame));
    const cv::Mat& first = camera->images.front();
    const cv::Mat& image = camera->images.back();
    if (image.size() != first.size() || image.type() != first.type()) {
      throw InputError(fmt::format("{}: {}x{} differs from {}[0], {}x{} (or its dtype does)", frame,
                                   image.cols, image.rows, name, first.cols, first.rows));
    }
  }
}

std::shared_ptr<PtvResult> RunPtv(const py::list& cameras_in, const py::list& frames,
                                  const std::optional<py::list>& masks, const py::object& progress,
                                  const py::kwargs& kwargs) {
  const ptv::PtvOptions options = PtvOptionsFrom(kwargs);
  if (cameras_in.size() != 3 || frames.size() != 3) {
    throw InputError(
        fmt::format("ptv: give three cameras and three frame sequences (got {} and {})",
                    cameras_in.size(), frames.size()));
  }
  if (masks && masks->size() != 3) {
    throw InputError("ptv: give masks for three cameras (one ROI image each) or none");
  }
  const std::vector<Camera> given = CamerasFrom(cameras_in, "cameras");
  std::vector<std::unique_ptr<calibration::CameraModel>> models;  // copies: sizes may be set
  std::vector<ptv::PtvCamera> cameras(3);
  std::vector<py::array> arrays;
  for (int c = 0; c < 3; ++c) {
    ptv::PtvCamera& camera = cameras[c];
    models.push_back(given[c].model->Clone());
    camera.model = models.back().get();
    camera.file = py::isinstance<py::str>(cameras_in[c]) ? cameras_in[c].cast<std::string>()
                                                         : "camera '" + models.back()->name() + "'";
    SetFrames(frames[c], fmt::format("frames[{}]", c), &camera, &arrays);
    // A camera fitted from points alone claims no image size: it is the frames'.
    if (models.back()->image_size().area() == 0) {
      if (!camera.images.empty()) models.back()->set_image_size(camera.images[0].size());
      if (camera.images.empty() && camera.frames.size() > 0) {
        models.back()->set_image_size(camera.frames.Read(0).size());
      }
    }
    if (masks) {
      const py::handle mask = (*masks)[c];
      if (py::isinstance<py::str>(mask)) {
        camera.mask = ReadImage(mask.cast<std::string>());
      } else {
        arrays.push_back(mask.cast<py::array>());
        camera.mask = ImageView(arrays.back(), fmt::format("masks[{}]", c));
      }
      if (camera.mask.type() != CV_8UC1) {
        throw InputError(fmt::format("masks[{}]: an ROI mask must be an 8-bit image", c));
      }
    }
  }
  auto result = std::make_shared<PtvResult>();
  result->tracks->dt_s = options.tracking.dt_s;
  MemorySink sink(result->tracks.get(), &result->particles);
  const ProgressCallback report = PythonProgress(progress);
  result->summary = WithoutGil([&] { return ptv::RunPtv(cameras, options, &sink, report); });
  return result;
}

std::shared_ptr<BedHeight> ComputeBedHeight(const py::object& tracks_in, const py::kwargs& kwargs) {
  const auto options =
      OptionsFromKwargs<ptv::BedHeightOptions>("bedheight", kwargs, ptv::ReadBedHeightOptions);
  const std::shared_ptr<Tracks> tracks = py::isinstance<py::str>(tracks_in)
                                             ? LoadTracks(tracks_in.cast<std::string>())
                                             : tracks_in.cast<std::shared_ptr<Tracks>>();
  auto out = std::make_shared<BedHeight>();
  WithoutGil([&] {
    out->map = ptv::BedHeightOfTracks(options, tracks->x, tracks->y, tracks->z, tracks->ranges,
                                      tracks->cameras);
    return 0;
  });
  return out;
}

py::dict SummaryDict(const ptv::PtvSummary& s) {
  py::list chosen;
  for (const ptv::ChosenSetting& c : s.chosen) {
    py::dict d;
    d["key"] = c.key;
    d["value"] = c.value;
    d["why"] = c.why;
    chosen.append(d);
  }
  py::dict d;
  d["report"] = s.BriefReport();
  d["frames"] = s.frames;
  d["particles_2d"] = s.particles_2d;
  d["particles_3d"] = s.particles_3d;
  d["triplets"] = s.correspondence.triplets;
  d["pairs"] = s.correspondence.pairs;
  d["tracks_kept"] = s.tracking.tracks_kept;
  d["tracks_too_short"] = s.tracking.tracks_too_short;
  d["tracking"] = s.tracking.BriefReport();
  d["measured"] = s.used.auto_settings ? py::object(py::str(s.measured.BriefReport())) : py::none();
  d["chosen"] = chosen;
  d["seconds"] = s.total_s;
  d["warnings"] = s.warnings;
  return d;
}

// An array over a column of the object `self` holds (None if the column is empty while the
// tracks are not: velocities of tracks read from a file).
template <class T>
py::object Column(py::object self, const std::vector<T>& column, std::size_t rows) {
  if (column.size() != rows) return py::none();
  return ViewOf(column, {static_cast<py::ssize_t>(rows)}, self);
}

// A bed-height array of shape [z], [z, x] or [z, x, y] (`dims` leading axes).
template <class T>
py::array_t<T> Grid(py::object self, const std::vector<T> ptv::BedHeightMap::*member, int dims) {
  const ptv::BedHeightMap& b = self.cast<const BedHeight&>().map;
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(b.z.size()),
                                 static_cast<py::ssize_t>(b.x.size()),
                                 static_cast<py::ssize_t>(b.y.size())};
  shape.resize(dims);
  return ViewOf(b.*member, shape, self);
}

}  // namespace

void BindPtv(py::module_& m) {
  using TracksClass = py::class_<Tracks, std::shared_ptr<Tracks>>;
  TracksClass tracks(m, "Tracks",
                     "3-D tracks as the ptv_tracks product holds them: one row per track point, "
                     "sorted by id then frame; x, y, z in m (camera world frame), u, v, w in m/s, "
                     "ax, ay, az in m/s^2, t = frame * dt_s.");
  tracks
      .def(py::init(&MakeTracks), py::arg("id"), py::arg("frame"), py::arg("x"), py::arg("y"),
           py::arg("z"), py::arg("dt_s") = 0.0, py::arg("cameras") = std::vector<std::int32_t>{})
      .def_static("load", &LoadTracks, py::arg("path"),
                  "Reads a ptv_tracks product (id, frame, x, y, z, cameras, dt_s) as `chutelab "
                  "bedheight` does.")
      .def_readonly("dt_s", &Tracks::dt_s)
      .def_property_readonly("track_count", [](const Tracks& t) { return t.ranges.size(); })
      .def("__len__", [](const Tracks& t) { return t.id.size(); })
      .def_property_readonly("t",
                             [](const Tracks& t) {
                               py::array_t<double> out(static_cast<py::ssize_t>(t.frame.size()));
                               for (std::size_t i = 0; i < t.frame.size(); ++i) {
                                 out.mutable_at(i) = static_cast<double>(t.frame[i]) * t.dt_s;
                               }
                               return out;
                             })
      .def("__repr__", [](const Tracks& t) {
        return fmt::format("<chutelab.Tracks {} tracks, {} points, dt {} s>", t.ranges.size(),
                           t.id.size(), t.dt_s);
      });
  auto column = [&tracks](const char* name, auto member) {
    tracks.def_property_readonly(name, [member](py::object self) {
      const Tracks& t = self.cast<const Tracks&>();
      return Column(self, t.*member, t.id.size());
    });
  };
  column("id", &Tracks::id);
  column("frame", &Tracks::frame);
  column("x", &Tracks::x);
  column("y", &Tracks::y);
  column("z", &Tracks::z);
  column("u", &Tracks::u);
  column("v", &Tracks::v);
  column("w", &Tracks::w);
  column("ax", &Tracks::ax);
  column("ay", &Tracks::ay);
  column("az", &Tracks::az);
  column("residual_px", &Tracks::residual_px);
  column("cameras", &Tracks::cameras);

  py::class_<PtvResult, std::shared_ptr<PtvResult>>(
      m, "PtvResult",
      "The result of ptv(): tracks (Tracks), particles (per-frame 3-D particles: frame, x, y, z, "
      "residual_px, cameras, as the product's particles/...) and summary.")
      .def_property_readonly("tracks", [](const PtvResult& r) { return r.tracks; })
      .def_property_readonly("particles",
                             [](py::object self) {
                               const Particles& p = self.cast<const PtvResult&>().particles;
                               const std::size_t n = p.frame.size();
                               py::dict d;
                               d["frame"] = Column(self, p.frame, n);
                               d["x"] = Column(self, p.x, n);
                               d["y"] = Column(self, p.y, n);
                               d["z"] = Column(self, p.z, n);
                               d["residual_px"] = Column(self, p.residual_px, n);
                               d["cameras"] = Column(self, p.cameras, n);
                               return d;
                             })
      .def_property_readonly("summary", [](const PtvResult& r) { return SummaryDict(r.summary); })
      .def("__repr__", [](const PtvResult& r) {
        return fmt::format("<chutelab.PtvResult {}>", r.summary.BriefReport());
      });

  py::class_<BedHeight, std::shared_ptr<BedHeight>>(
      m, "BedHeight",
      "Bed height from track density, as the bed_height product: z, x, y cell centres (m, chute "
      "frame), height, raw_height, valid [z, x], density [z, x, y], profile, profile_valid [z].")
      .def_property_readonly("z", [](py::object s) { return Grid(s, &ptv::BedHeightMap::z, 1); })
      .def_property_readonly("x",
                             [](py::object s) {
                               const auto& b = s.cast<const BedHeight&>().map;
                               return ViewOf(b.x, {static_cast<py::ssize_t>(b.x.size())}, s);
                             })
      .def_property_readonly("y",
                             [](py::object s) {
                               const auto& b = s.cast<const BedHeight&>().map;
                               return ViewOf(b.y, {static_cast<py::ssize_t>(b.y.size())}, s);
                             })
      .def_property_readonly("height",
                             [](py::object s) { return Grid(s, &ptv::BedHeightMap::height, 2); })
      .def_property_readonly(
          "raw_height", [](py::object s) { return Grid(s, &ptv::BedHeightMap::raw_height, 2); })
      .def_property_readonly("valid",
                             [](py::object s) { return Grid(s, &ptv::BedHeightMap::valid, 2); })
      .def_property_readonly("density",
                             [](py::object s) { return Grid(s, &ptv::BedHeightMap::density, 3); })
      .def_property_readonly("profile",
                             [](py::object s) { return Grid(s, &ptv::BedHeightMap::profile, 1); })
      .def_property_readonly(
          "profile_valid",
          [](py::object s) { return Grid(s, &ptv::BedHeightMap::profile_valid, 1); })
      .def_property_readonly("track_count", [](const BedHeight& b) { return b.map.tracks; })
      .def("__repr__", [](const BedHeight& b) {
        return fmt::format("<chutelab.BedHeight {}x{} (z, x) columns, {} tracks>", b.map.z.size(),
                           b.map.x.size(), b.map.tracks);
      });

  m.def("detect", &Detect, py::arg("image"), py::kw_only(), py::arg("background") = py::none(),
        py::arg("mask") = py::none(),
        "2-D particles in one frame (2-D uint8 or uint16 array, not copied), as chutelab ptv "
        "detects them: a dict of arrays x, y (px), peak, intensity (counts above background), "
        "area_px, clipped, split, in raster order. Keyword arguments are the `ptv.detection:` "
        "keys (threshold=40, polarity='dark', ...).");
  m.def("ptv", &RunPtv, py::arg("cameras"), py::arg("frames"), py::kw_only(),
        py::arg("masks") = py::none(), py::arg("progress") = py::none(),
        "3-D PTV as `chutelab ptv` (bit for bit): three cameras (Camera or file path) and per "
        "camera its frames (a pattern or glob, a list of paths, a list of 2-D arrays or a 3-D "
        "array); masks: None or one 8-bit ROI (array or path) per camera. Keyword arguments are "
        "the `ptv:` keys (tracking={'dt_s': 0.001}, auto_settings=False, ...). Returns a "
        "PtvResult.");
  m.def("bed_height", &ComputeBedHeight, py::arg("tracks"),
        "Bed height from track density as `chutelab bedheight`: tracks a Tracks or a ptv_tracks "
        "file. Keyword arguments are the `bedheight:` keys (z_range_m=[0, 0.5], "
        "chute_from_world={'x': 'X', 'y': 'Z', 'z': '-Y'}, ...). Returns a BedHeight.");
}

}  // namespace chutelab::python
