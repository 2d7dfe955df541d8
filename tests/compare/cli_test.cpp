// chutelab compare: the report folder on success, exit status 2 and one line naming the file
// for bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chromium_probe.h"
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

// The paper's set: its report config, relative to which its products are found.
const std::string kPaperConfig =
    std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/paper/validation.yaml";

// One rate of testing::WriteRate's products.
const char kOneRateConfig[] = R"(
compare:
  runs:
    - {rpm: 0, piv: piv_0.h5, piv_geometry: geometry_0.yaml, bed: bed_0.h5, dem: dem_0.h5}
  stations: [0.0525, 0.1025]
  experiment: {axis_z: -0.035}
)";

fs::path FreshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
#endif

TEST(CompareCli, WritesTheReportFolderAndRejectsMissingInputs) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = fs::temp_directory_path() / "chutelab_compare_cli";
  fs::remove_all(dir);
  testing::WriteRate((dir / "products").string(), 0);
  std::ofstream(dir / "validation.yaml") << kOneRateConfig;
  const std::string config = (dir / "validation.yaml").string();
  EXPECT_EQ(RunCli("--config " + config + " --inputs " + (dir / "products").string() +
                       " --no-figures --out " + (dir / "report").string(),
                   dir / "ok.log"),
            0)
      << testing::SlurpFile(dir / "ok.log");
  EXPECT_TRUE(fs::exists(dir / "report/report.html"));
  EXPECT_TRUE(fs::exists(dir / "report/summary.json"));
  EXPECT_TRUE(fs::exists(dir / "report/validation.config.yaml"));
  EXPECT_NE(testing::SlurpFile(dir / "ok.log").find("verdict pass"), std::string::npos)
      << testing::SlurpFile(dir / "ok.log");

  // Relative paths resolve against the config's folder by default: nothing there.
  EXPECT_EQ(RunCli("--config " + config + " --no-figures --out " + (dir / "r2").string(),
                   dir / "missing.log"),
            2);
  const std::string log = testing::SlurpFile(dir / "missing.log");
  EXPECT_NE(log.find("missing inputs: " + (dir / "piv_0.h5").string()), std::string::npos) << log;
  // An unknown key is refused with a suggestion.
  std::ofstream(dir / "typo.yaml") << "compare:\n  runs: [{rpm: 0}]\n  stationz: [0]\n";
  EXPECT_EQ(RunCli("--config " + (dir / "typo.yaml").string() + " --out " + (dir / "r3").string(),
                   dir / "typo.log"),
            2);
  EXPECT_NE(testing::SlurpFile(dir / "typo.log").find("stationz"), std::string::npos)
      << testing::SlurpFile(dir / "typo.log");
#endif
}

// Issue 31, items 3 and 4: a config does not choose the program compare starts, and a report
// without figures embeds none, whatever PNGs its folder already holds.
TEST(CompareCli, NeitherTheConfigNorTheOldFolderChoosesWhatTheReportRunsOrShows) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_compare_planted");
  testing::WriteRate((dir / "products").string(), 0);
  std::ofstream(dir / "python.yaml") << kOneRateConfig << "  report: {python: /bin/touch}\n";
  EXPECT_EQ(RunCli("--config " + (dir / "python.yaml").string() + " --inputs " +
                       (dir / "products").string() + " --out " + (dir / "r1").string(),
                   dir / "python.log"),
            2);
  const std::string log = testing::SlurpFile(dir / "python.log");
  EXPECT_NE(log.find("compare.report.python"), std::string::npos) << log;
  EXPECT_NE(log.find("--python"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(dir / "r1/summary.json"));

  std::ofstream(dir / "plain.yaml") << kOneRateConfig;
  fs::create_directories(dir / "r2/figures");
  std::ofstream(dir / "r2/figures/fig3.png") << "planted";
  ASSERT_EQ(RunCli("--config " + (dir / "plain.yaml").string() + " --inputs " +
                       (dir / "products").string() + " --no-figures --out " + (dir / "r2").string(),
                   dir / "plain.log"),
            0)
      << testing::SlurpFile(dir / "plain.log");
  const std::string html = testing::SlurpFile(dir / "r2/report.html");
  EXPECT_EQ(html.find("fig3.png"), std::string::npos);
  EXPECT_NE(html.find("Figures not drawn"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "r2/figures/fig3.png"));
#endif
}

