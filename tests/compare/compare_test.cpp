// Comparison of synthetic products: exact agreement passes, perturbations fail, the shift is
// recovered, and bad inputs give one clear error naming the file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "chutelab/compare/compare.h"
#include "chutelab/compare/report.h"
#include "chutelab/core/config.h"
#include "chutelab/core/error.h"
#include "test_products.h"

namespace chutelab::compare {
namespace {

using testing::Options;
using testing::Perturbation;
using testing::WriteRate;

std::string Dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() / ("chutelab_compare_" + name);
  std::filesystem::remove_all(d);
  return d.string();
}

std::string ErrorOf(const CompareOptions& o) {
  try {
    Compare(o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Compare, ExactProductsAgreeAndPass) {
  const std::string dir = Dir("exact");
  const CompareResult r =
      Compare(Options({WriteRate(dir, 16), WriteRate(dir, 0), WriteRate(dir, 8)}));
  ASSERT_EQ(r.rates.size(), 3u);
  EXPECT_EQ(r.rates[0].rpm, 0);  // sorted by rate
  EXPECT_LE(std::abs(r.shift_m), 1e-9);
  for (const RateResult& rate : r.rates) {
    for (const StationResult& st : rate.stations) {
      EXPECT_EQ(st.streamwise_metrics.points, 28);
      EXPECT_LT(st.streamwise_metrics.rms, 1e-6);  // float32 PIV storage
      EXPECT_LT(st.spanwise_metrics.rms, 1e-6);
      EXPECT_LT(st.streamwise_metrics.max_abs, 2e-6);
      EXPECT_DOUBLE_EQ(st.streamwise_metrics.within_fraction, 1.0);
      EXPECT_TRUE(st.pass);
    }
    EXPECT_GE(rate.bed_metrics.points, 40);
    EXPECT_LT(rate.bed_metrics.rms, 1e-12);
  }
  EXPECT_TRUE(r.pass) << r.verdict;
  EXPECT_EQ(r.verdict, "pass");
  EXPECT_EQ(r.axis.status, "pass");
  ASSERT_EQ(r.qualitative.size(), 3u);
  for (const auto& q : r.qualitative) {
    EXPECT_EQ(q.exp_status, "pass") << q.name << ": " << q.exp_detail;
    EXPECT_EQ(q.dem_status, "pass") << q.name << ": " << q.dem_detail;
    EXPECT_NE(q.exp_detail.find("±"), std::string::npos) << q.exp_detail;
    EXPECT_NE(q.exp_detail.find("standard errors"), std::string::npos) << q.exp_detail;
  }
  // The numbers that decide the findings carry their standard errors: PIV std 0.1 px over 10
  // pairs at 6400 px/m and 1 ms (at 0 rpm v_x is 0 everywhere: no maximum, no error); none for
  // this DEM; for the PTV bed, its y cell (0.5 mm) / sqrt 12 over the band's two columns.
  for (const RateResult& rate : r.rates) {
    ASSERT_EQ(rate.max_spanwise_exp_se.size(), rate.stations.size());
    ASSERT_EQ(rate.max_spanwise_dem_se.size(), rate.stations.size());
    for (double se : rate.max_spanwise_exp_se) {
      EXPECT_NEAR(se, rate.rpm > 0 ? 0.1 / std::sqrt(10.0) / 6.4 : 0, 1e-9) << rate.rpm;
    }
    for (double se : rate.max_spanwise_dem_se) EXPECT_EQ(se, 0);
    EXPECT_NEAR(rate.centre_bed_exp_se, 5e-4 / std::sqrt(12.0) / std::sqrt(2.0), 1e-12);
    EXPECT_EQ(rate.centre_bed_dem_se, 0);
  }
  // Inputs hashed: 4 files per rate.
  EXPECT_EQ(r.inputs.size(), 12u);
  EXPECT_EQ(r.inputs[0].sha256.size(), 64u);
}

// Finding (1) is about consecutive stations: a DEM whose spanwise speed dips after its peak and
// rises again at the last station fails it, though the peak is interior and above both ends
// (max |v_x| 0.34, 0.96, 0.56, 0.70 of 0.2 m/s); the experiment (0.34, 0.96, 0.56, 0.28) passes.
TEST(Compare, ASpanwiseRiseAfterThePeakFailsTheFirstFinding) {
  const std::string dir = Dir("rise_after_peak");
  Perturbation p;
  p.dem_spanwise_factor = 2.5;
  p.dem_spanwise_from_z_m = 0.215;
  CompareOptions o = Options({WriteRate(dir, 0), WriteRate(dir, 16, p)});
  o.stations_m = {0.0275, 0.1025, 0.2025, 0.2275};
  o.auto_shift = false;
  const CompareResult r = Compare(o);
  const QualitativeCheck& q = r.qualitative[0];
  ASSERT_EQ(q.name, "spanwise_rise_then_fall");
  EXPECT_EQ(q.exp_status, "pass") << q.exp_detail;
  EXPECT_EQ(q.dem_status, "fail") << q.dem_detail;
  const std::vector<double>& v = r.rates[1].max_spanwise_dem;
  ASSERT_EQ(v.size(), 4u);
  EXPECT_NEAR(
      v[3] / v[2],
      2.5 * std::sin(std::numbers::pi * 0.2275 / 0.25) / std::sin(std::numbers::pi * 0.2025 / 0.25),
      0.05);
  EXPECT_NE(q.dem_detail.find("the largest at station 2"), std::string::npos) << q.dem_detail;
}

// A DEM column that saw the surface in 4 of 50 samples (the dry edge of a bed) is left out:
// its 1 m/s sets neither a station's largest spanwise speed nor a metric; in 5 of 50 it counts.
TEST(Compare, DemColumnsSeenInFewSamplesAreLeftOut) {
  for (const int samples : {4, 5}) {
    const std::string dir = Dir("edge_" + std::to_string(samples));
    Perturbation p;
    p.dem_edge_samples = samples;
    CompareOptions o = Options({WriteRate(dir, 16, p)});
    o.auto_shift = false;
    const CompareResult r = Compare(o);
    for (double v : r.rates[0].max_spanwise_dem) {
      if (samples == 4) {
        EXPECT_LT(v, 0.25) << samples;
      } else {
        EXPECT_GT(v, 0.25) << samples;
      }
    }
    EXPECT_EQ(r.pass, samples == 4) << r.verdict;
  }
}

TEST(Compare, ScaledDemVelocityFailsTheVerdict) {
  const std::string dir = Dir("scaled");
  Perturbation p;
  p.dem_velocity_scale = 1.3;
  CompareOptions o = Options({WriteRate(dir, 0, p)});
  o.auto_shift = false;
  const CompareResult r = Compare(o);
  EXPECT_FALSE(r.pass);
  EXPECT_NE(r.verdict.find("streamwise velocity"), std::string::npos) << r.verdict;
  for (const StationResult& st : r.rates[0].stations) {
    // The largest difference is 30 % of the largest velocity; the RMS is 30 % of the profile's.
    EXPECT_NEAR(st.streamwise_metrics.max_abs / st.streamwise_metrics.scale, 0.3, 1e-4);
    EXPECT_GT(st.streamwise_metrics.nrms, o.streamwise.nrms_max);
    EXPECT_GT(st.streamwise_metrics.bias, 0);
    EXPECT_FALSE(st.streamwise_metrics.pass);
  }
  // One rate only: the rate-to-rate findings cannot be checked.
  EXPECT_EQ(r.qualitative[1].exp_status, "not applicable");
  EXPECT_EQ(r.qualitative[2].dem_status, "not applicable");
}

// Issue 16 (fuzz_products' finding): finite values whose squares overflow gave an infinite RMS
// and still a verdict; now a refusal naming the products.
TEST(Compare, HugeFiniteValuesAreRefusedNotScored) {
  const std::string dir = Dir("huge");
  Perturbation p;
  p.dem_velocity_scale = 1e300;
  CompareOptions o = Options({WriteRate(dir, 0, p)});
  o.auto_shift = false;
  try {
    Compare(o);
    ADD_FAILURE() << "Compare scored DEM velocities of 1e299 m/s";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("values too large to compare"), std::string::npos) << message;
    EXPECT_NE(message.find("dem_0.h5"), std::string::npos) << message;
  }
}

// Issue 31, item 13: a NaN bed height in a column the product marks valid is a broken product,
// not a column to leave out while the reported value changes.
TEST(Compare, ANanBedHeightMarkedValidIsRefusedNamingTheProduct) {
  const std::string dir = Dir("nan_bed");
  Perturbation p;
  p.bed_bias_m = std::numeric_limits<double>::quiet_NaN();
  CompareOptions o = Options({WriteRate(dir, 0, p)});
  o.auto_shift = false;
  try {
    Compare(o);
    ADD_FAILURE() << "Compare used a bed product whose valid columns hold NaN";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("bed_0.h5"), std::string::npos) << message;
    EXPECT_NE(message.find("dataset height holds nan"), std::string::npos) << message;
  }
}

TEST(Compare, AFieldSpanningFarBeyondAnyChuteIsRefusedNotSampled) {
  // fuzz_products' second finding: the alignment sampled a span of 1e296 m and cast its point
  // count to int.
  const std::string dir = Dir("span");
  Perturbation p;
  p.piv_last_column_px = 1e300;
  try {
    Compare(Options({WriteRate(dir, 0, p)}));
    ADD_FAILURE() << "Compare sampled a PIV field 1e296 m long";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("more than 1e+06 points"), std::string::npos) << message;
    EXPECT_NE(message.find("piv_0.h5"), std::string::npos) << message;
  }
}

