#include "chutelab/piv/io.h"

#include <fmt/format.h>

#include <cstdio>
#include <memory>

#include "chutelab/core/error.h"
#include "chutelab/core/output.h"
#include "chutelab/core/text_table.h"

namespace chutelab::piv {

void WritePivH5(const std::string& path, const PivProduct& product, const Provenance& provenance) {
  CHUTELAB_CHECK(!product.pairs.empty(), "a PIV product needs at least one field");
  const PivField& first = product.pairs.front();
  const std::uint64_t np = product.pairs.size();
  const std::uint64_t ny = first.ny, nx = first.nx;
  const std::size_t n = first.size();
  AtomicFile target(path);
  H5File file = H5File::Create(target.temp_path());
  file.Write("x", first.x);
  file.Write("y", first.y);
  std::vector<std::int32_t> pair_index(np);
  for (std::uint64_t k = 0; k < np; ++k) pair_index[k] = static_cast<std::int32_t>(k);
  file.Write("pair", pair_index);
  std::vector<float> u(np * n), v(np * n), ratio(np * n);
  std::vector<std::uint8_t> flag(np * n);
  for (std::uint64_t k = 0; k < np; ++k) {
    const PivField& f = product.pairs[k];
    CHUTELAB_CHECK(f.size() == n, "all fields of a product share the grid");
    std::copy(f.u.begin(), f.u.end(), u.begin() + k * n);
    std::copy(f.v.begin(), f.v.end(), v.begin() + k * n);
    std::copy(f.peak_ratio.begin(), f.peak_ratio.end(), ratio.begin() + k * n);
    std::copy(f.flag.begin(), f.flag.end(), flag.begin() + k * n);
  }
  const std::vector<std::uint64_t> shape3 = {np, ny, nx}, shape2 = {ny, nx};
  auto attach3 = [&](const std::string& name) {
    file.AttachScale(name, 0, "pair");
    file.AttachScale(name, 1, "y");
    file.AttachScale(name, 2, "x");
  };
  auto attach2 = [&](const std::string& name) {
    file.AttachScale(name, 0, "y");
    file.AttachScale(name, 1, "x");
  };
  file.Write("u", u, shape3);
  file.Write("v", v, shape3);
  file.Write("flag", flag, shape3);
  file.Write("peak_ratio", ratio, shape3);
  for (const char* name : {"u", "v", "flag", "peak_ratio"}) attach3(name);
  file.SetAttribute("u", "units", "px/pair");
  file.SetAttribute("v", "units", "px/pair");
  file.SetAttribute("flag", "meaning", "0 valid, 1 replaced, 2 invalid or masked (u = v = 0)");
  file.SetAttribute("x", "units", "px");
  file.SetAttribute("y", "units", "px");
  const FieldAverage& avg = product.average;
  if (avg.count.size() == n) {
    file.Write("mean/u", avg.mean_u, shape2);
    file.Write("mean/v", avg.mean_v, shape2);
    file.Write("std/u", avg.std_u, shape2);
    file.Write("std/v", avg.std_v, shape2);
    file.Write("count", avg.count, shape2);
    for (const char* name : {"mean/u", "mean/v", "std/u", "std/v", "count"}) attach2(name);
  }
  if (product.units.Metric()) {
    const float s = static_cast<float>(product.units.VelocityScale());
    auto scaled = [&](std::vector<float> values) {
      for (float& value : values) value *= s;
      return values;
    };
    file.Write("velocity/u", scaled(u), shape3);
    file.Write("velocity/v", scaled(v), shape3);
    attach3("velocity/u");
    attach3("velocity/v");
    if (avg.count.size() == n) {
      file.Write("mean/velocity_u", scaled(avg.mean_u), shape2);
      file.Write("mean/velocity_v", scaled(avg.mean_v), shape2);
      attach2("mean/velocity_u");
      attach2("mean/velocity_v");
    }
  }
  file.SetAttribute("/", "dt", product.units.dt_s);
  if (!product.dt_source.empty()) file.SetAttribute("/", "dt_source", product.dt_source);
  file.SetAttribute("/", "px_per_m", product.units.px_per_m);
  file.SetAttribute("/", "window", static_cast<std::int64_t>(first.window));
  file.SetAttribute("/", "step", static_cast<std::int64_t>(first.step));
  file.SetAttribute("/", "ensemble", static_cast<std::int64_t>(product.ensemble ? 1 : 0));
  std::string names;
  for (const auto& name : product.pair_names) names += name + "\n";
  file.SetAttribute("pair", "images", names);
  WriteProvenance(file, provenance);
  file.Close();
  target.Commit();
}

void WriteFieldCsv(const std::string& path, const PivField& field, const Units& units) {
  const double s = units.VelocityScale();
  std::vector<std::vector<double>> rows;
  rows.reserve(field.size());
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const std::size_t k = field.Index(i, j);
      rows.push_back({field.x[i], field.y[j], field.u[k] * s, field.v[k] * s,
                      static_cast<double>(field.flag[k])});
    }
  }
  WriteCsv(path, {"x", "y", "u", "v", "flag"}, rows);
}

void WriteAverageCsv(const std::string& path, const PivField& grid, const FieldAverage& average,
                     const Units& units) {
  const double s = units.VelocityScale();
  std::vector<std::vector<double>> rows;
  for (int j = 0; j < grid.ny; ++j) {
    for (int i = 0; i < grid.nx; ++i) {
      const std::size_t k = grid.Index(i, j);
      rows.push_back({grid.x[i], grid.y[j], average.mean_u[k] * s, average.mean_v[k] * s,
                      average.count[k] > 0 ? 0.0 : 2.0});
    }
  }
  WriteCsv(path, {"x", "y", "u", "v", "flag"}, rows);
}

void WriteOpenPivText(const std::string& path, const PivField& field, int image_height,
                      OpenPivCoordinates coordinates, const Units& units) {
  AtomicFile target(path);
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> out(std::fopen(target.temp_path().c_str(), "w"),
                                                      &std::fclose);
  if (!out) throw IoError(path + ": cannot write");
  const double s = units.VelocityScale();
  std::fputs("# x\ty\tu\tv\tflags\tmask\n", out.get());
  for (int j = 0; j < field.ny; ++j) {
    for (int i = 0; i < field.nx; ++i) {
      const std::size_t k = field.Index(i, j);
      double y = field.y[j], v = field.v[k] * s;
      if (coordinates == OpenPivCoordinates::kRightHanded) {
        y = (image_height - 1) - y;
        v = -v;
      }
      const int flags = field.flag[k] == kValid ? 0 : 1;
      const int mask = field.flag[k] == kInvalid ? 1 : 0;
      std::fprintf(out.get(), "%.4e\t%.4e\t%.4e\t%.4e\t%.4e\t%.4e\n", field.x[i], y, field.u[k] * s,
                   v, static_cast<double>(flags), static_cast<double>(mask));
    }
  }
  if (std::ferror(out.get()) || std::fclose(out.release()) != 0) {
    throw IoError(path + ": write failed");
  }
  target.Commit();
}

}  // namespace chutelab::piv
