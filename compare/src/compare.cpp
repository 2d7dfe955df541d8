// Alignment, sampling, metrics and the paper's qualitative findings.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <limits>

#include "chutelab/compare/compare.h"
#include "chutelab/compare/report.h"
#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "products.h"

namespace chutelab::compare {

namespace {

using internal::BedProduct;
using internal::DemProduct;
using internal::PivProduct;
using internal::Profile1;

struct RateData {
  const RunInputs* run = nullptr;
  PivProduct piv;
  BedProduct bed_product;
  DemProduct dem;
  Profile1 bed_exp, bed_dem;
};

// `what` names the profile in a refusal: "piv.h5 and dem.h5: 16 rpm, streamwise velocity at ...".
Metrics Score(const Series& s, const Tolerance& tol, double k_sigma, const std::string& unit,
              const std::string& what) {
  Metrics m;
  m.points = static_cast<int>(s.coord.size());
  if (m.points == 0) {
    m.reason = "no point where both experiment and DEM have data";
    return m;
  }
  double sum2 = 0, sum = 0;
  int within = 0;
  for (std::size_t k = 0; k < s.coord.size(); ++k) {
    const double d = s.dem[k] - s.exp[k];
    sum2 += d * d;
    sum += d;
    m.max_abs = std::max(m.max_abs, std::abs(d));
    m.scale = std::max(m.scale, std::abs(s.exp[k]));
    if (std::abs(d) <= k_sigma * std::hypot(s.exp_se[k], s.dem_se[k]) + 1e-12) ++within;
  }
  m.rms = std::sqrt(sum2 / m.points);
  m.bias = sum / m.points;
  m.nrms = m.scale > 0 ? m.rms / m.scale : 0;
  // The readers accept any finite value, but squares of values beyond ~1e154 overflow: no
  // verdict from an infinite RMS.
  if (!std::isfinite(m.rms) || !std::isfinite(m.bias) || !std::isfinite(m.nrms)) {
    throw InputError(
        fmt::format("{}: values too large to compare (largest |DEM - experiment| "
                    "{:.3g} {})",
                    what, m.max_abs, unit));
  }
  m.within_fraction = static_cast<double>(within) / m.points;
  const bool close = (m.scale > 0 && m.nrms <= tol.nrms_max) || m.rms <= tol.rms_abs_max;
  const bool agree = m.within_fraction >= tol.within_fraction_min;
  m.pass = close && agree;
  m.reason =
      fmt::format("normalised RMS {:.3g} (max {:.3g}) or RMS {:.3g} {} (max {:.3g}): {}", m.nrms,
                  tol.nrms_max, m.rms, unit, tol.rms_abs_max, close ? "within" : "outside");
  if (tol.within_fraction_min > 0) {
    m.reason += fmt::format("; {:.0f} % within {:.3g} sigma (min {:.0f} %)",
                            100 * m.within_fraction, k_sigma, 100 * tol.within_fraction_min);
  }
  return m;
}

// Points spaced `spacing` over `span`. Product coordinates can be any finite value, so a count
// beyond what a chute could hold is refused rather than cast to int.
int SampleCount(double span, double spacing, const std::string& what) {
  constexpr double kMaxSamples = 1e6;
  const double n = std::floor(span / spacing + 1e-9);
  if (!(n >= 0 && n <= kMaxSamples)) {
    throw InputError(fmt::format("{}: {:.3g} m at a spacing of {:.3g} m is more than {:.0e} points",
                                 what, span, spacing, kMaxSamples));
  }
  return static_cast<int>(n);
}

// Profiles across the width at station z (experiment) / z + shift (DEM).
void SampleStation(const RateData& r, const CompareOptions& o, double shift, StationResult* st) {
  const int n = SampleCount(2 * o.profile_half_width_m, o.profile_spacing_m,
                            o.config_source + ": compare.profile");
  for (int k = 0; k < n; ++k) {
    const double x = -o.profile_half_width_m + (k + 0.5) * o.profile_spacing_m;
    double ez = 0, ex = 0, sez = 0, sex = 0, dz = 0, dx = 0, sdz = 0, sdx = 0;
    if (!r.piv.Sample(st->z_m, x, &ez, &ex, &sez, &sex)) continue;
    const double zd = st->z_m + shift;
    if (!r.dem.vz.Sample(zd, x, &dz) || !r.dem.vx.Sample(zd, x, &dx) ||
        !r.dem.se_vz.Sample(zd, x, &sdz) || !r.dem.se_vx.Sample(zd, x, &sdx)) {
      continue;
    }
    for (auto [s, e, se, d, sd] : {std::tuple{&st->streamwise, ez, sez, dz, sdz},
                                   std::tuple{&st->spanwise, ex, sex, dx, sdx}}) {
      s->coord.push_back(x);
      s->exp.push_back(e);
      s->exp_se.push_back(se);
      s->dem.push_back(d);
      s->dem_se.push_back(sd);
    }
  }
}

Series SampleBed(const RateData& r, const CompareOptions& o, double shift) {
  Series s;
  if (r.bed_exp.a.empty()) return s;
  const double lo = r.bed_exp.Min(), hi = r.bed_exp.Max();
  const int n = SampleCount(hi - lo, o.bed_spacing_m, r.bed_product.path + ": the bed's extent");
  for (int k = 0; k <= n; ++k) {
    const double z = lo + k * o.bed_spacing_m;
    double e = 0, se = 0, d = 0, sd = 0;
    if (!r.bed_exp.Sample(z, &e, &se) || !r.bed_dem.Sample(z + shift, &d, &sd)) continue;
    s.coord.push_back(z);
    s.exp.push_back(e);
    s.exp_se.push_back(se);
    s.dem.push_back(d);
    s.dem_se.push_back(sd);
  }
  return s;
}

// The experiment's side of the alignment, (coordinate, value, standard error), the same for
// every shift: the centreline-band bed height, and the centreline streamwise velocity every
// bed.spacing along the PIV field.
struct AlignmentPoints {
  std::vector<std::array<double, 3>> bed, velocity;
};
AlignmentPoints ExperimentAlignmentPoints(const RateData& r, const CompareOptions& o) {
  AlignmentPoints p;
  for (std::size_t k = 0; k < r.bed_exp.a.size(); ++k) {
    if (r.bed_exp.valid[k]) p.bed.push_back({r.bed_exp.a[k], r.bed_exp.value[k], r.bed_exp.se[k]});
  }
  const int n = SampleCount(r.piv.z_max - r.piv.z_min, o.bed_spacing_m,
                            r.piv.path + ": the PIV field's streamwise extent");
  for (int k = 0; k <= n; ++k) {
    const double z = r.piv.z_min + k * o.bed_spacing_m;
    double ez = 0, ex = 0, s1 = 0, s2 = 0;
    if (r.piv.Sample(z, o.band_centre_m, &ez, &ex, &s1, &s2)) p.velocity.push_back({z, ez, s1});
  }
  return p;
}

// Mismatch of bed height (along the band) and centreline streamwise velocity (along z) at shift
// s; < 0 when the overlap is too small. kScale: each term's mean square divided by the
// experiment's largest value squared, then the mean of the terms. kUncertainty: chi^2 per point,
// each squared difference divided by the point's combined variance (a floor of 1e-3 of the
// term's scale keeps error-free products finite), so each term weighs by what it knows.
double Mismatch(const RateData& r, const AlignmentPoints& experiment, const CompareOptions& o,
                double shift) {
  const bool chi2 = o.alignment_weighting == AlignmentWeighting::kUncertainty;
  double total = 0;
  int terms = 0, points = 0;
  // One term from (coordinate, experiment, experiment se) and a DEM sampler.
  auto add_term = [&](const std::vector<std::array<double, 3>>& exp, auto&& dem_at) {
    double scale = 0;
    for (const auto& p : exp) scale = std::max(scale, std::abs(p[1]));
    const double floor2 = 1e-6 * scale * scale;
    int used = 0;
    double sum = 0;
    for (const auto& [a, e, se] : exp) {
      double d = 0, sd = 0;
      if (!dem_at(a + shift, &d, &sd)) continue;
      const double variance = se * se + sd * sd + floor2;  // 0 only for an all-zero term
      sum += chi2 && variance > 0 ? (d - e) * (d - e) / variance : (d - e) * (d - e);
      ++used;
    }
    if (exp.empty()) return true;
    if (used < o.min_overlap_fraction * static_cast<double>(exp.size()) || used == 0) return false;
    total += chi2 ? sum : sum / used / std::max(scale * scale, 1e-300);
    points += used;
    ++terms;
    return true;
  };
  if (!add_term(experiment.bed,
                [&](double z, double* d, double* sd) { return r.bed_dem.Sample(z, d, sd); })) {
    return -1;
  }
  if (!add_term(experiment.velocity, [&](double z, double* d, double* sd) {
        return r.dem.vz.Sample(z, o.band_centre_m, d) && r.dem.se_vz.Sample(z, o.band_centre_m, sd);
      })) {
    return -1;
  }
  if (terms == 0) return -1;
  return chi2 ? total / points : total / terms;
}

// The largest |value| and the standard error of the point where it is.
std::pair<double, double> LargestMagnitude(const std::vector<double>& v,
                                           const std::vector<double>& se) {
  std::pair<double, double> m{0, 0};
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (std::abs(v[k]) > m.first) m = {std::abs(v[k]), se[k]};
  }
  return m;
}

std::string Join(const std::vector<double>& v, const char* unit) {
  std::string s;
  for (double a : v) s += (s.empty() ? "" : ", ") + fmt::format("{:.3g}", a);
  return s + " " + unit;
}

// "a ± se" per value, and how far apart two values are in combined standard errors.
std::string WithError(double v, double se, const char* unit) {
  return fmt::format("{:.3g} ± {:.2g} {}", v, se, unit);
}
double Sigmas(double a, double sa, double b, double sb) {
  const double s = std::hypot(sa, sb);
  return s > 0 ? (a - b) / s : std::numeric_limits<double>::infinity() * (a - b);
}

// Rising then falling, as the paper says of consecutive stations: every step up to the largest
// value (at an interior station) a rise, every step after it a fall. A profile that dips and
// rises again after its peak fails, however large the peak.
std::string RiseThenFall(const std::vector<double>& v, const std::vector<double>& se,
                         std::string* detail) {
  *detail = "max |v_x| per station: ";
  for (std::size_t k = 0; k < v.size(); ++k) {
    *detail += (k ? ", " : "") + WithError(v[k], se[k], "m/s");
  }
  if (v.size() < 3) {
    *detail += " (needs 3 stations or more)";
    return "not applicable";
  }
  const std::size_t peak = std::max_element(v.begin(), v.end()) - v.begin();
  *detail += "; steps of";
  bool ok = peak > 0 && peak + 1 < v.size();
  for (std::size_t k = 1; k < v.size(); ++k) {
    *detail +=
        fmt::format("{} {:+.1f}", k > 1 ? "," : "", Sigmas(v[k], se[k], v[k - 1], se[k - 1]));
    ok = ok && (k <= peak ? v[k] > v[k - 1] : v[k] < v[k - 1]);
  }
  *detail += fmt::format(" standard errors, the largest at station {}", peak + 1);
  return ok ? "pass" : "fail";
}

std::string Monotone(const std::vector<double>& rpm, const std::vector<double>& v,
                     const std::vector<double>& se, bool increasing, const char* unit,
                     std::string* detail) {
  *detail = "";
  for (std::size_t k = 0; k < v.size(); ++k) {
    *detail += (k ? ", " : "") + fmt::format("{:g} rpm: ", rpm[k]) + WithError(v[k], se[k], unit);
  }
  if (v.size() < 2) {
    *detail += " (needs 2 rates or more)";
    return "not applicable";
  }
  *detail += "; steps of";
  for (std::size_t k = 1; k < v.size(); ++k) {
    const double step = increasing ? Sigmas(v[k], se[k], v[k - 1], se[k - 1])
                                   : Sigmas(v[k - 1], se[k - 1], v[k], se[k]);
    *detail += fmt::format("{} {:+.1f}", k > 1 ? "," : "", step);
  }
  *detail += " standard errors";
  for (std::size_t k = 1; k < v.size(); ++k) {
    if (increasing ? !(v[k] > v[k - 1]) : !(v[k] < v[k - 1])) return "fail";
  }
  return "pass";
}

// The peer's series against ours at the coordinates both have (the same sampling grid).
PeerAgreement Agreement(const Series& ours, const Series& peer, double factor, double k_sigma) {
  PeerAgreement a;
  double sum = 0, sum2 = 0;
  int within = 0;
  for (std::size_t i = 0; i < ours.coord.size(); ++i) {
    const auto j = std::find_if(peer.coord.begin(), peer.coord.end(),
                                [&](double c) { return std::abs(c - ours.coord[i]) < 1e-9; });
    if (j == peer.coord.end()) continue;
    const std::size_t k = static_cast<std::size_t>(j - peer.coord.begin());
    const double d = peer.dem[k] - ours.dem[i];
    const double sigma = factor * std::hypot(ours.dem_se[i], peer.dem_se[k]);
    ++a.points;
    sum += d;
    sum2 += d * d;
    const double sigmas = sigma > 0 ? std::abs(d) / sigma : (d == 0 ? 0.0 : 1e9);
    a.max_sigmas = std::max(a.max_sigmas, sigmas);
    within += sigmas <= k_sigma;
  }
  if (a.points > 0) {
    a.rms = std::sqrt(sum2 / a.points);
    a.bias = sum / a.points;
    a.within_fraction = static_cast<double>(within) / a.points;
  }
  a.within = a.points > 0 && within == a.points;
  return a;
}

InputFile Describe(const std::string& role, const std::string& path, double rpm) {
  InputFile f;
  f.role = role;
  f.path = path;
  f.rpm = rpm;
  f.sha256 = Sha256OfFile(path);
  f.bytes = std::filesystem::file_size(path);
  if (path.size() > 3 && path.substr(path.size() - 3) == ".h5") {
    try {
      const H5File h = H5File::OpenReadOnly(path);
      if (h.HasAttribute("/", "kind")) f.kind = h.GetStringAttribute("/", "kind");
      if (h.HasAttribute("/", "program_version")) {
        f.program_version = h.GetStringAttribute("/", "program_version");
      }
    } catch (const std::exception&) {
    }
  }
  return f;
}

}  // namespace