// A biased bed height (the PTV estimator's, a few tenths of a mm) along a bed that falls only
// 2 cm per m reads as a shift of centimetres when each term is weighed by its scale; weighed by
// their uncertainties, the velocity profile (known to 0.005 m/s at 50 points) holds the shift.
TEST(Compare, AutomaticShiftWeighsTheTermsByTheirUncertainty) {
  const std::string dir = Dir("biased_bed");
  Perturbation p;
  p.dem_z_offset = 0.0123;
  p.bed_bias_m = 2e-4;
  CompareOptions o = Options({WriteRate(dir, 0, p)});
  o.alignment_weighting = AlignmentWeighting::kScale;
  const double by_scale = Compare(o).shift_m;
  o.alignment_weighting = AlignmentWeighting::kUncertainty;
  const double by_uncertainty = Compare(o).shift_m;
  // A 0.2 mm bias is 2 standard errors of this bed: 6 mm off by scale, 2 mm by uncertainty.
  EXPECT_GT(std::abs(by_scale - 0.0123), 0.005) << by_scale;
  EXPECT_LT(std::abs(by_uncertainty - 0.0123), 0.0025) << by_uncertainty;
  EXPECT_GT(std::abs(by_scale - 0.0123), 2.5 * std::abs(by_uncertainty - 0.0123));
  EXPECT_EQ(CompareOptions().alignment_weighting, AlignmentWeighting::kUncertainty);
}