// Issue 31 row 6: a report whose HTML cannot be written (a file-size limit between the sizes
// of summary.json and of the HTML with its figures) leaves the old report and the old
// summary.json together, not a new summary beside the old report, and nothing staged.
TEST(CompareCli, AReportThatCannotBeWrittenLeavesTheOldSetTogether) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_compare_set");
  testing::WriteRate((dir / "products").string(), 0);
  std::ofstream(dir / "a.yaml") << kOneRateConfig;
  std::string other = kOneRateConfig;  // another station: another summary
  other.replace(other.find("0.1025"), 6, "0.0775");
  std::ofstream(dir / "b.yaml") << other;
  const std::string inputs =
      " --inputs " + (dir / "products").string() + " --out " + (dir / "report").string();
  ASSERT_EQ(RunCli("--config " + (dir / "a.yaml").string() + inputs, dir / "a.log"), 0)
      << testing::SlurpFile(dir / "a.log");
  const std::string summary = testing::SlurpFile(dir / "report/summary.json");
  const std::string html = testing::SlurpFile(dir / "report/report.html");
  const std::size_t limit = 96 * 1024;
  ASSERT_LT(summary.size() + 4096, limit);
  ASSERT_GT(html.size(), limit) << "the figures are needed to make the HTML the larger file";
  // dash's ulimit -f counts 512-byte blocks; SIGXFSZ ignored, so the write fails with EFBIG.
  const std::string command = "trap '' XFSZ; ulimit -f " + std::to_string(limit / 512) + "; " +
                              std::string(CHUTELAB_EXE) + " -q compare --config " +
                              (dir / "b.yaml").string() + inputs + " > " +
                              (dir / "b.log").string() + " 2>&1";
  const int status = std::system(command.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2) << testing::SlurpFile(dir / "b.log");
  EXPECT_TRUE(testing::SlurpFile(dir / "report/summary.json") == summary)
      << "a new summary.json beside the old report";
  EXPECT_TRUE(testing::SlurpFile(dir / "report/report.html") == html);
  EXPECT_FALSE(fs::exists(dir / "report/.staging"));
#endif
}

// The paper's four-rate set, committed in data_samples/paper/ (issue 20): its report
// regenerates in under a minute, passes, finds the streamwise shift within 2 mm of the truth
// (0: both sides are the same chute frame) and opens in Chromium with every figure.
TEST(PaperSet, FourRateReportPassesInUnderAMinuteWithEveryFigure) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_report");
  const auto start = std::chrono::steady_clock::now();
  const int status =
      RunCli("--config " + kPaperConfig + " --check --out " + (dir / "report").string(),
             dir / "report.log");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(status, 0) << testing::SlurpFile(dir / "report.log");
  EXPECT_LT(seconds, 60);
  const nlohmann::json j = nlohmann::json::parse(testing::SlurpFile(dir / "report/summary.json"));
  EXPECT_EQ(j["verdict"], "pass");
  ASSERT_EQ(j["rates"].size(), 4u);
  EXPECT_LE(std::abs(j["alignment"]["shift_m"].get<double>()), 0.002);
  EXPECT_EQ(j["qualitative"].size(), 3u);
  CHUTELAB_REQUIRE(fs::exists(testing::kChromium), "/usr/bin/chromium (Debian package chromium)");
  EXPECT_EQ(testing::ImagesLoadedInChromium(dir / "report/report.html"), "8/8");
#endif
}

