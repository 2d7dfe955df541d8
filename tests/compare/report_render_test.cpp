// The report: summary.json with every number, figures drawn by report_figures.py, and the HTML
// rendered by headless Chromium with every figure decoded.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chromium_probe.h"
#include "chutelab/compare/compare.h"
#include "chutelab/compare/report.h"
#include "require.h"
#include "test_products.h"

namespace chutelab::compare {
namespace {

namespace fs = std::filesystem;

std::string Script() {
  return std::string(CHUTELAB_SOURCE_DIR) + "/compare/scripts/report_figures.py";
}

bool HaveMatplotlib() {
  return std::system("/usr/bin/python3 -c 'import matplotlib, h5py' >/dev/null 2>&1") == 0;
}

// `script` empty: no figures (the report says so).
ReportFiles MakeReport(const std::string& name, const std::string& script) {
  const fs::path dir = fs::temp_directory_path() / ("chutelab_report_" + name);
  fs::remove_all(dir);
  const CompareResult r =
      Compare(testing::Options({testing::WriteRate((dir / "in").string(), 0),
                                testing::WriteRate((dir / "in").string(), 16)}));
  return WriteReport(r, (dir / "report").string(), {script, "/usr/bin/python3"});
}

TEST(Report, SummaryJsonHoldsEveryNumber) {
  const ReportFiles files = MakeReport("summary", "");
  const nlohmann::json j = nlohmann::json::parse(testing::SlurpFile(files.summary));
  EXPECT_EQ(j["verdict"], "pass");
  EXPECT_EQ(j["program"], "chutelab");
  ASSERT_EQ(j["rates"].size(), 2u);
  EXPECT_EQ(j["rates"][1]["rpm"], 16);
  EXPECT_EQ(j["rates"][1]["stations"].size(), 4u);
  EXPECT_EQ(j["rates"][1]["stations"][0]["streamwise"]["exp"].size(), 28u);
  EXPECT_EQ(j["rates"][1]["stations"][0]["spanwise"]["dem_se"].size(), 28u);
  EXPECT_TRUE(j["rates"][1]["stations"][3]["spanwise_metrics"].contains("nrms"));
  EXPECT_GE(j["rates"][0]["bed_height"]["coord_m"].size(), 40u);
  EXPECT_EQ(j["provenance"]["inputs"].size(), 8u);
  EXPECT_EQ(j["provenance"]["inputs"][0]["sha256"].get<std::string>().size(), 64u);
  EXPECT_EQ(j["qualitative"].size(), 3u);
  EXPECT_EQ(j["axis_check"]["status"], "pass");
  EXPECT_EQ(j["alignment"]["search_shift_m"].size(), j["alignment"]["search_mismatch"].size());
  EXPECT_TRUE(files.figures.empty());
  EXPECT_NE(testing::SlurpFile(files.html).find("Figures not drawn"), std::string::npos);
}

// The figures are drawn and embedded; headless Chromium opens the report and every image
// decodes to a non-empty picture.
TEST(Report, FiguresAreEmbeddedAndRenderInHeadlessChromium) {
  CHUTELAB_REQUIRE(HaveMatplotlib(), "python3-matplotlib or python3-h5py");
  const ReportFiles files = MakeReport("chromium", Script());
  EXPECT_EQ(files.figures.size(), 8u);
  std::string html = testing::SlurpFile(files.html);
  std::size_t images = 0;
  for (std::size_t at = html.find("src=\"data:image/png;base64,"); at != std::string::npos;
       at = html.find("src=\"data:image/png;base64,", at + 1)) {
    ++images;
  }
  EXPECT_EQ(images, 8u);
  EXPECT_EQ(html.find("src=\"fig"), std::string::npos);  // nothing outside the file

  CHUTELAB_REQUIRE(fs::exists(testing::kChromium), "/usr/bin/chromium (Debian package chromium)");
  std::string dom;
  EXPECT_EQ(testing::ImagesLoadedInChromium(files.html, &dom), "8/8");
  EXPECT_NE(dom.find("Verdict: pass"), std::string::npos);
}

}  // namespace
}  // namespace chutelab::compare
