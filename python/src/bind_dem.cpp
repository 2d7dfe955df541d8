// chutelab.Scene, chutelab.run: a `dem:` section read as `chutelab dem` reads it, and RunScene,
// the loop the command runs, with its run file read back as NumPy arrays.
#include <pybind11/stl.h>

#include <fmt/format.h>
#include <stdlib.h>  // mkdtemp

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "bindings.h"
#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/output.h"
#include "chutelab/core/version.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"
#include "convert.h"

namespace chutelab::python {

namespace {

namespace fs = std::filesystem;

// A scene and what it was made from, so that run() can rebuild it with more overrides and the
// run file holds the configuration that actually ran.
struct Scene {
  std::string path;                    // the YAML file; "" for keyword arguments
  std::string text;                    // its text, read once
  py::dict kwargs;                     // the `dem:` keys when not from a file
  std::vector<std::string> overrides;  // "dem.key=value", as --set
  dem::SceneOptions options;
  std::string effective_yaml;
};

Scene Make(std::string path, std::string text, py::dict kwargs,
           std::vector<std::string> overrides) {
  Scene s{std::move(path), std::move(text), std::move(kwargs), std::move(overrides), {}, {}};
  // As LoadConfig and the dem command do: the file (or keywords), then the overrides.
  Config config =
      s.path.empty() ? ConfigFromKwargs("dem", s.kwargs) : Config::FromString(s.text, s.path);
  config.ApplyOverrides(s.overrides);
  s.options = dem::SceneOptions::FromConfig(config.Root().Child("dem"));
  config.CheckUnknownKeys();
  s.effective_yaml = config.EffectiveYaml();
  return s;
}

// A Python value as the text after `=` in --set (parsed as YAML there).
std::string OverrideText(py::handle value, const std::string& key) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::int_>(value)) return py::str(value);
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    std::string out = "[";
    for (const auto& item : value) out += (out.size() > 1 ? ", " : "") + OverrideText(item, key);
    return out + "]";
  }
  if (py::isinstance<py::float_>(value) || py::hasattr(value, "__float__")) {
    const double x = py::float_(py::reinterpret_borrow<py::object>(value)).cast<double>();
    // YAML's spellings, so a NaN reaches the option's own check and message.
    return std::isnan(x)   ? ".nan"
           : std::isinf(x) ? (x > 0 ? ".inf" : "-.inf")
                           : fmt::format("{}", x);
  }
  throw InputError(fmt::format("overrides: {}: cannot use a {} as a value", key,
                               py::str(value.get_type().attr("__name__")).cast<std::string>()));
}

// None, one "dem.key=value", a list of them, or a dict {"dem.key": value}.
std::vector<std::string> Overrides(const py::object& overrides) {
  std::vector<std::string> out;
  if (overrides.is_none()) return out;
  if (py::isinstance<py::str>(overrides)) return {overrides.cast<std::string>()};
  if (py::isinstance<py::dict>(overrides)) {
    for (const auto& [key, value] : overrides.cast<py::dict>()) {
      const std::string name = py::str(key);
      out.push_back(name + "=" + OverrideText(value, name));
    }
    return out;
  }
  for (const auto& item : overrides) {
    if (!py::isinstance<py::str>(item)) {
      throw InputError("overrides: a list of \"dem.key=value\" strings or a dict is needed");
    }
    out.push_back(item.cast<std::string>());
  }
  return out;
}

Scene FromYaml(const std::string& path, const py::object& overrides) {
  Config::Load(path);  // the command's messages for a missing or unreadable file
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return Make(path, text.str(), py::dict(), Overrides(overrides));
}

Scene FromDict(const py::dict& options, const py::object& overrides) {
  // A deep copy: later changes to the caller's nested dicts must not change this scene.
  const py::dict own = py::module_::import("copy").attr("deepcopy")(options);
  return Make("", "", own, Overrides(overrides));
}

Scene WithOverrides(const Scene& scene, const py::object& more) {
  std::vector<std::string> overrides = scene.overrides;
  for (std::string& o : Overrides(more)) overrides.push_back(std::move(o));
  return Make(scene.path, scene.text, scene.kwargs, std::move(overrides));
}