// The report with its PTV bed height measured on the paper's kind of recording (issue 29,
// paper/make_beads: every bead in view, 5 % blue, 2000 frames of a seed-0 run at each rate): the
// verdict still passes at every rate. Measured 2026-12-25 with bedheight's top_centres on the
// triplets (bed RMS, DEM - PTV bias): 0 rpm 0.08 mm (+0.08), 4 rpm 0.31 mm (+0.30), 8 rpm
// 0.19 mm (+0.16), 16 rpm 0.07 mm (-0.06); with 600 frames and every point 0.19-0.73 mm
// (docs/validation.md).
TEST(PaperSet, BeadRecordingsGiveTheBedHeightAndTheVerdictStillPasses) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_beads");
  const std::string config =
      std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/paper/validation_beads.yaml";
  const int status =
      RunCli("--config " + config + " --check --no-figures --out " + (dir / "report").string(),
             dir / "report.log");
  ASSERT_EQ(status, 0) << testing::SlurpFile(dir / "report.log");
  const nlohmann::json j = nlohmann::json::parse(testing::SlurpFile(dir / "report/summary.json"));
  EXPECT_EQ(j["verdict"], "pass");
  EXPECT_LE(std::abs(j["alignment"]["shift_m"].get<double>()), 0.002);
  ASSERT_EQ(j["rates"].size(), 4u);
  for (const auto& rate : j["rates"]) {
    SCOPED_TRACE("rpm " + std::to_string(rate["rpm"].get<double>()));
    EXPECT_TRUE(rate["pass"]);
    const auto& bed = rate["bed_height_metrics"];
    EXPECT_GE(bed["points"].get<int>(), 10);
    // Issue 29's RMS bound for the bed against the recording's own run (0.6 mm), here against
    // the report's other seed (the point-spot recording's largest: 0.84 mm).
    EXPECT_LE(bed["rms"].get<double>(), 0.0006);
  }
#endif
}

// The report tells a different physics apart (issue 20): with the 16 rpm simulation replaced by
// a run with the particle friction x0.5 or x1.5 the verdict fails at 16 rpm; with a 7x softer
// spring it passes.
TEST(PaperSet, SensitivityRunsFailForFrictionAndPassForASofterSpring) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_sensitivity");
  for (const auto& [name, verdict] : {std::pair{"mu_low", 3}, {"mu_high", 3}, {"soft", 0}}) {
    const fs::path out = dir / name, log = dir / (std::string(name) + ".log");
    const int status =
        RunCli("--config " + kPaperConfig + " --set 'compare.runs[3].dem=sensitivity/dem_16rpm_" +
                   name + ".h5' --no-figures --check --out " + out.string(),
               log);
    EXPECT_EQ(status, verdict) << name << ": " << testing::SlurpFile(log);
    if (status != 0 && status != 3) continue;
    const nlohmann::json j = nlohmann::json::parse(testing::SlurpFile(out / "summary.json"));
    // Only the 16 rpm rate, the one replaced, may fail.
    ASSERT_EQ(j["rates"].size(), 4u);
    for (int r = 0; r < 3; ++r) EXPECT_TRUE(j["rates"][r]["pass"]) << name << ": " << j["verdict"];
    EXPECT_EQ(j["rates"][3]["pass"], verdict == 0) << name << ": " << j["verdict"];
  }
#endif
}