TEST(Compare, AutomaticShiftRecoversTheOffset) {
  const std::string dir = Dir("shift");
  Perturbation p;
  p.dem_z_offset = 0.0123;
  const CompareResult r = Compare(Options({WriteRate(dir, 0, p), WriteRate(dir + "/b", 16, p)}));
  EXPECT_NEAR(r.shift_m, 0.0123, 5e-4);
  EXPECT_EQ(r.axis.status, "pass") << r.axis.detail;
  for (const RateResult& rate : r.rates) {
    EXPECT_LT(rate.stations[0].streamwise_metrics.nrms, 0.01);
  }
  // A DEM whose axis is not where the experiment's is fails the axis check.
  CompareOptions o = Options({WriteRate(dir, 0, p)});
  o.experiment_axis_z_m = -0.045;
  const CompareResult bad = Compare(o);
  EXPECT_EQ(bad.axis.status, "fail");
  EXPECT_FALSE(bad.pass);
}

TEST(Compare, DemTemporalStandardErrorFromSnapshotsInTheAveragingWindow) {
  const std::string dir = Dir("snapshots");
  Perturbation p;
  p.window_snapshots = 3;  // velocities x 0.99, 1, 1.01: std 0.01 v, standard error 0.01 v / sqrt 3
  CompareOptions o = Options({WriteRate(dir, 16, p)});
  o.auto_shift = false;
  const CompareResult r = Compare(o);
  EXPECT_NE(r.rates[0].dem_uncertainty.find("spread of 3 snapshots"), std::string::npos)
      << r.rates[0].dem_uncertainty;
  for (const StationResult& st : r.rates[0].stations) {
    for (std::size_t k = 0; k < st.streamwise.coord.size(); ++k) {
      EXPECT_NEAR(st.streamwise.dem_se[k], 0.01 * std::abs(st.streamwise.dem[k]) / std::sqrt(3.0),
                  1e-9);
      EXPECT_NEAR(st.spanwise.dem_se[k], 0.01 * std::abs(st.spanwise.dem[k]) / std::sqrt(3.0),
                  1e-9);
    }
  }
  for (double se : r.rates[0].bed.dem_se) EXPECT_LT(se, 1e-9);  // the same bed each time (m)
  // Without: no temporal standard error, and the report says so.
  const CompareResult none = Compare(Options({WriteRate(dir + "/one", 16)}));
  EXPECT_NE(none.rates[0].dem_uncertainty.find("not available"), std::string::npos);
  EXPECT_EQ(none.rates[0].stations[0].streamwise.dem_se[3], 0);
}

