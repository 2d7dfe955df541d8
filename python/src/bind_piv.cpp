// chutelab.piv, chutelab.piv_sequence: the PIV engine on NumPy arrays or image files.
#include <pybind11/stl.h>

#include <fmt/format.h>

#include <algorithm>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "bindings.h"
#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/runtime.h"
#include "chutelab/piv/average.h"
#include "chutelab/piv/options.h"
#include "chutelab/piv/piv.h"
#include "chutelab/piv/sequence.h"
#include "convert.h"

namespace chutelab::python {

namespace {

// A field with its summary; the arrays view this object's storage.
struct Field {
  piv::PivField field;
  piv::PivSummary summary;
};

// The result of piv_sequence: every pair's field and the time average on their grid.
struct Sequence {
  std::vector<Field> fields;
  piv::FieldAverage average;
  bool ensemble = false;
  std::vector<std::pair<std::string, std::string>> pair_names;  // files, when read from files
};

const piv::PivField& GridOf(const Field& f) { return f.field; }
const piv::FieldAverage& GridOf(const Sequence& s) { return s.average; }

// A [y, x] array of the grid's nodes, viewing the result's storage (the view keeps it alive).
template <class Owner, class Grid, class T>
void AddGridArray(py::class_<Owner>& c, const char* name, std::vector<T> Grid::*member) {
  c.def_property_readonly(name, [member](py::object self) {
    const Grid& grid = GridOf(self.cast<const Owner&>());
    return ViewOf(grid.*member, {grid.ny, grid.nx}, self);
  });
}

py::dict SummaryDict(const piv::PivSummary& summary) {
  py::list passes;
  for (const piv::PassReport& pass : summary.passes) {
    py::dict p;
    p["window"] = pass.window;
    p["step"] = pass.step;
    p["nx"] = pass.nx;
    p["ny"] = pass.ny;
    p["iterations"] = pass.iterations;
    p["last_update_px"] = pass.last_update_px;
    p["no_texture"] = pass.no_texture;
    p["fallback"] = pass.fallback;
    p["rejected"] = pass.validation.rejected;
    p["replaced"] = pass.validation.replaced;
    p["unfilled"] = pass.validation.unfilled;
    p["frozen"] = pass.frozen;
    p["noise_px"] = pass.noise_px;
    passes.append(p);
  }
  py::dict seconds;
  seconds["prepare"] = summary.seconds.prepare;
  seconds["predictor"] = summary.seconds.predictor;
  seconds["deform"] = summary.seconds.deform;
  seconds["correlate"] = summary.seconds.correlate;
  seconds["validate"] = summary.seconds.validate;
  seconds["search"] = summary.seconds.search;
  py::dict d;
  d["passes"] = passes;
  d["converged"] = summary.converged;
  d["search_run"] = summary.search_run;
  d["search_used"] = summary.search_used;
  d["search_levels"] = summary.search_levels;
  d["search_max_px"] = summary.search_max_px;
  d["search_share"] = summary.search_share;
  d["seconds"] = seconds;
  d["report"] = summary.BriefReport();
  return d;
}

piv::PivOptions OptionsFrom(const py::dict& kwargs) {
  return OptionsFromKwargs<piv::PivOptions>("piv", kwargs, piv::ReadPivOptions);
}

cv::Mat MaskView(const std::optional<py::array>& mask) {
  return mask ? ImageView(*mask, "mask") : cv::Mat();
}

Field Pair(const py::array& a, const py::array& b, const std::optional<py::array>& mask,
           const py::object& progress, const py::kwargs& kwargs) {
  const piv::PivOptions options = OptionsFrom(kwargs);
  const cv::Mat image_a = ImageView(a, "a"), image_b = ImageView(b, "b");
  const cv::Mat mask_image = MaskView(mask);
  const ProgressCallback report = PythonProgress(progress);
  return WithoutGil([&] {
    Field out;
    out.field = piv::ProcessPair(image_a, image_b, options, mask_image, &out.summary, report);
    return out;
  });
}

// Frames as a pattern or glob (str), a list of paths, a list of 2-D arrays or a 3-D array.
Sequence RunSequence(const py::object& frames, const std::string& pairing_name, long first,
                     long last, const std::optional<py::array>& mask, bool ensemble,
                     bool include_replaced, const std::string& frame_split,
                     const py::object& progress, const py::kwargs& kwargs) {
  const piv::PivOptions options = OptionsFrom(kwargs);
  piv::Pairing pairing = piv::Pairing::kAb;
  if (!EnumFromString(piv::kPairingNames, pairing_name, &pairing)) {
    throw InputError(fmt::format("pairing = '{}': must be 'ab' or 'sliding'", pairing_name));
  }
  piv::FrameSplit split = piv::FrameSplit::kNone;
  if (!EnumFromString(piv::kFrameSplitNames, frame_split, &split)) {
    throw InputError(
        fmt::format("frame_split = '{}': must be 'none', 'vertical' or 'horizontal'", frame_split));
  }
  const cv::Mat mask_image = MaskView(mask);
  Sequence out;
  out.ensemble = ensemble;
  piv::PairLoader load;
  std::vector<py::array> arrays;  // kept alive while their views are used
  std::vector<cv::Mat> views;
  if (py::isinstance<py::str>(frames) ||
      (py::isinstance<py::list>(frames) && !frames.cast<py::list>().empty() &&
       py::isinstance<py::str>(frames.cast<py::list>()[0]))) {
    std::vector<std::string> files;
    std::string pattern;
    if (py::isinstance<py::str>(frames)) {
      pattern = frames.cast<std::string>();
    } else {
      files = ImageSequence::FromFiles(frames.cast<std::vector<std::string>>()).files();
    }
    if (!pattern.empty()) {
      out.pair_names = piv::PairFiles({}, pattern, pairing, first, last, split);
    } else if (split != piv::FrameSplit::kNone) {
      const long n = static_cast<long>(files.size());
      const long end = last < 0 ? n - 1 : std::min(last, n - 1);
      const std::vector<std::string> chosen(files.begin() + std::clamp(first, 0L, n),
                                            files.begin() + std::clamp(end + 1, 0L, n));
      out.pair_names = piv::PairFiles(chosen, "", pairing, 0, -1, split);
    } else {
      for (const auto& [i, j] : piv::MakePairs(files.size(), pairing, first, last)) {
        out.pair_names.emplace_back(files[i], files[j]);
      }
    }
    load = piv::ReadPairFiles(out.pair_names, mask_image, "mask", options, split);
  } else {
    if (split != piv::FrameSplit::kNone) {
      throw InputError(
          "frame_split applies to frames given as files; split arrays as a[:h // 2], a[h // 2:]");
    }
    const py::array stack =
        py::isinstance<py::array>(frames) ? frames.cast<py::array>() : py::array();
    if (stack && stack.ndim() == 3) {
      for (py::ssize_t k = 0; k < stack.shape(0); ++k) {
        arrays.push_back(stack[py::int_(k)].cast<py::array>());
      }
    } else if (py::isinstance<py::list>(frames) || py::isinstance<py::tuple>(frames)) {
      for (const auto& item : frames) arrays.push_back(item.cast<py::array>());
    } else {
      throw InputError(
          "frames: a pattern or glob, a list of paths, a list of 2-D arrays or a 3-D array");
    }
    for (std::size_t k = 0; k < arrays.size(); ++k) {
      views.push_back(ImageView(arrays[k], fmt::format("frames[{}]", k)));
    }
    const auto pairs = piv::MakePairs(views.size(), pairing, first, last);
    for (const auto& [i, j] : pairs) {
      piv::CheckPairInput(views[i], fmt::format("frames[{}]", i), views[j],
                          fmt::format("frames[{}]", j), mask_image);
    }
    load = [pairs, &views](std::size_t k, cv::Mat* a, cv::Mat* b) {
      *a = views[pairs[k].first];
      *b = views[pairs[k].second];
    };
    out.pair_names.resize(pairs.size());
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      out.pair_names[k] = {fmt::format("frames[{}]", pairs[k].first),
                           fmt::format("frames[{}]", pairs[k].second)};
    }
  }
  const std::size_t pair_count = out.pair_names.size();
  const ProgressCallback report = PythonProgress(progress);
  WithoutGil([&] {
    if (ensemble) {
      Field field;
      field.field =
          piv::ProcessEnsemble(pair_count, load, options, mask_image, &field.summary, report);
      out.average = piv::EnsembleAverage(field.field, pair_count);
      out.fields.push_back(std::move(field));
    } else {
      piv::FieldAccumulator accumulator(include_replaced);
      out.fields.reserve(pair_count);
      piv::ProcessPairs(
          pair_count, load, options, mask_image, ThreadCount(),
          [&](std::size_t, piv::PivField&& field, const piv::PivSummary& summary) {
            accumulator.Add(field);
            out.fields.push_back({std::move(field), summary});
          },
          report);
      out.average = accumulator.Result();
    }
    return 0;
  });
  return out;
}

}  // namespace

