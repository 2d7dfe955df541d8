// `dem import`: LAMMPS/LIGGGHTS dump custom files (text and both binary layouts) into dem_run
// products, against the same particles averaged directly; the frame conversion; and the clear
// errors for a missing column, a wrong frame, other units, steps that go back and damaged files.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/dem/dump_import.h"
#include "chutelab/dem/field_average.h"
#include "chutelab/dem/run_file.h"
#include "chutelab/dem/scene.h"
#include "require.h"

namespace chutelab::dem {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("chutelab_dump_" + name)).string();
}

const char* kScene = R"(
dem:
  rpm: 8
  chute: {z_start: -0.05, z_outlet: 0.1}
  run: {snapshot_interval: 0.01}
  fields: {nx: 14, ny: 10, nz: 15}
)";

SceneOptions Scene(std::string* effective_yaml = nullptr) {
  Config config = Config::FromString(kScene, "scene.yaml");
  SceneOptions scene = SceneOptions::FromConfig(config.Root().Child("dem"));
  if (effective_yaml) *effective_yaml = config.EffectiveYaml();
  scene.Derive();
  return scene;
}

// A bed of particles in the chute frame at frame k: a few layers over the bottom, sliding
// down at a speed that changes with k; spins, radius and mass as the scene's.
ParticleArrays Bed(const SceneOptions& s, int k) {
  ParticleArrays p;
  const double d = s.particle_diameter, R = s.chute.radius;
  const double m = s.particle_density * std::numbers::pi / 6 * d * d * d;
  std::int64_t id = 1;
  for (double z = s.chute.z_start + d; z < s.chute.z_outlet - d; z += 1.1 * d) {
    for (double x = -0.02; x <= 0.02; x += 1.1 * d) {
      for (int layer = 0; layer < 3; ++layer) {
        const double y = R - std::sqrt((R - d / 2) * (R - d / 2) - x * x) + layer * 1.05 * d;
        p.x.push_back(x + 1e-4 * std::sin(id + k));
        p.y.push_back(y);
        p.z.push_back(z);
        p.vx.push_back(0.01 * x / 0.02);
        p.vy.push_back(0.001 * k);
        p.vz.push_back(0.5 + 0.1 * layer + 0.01 * k);
        p.wx.push_back(1.0 * id);
        p.wy.push_back(-2.0);
        p.wz.push_back(3.0 + k);
        p.radius.push_back(d / 2);
        p.mass.push_back(m);
        p.id.push_back(id++);
      }
    }
  }
  return p;
}

// The dump axes of a particle state: dump = axes^T (chute - offset) for axes [-y, x, z] and
// offset (0, R, 0), i.e. the LAMMPS frame of ../shared/dem_bench.
struct Rows {
  std::vector<std::string> columns{"id", "type", "radius", "mass",   "x",      "y",     "z",
                                   "vx", "vy",   "vz",     "omegax", "omegay", "omegaz"};
  std::vector<double> values;
};
Rows DumpRows(const ParticleArrays& p, bool lammps_frame, double R, double spin_offset_z = 0) {
  Rows rows;
  for (std::size_t i = p.size(); i-- > 0;) {  // reversed: the reader sorts by id
    double x = p.x[i], y = p.y[i], z = p.z[i], vx = p.vx[i], vy = p.vy[i], vz = p.vz[i];
    double wx = p.wx[i], wy = p.wy[i], wz = p.wz[i] - spin_offset_z;
    if (lammps_frame) {
      // chute x = -y_l, chute y = x_l + R  =>  x_l = y - R, y_l = -x.
      const double lx = y - R, ly = -x, lvx = vy, lvy = -vx, lwx = wy, lwy = -wx;
      x = lx, y = ly, vx = lvx, vy = lvy, wx = lwx, wy = lwy;
    }
    const double row[] = {
        static_cast<double>(p.id[i]), 1, p.radius[i], p.mass[i], x, y, z, vx, vy, vz, wx, wy, wz};
    rows.values.insert(rows.values.end(), std::begin(row), std::end(row));
  }
  return rows;
}

