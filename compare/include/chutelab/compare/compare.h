// Experiment versus simulation (Shirsath et al. 2015, figs 3-5): per rotation rate, the PIV
// surface velocity, the PTV bed height and a DEM run are brought into one chute frame, sampled
// at the same points (profiles across the width at stations, bed height along z in a width
// band), and compared with metrics, uncertainties and a verdict against tolerances.
//
//   Config config = Config::Load("validation.yaml");
//   CompareOptions options = CompareOptions::FromConfig(config.Root().Child("compare"), dir);
//   config.CheckUnknownKeys();
//   CompareResult result = Compare(options);      // InputError names the file at fault
//   WriteSummaryJson(result, "report/summary.json");  (report.h)
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::compare {

// PIV image coordinates (px) to the chute frame (m): z = z_from_px . (x_px, y_px, 1),
// x = x_from_px . (x_px, y_px, 1) (the `chute_from_image` block of a PIV geometry file,
// synth/piv_geometry.h; `image_to_chute` is its older name).
struct PivAlignment {
  std::array<double, 3> z_from_px{0, 0, 0};
  std::array<double, 3> x_from_px{0, 0, 0};
  double px_per_m = 0;  // 0 = take it from the PIV product
  double dt_s = 0;      // time between the images of a pair; 0 = from the PIV product
  double rpm = -1;      // optional in a geometry file; < 0 = not stated
  std::string source;   // the geometry file, or "<config>.compare.runs[i].piv_alignment"
  bool given = false;
};

// Another code's run of the same rate (a LIGGGHTS or LAMMPS run read by `chutelab dem
// import`): compared with the experiment as our DEM is, and with our DEM.
struct PeerRun {
  std::string name;  // "LIGGGHTS"
  std::string dem;   // a dem_run product
};

// One rotation rate: the three products (paths resolved) and how PIV pixels map to the chute.
struct RunInputs {
  double rpm = 0;
  std::string piv, piv_geometry, bed, dem;
  PivAlignment alignment;      // from piv_alignment (scale + origin) or the geometry file
  std::vector<PeerRun> peers;  // compare.runs[i].peers: [{name, dem}]
};

// A quantity passes when its normalised RMS difference is within `nrms_max` or its RMS
// difference within `rms_abs_max` (for quantities near zero, such as spanwise velocity at
// 0 rpm), and at least `within_fraction_min` of its points agree within k_sigma times the
// combined standard error.
struct Tolerance {
  double nrms_max = 0.15;
  double rms_abs_max = 0.05;  // m/s or m
  double within_fraction_min = 0;
};

// How the automatic shift weighs the mismatch of its terms (Mismatch in compare.cpp).
enum class AlignmentWeighting { kScale, kUncertainty };
inline constexpr EnumNames<AlignmentWeighting, 2> kAlignmentWeightingNames{
    {{"scale", AlignmentWeighting::kScale}, {"uncertainty", AlignmentWeighting::kUncertainty}}};

struct CompareOptions {
  std::vector<RunInputs> runs;
  std::vector<std::string> extra_inputs;  // hashed into the provenance (camera files, ...)
  std::vector<double> stations_m{0.0, 0.2, 0.4, 0.6};  // the paper's
  double profile_half_width_m = 0.035;
  double profile_spacing_m = 0.0025;
  double band_centre_m = 0;  // bed-height width band (the paper's 0.5 cm centreline band)
  double band_width_m = 0.005;
  double bed_spacing_m = 0.005;  // sample spacing along z
  // Streamwise shift s: a DEM point at z_dem is compared with the experiment at z_dem - s.
  bool auto_shift = true;
  double shift_m = 0;
  double search_min_m = -0.05, search_max_m = 0.05, search_step_m = 5e-4;
  double min_overlap_fraction = 0.5;  // of the experiment's points, for a shift to count
  AlignmentWeighting alignment_weighting = AlignmentWeighting::kUncertainty;
  std::optional<double> experiment_axis_z_m;  // rotation axis in the experiment's frame
  double axis_tolerance_m = 1e-3;
  double k_sigma = 2;
  // The seed-to-seed scatter of a DEM field over the temporal standard error of its average
  // (measured 1.35-1.62 per cell, docs/validation.md): a peer and our DEM differ "within k
  // sigma" when |peer - dem| <= k_sigma * peer_scatter_factor * sqrt(se_dem^2 + se_peer^2).
  double peer_scatter_factor = 1.62;
  Tolerance streamwise{0.15, 0.05, 0}, spanwise{0.3, 0.05, 0}, bed_height{0.15, 1.5e-3, 0};
  std::string title = "chutelab validation report";
  std::string python = "/usr/bin/python3";
  std::string config_source, config_yaml;  // for the provenance

  // Reads the `compare` section. Relative paths resolve against `base_dir` (key base_dir, else
  // the given default); "${samples_dir}" and "${base_dir}" in a path are substituted.
  static CompareOptions FromConfig(const ConfigNode& node, const std::string& default_base_dir,
                                   const std::string& default_samples_dir = "");
  bool IsValid(std::string* why) const;
};

// Points sampled from both sides: coordinate (x across the width, or z along the chute in the
// experiment's frame), values and standard errors.
struct Series {
  std::vector<double> coord, exp, exp_se, dem, dem_se;
};

struct Metrics {
  int points = 0;
  double rms = 0, bias = 0, max_abs = 0;  // of dem - exp
  double scale = 0;                       // max |exp|: the normaliser
  double nrms = 0;                        // rms / scale (0 when both are 0)
  double within_fraction = 0;             // |dem - exp| <= k sigma_combined
  bool pass = false;
  std::string reason;  // why it passed or failed, in words
};

struct StationResult {
  double z_m = 0;
  Series streamwise, spanwise;
  Metrics streamwise_metrics, spanwise_metrics;
  bool pass = false;
};

struct InputFile {
  std::string role;  // "piv", "piv_geometry", "bed", "dem", "config", "extra"
  std::string path, sha256;
  double rpm = -1;  // the rate it belongs to; < 0 for shared files
  std::uint64_t bytes = 0;
  std::string kind, program_version;  // from an HDF5 product's provenance
};

struct RateResult {
  double rpm = 0;
  RunInputs inputs;
  std::vector<StationResult> stations;
  Series bed;  // along z
  Metrics bed_metrics;
  double dem_axis_z_m = 0;
  double piv_px_per_m = 0, piv_dt_s = 0;
  std::string piv_uncertainty, dem_uncertainty;  // how the standard errors were obtained
  std::string snapshot;                          // last DEM snapshot group (fig 2)
  double snapshot_time_s = 0;
  // Spanwise speed max_x |v_x| per station, experiment and DEM (qualitative checks), with the
  // standard error of the point where the maximum is.
  std::vector<double> max_spanwise_exp, max_spanwise_dem;
  std::vector<double> max_spanwise_exp_se, max_spanwise_dem_se;
  // Mean band height over the z range every rate has, and its standard error (the mean of the
  // points' errors: the points along the band are correlated).
  double centre_bed_exp = 0, centre_bed_dem = 0;
  double centre_bed_exp_se = 0, centre_bed_dem_se = 0;
  bool pass = false;
};

struct QualitativeCheck {
  std::string name, finding;           // the paper's finding in words
  std::string exp_status, dem_status;  // "pass", "fail", "not applicable"
  std::string exp_detail, dem_detail;
};

struct AxisCheck {
  std::string status;  // "pass", "fail", "not checked"
  std::optional<double> experiment_z_m;
  std::vector<double> dem_z_m;  // per rate, in the experiment's frame (z_axis - shift)
  std::string detail;
};

// A peer against our DEM over the points both sampled, in standard errors of the seed-to-seed
// scatter (sigma = peer_scatter_factor * sqrt(se_dem^2 + se_peer^2)).
struct PeerAgreement {
  int points = 0;
  double rms = 0, bias = 0;    // of peer - dem
  double max_sigmas = 0;       // largest |peer - dem| / sigma
  double within_fraction = 0;  // of the points with |peer - dem| <= k_sigma sigma
  bool within = false;         // every point within k_sigma sigma
};

struct PeerRate {
  double rpm = 0;
  std::vector<double> z_m;                          // the stations
  std::vector<PeerAgreement> streamwise, spanwise;  // per station
  PeerAgreement bed;                                // the centreline band along z
  double centre_bed_sigmas = 0;  // (peer - dem) of the mean band height, in sigma
};

struct PeerResult {
  std::string name;
  // The peer in our DEM's place against the experiment, with the same shift: its metrics, its
  // verdict and the paper's findings as it shows them (dem_status).
  std::vector<RateResult> rates;
  std::vector<QualitativeCheck> qualitative;
  bool pass = false;
  std::string verdict;
  std::vector<PeerRate> agreement;  // the peer against our DEM, per rate it has
};

struct CompareResult {
  CompareOptions options;
  std::vector<RateResult> rates;  // by increasing rpm
  double shift_m = 0;
  std::string shift_source;                    // "given" or "auto (... rpm)"
  std::vector<double> shift_grid_m, mismatch;  // the search (auto only); mismatch < 0: no overlap
  AxisCheck axis;
  std::vector<QualitativeCheck> qualitative;
  std::vector<InputFile> inputs;
  std::vector<std::string> notes;  // missing pieces and how uncertainties were estimated
  std::vector<PeerResult> peers;   // in the order they first appear in compare.runs
  bool pass = false;
  std::string verdict;  // "pass" or "fail: ..."
};

// Reads every product, aligns, samples and scores. Throws InputError naming the file for a
// missing file, an empty product, an rpm that differs between the YAML and a product, or
// unknown units.
CompareResult Compare(const CompareOptions& options, const ProgressCallback& progress = {});

}  // namespace chutelab::compare
