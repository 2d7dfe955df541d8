// Fuzz target: every HDF5 product reader (PTV tracks, and compare's PIV field, bed height and
// DEM run readers, plus `info`'s listing). Structure-aware: valid products are written once; each
// input is a list of edits to copies of them (a dataset removed, replaced by one of another
// shape, type or size, an element set to NaN, infinity or a huge value, an attribute changed or
// removed), then the readers run. libhdf5 only parses files it wrote, so the readers' own checks
// are what is tested. A result must never be computed from a non-finite number.
#include <H5Apublic.h>
#include <H5Fpublic.h>
#include <H5Lpublic.h>
#include <hdf5_hl.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "../compare/test_products.h"
#include "chutelab/compare/compare.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/ptv/tracks_io.h"
#include "fuzz_util.h"

namespace {

using namespace chutelab;
namespace fs = std::filesystem;

struct Product {
  std::string file;  // name in the scratch folder
  std::vector<const char*> datasets;
  std::vector<std::pair<const char*, const char*>> attributes;  // (object, name)
};

const std::vector<Product>& Products() {
  static const std::vector<Product> products = {
      {"piv_16.h5",
       {"x", "y", "mean/u", "mean/v", "std/u", "std/v", "count", "u"},
       {{"/", "dt"},
        {"/", "px_per_m"},
        {"/", "kind"},
        {"/", "rpm"},
        {"/", "ensemble"},
        {"x", "units"},
        {"u", "units"}}},
      {"bed_16.h5", {"z", "x", "y", "height", "valid"}, {{"/", "kind"}, {"/", "rpm"}}},
      {"dem_16.h5",
       {"fields/x", "fields/y", "fields/z", "fields/surface_velocity_z",
        "fields/surface_velocity_x", "fields/surface_samples", "fields/bed_height",
        "fields/bed_height_valid", "snapshots/000000/position", "snapshots/000000/velocity",
        "snapshots/000000/radius"},
       {{"/", "kind"},
        {"/", "config"},
        {"fields", "samples"},
        {"fields", "average_from"},
        {"fields", "average_to"},
        {"snapshots/000000", "time"}}},
      {"tracks.h5",
       {"tracks/id", "tracks/frame", "tracks/X", "tracks/Y", "tracks/Z"},
       {{"/", "kind"}, {"tracks", "dt_s"}}},
  };
  return products;
}

const fs::path& BaseDir() {
  static const fs::path dir = [] {
    const fs::path d = fuzz::ScratchDir() / "base";
    compare::testing::Perturbation p;
    p.window_snapshots = 3;
    compare::testing::WriteRate(d.string(), 16, p);
    H5File tracks = H5File::Create((d / "tracks.h5").string());
    WriteProvenance(tracks, {"ptv_tracks", "ptv: {}\n", {}});
    tracks.Write<std::int64_t>("tracks/id", {1, 1, 1, 2, 2});
    tracks.Write<std::int64_t>("tracks/frame", {0, 1, 2, 0, 1});
    tracks.Write<double>("tracks/X", {0, 0.001, 0.002, 0.01, 0.011});
    tracks.Write<double>("tracks/Y", {0.01, 0.01, 0.01, 0.02, 0.02});
    tracks.Write<double>("tracks/Z", {0.1, 0.1, 0.1, 0.2, 0.2});
    tracks.SetAttribute("tracks", "dt_s", 5e-4);
    return d;
  }();
  return dir;
}

// Rewrites dataset `name` as doubles of `dims` (HDF5 converts the stored type on reading).
void Replace(hid_t file, const char* name, const std::vector<hsize_t>& dims,
             const std::vector<double>& values, fuzz::Bytes& bytes) {
  H5Ldelete(file, name, H5P_DEFAULT);
  const int rank = static_cast<int>(dims.size());
  switch (bytes.Below(3)) {
    case 0:
      H5LTmake_dataset_double(file, name, rank, dims.data(), values.data());
      break;
    case 1: {
      std::vector<float> f(values.begin(), values.end());
      H5LTmake_dataset_float(file, name, rank, dims.data(), f.data());
      break;
    }
    default: {
      std::vector<int> i(values.size());
      for (std::size_t k = 0; k < values.size(); ++k) {
        i[k] = std::isfinite(values[k]) && std::abs(values[k]) < 2e9 ? static_cast<int>(values[k])
                                                                     : -1;
      }
      H5LTmake_dataset_int(file, name, rank, dims.data(), i.data());
    }
  }
}

void Edit(const Product& product, fuzz::Bytes& bytes) {
  const std::string path = (fuzz::ScratchDir() / product.file).string();
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (file < 0) fuzz::Finding("cannot reopen " + path);
  const char* name =
      product.datasets[bytes.Below(static_cast<std::uint32_t>(product.datasets.size()))];
  const auto& [object, attribute] =
      product.attributes[bytes.Below(static_cast<std::uint32_t>(product.attributes.size()))];
  int rank = 0;
  std::vector<hsize_t> dims(8, 0);
  const bool exists = H5LTfind_dataset(file, name) > 0 || H5Lexists(file, name, H5P_DEFAULT) > 0;
  switch (bytes.Below(6)) {
    case 0:  // remove the dataset
      H5Ldelete(file, name, H5P_DEFAULT);
      break;
    case 1: {  // another shape (rank 0-3, up to 40 per axis), usual or broken values
      std::vector<hsize_t> shape(bytes.Below(4));
      std::size_t count = 1;
      for (auto& d : shape) count *= (d = bytes.Below(41));
      std::vector<double> values(count);
      for (auto& v : values) v = bytes.Number(1.0 + bytes.Below(100));
      Replace(file, name, shape, values, bytes);
      break;
    }
    case 2:  // one element (or all) set to NaN, infinity, huge, zero, ...
    case 3: {
      if (!exists || H5LTget_dataset_ndims(file, name, &rank) < 0 || rank > 8) break;
      H5T_class_t type_class;
      std::size_t type_size = 0;
      if (H5LTget_dataset_info(file, name, dims.data(), &type_class, &type_size) < 0) break;
      dims.resize(static_cast<std::size_t>(rank));
      std::size_t count = 1;
      for (auto d : dims) count *= d;
      std::vector<double> values(count);
      if (count == 0 || H5LTread_dataset_double(file, name, values.data()) < 0) break;
      const double poison = bytes.Number(values[0] == 0 ? 1.0 : values[0]);
      if (bytes.Chance(32)) {
        for (auto& v : values) v = poison;
      } else {
        values[bytes.Below(static_cast<std::uint32_t>(count))] = poison;
      }
      Replace(file, name, dims, values, bytes);
      break;
    }
    case 4: {  // an attribute: a number (maybe broken), a string, or removed
      const hid_t target = H5Oopen(file, object, H5P_DEFAULT);
      if (target < 0) break;
      if (H5Aexists(target, attribute) > 0) H5Adelete(target, attribute);
      H5Oclose(target);
      const std::uint32_t what = bytes.Below(4);
      if (what == 0) {
        const double value = bytes.Number(1.0);
        H5LTset_attribute_double(file, object, attribute, &value, 1);
      } else if (what == 1) {
        const double values[3] = {bytes.Number(1.0), 2, 3};  // an array where one value is read
        H5LTset_attribute_double(file, object, attribute, values, 3);
      } else if (what == 2) {
        static const char* const kTexts[] = {"piv_field",
                                             "dem_run",
                                             "bed_height",
                                             "ptv_tracks",
                                             "m",
                                             "px",
                                             "",
                                             "dem:\n  rpm: .nan\n  chute: {z_axis: -0.035}\n",
                                             "dem:\n  rpm: 16\n  chute: {z_axis: [1, 2]}\n",
                                             "dem: [1, 2]\n",
                                             "dem:\n  rpm: 16\n  chute: 3\n",
                                             "{{{{"};
        H5LTset_attribute_string(file, object, attribute, kTexts[bytes.Below(12)]);
      }
      break;
    }
    default:  // the dataset as text in place of numbers
      H5Ldelete(file, name, H5P_DEFAULT);
      H5LTmake_dataset_string(file, name, "not numbers");
  }
  H5Fclose(file);
}

void CheckFinite(double value, const char* what) {
  if (!std::isfinite(value)) fuzz::Finding(std::string("a result from non-finite input: ") + what);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const fs::path& base = BaseDir();
  for (const auto& entry : fs::directory_iterator(base)) {
    fs::copy_file(entry.path(), fuzz::ScratchDir() / entry.path().filename(),
                  fs::copy_options::overwrite_existing);
  }
  fuzz::Bytes bytes(data, size);
  const int edits = 1 + static_cast<int>(bytes.Below(4));
  for (int e = 0; e < edits && !bytes.empty(); ++e) {
    Edit(Products()[bytes.Below(static_cast<std::uint32_t>(Products().size()))], bytes);
  }
  const std::string dir = fuzz::ScratchDir().string();
  fuzz::ExpectOnlyInputErrors("ReadTracks", [&] {
    const ptv::TrackSet tracks = ptv::ReadTracks(dir + "/tracks.h5");
    for (std::size_t k = 0; k < tracks.x.size(); ++k) {
      CheckFinite(tracks.x[k] + tracks.y[k] + tracks.z[k], "tracks X, Y, Z");
    }
    CheckFinite(tracks.dt_s, "tracks dt_s");
  });
  for (const Product& product : Products()) {
    fuzz::ExpectOnlyInputErrors("DescribeH5", [&] { DescribeH5(dir + "/" + product.file); });
  }
  fuzz::ExpectOnlyInputErrors("Compare", [&] {
    compare::RunInputs run;
    run.rpm = 16;
    run.piv = dir + "/piv_16.h5";
    run.piv_geometry = dir + "/geometry_16.yaml";
    run.bed = dir + "/bed_16.h5";
    run.dem = dir + "/dem_16.h5";
    compare::CompareOptions options = compare::testing::Options({run});
    options.auto_shift = bytes.Chance(64);
    const compare::CompareResult result = compare::Compare(options);
    for (const auto& rate : result.rates) {
      for (const auto& station : rate.stations) {
        // Each on its own: a sum of huge finite values overflows by itself.
        for (const auto* m : {&station.streamwise_metrics, &station.spanwise_metrics}) {
          for (double value : {m->rms, m->bias, m->max_abs, m->scale, m->nrms}) {
            CheckFinite(value, "station metrics");
          }
        }
      }
      CheckFinite(rate.bed_metrics.rms, "bed metrics");
      CheckFinite(rate.bed_metrics.nrms, "bed metrics");
      for (double value : {rate.piv_px_per_m, rate.piv_dt_s, rate.dem_axis_z_m}) {
        CheckFinite(value, "alignment");
      }
    }
    CheckFinite(result.shift_m, "shift");
  });
  return 0;
}