void WriteText(std::ofstream& out, std::int64_t step, const Rows& rows) {
  const std::size_t ncol = rows.columns.size(), n = rows.values.size() / ncol;
  out << "ITEM: TIMESTEP\n" << step << "\nITEM: NUMBER OF ATOMS\n" << n << "\n";
  out << "ITEM: BOX BOUNDS ff ff ff\n-0.1 0.1\n-0.1 0.1\n-0.1 0.2\nITEM: ATOMS";
  for (const auto& c : rows.columns) out << " " << c;
  out << "\n";
  char buffer[40];
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t c = 0; c < ncol; ++c) {
      std::snprintf(buffer, sizeof buffer, "%.17g", rows.values[a * ncol + c]);
      out << (c ? " " : "") << buffer;
    }
    out << "\n";
  }
}

template <class T>
void Put(std::ofstream& out, T v) {
  out.write(reinterpret_cast<const char*>(&v), sizeof v);
}

// Binary dump custom: `named` the LAMMPS layout since 2021 (magic, column names), else the
// older one LIGGGHTS writes. Two chunks, as two ranks write them.
void WriteBinary(std::ofstream& out, std::int64_t step, const Rows& rows, bool named) {
  const int ncol = static_cast<int>(rows.columns.size());
  const std::int64_t n = static_cast<std::int64_t>(rows.values.size()) / ncol;
  if (named) {
    Put<std::int64_t>(out, -10);
    out.write("DUMPCUSTOM", 10);
    Put<std::int32_t>(out, 1);
    Put<std::int32_t>(out, 2);
  }
  Put<std::int64_t>(out, step);
  Put<std::int64_t>(out, n);
  Put<std::int32_t>(out, 0);
  for (int k = 0; k < 6; ++k) Put<std::int32_t>(out, 1);
  for (double b : {-0.1, 0.1, -0.1, 0.1, -0.1, 0.2}) Put(out, b);
  Put<std::int32_t>(out, ncol);
  if (named) {
    Put<std::int32_t>(out, 0);  // no unit style
    Put<char>(out, 0);          // no time
    std::string names;
    for (const auto& c : rows.columns) names += (names.empty() ? "" : " ") + c;
    Put<std::int32_t>(out, static_cast<std::int32_t>(names.size()));
    out.write(names.data(), static_cast<std::streamsize>(names.size()));
  }
  Put<std::int32_t>(out, 2);
  const std::int64_t first = n / 3;
  for (auto [from, to] : {std::pair{std::int64_t{0}, first}, std::pair{first, n}}) {
    Put<std::int32_t>(out, static_cast<std::int32_t>((to - from) * ncol));
    out.write(reinterpret_cast<const char*>(rows.values.data() + from * ncol),
              static_cast<std::streamsize>((to - from) * ncol * sizeof(double)));
  }
}

constexpr int kFrames = 6;
constexpr std::int64_t kStepsPerFrame = 2000;  // 5 ms at the scene's dt of 2.5 us

enum class Kind { kText, kNamedBinary, kOldBinary };
std::string WriteDump(const std::string& name, Kind kind, bool lammps_frame,
                      double spin_offset_z = 0) {
  const SceneOptions s = Scene();
  const std::string path = TempPath(name);
  std::ofstream out(path, std::ios::binary);
  for (int k = 0; k < kFrames; ++k) {
    const Rows rows = DumpRows(Bed(s, k), lammps_frame, s.chute.radius, spin_offset_z);
    if (kind == Kind::kText) {
      WriteText(out, k * kStepsPerFrame, rows);
    } else {
      WriteBinary(out, k * kStepsPerFrame, rows, kind == Kind::kNamedBinary);
    }
  }
  return path;
}

DumpImportOptions Options(bool lammps_frame) {
  DumpImportOptions o;
  if (lammps_frame) {
    o.axes = {"-y", "x", "z"};
    o.offset = {0, 0.035, 0};
  }
  o.binary_columns = Rows().columns;
  return o;
}

// The fields of the bed's frames averaged directly, as RunScene would.
RunFields Direct(int first_frame) {
  const SceneOptions s = Scene();
  FieldAverager average(s);
  for (int k = first_frame; k < kFrames; ++k) average.Add(Bed(s, k));
  const double dt = s.engine.dt;
  return average.Fields(first_frame * kStepsPerFrame * dt, (kFrames - 1) * kStepsPerFrame * dt);
}