TEST(Compare, MissingInputsAreNamed) {
  const std::string dir = Dir("missing");
  RunInputs run = WriteRate(dir, 0);
  std::filesystem::remove(run.dem);
  const std::string e = ErrorOf(Options({run}));
  EXPECT_NE(e.find("missing inputs"), std::string::npos) << e;
  EXPECT_NE(e.find(run.dem), std::string::npos) << e;
  RunInputs no_bed = WriteRate(dir + "/b", 0);
  no_bed.bed.clear();
  EXPECT_NE(ErrorOf(Options({no_bed})).find("compare.runs[0].bed (0 rpm) not given"),
            std::string::npos);
  RunInputs no_geometry = WriteRate(dir + "/c", 0);
  no_geometry.piv_geometry.clear();
  EXPECT_NE(ErrorOf(Options({no_geometry})).find("needs piv_geometry"), std::string::npos);
}

TEST(Compare, InconsistentRateUnitsAndEmptyProductsAreClearErrors) {
  const std::string dir = Dir("bad");
  Perturbation rpm;
  rpm.dem_rpm = 16;
  const RunInputs a = WriteRate(dir + "/rpm", 8, rpm);
  const std::string e1 = ErrorOf(Options({a}));
  EXPECT_NE(e1.find(a.dem + ": rotation rate 16 rpm"), std::string::npos) << e1;
  EXPECT_NE(e1.find("compare.runs[0].rpm = 8"), std::string::npos) << e1;

  Perturbation units;
  units.piv_units = "mm/s";
  const RunInputs b = WriteRate(dir + "/units", 0, units);
  const std::string e2 = ErrorOf(Options({b}));
  EXPECT_NE(e2.find(b.piv + ": unknown units 'mm/s'"), std::string::npos) << e2;

  Perturbation empty;
  empty.piv_empty = true;
  const RunInputs c = WriteRate(dir + "/empty", 0, empty);
  const std::string e3 = ErrorOf(Options({c}));
  EXPECT_NE(e3.find(c.piv + ": empty PIV product"), std::string::npos) << e3;

  // Swapped files: a bed-height product given as the DEM run.
  RunInputs d = WriteRate(dir + "/swap", 0);
  d.dem = d.bed;
  const std::string e4 = ErrorOf(Options({d}));
  EXPECT_NE(e4.find("a bed_height product, expected dem_run"), std::string::npos) << e4;
}

TEST(Compare, ConfigResolvesPathsAndRejectsUnknownUnits) {
  Config config = Config::FromString(R"(
compare:
  samples_dir: /samples
  length_unit: cm
  runs:
    - {rpm: 16, piv: piv.h5, piv_geometry: "${samples_dir}/piv/geometry.yaml", bed: bed.h5,
       dem: dem.h5}
  stations: [0, 5, 10]
  experiment: {axis_z: -3.5}
)",
                                     "v.yaml");
  const CompareOptions o = CompareOptions::FromConfig(config.Root().Child("compare"), "/out");
  config.CheckUnknownKeys();
  ASSERT_EQ(o.runs.size(), 1u);
  EXPECT_EQ(o.runs[0].piv, "/out/piv.h5");
  EXPECT_EQ(o.runs[0].piv_geometry, "/samples/piv/geometry.yaml");
  EXPECT_DOUBLE_EQ(o.stations_m[2], 0.1);
  EXPECT_DOUBLE_EQ(*o.experiment_axis_z_m, -0.035);

  Config bad = Config::FromString("compare: {length_unit: furlong, runs: [{rpm: 0}]}", "w.yaml");
  try {
    CompareOptions::FromConfig(bad.Root().Child("compare"), "/out");
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown unit 'furlong'"), std::string::npos) << e.what();
  }
  Config twice = Config::FromString("compare: {runs: [{rpm: 4}, {rpm: 4}]}", "t.yaml");
  EXPECT_THROW(CompareOptions::FromConfig(twice.Root().Child("compare"), "/out"), InputError);
}

TEST(Compare, Sha256AndBase64MatchTheStandardVectors) {
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex(std::string(1000, 'a')).substr(0, 16), "41edece42d63e8d9");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(Base64("foob"), "Zm9vYg==");
}

}  // namespace
}  // namespace chutelab::compare
