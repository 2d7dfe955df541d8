// Another code's particles as a chutelab DEM run: LAMMPS and LIGGGHTS `dump custom` files
// (text, and binary as `dump ... custom` writes a `*.bin` file) read frame by frame, turned into
// the chute frame and averaged into a `dem_run` product through the same FieldAverager as our
// own runs, so `compare` and Python take a LIGGGHTS run as they take ours (docs/formats.md,
// "Dumps of other DEM codes").
//
//   DumpReader dump("run.dump");
//   DumpFrame frame;
//   while (dump.Next(&frame)) { ... frame.Column("x") ... }
//
//   DumpImportOptions options;
//   options.Read(config.Root().Child("import"));
//   ImportDumps(scene, {"run.dump"}, options, "liggghts.h5", progress, config.EffectiveYaml());
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"
#include "chutelab/dem/scene.h"

namespace chutelab::dem {

// One dump frame: the atoms of one time step as rows of the named columns.
struct DumpFrame {
  std::int64_t step = 0;
  double time_s = -1;                // from `ITEM: TIME` or a binary header's time; -1 if none
  std::string units;                 // from `ITEM: UNITS` or a binary header; "" if none
  std::vector<std::string> columns;  // the ATOMS header's names
  std::vector<double> values;        // [atom][column]
  std::size_t atoms() const { return columns.empty() ? 0 : values.size() / columns.size(); }
  // The index of `name` in columns, or -1.
  int Column(const std::string& name) const;
};

// Frames of one dump file, text or binary (detected from the first bytes). The binary layouts:
// LAMMPS's since 2021 (a "DUMPCUSTOM" magic, with the column names) and the older one that
// LIGGGHTS 3.8 writes (no names: give them as `binary_columns`). Every count and size is
// checked against what is left of the file before it is used; a damaged or truncated file is
// an InputError naming the file, the frame and the problem.
class DumpReader {
 public:
  explicit DumpReader(std::string path, std::vector<std::string> binary_columns = {});
  ~DumpReader();
  DumpReader(const DumpReader&) = delete;
  DumpReader& operator=(const DumpReader&) = delete;

  // The next frame into *frame; false at the end of the file.
  bool Next(DumpFrame* frame);
  bool binary() const { return binary_; }
  const std::string& path() const { return path_; }

 private:
  bool NextText(DumpFrame* frame);
  bool NextBinary(DumpFrame* frame);
  [[noreturn]] void Fail(const std::string& problem) const;

  std::string path_;
  std::vector<std::string> binary_columns_;
  std::FILE* file_ = nullptr;
  bool binary_ = false;
  std::int64_t size_ = 0;  // bytes
  int frames_read_ = 0;
  int line_ = 0;  // text: lines read so far
};

// The dump's spin: relative to the chute (LAMMPS and LIGGGHTS in the rotating frame integrate
// it so) or inertial (as chutelab stores it).
enum class SpinFrame { kRelative, kInertial };
inline constexpr EnumNames<SpinFrame, 2> kSpinFrameNames{
    {{"relative", SpinFrame::kRelative}, {"inertial", SpinFrame::kInertial}}};

// The `import:` section: how the dump's frame maps to the chute frame, and which frames count.
struct DumpImportOptions {
  // Chute axis k is the dump axis axes[k], with a sign: {"-y", "x", "z"} for the LAMMPS frame of
  // ../shared/dem_bench (chute x = -y, chute y = x + R with offset (0, R, 0)).
  std::array<std::string, 3> axes = {"x", "y", "z"};
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // m, added after the axes
  SpinFrame spin = SpinFrame::kRelative;
  double dt = 0;            // s per time step; 0: the scene's dem.dt
  double average_from = 0;  // s: frames at or after this time are averaged
  double average_to = 0;    // s: and at or before this one (no later frame is read); 0: to the end
  std::vector<std::string> binary_columns;  // column names for binary dumps that carry none

  void Read(const ConfigNode& node);
  bool IsValid(std::string* why) const;  // `why` starts with the key ("import.axes = ...")
};

struct DumpImportSummary {
  std::int64_t files = 0, frames = 0, samples = 0;
  std::int64_t particles_last = 0;
  double first_time = 0, last_time = 0, average_from = 0, average_to = 0;
  std::vector<std::string> warnings;
  std::string BriefReport() const;
};

// Reads `dumps` in order (their time steps must increase; a repeated step, as a restarted run
// writes, is skipped), averages the frames in the window into `out_path` (a dem_run product:
// fields/, the snapshots at the scene's snapshot interval and the last one, provenance with
// `config_yaml`). InputError for a missing column, a frame whose particles lie outside the
// chute (wrong axes or offset), radii or masses that disagree with the scene (units), time
// steps that go back, or no frame in the window.
DumpImportSummary ImportDumps(const SceneOptions& scene, const std::vector<std::string>& dumps,
                              const DumpImportOptions& options, const std::string& out_path,
                              const ProgressCallback& progress = {},
                              const std::string& config_yaml = "");

}  // namespace chutelab::dem