// Other codes' runs beside ours (compare.runs[i].peers): the same code with another seed (the
// set's seed-0 run at 16 rpm) agrees with the seed-1 DEM within 2 sigma of the seed scatter at
// nine points in ten or more; the friction x0.5 run is tens of sigma away, and fails on its own.
TEST(PaperSet, PeerRunsAreScoredAgainstTheDemInSeedScatter) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_peers");
  const int status =
      RunCli("--config " + kPaperConfig +
                 " --set 'compare.runs[3].peers=[{name: seed 0, dem: rpm16/dem_seed0.h5}, {name: "
                 "friction x0.5, dem: sensitivity/dem_16rpm_mu_low.h5}]' --no-figures --out " +
                 (dir / "report").string(),
             dir / "report.log");
  ASSERT_EQ(status, 0) << testing::SlurpFile(dir / "report.log");
  const nlohmann::json j = nlohmann::json::parse(testing::SlurpFile(dir / "report/summary.json"));
  EXPECT_EQ(j["verdict"], "pass");  // the peers do not change our DEM's verdict
  ASSERT_EQ(j["peers"].size(), 2u);
  const nlohmann::json& seed = j["peers"][0];
  const nlohmann::json& friction = j["peers"][1];
  EXPECT_EQ(seed["name"], "seed 0");
  ASSERT_EQ(seed["rates"].size(), 1u);
  EXPECT_EQ(seed["rates"][0]["rpm"], 16);
  int points = 0;
  double within = 0;
  for (const auto& st : seed["rates"][0]["stations"]) {
    for (const char* q : {"streamwise_vs_dem", "spanwise_vs_dem"}) {
      points += st[q]["points"].get<int>();
      within += st[q]["within_fraction"].get<double>() * st[q]["points"].get<int>();
    }
  }
  ASSERT_GT(points, 50);
  EXPECT_GE(within / points, 0.9);
  EXPECT_TRUE(seed["rates"][0]["bed_height_vs_dem"]["within"]);
  EXPECT_LE(std::abs(seed["rates"][0]["centre_bed_vs_dem_sigmas"].get<double>()), 2);
  EXPECT_TRUE(seed["pass"]);
  EXPECT_FALSE(friction["pass"]);
  EXPECT_LE(friction["rates"][0]["centre_bed_vs_dem_sigmas"].get<double>(), -10);
  EXPECT_EQ(friction["rates"][0]["stations"][2]["streamwise_vs_dem"]["within_fraction"], 0);
  EXPECT_NE(testing::SlurpFile(dir / "report/report.html").find("Other DEM codes"),
            std::string::npos);
  // A peer file that is not there is named with its key, as every missing input is.
  EXPECT_EQ(RunCli("--config " + kPaperConfig +
                       " --set 'compare.runs[0].peers=[{name: X, dem: nowhere.h5}]' --no-figures "
                       "--out " +
                       (dir / "r2").string(),
                   dir / "missing.log"),
            2);
  EXPECT_NE(testing::SlurpFile(dir / "missing.log").find("compare.runs[0].peers[0].dem"),
            std::string::npos)
      << testing::SlurpFile(dir / "missing.log");
#endif
}

