// chutelab compare: the report folder on success, exit status 2 and one line naming the file
// for bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "require.h"
#include "test_products.h"

namespace chutelab::compare {
namespace {

namespace fs = std::filesystem;

#ifdef CHUTELAB_EXE
int RunCli(const std::string& args, const fs::path& log) {
  const std::string command =
      std::string(CHUTELAB_EXE) + " compare " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string Slurp(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
#endif

TEST(CompareCli, WritesTheReportFolderAndRejectsMissingInputs) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = fs::temp_directory_path() / "chutelab_compare_cli";
  fs::remove_all(dir);
  testing::WriteRate((dir / "products").string(), 0);
  std::ofstream(dir / "validation.yaml") << R"(
compare:
  runs:
    - {rpm: 0, piv: piv_0.h5, piv_geometry: geometry_0.yaml, bed: bed_0.h5, dem: dem_0.h5}
  stations: [0.0525, 0.1025]
  experiment: {axis_z: -0.035}
)";
  const std::string config = (dir / "validation.yaml").string();
  EXPECT_EQ(RunCli("--config " + config + " --inputs " + (dir / "products").string() +
                       " --no-figures --out " + (dir / "report").string(),
                   dir / "ok.log"),
            0)
      << Slurp(dir / "ok.log");
  EXPECT_TRUE(fs::exists(dir / "report/report.html"));
  EXPECT_TRUE(fs::exists(dir / "report/summary.json"));
  EXPECT_TRUE(fs::exists(dir / "report/validation.config.yaml"));
  EXPECT_NE(Slurp(dir / "ok.log").find("verdict pass"), std::string::npos) << Slurp(dir / "ok.log");

  // Relative paths resolve against the config's folder by default: nothing there.
  EXPECT_EQ(RunCli("--config " + config + " --no-figures --out " + (dir / "r2").string(),
                   dir / "missing.log"),
            2);
  const std::string log = Slurp(dir / "missing.log");
  EXPECT_NE(log.find("missing inputs: " + (dir / "piv_0.h5").string()), std::string::npos) << log;
  // An unknown key is refused with a suggestion.
  std::ofstream(dir / "typo.yaml") << "compare:\n  runs: [{rpm: 0}]\n  stationz: [0]\n";
  EXPECT_EQ(RunCli("--config " + (dir / "typo.yaml").string() + " --out " + (dir / "r3").string(),
                   dir / "typo.log"),
            2);
  EXPECT_NE(Slurp(dir / "typo.log").find("stationz"), std::string::npos) << Slurp(dir / "typo.log");
#endif
}

}  // namespace
}  // namespace chutelab::compare