void ExpectSameFields(const RunFields& a, const RunFields& b) {
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_EQ(a.solid_fraction, b.solid_fraction);
  EXPECT_EQ(a.velocity_z, b.velocity_z);
  EXPECT_EQ(a.surface_velocity_z, b.surface_velocity_z);
  EXPECT_EQ(a.surface_velocity_x, b.surface_velocity_x);
  EXPECT_EQ(a.surface_velocity_z_std, b.surface_velocity_z_std);
  EXPECT_EQ(a.bed_height, b.bed_height);
  EXPECT_EQ(a.bed_height_valid, b.bed_height_valid);
  EXPECT_DOUBLE_EQ(a.average_from, b.average_from);
  EXPECT_DOUBLE_EQ(a.average_to, b.average_to);
}

RunFields Import(const std::string& dump, const DumpImportOptions& o, const std::string& out,
                 DumpImportSummary* summary = nullptr) {
  std::string yaml;
  const SceneOptions scene = Scene(&yaml);
  const DumpImportSummary s = ImportDumps(scene, {dump}, o, out, {}, yaml);
  if (summary) *summary = s;
  return ReadRunFields(H5File::OpenReadOnly(out));
}

TEST(DemImport, TextAndBothBinaryLayoutsGiveTheDirectAverageBitForBit) {
  const RunFields direct = Direct(0);
  ASSERT_GT(direct.samples, 0);
  for (auto [kind, name] : {std::pair{Kind::kText, "text"}, std::pair{Kind::kNamedBinary, "named"},
                            std::pair{Kind::kOldBinary, "old"}}) {
    SCOPED_TRACE(name);
    const std::string dump = WriteDump(std::string(name) + ".dump", kind, false);
    const std::string out = TempPath(std::string(name) + ".h5");
    DumpImportSummary summary;
    ExpectSameFields(Import(dump, Options(false), out, &summary), direct);
    EXPECT_EQ(summary.frames, kFrames);
    EXPECT_EQ(summary.samples, kFrames);
    EXPECT_TRUE(summary.warnings.empty());
    // The product is one compare reads: kind, rate and axis from the config, snapshots.
    const H5File file = H5File::OpenReadOnly(out);
    EXPECT_EQ(file.GetStringAttribute("/", "kind"), "dem_run");
    const RunInfo info = ReadRunInfo(file);
    EXPECT_TRUE(info.scene_known);
    EXPECT_DOUBLE_EQ(info.rpm, 8);
    // Snapshots every 10 ms (frames 0, 2, 4) and the last (frame 5).
    ASSERT_EQ(info.snapshots.size(), 4u);
    const Snapshot last = ReadSnapshot(file, info.snapshots.back().name);
    const ParticleArrays bed = Bed(Scene(), kFrames - 1);
    ASSERT_EQ(last.size(), bed.size());
    EXPECT_EQ(last.id, bed.id);
    EXPECT_EQ(last.position[3 * 7 + 1], bed.y[7]);
    // Spin relative to the chute in the dump: the frame's rotation is added.
    EXPECT_DOUBLE_EQ(last.omega[3 * 7 + 2], bed.wz[7] + Scene().engine.frame_omega.z());
    std::filesystem::remove(dump);
    std::filesystem::remove(out);
  }
}