void BindPiv(py::module_& m) {
  py::class_<Field> field(
      m, "PivField",
      "A displacement field on the window-centre grid: x, y (px, image "
      "coordinates), u, v (px per pair) and flag, peak_ratio as [y, x] arrays.");
  field.def_property_readonly("nx", [](const Field& f) { return f.field.nx; })
      .def_property_readonly("ny", [](const Field& f) { return f.field.ny; })
      .def_property_readonly("window", [](const Field& f) { return f.field.window; })
      .def_property_readonly("step", [](const Field& f) { return f.field.step; })
      .def_property_readonly("x",
                             [](py::object self) {
                               const Field& f = self.cast<const Field&>();
                               return ViewOf(f.field.x, {f.field.nx}, self);
                             })
      .def_property_readonly("y",
                             [](py::object self) {
                               const Field& f = self.cast<const Field&>();
                               return ViewOf(f.field.y, {f.field.ny}, self);
                             })
      .def_property_readonly("summary", [](const Field& f) { return SummaryDict(f.summary); })
      .def("__repr__", [](const Field& f) {
        return fmt::format("<chutelab.PivField {}x{} nodes, window {} px, step {} px>", f.field.nx,
                           f.field.ny, f.field.window, f.field.step);
      });
  for (const auto& [name, member] : {std::pair{"u", &piv::PivField::u},
                                     {"v", &piv::PivField::v},
                                     {"peak_ratio", &piv::PivField::peak_ratio}}) {
    AddGridArray<Field>(field, name, member);
  }
  AddGridArray<Field>(field, "flag", &piv::PivField::flag);

  py::class_<Sequence> sequence(
      m, "PivSequence",
      "The fields of a sequence and their time average (mean_u, mean_v, std_u, "
      "std_v in px per pair and count, each [y, x]).");
  sequence.def_readonly("fields", &Sequence::fields)
      .def_readonly("ensemble", &Sequence::ensemble)
      .def_readonly("pairs", &Sequence::pair_names)
      .def_property_readonly("x",
                             [](py::object self) {
                               const piv::PivField& f =
                                   self.cast<const Sequence&>().fields[0].field;
                               return ViewOf(f.x, {f.nx}, self);
                             })
      .def_property_readonly("y", [](py::object self) {
        const piv::PivField& f = self.cast<const Sequence&>().fields[0].field;
        return ViewOf(f.y, {f.ny}, self);
      });
  for (const auto& [name, member] : {std::pair{"mean_u", &piv::FieldAverage::mean_u},
                                     {"mean_v", &piv::FieldAverage::mean_v},
                                     {"std_u", &piv::FieldAverage::std_u},
                                     {"std_v", &piv::FieldAverage::std_v}}) {
    AddGridArray<Sequence>(sequence, name, member);
  }
  AddGridArray<Sequence>(sequence, "count", &piv::FieldAverage::count);

  m.def("piv", &Pair, py::arg("a"), py::arg("b"), py::kw_only(), py::arg("mask") = py::none(),
        py::arg("progress") = py::none(),
        "PIV of one image pair (2-D uint8, uint16 or float32 arrays, not copied). Keyword "
        "arguments are the `piv:` keys of docs/cli.md (passes=[{'window': 64, 'overlap': 0.5}], "
        "subpixel='gaussian', validation={'median_threshold': 2}, ...), checked as in a "
        "configuration file. `progress(stage, done, total, detail)` may return False to stop.");
  m.def("piv_sequence", &RunSequence, py::arg("frames"), py::kw_only(), py::arg("pairing") = "ab",
        py::arg("first") = 0, py::arg("last") = -1, py::arg("mask") = py::none(),
        py::arg("ensemble") = false, py::arg("include_replaced") = false,
        py::arg("frame_split") = "none", py::arg("progress") = py::none(),
        "PIV of a sequence: `frames` a frame-number pattern or glob, a list of paths, a list of "
        "arrays or a 3-D array; pairs 'ab' (1-2, 3-4, ...) or 'sliding' (1-2, 2-3, ...) within "
        "[first, last]; frame_split 'vertical' or 'horizontal': each file a double-frame image, "
        "one pair. Pairs are processed as `chutelab piv --sequence` does (bit for bit). "
        "Other keyword arguments as for piv().");
}

}  // namespace chutelab::python