// LIGGGHTS 3.8 on the paper's chute beside chutelab (issue 33, data_samples/paper/liggghts/,
// measured 2026-12-24). At 0 rpm, with one tangential law (chutelab's history_spring_cap), the
// two codes' surface velocities agree within 2 sigma of the seed scatter at 92-100 % of the
// points of every station and their centre bed heights within 0.6 sigma; with our default law
// the same holds (92-100 %, 1.0 sigma), and the law itself moves nothing beyond the scatter. At
// 16 rpm with one law: 162 of 168 points within 2 sigma (84-100 % per station, the largest 2.56
// sigma), centre bed -1.12 sigma; against our default law 163 of 168 (the largest 3.07 sigma),
// -0.84 sigma; our two laws against each other 161 of 168, +0.28 sigma. The paper's three
// findings get the same verdicts from every run (and from the recording). A normal scatter puts
// 95.4 % of the points within 2 sigma.
TEST(PaperSet, LiggghtsAgreesWithChutelabWithinTheSeedScatter) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_liggghts");
  const std::string configs = std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/paper/liggghts/";
  auto summary = [&](const std::string& name) {
    const int status = RunCli("--config " + configs + "validation_" + name +
                                  ".yaml --no-figures --check --out " + (dir / name).string(),
                              dir / (name + ".log"));
    EXPECT_EQ(status, 0) << testing::SlurpFile(dir / (name + ".log"));
    return nlohmann::json::parse(testing::SlurpFile(dir / name / "summary.json"));
  };
  // Every station of a peer's rate against our DEM: velocity points within 2 sigma, per
  // station and over the rate's eight profiles (>= 93 %: a normal scatter gives 95.4 %).
  // The feed station's streamwise points may hold fewer (`feed_min`): there the codes agree to
  // 0.2 % in speed, which the details of insertion move by more than its sigma (feed test below).
  auto expect_agreement = [](const nlohmann::json& rate, double within_min, double max_sigmas,
                             double centre_max, double feed_min = 1) {
    SCOPED_TRACE("rpm " + std::to_string(rate["rpm"].get<double>()));
    EXPECT_TRUE(rate["pass"]);
    ASSERT_EQ(rate["stations"].size(), 4u);
    double points = 0, within = 0;
    for (const auto& st : rate["stations"]) {
      for (const char* q : {"streamwise_vs_dem", "spanwise_vs_dem"}) {
        const bool feed = &st == &rate["stations"][0] && std::string(q) == "streamwise_vs_dem";
        EXPECT_GE(st[q]["points"].get<int>(), 19) << q;
        EXPECT_GE(st[q]["within_fraction"].get<double>(), std::min(within_min, feed ? feed_min : 1))
            << q;
        EXPECT_LE(st[q]["max_sigmas"].get<double>(), max_sigmas) << q;
        points += st[q]["points"].get<int>();
        within += st[q]["within_fraction"].get<double>() * st[q]["points"].get<int>();
      }
    }
    EXPECT_GE(within / points, 0.93);
    EXPECT_TRUE(rate["bed_height_vs_dem"]["within"]);
    EXPECT_LE(rate["bed_height_vs_dem"]["rms"].get<double>(), 0.0005);
    EXPECT_LE(std::abs(rate["centre_bed_vs_dem_sigmas"].get<double>()), centre_max);
  };
  const nlohmann::json same = summary("same_law");
  EXPECT_EQ(same["verdict"], "pass");
  ASSERT_EQ(same["peers"].size(), 1u);
  EXPECT_EQ(same["peers"][0]["name"], "LIGGGHTS");
  EXPECT_TRUE(same["peers"][0]["pass"]);
  ASSERT_EQ(same["peers"][0]["rates"].size(), 2u);
  expect_agreement(same["peers"][0]["rates"][0], 0.9, 3, 1);    // 0 rpm
  expect_agreement(same["peers"][0]["rates"][1], 0.8, 3, 1.5);  // 16 rpm
  // The findings: the same verdict from LIGGGHTS as from our DEM, finding by finding.
  auto expect_same_findings = [](const nlohmann::json& report, const nlohmann::json& peer) {
    ASSERT_EQ(peer["qualitative"].size(), report["qualitative"].size());
    for (std::size_t k = 0; k < report["qualitative"].size(); ++k) {
      const nlohmann::json& ours = report["qualitative"][k];
      const nlohmann::json& theirs = peer["qualitative"][k];
      EXPECT_EQ(theirs["name"], ours["name"]);
      EXPECT_NE(ours["dem"], "not applicable") << ours["name"];
      EXPECT_EQ(theirs["status"], ours["dem"]) << ours["name"] << ": " << theirs["detail"];
    }
  };
  expect_same_findings(same, same["peers"][0]);
  const nlohmann::json other = summary("default_law");
  EXPECT_EQ(other["verdict"], "pass");
  ASSERT_EQ(other["peers"].size(), 2u);
  const nlohmann::json& liggghts = other["peers"][0];
  EXPECT_EQ(liggghts["name"], "LIGGGHTS");
  EXPECT_TRUE(liggghts["pass"]);
  ASSERT_EQ(liggghts["rates"].size(), 2u);
  expect_agreement(liggghts["rates"][0], 0.9, 3, 1.5);     // 0 rpm
  expect_agreement(liggghts["rates"][1], 0.85, 3.5, 1.5);  // 16 rpm
  expect_same_findings(other, liggghts);
  // Our two tangential laws against each other: 198 of 200 and 161 of 168 points within 2 sigma.
  const nlohmann::json& cap = other["peers"][1];
  ASSERT_EQ(cap["rates"].size(), 2u);
  expect_agreement(cap["rates"][0], 0.9, 3, 1);
  expect_agreement(cap["rates"][1], 0.85, 3, 1);
  expect_same_findings(other, cap);
  // All four rates with one law (4 and 8 rpm: 192/200 and 183/192 points within 2 sigma; the
  // 4 rpm feed station 18/26 streamwise) and with our default law (195/200, 190/192).
  for (const char* name : {"same_law_four_rates", "default_law_four_rates"}) {
    SCOPED_TRACE(name);
    const nlohmann::json four = summary(name);
    EXPECT_EQ(four["verdict"], "pass");
    const nlohmann::json& peer = four["peers"][0];
    EXPECT_EQ(peer["name"], "LIGGGHTS");
    ASSERT_EQ(peer["rates"].size(), 4u);
    expect_agreement(peer["rates"][0], 0.9, 3, 1.5);
    expect_agreement(peer["rates"][1], 0.85, 3.5, 1.5, 0.6);
    expect_agreement(peer["rates"][2], 0.85, 3.5, 1.5);
    expect_agreement(peer["rates"][3], 0.8, 3.5, 1.5);
  }
