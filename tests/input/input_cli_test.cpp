// Issue 16, input side: the probes of rows 5-9, 12, 14 and 15 run on the built `chutelab`. Bad
// input is exit 2 with one stderr line naming the file or key, never a crash, a silent NaN or a
// verdict computed from NaN.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "../compare/test_products.h"
#include "chutelab/core/hdf5.h"
#include "require.h"

namespace chutelab {
namespace {

namespace fs = std::filesystem;

const std::string kSamples = CHUTELAB_SOURCE_DIR "/data_samples";
const std::string kSeeds = CHUTELAB_SOURCE_DIR "/tests/fuzz/seeds";

// Sets element `index` of dataset `name` to NaN in place (same shape and type).
void PoisonElement(const std::string& path, const char* name, std::size_t index) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  const hid_t dataset = H5Dopen2(file, name, H5P_DEFAULT);
  const hid_t space = H5Dget_space(dataset);
  std::vector<double> values(static_cast<std::size_t>(H5Sget_simple_extent_npoints(space)));
  H5Dread(dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  values.at(index) = std::nan("");
  H5Dwrite(dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Sclose(space);
  H5Dclose(dataset);
  H5Fclose(file);
}

std::string Slurp(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A path in single quotes for the shell.
std::string Q(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

struct CliRun {
  int status = -1;  // exit status; 128 + signal when killed by one
  std::string err;
  int ErrLines() const {
    int n = 0;
    for (char c : err) n += c == '\n';
    return n;
  }
};

class InputCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("chutelab_input_cli_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  CliRun Chutelab(const std::string& args) const {
    const std::string command = std::string(CHUTELAB_EXE) + " -q " + args + " > " +
                                Q(Path("stdout.txt")) + " 2> " + Q(Path("stderr.txt"));
    const int raw = std::system(command.c_str());
    CliRun run;
    run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
    run.err = Slurp(Path("stderr.txt"));
    return run;
  }
  // Exit 2 and one stderr line holding every `parts`.
  void ExpectRefused(const std::string& args, std::initializer_list<std::string> parts) const {
    const CliRun run = Chutelab(args);
    EXPECT_EQ(run.status, 2) << args << "\n" << run.err;
    EXPECT_EQ(run.ErrLines(), 1) << args << "\n" << run.err;
    for (const auto& part : parts) {
      EXPECT_NE(run.err.find(part), std::string::npos) << args << "\nwanted: " << part << "\n"
                                                       << run.err;
    }
  }
  std::string Pair() const {
    return Q(kSamples + "/piv/frame_00000.png") + " " + Q(kSamples + "/piv/frame_00001.png");
  }
  // The pinhole seed camera with `key: value` replaced.
  std::string Camera(const std::string& name, const std::string& key,
                     const std::string& value) const {
    std::string text = Slurp(kSeeds + "/camera/pinhole.yaml");
    const std::size_t at = text.find("  " + key + ":");
    EXPECT_NE(at, std::string::npos) << key;
    text.replace(at, text.find('\n', at) - at, "  " + key + ": " + value);
    std::ofstream(Path(name)) << text;
    return Path(name);
  }
  fs::path dir_;
};

// Row 5: a pattern is never a printf format.
TEST_F(InputCli, PercentSAndPercentNInPatternsAreNamesNotFormats) {
  ExpectRefused("piv --sequence " + Q(kSamples + "/piv/frame_%s.png") + " --out " + Q(Path("x.h5")),
                {"frame_%s.png: no file matches"});
  const std::string cam = Q(kSeeds + "/camera/pinhole.yaml");
  ExpectRefused("ptv --camera " + cam + " --camera " + cam + " --camera " + cam + " --frames " +
                    Q(Path("%n%n%n%s.png")) + " --frames " + Q(Path("b/%05d.png")) + " --frames " +
                    Q(Path("c/%05d.png")) + " --out " + Q(Path("t.h5")),
                {"no file matches"});
  // A folder named s%sx: its frames are found and measured.
  fs::create_directories(dir_ / "s%sx");
  fs::copy_file(kSamples + "/piv/frame_00000.png", dir_ / "s%sx/frame_00000.png");
  fs::copy_file(kSamples + "/piv/frame_00001.png", dir_ / "s%sx/frame_00001.png");
  const CliRun run = Chutelab("piv --sequence " + Q(Path("s%sx/frame_%05d.png")) + " --out " +
                              Q(Path("folder.h5")));
  EXPECT_EQ(run.status, 0) << run.err;
  EXPECT_TRUE(fs::exists(Path("folder.h5")));
}

// Row 6: --threads is bounded with a message.
TEST_F(InputCli, ThreadCountIsBounded) {
  ExpectRefused("piv " + Pair() + " --out " + Q(Path("x.h5")) + " --threads 100000",
                {"--threads 100000: must be in [0, "});
  EXPECT_FALSE(fs::exists(Path("x.h5")));
}

// Row 7: non-finite or absurd camera files.
TEST_F(InputCli, NonFiniteCameraFilesAreRefusedNamingKeyAndFile) {
  std::ofstream(Path("world.txt")) << "0 0 0\n0.01 0.01 0\n";
  struct Case {
    std::string key, value, wanted;
  };
  for (const Case& c : {Case{"fx", ".nan", "pinhole.fx must be a finite number"},
                        Case{"fx", ".inf", "pinhole.fx must be a finite number"},
                        Case{"fx", "0", "pinhole.fx must be in [0.001, 1000000000], got 0"},
                        Case{"fx", "-1000", "pinhole.fx must be in"},
                        Case{"k1", ".nan", "pinhole.k1 must be a finite number"},
                        Case{"translation_camera_from_world", "[0, .inf, 0.5]",
                             "pinhole.translation_camera_from_world must be a list of finite"}}) {
    const std::string camera = Camera("cam_" + c.key + ".yaml", c.key, c.value);
    ExpectRefused("camera project --camera " + Q(camera) + " --points " + Q(Path("world.txt")) +
                      " --out " + Q(Path("image.txt")),
                  {camera + ": " + c.wanted});
  }
}

// Row 8: non-finite or absurd settings, each named with its --set.
TEST_F(InputCli, NonFiniteOrAbsurdSettingsAreRefused) {
  ExpectRefused("piv " + Pair() + " --out " + Q(Path("x.h5")) +
                    " --set piv.dt_s=1e-320 --set piv.px_per_m=1000",
                {"--set 'piv.dt_s=1e-320': piv.dt_s must be in [1e-09, 1000]"});
  ExpectRefused("piv " + Pair() + " --out " + Q(Path("x.h5")) + " --set piv.dt_s=.nan",
                {"--set 'piv.dt_s=.nan': piv.dt_s must be a finite number"});
  const std::string scene = Q(kSamples + "/scenes/small.yaml");
  ExpectRefused(
      "dem --config " + scene + " --out " + Q(Path("d.h5")) + " --set dem.run.end_time=1e30",
      {"--set 'dem.run.end_time=1e30'", "dem.run.end_time must be in"});
  ExpectRefused("dem --config " + scene + " --out " + Q(Path("d.h5")) +
                    " --set dem.run.checkpoint_interval=.nan",
                {"--set 'dem.run.checkpoint_interval=.nan'", "must be a finite number"});
  const std::string cam = Q(kSeeds + "/camera/pinhole.yaml");
  ExpectRefused("ptv --camera " + cam + " --camera " + cam + " --camera " + cam +
                    " --frames a/%05d.png --frames b/%05d.png --frames c/%05d.png --out " +
                    Q(Path("t.h5")) + " --set ptv.tracking.dt_s=.inf",
                {"--set 'ptv.tracking.dt_s=.inf': ptv.tracking.dt_s must be a finite number"});
  ExpectRefused("render piv --out " + Q(Path("r")) + " --set render_piv.flow.u_px=.nan",
                {"render_piv.flow.u_px must be a finite number"});
  std::string rig = Slurp(kSamples + "/rigs/piv_rig.yaml");
  rig.replace(rig.find("focal_px: 2200"), 14, "focal_px: .nan");
  std::ofstream(Path("rig.yaml")) << rig;
  ExpectRefused("render tracers --rig " + Q(Path("rig.yaml")) + " --out " + Q(Path("tr")),
                {Path("rig.yaml") + ": cameras[0].focal_px must be a finite number"});
}

// Row 9: NaN reaching compare is exit 2 (also with --check), never a verdict.
TEST_F(InputCli, NanInProductsNeverReachesAVerdict) {
  const std::string products = Path("products");
  compare::testing::WriteRate(products, 16);
  const std::string config = Path("validation.yaml");
  std::ofstream(config) << "compare:\n  runs:\n    - {rpm: 16, piv: piv_16.h5, piv_geometry: "
                           "geometry_16.yaml, bed: bed_16.h5, dem: dem_16.h5}\n"
                           "  stations: [0.0525, 0.1025]\n  experiment: {axis_z: -0.035}\n";
  const std::string args = "compare --config " + Q(config) + " --inputs " + Q(products) +
                           " --no-figures --out " + Q(Path("report"));
  ASSERT_EQ(Chutelab(args).status, 0) << Chutelab(args).err;
  const double nan = std::nan("");
  // Each product edited in turn, then restored.
  auto poison = [&](const std::string& file, auto&& edit, const std::string& wanted) {
    const std::string path = products + "/" + file;
    fs::copy_file(path, Path(file + ".good"), fs::copy_options::overwrite_existing);
    edit(path);
    ExpectRefused(args, {path, wanted});
    ExpectRefused(args + " --check", {path, wanted});
    fs::copy_file(Path(file + ".good"), path, fs::copy_options::overwrite_existing);
  };
  auto attribute = [&](const char* name) {
    return [name, nan](const std::string& path) {
      H5File h5 = H5File::OpenReadWrite(path);
      h5.SetAttribute("/", name, nan);
    };
  };
  poison("piv_16.h5", attribute("px_per_m"), "attribute px_per_m = nan is not a finite number");
  poison("piv_16.h5", attribute("dt"), "attribute dt = nan is not a finite number");
  poison(
      "piv_16.h5", [&](const std::string& path) { PoisonElement(path, "mean/u", 5); },
      "dataset mean/u holds nan at element 5 (a valid node)");
  poison(
      "dem_16.h5",
      [&](const std::string& path) { PoisonElement(path, "fields/surface_velocity_z", 3); },
      "dataset fields/surface_velocity_z holds nan at element 3");
  std::ofstream(Path("nan_station.yaml"))
      << "compare:\n  runs:\n    - {rpm: 16, piv: piv_16.h5, piv_geometry: geometry_16.yaml, "
         "bed: bed_16.h5, dem: dem_16.h5}\n  stations: [.nan]\n";
  ExpectRefused("compare --config " + Q(Path("nan_station.yaml")) + " --inputs " + Q(products) +
                    " --no-figures --out " + Q(Path("r2")) + " --check",
                {"compare.stations must be a list of finite numbers"});
}

// Row 12: sizes checked before allocation: exit 2 naming the problem, not bad_alloc.
TEST_F(InputCli, HugeSizesAreUserErrorsBeforeAllocation) {
  ExpectRefused("render piv --out " + Q(Path("r")) + " --set render_piv.flow.u_px=1e30",
                {"the flow moves particles up to"});
  ExpectRefused("render piv --out " + Q(Path("r")) + " --set render_piv.image.width=2000000000",
                {"granular surface: a 2000000000x256 px image: "});
  ExpectRefused("dem --config " + Q(kSamples + "/scenes/small.yaml") + " --out " + Q(Path("d.h5")) +
                    " --set dem.fields.nx=1000 --set dem.fields.ny=1000 --set dem.fields.nz=1000",
                {"dem.fields: 1000 x 1000 x 1000 cells"});
}

// Row 14: the documented --set piv.passes[0].window=64 keeps the second pass.
TEST_F(InputCli, SettingTheFirstPassKeepsTheSecond) {
  const CliRun run =
      Chutelab("piv " + Pair() + " --out " + Q(Path("f.h5")) + " --set piv.passes[0].window=64");
  ASSERT_EQ(run.status, 0) << run.err;
  const YAML::Node effective = YAML::LoadFile(Path("f.h5.config.yaml"));
  const YAML::Node passes = effective["piv"]["passes"];
  ASSERT_EQ(passes.size(), 2u) << Slurp(Path("f.h5.config.yaml"));
  EXPECT_EQ(passes[0]["window"].as<int>(), 64);
  EXPECT_EQ(passes[1]["window"].as<int>(), 16);
}

// Row 15: truncated images, a 1x1 image, --set errors, duplicate keys.
TEST_F(InputCli, BadInputsGiveOneLineNamingTheCulprit) {
  for (const char* name : {"cut.png", "cut.tif"}) {
    const std::string whole = Path(std::string("whole_") + name);
    if (std::string(name) == "cut.png") {
      fs::copy_file(kSamples + "/piv/frame_00000.png", whole);
    } else {
      const CliRun render =
          Chutelab("render piv --out " + Q(Path("tiffs")) +
                   " --set render_piv.pairs=1 --set render_piv.image.bit_depth=16");
      ASSERT_EQ(render.status, 0) << render.err;
      cv::Mat image = cv::imread(Path("tiffs/frame_00000.png"), cv::IMREAD_UNCHANGED);
      ASSERT_TRUE(cv::imwrite(whole, image));
    }
    const std::string cut = Path(name);
    fs::copy_file(whole, cut);
    fs::resize_file(cut, fs::file_size(whole) / 2);
    ExpectRefused("piv " + Q(cut) + " " + Q(whole) + " --out " + Q(Path("x.h5")),
                  {"chutelab: error: " + cut + ": "});
  }
  cv::imwrite(Path("one.png"), cv::Mat(1, 1, CV_8UC1, cv::Scalar(5)));
  ExpectRefused(
      "piv " + Q(Path("one.png")) + " " + Q(Path("one.png")) + " --out " + Q(Path("x.h5")),
      {Path("one.png")});
  std::ofstream(Path("cfg.yaml")) << "piv:\n  dt_s: 0.001\n";
  const CliRun blamed = Chutelab("piv " + Pair() + " --out " + Q(Path("x.h5")) + " --config " +
                                 Q(Path("cfg.yaml")) + " --set piv.px_per_m=abc");
  EXPECT_EQ(blamed.status, 2);
  EXPECT_NE(blamed.err.find("--set 'piv.px_per_m=abc': piv.px_per_m must be a number"),
            std::string::npos)
      << blamed.err;
  EXPECT_EQ(blamed.err.find("cfg.yaml"), std::string::npos) << blamed.err;
  ExpectRefused("piv " + Pair() + " --out " + Q(Path("x.h5")) + " --config " + Q(Path("cfg.yaml")) +
                    " --set piv.dt=0.002",
                {"--set 'piv.dt=0.002': unknown key 'piv.dt'"});
  std::ofstream(Path("dup.yaml")) << "piv:\n  dt_s: 0.001\n  dt_s: 0.002\n";
  ExpectRefused("piv " + Pair() + " --out " + Q(Path("x.h5")) + " --config " + Q(Path("dup.yaml")),
                {Path("dup.yaml") + ":3: duplicate key 'piv.dt_s' (first given on line 2)"});
}

}  // namespace
}  // namespace chutelab

namespace chutelab {
namespace {

// Issue 32: a damaged camera recording (the real chart1.cine cut short, or with its image count
// past the file's end) is exit 2 with one line naming the file, from every command taking one.
TEST_F(InputCli, DamagedCameraRecordingsAreOneLineNamingTheFile) {
  const std::string cine = std::string(CHUTELAB_SHARED_DIR) + "/camera_files/chart1.cine";
  CHUTELAB_REQUIRE(fs::exists(cine), cine);
  std::string bytes = Slurp(cine);
  ASSERT_EQ(bytes.size(), 2775328u);
  std::ofstream(Path("cut.cine"), std::ios::binary) << bytes.substr(0, 100000);
  bytes[20] = bytes[21] = bytes[22] = static_cast<char>(0xff);  // ImageCount 2^24 - 1
  std::ofstream(Path("count.cine"), std::ios::binary) << bytes;
  for (const std::string name : {"cut.cine", "count.cine"}) {
    ExpectRefused("info " + Q(Path(name)), {Path(name)});
    ExpectRefused("piv --sequence " + Q(Path(name)) + " --out " + Q(Path("x.h5")), {Path(name)});
  }
}

}  // namespace
}  // namespace chutelab