TEST(DemImport, LammpsFrameAxesAndTheAveragingWindow) {
  const std::string dump = WriteDump("lammps_frame.bin", Kind::kNamedBinary, true);
  const std::string out = TempPath("lammps_frame.h5");
  DumpImportOptions o = Options(true);
  const double dt = Scene().engine.dt;
  o.average_from = 2 * kStepsPerFrame * dt;
  const RunFields f = Import(dump, o, out);
  // The axes turn the dump exactly (signs and a permutation); the offset adds R, which rounds:
  // compare within 1e-15 m where the direct average is exact.
  const RunFields direct = Direct(2);
  EXPECT_EQ(f.samples, direct.samples);
  ASSERT_EQ(f.surface_velocity_z.size(), direct.surface_velocity_z.size());
  double worst = 0;
  for (std::size_t k = 0; k < f.bed_height.size(); ++k) {
    worst = std::max(worst, std::abs(f.bed_height[k] - direct.bed_height[k]));
    EXPECT_NEAR(f.surface_velocity_x[k], direct.surface_velocity_x[k], 1e-12);
  }
  EXPECT_LE(worst, 1e-12);
  EXPECT_DOUBLE_EQ(f.average_from, o.average_from);
  // A window that ends early reads no later frame: a partial last frame is never parsed.
  std::ifstream in(dump, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  std::ofstream(dump, std::ios::binary) << bytes.substr(0, bytes.size() - 100);
  o.average_to = 3 * kStepsPerFrame * dt;
  EXPECT_EQ(Import(dump, o, out).samples, 2);
  o.average_to = 0;
  EXPECT_THROW(Import(dump, o, out), InputError);
  // The same dump read without its axes: the particles lie outside the chute.
  try {
    Import(dump, Options(false), out);
    ADD_FAILURE() << "a dump in another frame was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("outside the chute"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("import.axes"), std::string::npos) << e.what();
  }
  std::filesystem::remove(dump);
  std::filesystem::remove(out);
}

// Writes `text` as a dump and expects an InputError containing `expected`.
void ExpectRefused(const std::string& text, const std::string& expected,
                   const DumpImportOptions& o = DumpImportOptions()) {
  const std::string path = TempPath("refused.dump");
  std::ofstream(path, std::ios::binary) << text;
  try {
    ImportDumps(Scene(), {path}, o, TempPath("refused.h5"), {}, kScene);
    ADD_FAILURE() << "accepted; expected: " << expected;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(TempPath("refused.h5")));
  std::filesystem::remove(path);
}

std::string TextFrame(std::int64_t step, const std::string& columns, const std::string& row) {
  return "ITEM: TIMESTEP\n" + std::to_string(step) +
         "\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\nITEM: ATOMS " +
         columns + "\n" + row + "\n";
}

TEST(DemImport, MissingColumnsOtherUnitsAndStepsThatGoBackAreRefused) {
  const std::string good_row = "1 0.0015 0 0.002 0.01 0 0 1";
  const std::string cols = "id radius x y z vx vy vz";
  ExpectRefused(TextFrame(0, "id radius x y z vx vy", "1 0.0015 0 0.002 0.01 0 0"),
                "lacks the column(s) vz");
  ExpectRefused(TextFrame(0, "id x y z vx vy vz", "1 0 0.002 0.01 0 0 1"),
                "lacks the column(s) radius or diameter");
  ExpectRefused(TextFrame(0, cols, "1 1.5 0 2 10 0 0 1000"), "is the dump in SI units");
  ExpectRefused(TextFrame(0, cols + " mass", good_row + " 3.6e-2"), "mixed units");
  ExpectRefused(TextFrame(100, cols, good_row) + TextFrame(50, cols, good_row),
                "the time steps go back");
  ExpectRefused("ITEM: UNITS\nreal\n" + TextFrame(0, cols, good_row), "units 'real'");
  ExpectRefused("ITEM: TIME\n1.0\n" + TextFrame(10, cols, good_row), "set import.dt");
  ExpectRefused(TextFrame(0, cols, "1 0.0015 0 0.002"), "atom row 1 has 4 values");
  ExpectRefused(TextFrame(0, cols, good_row).substr(0, 60), "the file ends");
  ExpectRefused(TextFrame(0, cols, good_row + " 7"), "more values");
  ExpectRefused(TextFrame(0, cols, "1 0.0015 nan 0.002 0.01 0 0 1"), "not finite");
  ExpectRefused("", "the dump is empty");
  DumpImportOptions late;
  late.average_from = 1;
  ExpectRefused(TextFrame(0, cols, good_row), "no frame in the averaging window", late);
  // A restarted run repeats a step: skipped with a warning, not refused.
  const std::string path = TempPath("repeat.dump");
  std::ofstream(path) << TextFrame(0, cols, good_row) << TextFrame(0, cols, good_row)
                      << TextFrame(40, cols, good_row);
  const auto summary =
      ImportDumps(Scene(), {path}, DumpImportOptions(), TempPath("repeat.h5"), {}, kScene);
  EXPECT_EQ(summary.samples, 2);
  EXPECT_TRUE(std::any_of(summary.warnings.begin(), summary.warnings.end(),
                          [](const std::string& w) { return w.find("repeats") != w.npos; }));
  std::filesystem::remove(path);
  std::filesystem::remove(TempPath("repeat.h5"));
}

TEST(DemImport, AxesThatAreNoRotationAreRefused) {
  std::string why;
  DumpImportOptions o;
  o.axes = {"x", "x", "z"};
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("each of x, y and z must appear once"), std::string::npos) << why;
  o.axes = {"-x", "y", "z"};
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("mirror image"), std::string::npos) << why;
  o.axes = {"w", "y", "z"};
  EXPECT_FALSE(o.IsValid(&why));
  o.axes = {"-y", "x", "z"};
  EXPECT_TRUE(o.IsValid(&why)) << why;
}