// The runs of other codes (compare.runs[i].peers), into result->peers.
void ComparePeers(const CompareOptions& options, CompareResult* result,
                  const ProgressCallback& progress);

CompareResult Compare(const CompareOptions& options, const ProgressCallback& progress) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(options.config_source + ": compare." + why);
  if (options.runs.empty()) throw InputError(options.config_source + ": compare.runs is empty");
  CompareResult result;
  result.options = options;
  const std::string& src = options.config_source;

  // Read everything first so that every missing piece is named before any work.
  std::vector<std::size_t> order(options.runs.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return options.runs[a].rpm < options.runs[b].rpm;
  });
  std::vector<std::string> missing;
  for (std::size_t k : order) {
    const RunInputs& run = options.runs[k];
    for (auto [role, path] : {std::pair<const char*, const std::string*>{"piv", &run.piv},
                              {"bed", &run.bed},
                              {"dem", &run.dem},
                              {"piv_geometry", &run.piv_geometry}}) {
      if (path->empty()) {
        if (std::string(role) != "piv_geometry") {
          missing.push_back(
              fmt::format("compare.runs[{}].{} ({} rpm) not given", k, role, run.rpm));
        }
      } else if (!std::filesystem::exists(*path)) {
        missing.push_back(
            fmt::format("{} (compare.runs[{}].{}, {} rpm) not found", *path, k, role, run.rpm));
      }
    }
  }
  for (std::size_t k : order) {
    const RunInputs& run = options.runs[k];
    for (std::size_t j = 0; j < run.peers.size(); ++j) {
      if (!std::filesystem::exists(run.peers[j].dem)) {
        missing.push_back(fmt::format("{} (compare.runs[{}].peers[{}].dem, {}, {} rpm) not found",
                                      run.peers[j].dem, k, j, run.peers[j].name, run.rpm));
      }
    }
  }
  for (const auto& p : options.extra_inputs) {
    if (!std::filesystem::exists(p)) {
      missing.push_back(p + " (compare.extra_inputs) not found");
    } else if (!std::filesystem::is_regular_file(p)) {
      missing.push_back(p + " (compare.extra_inputs) is not a regular file");
    }
  }
  if (!missing.empty()) {
    std::string text;
    for (const auto& m : missing) text += (text.empty() ? "" : "; ") + m;
    throw InputError(src + ": missing inputs: " + text);
  }

  std::vector<RateData> data(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t k = order[i];
    const RunInputs& run = options.runs[k];
    ReportProgress(progress, {"compare: reading", static_cast<std::int64_t>(i),
                              static_cast<std::int64_t>(order.size()), run.piv});
    RateData& r = data[i];
    r.run = &run;
    r.piv = internal::ReadPiv(run, src, k);
    r.bed_product = internal::ReadBed(run, src, k);
    r.dem = internal::ReadDem(run, src, k);
    const std::vector<double> bed_se(r.bed_product.height.size(), r.bed_product.se_m);
    r.bed_exp =
        internal::BandProfile(r.bed_product.z, r.bed_product.x, r.bed_product.height, bed_se,
                              r.bed_product.valid, options.band_centre_m, options.band_width_m);
    r.bed_dem = internal::BandProfile(r.dem.z, r.dem.x, r.dem.bed, r.dem.bed_se, r.dem.bed_valid,
                                      options.band_centre_m, options.band_width_m);
    for (auto [role, path] : {std::pair<const char*, const std::string*>{"piv", &run.piv},
                              {"piv_geometry", &run.piv_geometry},
                              {"bed", &run.bed},
                              {"dem", &run.dem}}) {
      if (!path->empty()) result.inputs.push_back(Describe(role, *path, run.rpm));
    }
  }
  if (!src.empty() && std::filesystem::exists(src)) {
    result.inputs.push_back(Describe("config", src, -1));
  }
  for (const auto& p : options.extra_inputs) result.inputs.push_back(Describe("extra", p, -1));

  // The streamwise shift, found on the lowest rate present (the non-rotating case when there).
  if (options.auto_shift) {
    const RateData& ref = data.front();
    const AlignmentPoints points = ExperimentAlignmentPoints(ref, options);
    double best = std::numeric_limits<double>::infinity(), best_s = 0;
    const int n = SampleCount(options.search_max_m - options.search_min_m, options.search_step_m,
                              src + ": compare.alignment's search");
    for (int k = 0; k <= n; ++k) {
      const double s = options.search_min_m + k * options.search_step_m;
      const double m = Mismatch(ref, points, options, s);
      result.shift_grid_m.push_back(s);
      result.mismatch.push_back(m);
      if (m >= 0 && m < best) {
        best = m;
        best_s = s;
      }
    }
    if (!std::isfinite(best)) {
      throw InputError(fmt::format(
          "{}: experiment and DEM at {} rpm ({}, {}) do not overlap for any streamwise shift in "
          "[{}, {}] m (need {:.0f} % of the experiment's points)",
          src, ref.run->rpm, ref.run->piv, ref.run->dem, options.search_min_m, options.search_max_m,
          100 * options.min_overlap_fraction));
    }
    // Parabola through the best grid point and its neighbours; kept only if it is better.
    const auto at = std::find(result.shift_grid_m.begin(), result.shift_grid_m.end(), best_s) -
                    result.shift_grid_m.begin();
    if (at > 0 && at + 1 < static_cast<long>(result.mismatch.size()) &&
        result.mismatch[at - 1] >= 0 && result.mismatch[at + 1] >= 0) {
      const double a = result.mismatch[at - 1], b = result.mismatch[at],
                   c = result.mismatch[at + 1];
      const double denom = a - 2 * b + c;
      if (denom > 0) {
        const double s = best_s + 0.5 * options.search_step_m * (a - c) / denom;
        const double m = Mismatch(ref, points, options, s);
        if (m >= 0 && m < best) {
          best = m;
          best_s = s;
        }
      }
    }
    result.shift_m = best_s;
    result.shift_source = fmt::format(
        "auto: minimum of the bed-height and centreline streamwise-velocity mismatch at {} rpm "
        "over [{}, {}] m in steps of {} m (mismatch {:.3g})",
        ref.run->rpm, options.search_min_m, options.search_max_m, options.search_step_m, best);
  } else {
    result.shift_m = options.shift_m;
    result.shift_source = "given (compare.alignment.shift)";
  }
  const double shift = result.shift_m;

  // Rotation axis: the same distance from the origin in experiment and every DEM run.
  result.axis.experiment_z_m = options.experiment_axis_z_m;
  bool axis_ok = true;
  for (const RateData& r : data) {
    result.axis.dem_z_m.push_back(r.dem.z_axis_m - shift);
    if (options.experiment_axis_z_m &&
        std::abs(r.dem.z_axis_m - shift - *options.experiment_axis_z_m) >
            options.axis_tolerance_m) {
      axis_ok = false;
    }
  }
  if (!options.experiment_axis_z_m) {
    result.axis.status = "not checked";
    result.axis.detail =
        "the experiment's axis position is not given (compare.experiment.axis_z); DEM axis at " +
        Join(result.axis.dem_z_m, "m") + " in the experiment's frame";
    result.notes.push_back("rotation axis not checked: compare.experiment.axis_z not given");
  } else {
    result.axis.status = axis_ok ? "pass" : "fail";
    result.axis.detail = fmt::format(
        "experiment axis at z = {:.4g} m; DEM axis (dem.chute.z_axis - shift) at {}; tolerance "
        "{:.3g} m",
        *options.experiment_axis_z_m, Join(result.axis.dem_z_m, "m"), options.axis_tolerance_m);
  }

  // Sampling and metrics.
  bool all_pass = axis_ok;
  std::vector<std::string> failures;
  if (!axis_ok) failures.push_back("rotation axis position differs");
  for (std::size_t i = 0; i < data.size(); ++i) {
    const RateData& r = data[i];
    ReportProgress(progress, {"compare: sampling", static_cast<std::int64_t>(i),
                              static_cast<std::int64_t>(data.size()), ""});
    RateResult rate;
    rate.rpm = r.run->rpm;
    rate.inputs = *r.run;
    rate.inputs.alignment = r.piv.alignment;
    rate.dem_axis_z_m = r.dem.z_axis_m;
    rate.piv_px_per_m = r.piv.px_per_m;
    rate.piv_dt_s = r.piv.dt_s;
    rate.piv_uncertainty = r.piv.uncertainty;
    rate.dem_uncertainty = r.dem.uncertainty;
    rate.snapshot = r.dem.last_snapshot;
    rate.snapshot_time_s = r.dem.last_snapshot_time;
    rate.pass = true;
    for (double z : options.stations_m) {
      StationResult st;
      st.z_m = z;
      SampleStation(r, options, shift, &st);
      const std::string where =
          fmt::format("{} and {}: {:g} rpm at z = {:g} m", r.run->piv, r.run->dem, rate.rpm, z);
      st.streamwise_metrics = Score(st.streamwise, options.streamwise, options.k_sigma, "m/s",
                                    where + ", streamwise velocity");
      st.spanwise_metrics = Score(st.spanwise, options.spanwise, options.k_sigma, "m/s",
                                  where + ", spanwise velocity");
      st.pass = st.streamwise_metrics.pass && st.spanwise_metrics.pass;
      if (!st.pass) {
        std::string what;
        if (st.streamwise_metrics.points == 0) {
          what = "no data";
        } else {
          if (!st.streamwise_metrics.pass) what = "streamwise velocity";
          if (!st.spanwise_metrics.pass)
            what += std::string(what.empty() ? "" : ", ") + "spanwise velocity";
        }
        failures.push_back(fmt::format("{:g} rpm at z = {:g} m: {}", rate.rpm, z, what));
      }
      rate.pass = rate.pass && st.pass;
      const auto [exp_max, exp_se] = LargestMagnitude(st.spanwise.exp, st.spanwise.exp_se);
      const auto [dem_max, dem_se] = LargestMagnitude(st.spanwise.dem, st.spanwise.dem_se);
      rate.max_spanwise_exp.push_back(exp_max);
      rate.max_spanwise_exp_se.push_back(exp_se);
      rate.max_spanwise_dem.push_back(dem_max);
      rate.max_spanwise_dem_se.push_back(dem_se);
      rate.stations.push_back(std::move(st));
    }
    rate.bed = SampleBed(r, options, shift);
    rate.bed_metrics =
        Score(rate.bed, options.bed_height, options.k_sigma, "m",
              fmt::format("{} and {}: {:g} rpm, bed height", r.run->bed, r.run->dem, rate.rpm));
    if (!rate.bed_metrics.pass) {
      failures.push_back(fmt::format("{:g} rpm: bed height{}", rate.rpm,
                                     rate.bed_metrics.points == 0 ? " (no data)" : ""));
    }
    rate.pass = rate.pass && rate.bed_metrics.pass;
    all_pass = all_pass && rate.pass;
    result.notes.push_back(
        fmt::format("{:g} rpm: {}; {}", rate.rpm, r.piv.uncertainty, r.dem.uncertainty));
    result.rates.push_back(std::move(rate));
  }
  // Centre bed height over the z range every rate has in common (so rates compare like with like).
  double lo = -std::numeric_limits<double>::infinity(), hi = -lo;
  for (const RateResult& r : result.rates) {
    if (r.bed.coord.empty()) continue;
    lo = std::max(lo, r.bed.coord.front());
    hi = std::min(hi, r.bed.coord.back());
  }
  for (RateResult& r : result.rates) {
    double e = 0, d = 0, e_se = 0, d_se = 0;
    int n = 0;
    for (std::size_t k = 0; k < r.bed.coord.size(); ++k) {
      if (r.bed.coord[k] < lo - 1e-12 || r.bed.coord[k] > hi + 1e-12) continue;
      e += r.bed.exp[k];
      d += r.bed.dem[k];
      e_se += r.bed.exp_se[k];
      d_se += r.bed.dem_se[k];
      ++n;
    }
    r.centre_bed_exp = n ? e / n : 0;
    r.centre_bed_dem = n ? d / n : 0;
    r.centre_bed_exp_se = n ? e_se / n : 0;
    r.centre_bed_dem_se = n ? d_se / n : 0;
  }

  // The paper's qualitative findings (section 4), for experiment and DEM separately.
  {
    QualitativeCheck q;
    q.name = "spanwise_rise_then_fall";
    q.finding =
        "the magnitude of the spanwise velocity first increases and then decreases along "
        "the chute (rotating cases)";
    std::vector<std::string> se, sd, de, dd;
    for (const RateResult& r : result.rates) {
      if (r.rpm == 0) continue;
      std::string a, b;
      se.push_back(RiseThenFall(r.max_spanwise_exp, r.max_spanwise_exp_se, &a));
      sd.push_back(RiseThenFall(r.max_spanwise_dem, r.max_spanwise_dem_se, &b));
      de.push_back(fmt::format("{:g} rpm: {}", r.rpm, a));
      dd.push_back(fmt::format("{:g} rpm: {}", r.rpm, b));
    }
    auto combine = [](const std::vector<std::string>& s) -> std::string {
      if (s.empty() ||
          std::all_of(s.begin(), s.end(), [](const auto& v) { return v == "not applicable"; })) {
        return "not applicable";
      }
      return std::any_of(s.begin(), s.end(), [](const auto& v) { return v == "fail"; }) ? "fail"
                                                                                        : "pass";
    };
    q.exp_status = combine(se);
    q.dem_status = combine(sd);
    for (const auto& s : de) q.exp_detail += (q.exp_detail.empty() ? "" : "; ") + s;
    for (const auto& s : dd) q.dem_detail += (q.dem_detail.empty() ? "" : "; ") + s;
    if (de.empty()) q.exp_detail = q.dem_detail = "no rotating case";
    result.qualitative.push_back(q);
  }
  std::vector<double> rpms, span_e, span_d, bed_e, bed_d, span_e_se, span_d_se, bed_e_se, bed_d_se;
  for (const RateResult& r : result.rates) {
    rpms.push_back(r.rpm);
    const auto [e, e_se] = LargestMagnitude(r.max_spanwise_exp, r.max_spanwise_exp_se);
    const auto [d, d_se] = LargestMagnitude(r.max_spanwise_dem, r.max_spanwise_dem_se);
    span_e.push_back(e);
    span_e_se.push_back(e_se);
    span_d.push_back(d);
    span_d_se.push_back(d_se);
    bed_e.push_back(r.centre_bed_exp);
    bed_e_se.push_back(r.centre_bed_exp_se);
    bed_d.push_back(r.centre_bed_dem);
    bed_d_se.push_back(r.centre_bed_dem_se);
  }
  {
    QualitativeCheck q;
    q.name = "spanwise_max_grows_with_rate";
    q.finding = "the maximum spanwise velocity increases with the rotation rate";
    q.exp_status = Monotone(rpms, span_e, span_e_se, true, "m/s", &q.exp_detail);
    q.dem_status = Monotone(rpms, span_d, span_d_se, true, "m/s", &q.dem_detail);
    result.qualitative.push_back(q);
  }
  {
    QualitativeCheck q;
    q.name = "centre_bed_falls_with_rate";
    q.finding = "the bed height at the centre decreases as the rotation rate increases";
    q.exp_status = Monotone(rpms, bed_e, bed_e_se, false, "m", &q.exp_detail);
    q.dem_status = Monotone(rpms, bed_d, bed_d_se, false, "m", &q.dem_detail);
    if (std::isfinite(lo) && std::isfinite(hi)) {
      q.exp_detail += fmt::format(" (mean over z in [{:.4g}, {:.4g}] m)", lo, hi);
      q.dem_detail += fmt::format(" (mean over z in [{:.4g}, {:.4g}] m)", lo, hi);
    }
    result.qualitative.push_back(q);
  }

  result.pass = all_pass;
  if (all_pass) {
    result.verdict = "pass";
  } else {
    std::string text;
    for (const auto& f : failures) text += (text.empty() ? "" : "; ") + f;
    result.verdict = "fail: " + text;
  }
  ComparePeers(options, &result, progress);
  return result;
}