#endif
}

// The feed station at 4 rpm (docs/validation.md, "What the feed station shows"): LIGGGHTS
// against chutelab runs that remove one difference at a time (law; law and feed; law, feed and
// integrator) and against our default law. Downstream of the feed every run agrees point by point
// (94-100 % per station); at z = 0 the streamwise points agree 15-24 of 26 (our own runs among
// themselves 20-22), their mean within 0.4 % of the 1.29 m/s there: no removed difference
// brings the feed station closer, and our runs differ there by as much among themselves.
TEST(PaperSet, FeedStationRunsAgreeWithLiggghtsDownstreamAndWithinAFractionOfAPercentAtTheFeed) {
#ifndef CHUTELAB_EXE
  CHUTELAB_REQUIRE(false, "the chutelab executable (not part of this build)");
#else
  const fs::path dir = FreshDir("chutelab_paper_feed_station");
  const std::string config =
      std::string(CHUTELAB_SOURCE_DIR) + "/data_samples/paper/liggghts/feed_station_rpm4.yaml";
  const int status =
      RunCli("--config " + config + " --no-figures --check --out " + (dir / "report").string(),
             dir / "compare.log");
  ASSERT_EQ(status, 0) << testing::SlurpFile(dir / "compare.log");
  const auto summary = nlohmann::json::parse(testing::SlurpFile(dir / "report" / "summary.json"));
  ASSERT_EQ(summary["peers"].size(), 4u);
  for (const auto& peer : summary["peers"]) {
    SCOPED_TRACE(peer["name"].get<std::string>());
    ASSERT_EQ(peer["rates"].size(), 1u);
    const auto& stations = peer["rates"][0]["stations"];
    ASSERT_EQ(stations.size(), 4u);
    for (std::size_t k = 0; k < stations.size(); ++k) {
      for (const char* q : {"streamwise_vs_dem", "spanwise_vs_dem"}) {
        const auto& a = stations[k][q];
        const bool feed_streamwise = k == 0 && std::string(q) == "streamwise_vs_dem";
        EXPECT_GE(a["within_fraction"].get<double>(), feed_streamwise ? 0.55 : 0.9)
            << q << " at station " << k;
      }
    }
    const auto& feed = stations[0]["streamwise_vs_dem"];
    EXPECT_LE(std::abs(feed["bias"].get<double>()), 0.005);
    EXPECT_LE(feed["rms"].get<double>(), 0.006);
    EXPECT_TRUE(peer["rates"][0]["bed_height_vs_dem"]["within"]);
  }
#endif
}

}  // namespace
}  // namespace chutelab::compare