// One snapshot; arrays own their data.
struct DemSnapshot {
  double time = 0;
  py::array position, velocity, omega, radius, id, tracer;
};

// What run() returns; the arrays are the run file's (docs/formats.md, "DEM run").
struct DemRun {
  py::list snapshots;
  py::dict fields, outflow, tracers, summary;
  std::string effective_yaml;
  std::optional<std::string> out;
};

// The run file and summary as C++ data, read without the GIL.
struct Loaded {
  dem::RunSummary summary;
  std::vector<dem::Snapshot> snapshots;
  dem::RunFields fields;
  dem::RunTracers tracers;
  std::vector<double> outflow_time, mass_rate, holdup_mass;
  std::vector<std::int64_t> outflow_particles;
};

// A private folder for the run file when the caller wants only the arrays.
class TempFolder {
 public:
  TempFolder() {
    std::string pattern = (fs::temp_directory_path() / "chutelab-dem-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) {
      throw IoError(pattern + ": cannot create a temporary folder for the run file");
    }
    path_ = pattern;
  }
  ~TempFolder() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

Loaded RunAndRead(const Scene& scene, const std::string& path, bool claim_output,
                  const std::string& restart, const ProgressCallback& report) {
  // As the dem command: claim the output, run, write the effective configuration beside it.
  std::optional<OutputClaim> claim;
  if (claim_output) claim.emplace(std::vector<std::string>{path}, std::vector{scene.path, restart});
  Loaded l;
  l.summary = dem::RunScene(scene.options, path, report, scene.effective_yaml, restart);
  if (claim_output) {
    WriteFileAtomically(path + ".config.yaml", std::string("# effective configuration written by "
                                                           "chutelab ") +
                                                   Version() + "\n" + scene.effective_yaml);
  }
  const H5File file = H5File::OpenReadOnly(path);
  for (const dem::SnapshotInfo& info : dem::ReadRunInfo(file).snapshots) {
    l.snapshots.push_back(dem::ReadSnapshot(file, info.name));
  }
  l.fields = dem::ReadRunFields(file);
  l.tracers = dem::ReadRunTracers(file);
  l.outflow_time = file.Read<double>("outflow/time").data;
  l.mass_rate = file.Read<double>("outflow/mass_rate").data;
  l.holdup_mass = file.Read<double>("outflow/holdup_mass").data;
  l.outflow_particles = file.Read<std::int64_t>("outflow/particles").data;
  return l;
}

template <class T>
py::array Vector(std::vector<T>&& v) {
  const auto n = static_cast<py::ssize_t>(v.size());
  return ArrayOf(std::move(v), {n});
}
py::array Rows3(std::vector<double>&& v) {
  const auto n = static_cast<py::ssize_t>(v.size() / 3);
  return ArrayOf(std::move(v), {n, 3});
}

py::dict FieldsDict(dem::RunFields&& f) {
  const auto nx = static_cast<py::ssize_t>(f.x.size()), ny = static_cast<py::ssize_t>(f.y.size()),
             nz = static_cast<py::ssize_t>(f.z.size());
  py::dict d;
  d["samples"] = f.samples;
  d["average_from"] = f.average_from;
  d["average_to"] = f.average_to;
  auto put = [&](const char* name, auto&& v, std::vector<py::ssize_t> shape) {
    if (!v.empty()) d[name] = ArrayOf(std::move(v), std::move(shape));
  };
  for (auto [name, v] : dem::CellFields(f)) put(name, std::move(*v), {nz, ny, nx});
  for (auto [name, v] : dem::ColumnFields(f)) put(name, std::move(*v), {nz, nx});
  put("bed_height_valid", std::move(f.bed_height_valid), {nz, nx});
  d["x"] = Vector(std::move(f.x));
  d["y"] = Vector(std::move(f.y));
  d["z"] = Vector(std::move(f.z));
  return d;
}

py::dict SummaryDict(const dem::RunSummary& s) {
  py::dict d;
  d["simulated_time"] = s.simulated_time;
  d["steps"] = s.steps;
  d["wall_seconds"] = s.wall_seconds;
  d["particle_steps_per_second"] = s.particle_steps_per_second;
  d["inserted"] = s.inserted;
  d["out_outlet"] = s.out_outlet;
  d["out_rim"] = s.out_rim;
  d["escaped"] = s.escaped;
  d["in_chute"] = s.in_chute;
  d["mass_rate_out"] = s.mass_rate_out;
  d["steady"] = s.steady;
  d["steady_time"] = s.steady_time;
  d["average_from"] = s.average_from;
  d["average_to"] = s.average_to;
  d["stop_reason"] = s.stop_reason;
  d["warnings"] = s.warnings;
  d["report"] = s.BriefReport();
  return d;
}

DemRun Run(const Scene& given, std::optional<double> end_time,
           std::optional<double> snapshot_interval, std::optional<std::string> out,
           std::optional<std::string> restart, py::object progress) {
  py::dict more;
  if (end_time) more["dem.run.end_time"] = *end_time;
  if (snapshot_interval) more["dem.run.snapshot_interval"] = *snapshot_interval;
  const Scene scene = more.empty() ? given : WithOverrides(given, more);
  const ProgressCallback report = PythonProgress(std::move(progress));
  std::optional<TempFolder> temp;
  const std::string path = out ? *out : temp.emplace().path() + "/run.h5";
  Loaded l = WithoutGil(
      [&] { return RunAndRead(scene, path, out.has_value(), restart.value_or(""), report); });

  DemRun r;
  r.effective_yaml = scene.effective_yaml;
  r.out = out;
  r.summary = SummaryDict(l.summary);
  for (dem::Snapshot& s : l.snapshots) {
    py::array_t<bool> tracer(static_cast<py::ssize_t>(s.id.size()));
    auto flag = tracer.mutable_unchecked<1>();
    for (std::size_t i = 0; i < s.id.size(); ++i) {
      flag(static_cast<py::ssize_t>(i)) = scene.options.feed.IsTracer(s.id[i]);
    }
    DemSnapshot snap{s.time_s,
                     Rows3(std::move(s.position)),
                     Rows3(std::move(s.velocity)),
                     Rows3(std::move(s.omega)),
                     Vector(std::move(s.radius)),
                     Vector(std::move(s.id)),
                     std::move(tracer)};
    r.snapshots.append(py::cast(std::move(snap)));
  }
  r.fields = FieldsDict(std::move(l.fields));
  r.outflow["time"] = Vector(std::move(l.outflow_time));
  r.outflow["mass_rate"] = Vector(std::move(l.mass_rate));
  r.outflow["holdup_mass"] = Vector(std::move(l.holdup_mass));
  r.outflow["particles"] = Vector(std::move(l.outflow_particles));
  std::vector<double> positions;
  for (const Eigen::Vector3d& p : l.tracers.position)
    positions.insert(positions.end(), {p.x(), p.y(), p.z()});
  r.tracers["id"] = Vector(std::move(l.tracers.id));
  r.tracers["frame"] = Vector(std::move(l.tracers.frame));
  r.tracers["time"] = Vector(std::move(l.tracers.time_s));
  r.tracers["position"] = Rows3(std::move(positions));
  return r;
}

}  // namespace