void ComparePeers(const CompareOptions& options, CompareResult* result,
                  const ProgressCallback& progress) {
  std::vector<std::string> names;
  for (const RunInputs& run : options.runs) {
    for (const PeerRun& p : run.peers) {
      if (std::find(names.begin(), names.end(), p.name) == names.end()) names.push_back(p.name);
    }
  }
  for (const std::string& name : names) {
    // The peer in our DEM's place, at the rates it has, with our alignment.
    CompareOptions po = options;
    po.runs.clear();
    for (std::size_t k = 0; k < options.runs.size(); ++k) {
      for (const PeerRun& p : options.runs[k].peers) {
        if (p.name != name) continue;
        RunInputs run = options.runs[k];
        run.dem = p.dem;
        run.peers.clear();
        po.runs.push_back(run);
      }
    }
    po.auto_shift = false;
    po.shift_m = result->shift_m;
    const CompareResult pr = Compare(po, progress);
    PeerResult peer;
    peer.name = name;
    peer.rates = pr.rates;
    peer.qualitative = pr.qualitative;
    peer.pass = pr.pass;
    peer.verdict = pr.verdict;
    const double f = options.peer_scatter_factor, k = options.k_sigma;
    for (const RateResult& theirs : pr.rates) {
      const auto ours = std::find_if(result->rates.begin(), result->rates.end(),
                                     [&](const RateResult& r) { return r.rpm == theirs.rpm; });
      PeerRate a;
      a.rpm = theirs.rpm;
      for (std::size_t s = 0; s < theirs.stations.size(); ++s) {
        a.z_m.push_back(theirs.stations[s].z_m);
        a.streamwise.push_back(
            Agreement(ours->stations[s].streamwise, theirs.stations[s].streamwise, f, k));
        a.spanwise.push_back(
            Agreement(ours->stations[s].spanwise, theirs.stations[s].spanwise, f, k));
      }
      a.bed = Agreement(ours->bed, theirs.bed, f, k);
      const double sigma = f * std::hypot(ours->centre_bed_dem_se, theirs.centre_bed_dem_se);
      a.centre_bed_sigmas =
          sigma > 0 ? (theirs.centre_bed_dem - ours->centre_bed_dem) / sigma : 0.0;
      peer.agreement.push_back(a);
      result->inputs.push_back(Describe("dem peer " + name, theirs.inputs.dem, theirs.rpm));
    }
    result->peers.push_back(peer);
  }
}

}  // namespace chutelab::compare