// Every count and size of a binary header set to 0, -1, 2^31 - 1 and past the file, and the
// file cut at every few bytes: an InputError, never a crash or a huge allocation.
TEST(DemImport, DamagedAndTruncatedBinaryDumpsAreRefusedCleanly) {
  const std::string dump = WriteDump("damaged_src.bin", Kind::kNamedBinary, false);
  std::ifstream in(dump, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  // Offsets in the named layout: the magic's length (0), natoms (34, int64), the box kind (42),
  // size_one (118), the unit style's length (122), the column names' length (127), then the
  // number of chunks and the first chunk's length after the names.
  const std::size_t name_length_at = 127;
  std::int32_t name_length = 0;
  std::memcpy(&name_length, bytes.data() + name_length_at, 4);
  ASSERT_EQ(name_length, 55);  // "id type radius mass x y z vx vy vz omegax omegay omegaz"
  const std::size_t nchunk_at = name_length_at + 4 + static_cast<std::size_t>(name_length);
  struct Field {
    std::size_t at;
    int size;
  };
  const Field fields[] = {{0, 8},         {34, 8},           {42, 4},
                          {118, 4},       {122, 4},          {name_length_at, 4},
                          {nchunk_at, 4}, {nchunk_at + 4, 4}};
  const std::string path = TempPath("damaged.bin");
  int refused = 0;
  for (const Field& f : fields) {
    for (std::int64_t value : {std::int64_t{0}, std::int64_t{-1}, std::int64_t{2147483647},
                               static_cast<std::int64_t>(bytes.size())}) {
      std::string damaged = bytes;
      std::memcpy(damaged.data() + f.at, &value, static_cast<std::size_t>(f.size));
      std::ofstream(path, std::ios::binary) << damaged;
      try {
        ImportDumps(Scene(), {path}, DumpImportOptions(), TempPath("damaged.h5"), {}, kScene);
      } catch (const InputError& e) {
        ++refused;
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      }
    }
  }
  // Of the 32, two leave the file as it was (the box kind and the unit style's length are 0).
  EXPECT_GE(refused, 30);
  for (std::size_t cut = 1; cut < 400; cut += 7) {
    std::ofstream(path, std::ios::binary) << bytes.substr(0, cut);
    EXPECT_THROW(
        ImportDumps(Scene(), {path}, DumpImportOptions(), TempPath("damaged.h5"), {}, kScene),
        InputError)
        << "cut at " << cut;
  }
  std::filesystem::remove(path);
  std::filesystem::remove(dump);
  std::filesystem::remove(TempPath("damaged.h5"));
}

// LAMMPS itself (Debian's lmp) dumps ../shared/dem_bench's initial state: its binary dump,
// read through the bench scene's axes, is the data file's state bit for bit (as ReadLammpsData
// and ChuteFromLammps read it), and so are the fields; its text dump (6 digits) within 1e-5.
TEST(DemImport, LammpsDumpsOfTheBenchSliceAreItsDataFile) {
  const std::string gz = std::string(CHUTELAB_SHARED_DIR) + "/dem_bench/chute_init.data.gz";
  CHUTELAB_REQUIRE(std::filesystem::exists(gz), gz);
  CHUTELAB_REQUIRE(std::system("command -v lmp > /dev/null 2>&1") == 0,
                   "lmp (Debian package lammps)");
  const std::string dir = TempPath("lammps/");
  std::filesystem::create_directories(dir);
  ASSERT_EQ(std::system(("gzip -dc '" + gz + "' > '" + dir + "chute_init.data'").c_str()), 0);
  std::ofstream(dir + "in.dump")
      << "units si\natom_style sphere\natom_modify map array\nboundary f f p\n"
         "read_data chute_init.data\n"
         "write_dump all custom lammps.bin id type diameter mass x y z vx vy vz omegax omegay "
         "omegaz\n"
         "write_dump all custom lammps.dump id type diameter mass x y z vx vy vz omegax omegay "
         "omegaz modify sort id\n";
  ASSERT_EQ(std::system(("cd '" + dir + "' && lmp -in in.dump -log none -screen none").c_str()), 0);
  Config config =
      Config::Load(std::string(CHUTELAB_SOURCE_DIR) + "/bench/dem/dem_bench_scene.yaml");
  SceneOptions scene = SceneOptions::FromConfig(config.Root().Child("dem"));
  DumpImportOptions options;
  options.Read(config.Root().Child("import"));
  const std::string yaml = config.EffectiveYaml();
  scene.Derive();

  // The data file's state in the chute frame, in id order, averaged directly.
  std::vector<ParticleState> data;
  const double length = scene.chute.z_outlet - scene.chute.z_start;  // the periodic box
  for (const auto& p : ReadLammpsData(dir + "chute_init.data")) {
    data.push_back(ChuteFromLammps(p, scene.chute.radius));
    // LAMMPS puts what lies beyond the periodic box back into it when it reads the file.
    double& z = data.back().position.z();
    if (z >= length) z -= length;
    if (z < 0) z += length;
  }
  ASSERT_EQ(data.size(), 14060u);
  std::sort(data.begin(), data.end(),
            [](const ParticleState& a, const ParticleState& b) { return a.id < b.id; });
  ParticleArrays state;
  const double d = scene.particle_diameter;
  for (const auto& p : data) {
    state.x.push_back(p.position.x()), state.y.push_back(p.position.y());
    state.z.push_back(p.position.z());
    state.vx.push_back(p.velocity.x()), state.vy.push_back(p.velocity.y());
    state.vz.push_back(p.velocity.z());
    state.radius.push_back(p.radius);
    state.mass.push_back(p.density * std::numbers::pi / 6 * d * d * d);
    state.id.push_back(p.id);
  }
  FieldAverager average(scene);
  average.Add(state);
  const RunFields direct = average.Fields(0, 0);

  for (const char* name : {"lammps.bin", "lammps.dump"}) {
    SCOPED_TRACE(name);
    const bool binary = std::string(name).ends_with(".bin");
    const std::string out = dir + name + ".h5";
    ImportDumps(scene, {dir + name}, options, out, {}, yaml);
    const H5File file = H5File::OpenReadOnly(out);
    const Snapshot snap = ReadSnapshot(file, ReadRunInfo(file).snapshots.back().name);
    ASSERT_EQ(snap.size(), data.size());
    double worst = 0;
    for (std::size_t i = 0; i < data.size(); ++i) {
      ASSERT_EQ(snap.id[i], data[i].id);
      for (int k = 0; k < 3; ++k) {
        worst = std::max({worst, std::abs(snap.position[3 * i + k] - data[i].position[k]),
                          std::abs(snap.velocity[3 * i + k] - data[i].velocity[k])});
      }
    }
    if (binary) {
      EXPECT_EQ(worst, 0.0);
      const RunFields f = ReadRunFields(file);
      EXPECT_EQ(f.solid_fraction, direct.solid_fraction);
      EXPECT_EQ(f.surface_velocity_z, direct.surface_velocity_z);
      EXPECT_EQ(f.bed_height, direct.bed_height);
    } else {
      EXPECT_LE(worst, 1e-5);  // 6 significant digits of values up to 2 m/s
    }
  }
  // Read in LAMMPS's own frame (no axes), the bed lies on a side of the chute: refused.
  try {
    ImportDumps(scene, {dir + "lammps.bin"}, DumpImportOptions(), dir + "bad.h5", {}, yaml);
    ADD_FAILURE() << "the dump in LAMMPS's frame was accepted as the chute frame";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("import.axes"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(DemImport, OldBinaryLayoutNeedsItsColumnNames) {
  const std::string dump = WriteDump("old_nonames.bin", Kind::kOldBinary, false);
  try {
    ImportDumps(Scene(), {dump}, DumpImportOptions(), TempPath("old.h5"), {}, kScene);
    ADD_FAILURE() << "an old binary dump without names was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("import.binary_columns"), std::string::npos) << e.what();
  }
  std::filesystem::remove(dump);
}

}  // namespace
}  // namespace chutelab::dem
