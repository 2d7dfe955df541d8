// The report: summary.json with every number, figures drawn by report_figures.py, and the HTML
// rendered by headless Chromium with every figure decoded.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chutelab/compare/compare.h"
#include "chutelab/compare/report.h"
#include "require.h"
#include "test_products.h"

namespace chutelab::compare {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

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
  const nlohmann::json j = nlohmann::json::parse(Slurp(files.summary));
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
  EXPECT_NE(Slurp(files.html).find("Figures not drawn"), std::string::npos);
}

// The figures are drawn and embedded; headless Chromium opens the report and a script added to
// a copy records, after the load event, how many images there are and how many decoded to a
// non-empty picture.
TEST(Report, FiguresAreEmbeddedAndRenderInHeadlessChromium) {
  CHUTELAB_REQUIRE(HaveMatplotlib(), "python3-matplotlib or python3-h5py");
  const ReportFiles files = MakeReport("chromium", Script());
  EXPECT_EQ(files.figures.size(), 8u);
  std::string html = Slurp(files.html);
  std::size_t images = 0;
  for (std::size_t at = html.find("src=\"data:image/png;base64,"); at != std::string::npos;
       at = html.find("src=\"data:image/png;base64,", at + 1)) {
    ++images;
  }
  EXPECT_EQ(images, 8u);
  EXPECT_EQ(html.find("src=\"fig"), std::string::npos);  // nothing outside the file

  const char* chromium = "/usr/bin/chromium";
  CHUTELAB_REQUIRE(fs::exists(chromium), "/usr/bin/chromium (Debian package chromium)");
  const std::string probe =
      "<script>window.addEventListener('load', () => { const all = [...document.images]; "
      "const ok = all.filter(i => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0); "
      "document.body.setAttribute('data-render-check', all.length + '/' + ok.length); "
      "});</script>";
  const auto end = html.rfind("</body>");
  ASSERT_NE(end, std::string::npos);
  html.insert(end, probe);
  const fs::path folder = fs::path(files.html).parent_path();
  const fs::path check = folder / "render_check.html";
  std::ofstream(check) << html;
  const fs::path dom = folder / "dom.html";
  const std::string command =
      std::string(chromium) + " --headless --disable-gpu --no-sandbox --user-data-dir=" +
      (folder / "chromium_profile").string() + " --virtual-time-budget=10000 --dump-dom file://" +
      check.string() + " > " + dom.string() + " 2>/dev/null";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const std::string out = Slurp(dom.string());
  // The probe writes data-render-check="LOADED/TOTAL" into the DOM.
  const std::string key = "data-render-check=\"";
  const std::size_t at = out.find(key);
  ASSERT_NE(at, std::string::npos) << "no render result in the DOM (" << out.size() << " bytes)";
  const std::size_t close = out.find('"', at + key.size());
  ASSERT_NE(close, std::string::npos);
  EXPECT_EQ(out.substr(at + key.size(), close - at - key.size()), "8/8");
  EXPECT_NE(out.find("Verdict: pass"), std::string::npos);
}

}  // namespace
}  // namespace chutelab::compare