void BindDem(py::module_& m) {
  py::class_<Scene>(m, "Scene",
                    "A DEM scene: the `dem:` section of docs/cli.md, read and checked as "
                    "`chutelab dem` reads it. Scene(**options) takes its keys as keyword "
                    "arguments (rpm=16, chute={'radius': 0.035}, run={'end_time': 0.3}, ...).")
      .def(py::init([](const py::kwargs& options) { return FromDict(options, py::none()); }))
      .def_static("from_yaml", &FromYaml, py::arg("path"), py::arg("overrides") = py::none(),
                  "The `dem:` section of a YAML file; `overrides` as --set: a list of "
                  "\"dem.key=value\" strings or a dict {\"dem.key\": value}.")
      .def_static("from_dict", &FromDict, py::arg("options"), py::arg("overrides") = py::none(),
                  "The `dem:` keys as a dict (the same as Scene(**options)).")
      .def("with_overrides", &WithOverrides, py::arg("overrides"),
           "This scene with more overrides (\"dem.key=value\" strings or a dict).")
      .def_property_readonly(
          "source",
          [](const Scene& s) { return s.path.empty() ? std::string("keyword arguments") : s.path; })
      .def_readonly("overrides", &Scene::overrides)
      .def_readonly("effective_yaml", &Scene::effective_yaml,
                    "The configuration that runs, defaults included (as in the run file).")
      .def_property_readonly("rpm", [](const Scene& s) { return s.options.chute.rpm; })
      .def_property_readonly(
          "dt", [](const Scene& s) { return s.options.engine.dt; },
          "Time step in s, after dem.stiffness.")
      .def_property_readonly("k_n_particle",
                             [](const Scene& s) { return s.options.engine.k_n_particle; })
      .def_property_readonly("k_n_wall", [](const Scene& s) { return s.options.engine.k_n_wall; })
      .def_property_readonly("particle_diameter",
                             [](const Scene& s) { return s.options.particle_diameter; })
      .def_property_readonly("particle_density",
                             [](const Scene& s) { return s.options.particle_density; })
      .def_property_readonly("chute_radius", [](const Scene& s) { return s.options.chute.radius; })
      .def_property_readonly("inclination_deg",
                             [](const Scene& s) { return s.options.chute.inclination_deg; })
      .def_property_readonly("mass_rate", [](const Scene& s) { return s.options.feed.mass_rate; })
      .def_property_readonly("tracer_fraction",
                             [](const Scene& s) { return s.options.feed.tracer_fraction; })
      .def_property_readonly("end_time", [](const Scene& s) { return s.options.run.end_time; })
      .def_property_readonly("snapshot_interval",
                             [](const Scene& s) { return s.options.run.snapshot_interval; })
      .def("__repr__", [](const Scene& s) {
        return fmt::format("<chutelab.Scene from {}, {} rpm, dt {} s, end time {} s>",
                           s.path.empty() ? "keyword arguments" : s.path, s.options.chute.rpm,
                           s.options.engine.dt, s.options.run.end_time);
      });

  py::class_<DemSnapshot>(m, "DemSnapshot",
                          "Particles at one time, chute frame: position [n, 3] (m), velocity "
                          "[n, 3] (m/s, rotating frame), omega [n, 3] (rad/s), radius, id, "
                          "tracer [n].")
      .def_readonly("time", &DemSnapshot::time)
      .def_readonly("position", &DemSnapshot::position)
      .def_readonly("velocity", &DemSnapshot::velocity)
      .def_readonly("omega", &DemSnapshot::omega)
      .def_readonly("radius", &DemSnapshot::radius)
      .def_readonly("id", &DemSnapshot::id)
      .def_readonly("tracer", &DemSnapshot::tracer)
      .def("__len__", [](const DemSnapshot& s) { return s.radius.shape(0); });

  py::class_<DemRun>(m, "DemRun",
                     "A DEM run as its run file holds it (docs/formats.md, \"DEM run\"): "
                     "snapshots, fields (averaged grids [z, y, x] and [z, x] with their cell "
                     "centres x, y, z), outflow, tracers, summary.")
      .def_readonly("snapshots", &DemRun::snapshots)
      .def_property_readonly("last",
                             [](const DemRun& r) { return r.snapshots[r.snapshots.size() - 1]; })
      .def_readonly("fields", &DemRun::fields)
      .def_readonly("outflow", &DemRun::outflow)
      .def_readonly("tracers", &DemRun::tracers)
      .def_readonly("summary", &DemRun::summary)
      .def_readonly("effective_yaml", &DemRun::effective_yaml)
      .def_readonly("out", &DemRun::out)
      .def("__repr__", [](const DemRun& r) {
        return "<chutelab.DemRun " + r.summary["report"].cast<std::string>() + ">";
      });

  m.def("run", &Run, py::arg("scene"), py::kw_only(), py::arg("end_time") = py::none(),
        py::arg("snapshot_interval") = py::none(), py::arg("out") = py::none(),
        py::arg("restart") = py::none(), py::arg("progress") = py::none(),
        "Runs the scene as `chutelab dem` does (the same library run, bit for bit); end_time "
        "and snapshot_interval (s) override dem.run. out: also keep the run file there (with "
        "its .xdmf and .config.yaml, as the command writes them); restart: a checkpoint. "
        "`progress(stage, done, total, detail)` gets the step and end step and 't = ... s, N "
        "particles' and may return False to stop (chutelab.Cancelled; no file is written).");
}

}  // namespace chutelab::python
