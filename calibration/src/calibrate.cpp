// Model selection by cross-validation and the calibration report.
#include "chutelab/calibration/calibrate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/image.h"
#include "chutelab/core/output.h"
#include "fit_internal.h"

namespace chutelab::calibration {

std::string ModelCandidate::ToString() const {
  return kind == ModelChoice::kPinhole ? "pinhole " + distortion.ToString()
                                       : "soloff " + orders.ToString();
}

bool ModelCandidate::FromString(const std::string& text, ModelCandidate* candidate) {
  std::istringstream in(text);
  std::string kind, detail, extra;
  in >> kind >> detail >> extra;
  if (!extra.empty()) return false;
  ModelCandidate c;
  if (kind == "soloff") {
    c.kind = ModelChoice::kSoloff;
    if (!detail.empty()) {
      int x = 0, y = 0, z = 0;
      char d1 = 0, d2 = 0;
      std::istringstream orders(detail);
      if (!(orders >> x >> d1 >> y >> d2 >> z) || d1 != '-' || d2 != '-') return false;
      c.orders = {x, y, z};
      if (!c.orders.IsValid(nullptr)) return false;
    }
  } else if (kind == "pinhole") {
    c.kind = ModelChoice::kPinhole;
    if (!detail.empty() && !PinholeDistortion::FromString(detail, &c.distortion)) return false;
  } else {
    return false;
  }
  *candidate = c;
  return true;
}

bool CalibrateOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (!soloff_orders.IsValid(why)) return false;
  if (!robust.IsValid(why)) return false;
  if (!(noise_factor >= 0)) return fail("calibration.noise_factor: must be >= 0");
  if (!(max_held_out_ratio > 1)) return fail("calibration.max_held_out_ratio: must be > 1");
  if (!(held_out_floor_px >= 0)) return fail("calibration.held_out_floor_px: must be >= 0");
  if (!(max_fit_rms_px > 0)) return fail("calibration.max_fit_rms_px: must be > 0");
  if (model == ModelChoice::kAuto && candidates.empty()) {
    return fail("calibration.candidates: must name at least one model for model: auto");
  }
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    ModelCandidate c;
    if (!ModelCandidate::FromString(candidates[i], &c)) {
      return fail(fmt::format(
          "calibration.candidates[{}] = '{}': must be 'soloff X-Y-Z' or 'pinhole TERMS' (TERMS: "
          "none or k1, k2, k3, p1, p2 run together)",
          i, candidates[i]));
    }
  }
  return true;
}

std::unique_ptr<CameraModel> FitCandidate(const ModelCandidate& candidate,
                                          std::span<const CalibrationPoint> points,
                                          cv::Size image_size, const RobustOptions& robust,
                                          CalibrationSummary* summary) {
  if (candidate.kind == ModelChoice::kPinhole) {
    PinholeFitOptions options;
    options.distortion = candidate.distortion;
    options.robust = robust;
    return FitPinhole(points, image_size, options, summary);
  }
  SoloffFitOptions options;
  options.orders = candidate.orders;
  options.robust = robust;
  return FitSoloff(points, image_size, options, summary);
}

namespace {

struct CrossValidation {
  double rms_px = -1;
  int count = 0;
  std::string failure;
};

// `candidate` fitted to `points`, warm-started from the fit of the same candidate to all points
// (`full_model`) with that fit's inlier flags for these points: the rejection rounds then
// usually settle at once, and the pinhole solve starts next to its answer.
std::unique_ptr<CameraModel> FitCandidateFrom(const ModelCandidate& candidate,
                                              std::span<const CalibrationPoint> points,
                                              cv::Size image_size, const RobustOptions& robust,
                                              const CameraModel& full_model,
                                              const std::vector<bool>& inlier) {
  if (candidate.kind == ModelChoice::kPinhole) {
    PinholeFitOptions options;
    options.distortion = candidate.distortion;
    options.robust = robust;
    if (const auto* pinhole = dynamic_cast<const PinholeModel*>(&full_model)) {
      options.start = pinhole->parameters();
    }
    options.start_inlier = inlier;
    return FitPinhole(points, image_size, options, nullptr);
  }
  SoloffFitOptions options;
  options.orders = candidate.orders;
  options.robust = robust;
  options.start_inlier = inlier;
  return FitSoloff(points, image_size, options, nullptr);
}

// One fold of the cross-validation: `candidate` fitted on the points outside fold `f`, its
// squared reprojection errors summed over the fold's points in `mask`.
struct FoldFit {
  double sum_sq = 0;
  int count = 0;
  std::string failure;  // the fit was refused (InputError)
  std::exception_ptr error;
};

FoldFit FitFold(const ModelCandidate& candidate, const CameraModel& full_model,
                const CalibrationSummary& full_summary, std::span<const CalibrationPoint> points,
                const std::vector<int>& fold, int f, const std::vector<bool>& mask,
                cv::Size image_size, const RobustOptions& robust) {
  FoldFit result;
  std::vector<CalibrationPoint> train;
  std::vector<bool> train_inlier;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (fold[i] == f) continue;
    train.push_back(points[i]);
    train_inlier.push_back(full_summary.inlier.empty() || full_summary.inlier[i]);
  }
  std::unique_ptr<CameraModel> model;
  try {
    model = FitCandidateFrom(candidate, train, image_size, robust, full_model, train_inlier);
  } catch (const InputError& e) {
    result.failure = e.what();
    return result;
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (fold[i] != f || !mask[i]) continue;
    result.sum_sq += (model->Project(points[i].world) - points[i].pixel).squaredNorm();
    ++result.count;
  }
  return result;
}

// Held-out RMS over the folds of one candidate.
CrossValidation Combine(std::span<const FoldFit> folds) {
  CrossValidation result;
  double sum_sq = 0;
  for (const FoldFit& f : folds) {
    if (!f.failure.empty()) {
      result.failure = f.failure;
      return result;
    }
    sum_sq += f.sum_sq;
    result.count += f.count;
  }
  result.rms_px = result.count ? std::sqrt(sum_sq / result.count) : -1;
  return result;
}

void CheckFitRms(const std::string& model, double rms_px, const CalibrateOptions& options) {
  if (rms_px > options.max_fit_rms_px) {
    throw InputError(fmt::format(
        "calibration: {} fits the dots with RMS {:.3f} px > calibration.max_fit_rms_px = {:g}: "
        "the plates disagree (plates from different cameras, a wrong Z) or dots are mismatched",
        model, rms_px, options.max_fit_rms_px));
  }
}

// A model that predicts left-out dots many times worse than the dots it was fitted to, or one
// plate many times worse than the others, rests on plates that disagree: refuse it.
void CheckHeldOut(const CalibrationResult& result, int chosen, std::span<const FoldFit> folds,
                  const std::vector<double>& levels, bool by_plane,
                  const CalibrateOptions& options) {
  const SelectionRow& row = result.selection[chosen];
  CheckFitRms(row.model, row.fit_rms_px, options);
  const double ratio = options.max_held_out_ratio, floor = options.held_out_floor_px;
  if (row.held_out_rms_px > floor && row.held_out_rms_px > ratio * row.fit_rms_px) {
    throw InputError(fmt::format(
        "calibration: {} predicts left-out dots with RMS {:.3f} px, {:.1f} times its in-sample "
        "{:.3f} px ({}): the plates disagree (plates from different cameras, a wrong Z, or a "
        "camera moved between plates); limit calibration.max_held_out_ratio = {:g}",
        row.model, row.held_out_rms_px, row.held_out_rms_px / std::max(1e-12, row.fit_rms_px),
        row.fit_rms_px, result.validation_scheme, ratio));
  }
  if (!by_plane || folds.size() < 3) return;
  std::vector<double> rms;
  for (const FoldFit& f : folds) rms.push_back(f.count ? std::sqrt(f.sum_sq / f.count) : 0);
  std::vector<double> sorted = rms;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (std::size_t i = 0; i < rms.size(); ++i) {
    if (rms[i] > floor && rms[i] > ratio * median) {
      throw InputError(fmt::format(
          "calibration: left out, the plate at Z = {:.6g} m is predicted with RMS {:.3f} px, "
          "{:.1f} times the median plate's {:.3f} px: it disagrees with the others (another "
          "camera's image, a wrong Z, or a camera moved); limit calibration.max_held_out_ratio "
          "= {:g}",
          levels[i], rms[i], rms[i] / std::max(1e-12, median), median, ratio));
    }
  }
}

}  // namespace

CalibrationResult Calibrate(std::span<const CalibrationPoint> points, cv::Size image_size,
                            const CalibrateOptions& options, const ProgressCallback& progress) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError(why);
  CalibrationResult result;
  result.robust = options.robust;
  // A forced model is cross-validated like the candidates of `auto`: the held-out check
  // (plates that disagree) holds for it too.
  const bool forced = options.model != ModelChoice::kAuto;
  std::vector<ModelCandidate> candidates(forced ? 1 : options.candidates.size());
  if (forced) {
    candidates[0].kind = options.model;
    candidates[0].orders = options.soloff_orders;
    candidates[0].distortion = options.pinhole_distortion;
  } else {
    for (std::size_t i = 0; i < candidates.size(); ++i) {
      ModelCandidate::FromString(options.candidates[i], &candidates[i]);
    }
  }
  // Full fits first: they tell which candidates the data can determine at all.
  struct Fitted {
    std::unique_ptr<CameraModel> model;
    CalibrationSummary summary;
    std::string failure;
  };
  std::vector<Fitted> full(candidates.size());
  const std::int64_t total = 2 * static_cast<std::int64_t>(candidates.size());
  // A candidate listed twice is fitted once: same_as[i] is the first index with its name.
  std::vector<int> same_as(candidates.size());
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    same_as[i] = static_cast<int>(i);
    for (std::size_t j = 0; j < i; ++j) {
      if (candidates[j].ToString() == candidates[i].ToString()) {
        same_as[i] = static_cast<int>(j);
        break;
      }
    }
  }
  ReportProgress(progress, {"calibration fit", 0, total, "full fits"});
  // The candidates are independent: fit them in parallel (errors kept per candidate).
  std::vector<std::exception_ptr> errors(candidates.size());
  const int candidate_count = static_cast<int>(candidates.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < candidate_count; ++i) {
    if (same_as[i] != i) continue;
    try {
      full[i].model =
          FitCandidate(candidates[i], points, image_size, options.robust, &full[i].summary);
    } catch (const InputError& e) {
      full[i].failure = e.what();
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const Fitted& first = full[same_as[i]];
    if (same_as[i] == static_cast<int>(i)) continue;
    full[i].model = first.model ? first.model->Clone() : nullptr;
    full[i].summary = first.summary;
    full[i].failure = first.failure;
  }
  // Outlier dots are a property of the data: take them from the most flexible candidate that
  // could be fitted, and leave them out of every held-out error.
  int reference = -1;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    if (!full[i].model) continue;
    if (reference < 0 ||
        full[i].summary.parameter_count > full[reference].summary.parameter_count) {
      reference = static_cast<int>(i);
    }
  }
  if (reference < 0) {
    if (forced) throw InputError(full[0].failure);
    std::string reasons;
    for (const auto& f : full) reasons += (reasons.empty() ? "" : "; ") + f.failure;
    throw InputError("calibration: no candidate model can be fitted: " + reasons);
  }
  const std::vector<bool>& mask = full[reference].summary.inlier;

  // Folds: one per plate height if every candidate can still be fitted without one of them,
  // otherwise five interleaved folds over the dots.
  const std::vector<double> levels = DistinctLevels(points);
  int max_z_order = 0;
  bool has_pinhole = false;
  for (const auto& c : candidates) {
    if (c.kind == ModelChoice::kSoloff) max_z_order = std::max(max_z_order, c.orders.z);
    if (c.kind == ModelChoice::kPinhole) has_pinhole = true;
  }
  const int needed = std::max(max_z_order + 2, has_pinhole ? 3 : 2);
  std::vector<int> fold(points.size());
  int fold_count = 0;
  if (static_cast<int>(levels.size()) >= needed) {
    const double tolerance = internal::LevelTolerance(points);
    for (std::size_t i = 0; i < points.size(); ++i) {
      fold[i] = internal::LevelIndex(levels, points[i].world.z(), tolerance);
    }
    fold_count = static_cast<int>(levels.size());
    result.validation_scheme = fmt::format("leave-one-plane-out ({} planes)", fold_count);
  } else {
    fold_count = 5;
    for (std::size_t i = 0; i < points.size(); ++i) fold[i] = static_cast<int>(i % 5);
    result.validation_scheme = fmt::format(
        "5-fold over dots ({} plate heights: leave-one-plane-out needs {} for these candidates)",
        levels.size(), needed);
  }

  std::vector<CrossValidation> cv(candidates.size());
  ReportProgress(
      progress, {"calibration cross-validation", candidate_count, total, result.validation_scheme});
  // Every (candidate, fold) fit is independent: run them in parallel, then sum per candidate.
  std::vector<FoldFit> folds(candidates.size() * fold_count);
  const int task_count = static_cast<int>(folds.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (int task = 0; task < task_count; ++task) {
    const int i = task / fold_count, f = task % fold_count;
    if (same_as[i] != i || !full[i].model) continue;
    try {
      folds[task] = FitFold(candidates[i], *full[i].model, full[i].summary, points, fold, f, mask,
                            image_size, options.robust);
    } catch (...) {
      folds[task].error = std::current_exception();
    }
  }
  for (const auto& f : folds) {
    if (f.error) std::rethrow_exception(f.error);
  }
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    SelectionRow row;
    row.model = candidates[i].ToString();
    if (!full[i].model) {
      row.note = "refused: " + full[i].failure;
      row.held_out_rms_px = -1;
    } else {
      row.parameter_count = full[i].summary.parameter_count;
      row.fit_rms_px = full[i].summary.statistics.rms_px;
      cv[i] = Combine(std::span(folds).subspan(same_as[i] * fold_count, fold_count));
      row.held_out_rms_px = cv[i].rms_px;
      if (cv[i].rms_px < 0) row.note = "not cross-validated: " + cv[i].failure;
    }
    result.selection.push_back(row);
  }
  int best = -1;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    if (cv[i].rms_px < 0) continue;
    if (best < 0 || cv[i].rms_px < cv[best].rms_px) best = static_cast<int>(i);
  }
  int chosen = best;
  double margin = 0;
  if (best >= 0) {
    // Standard error of an RMS over 2N Gaussian components: rms / (2 sqrt(N)).
    margin = options.noise_factor * cv[best].rms_px / (2.0 * std::sqrt(cv[best].count)) + 1e-4;
    for (std::size_t i = 0; i < candidates.size(); ++i) {
      if (cv[i].rms_px < 0 || cv[i].rms_px > cv[best].rms_px + margin) continue;
      const int params = full[i].summary.parameter_count;
      const int chosen_params = full[chosen].summary.parameter_count;
      if (params < chosen_params || (params == chosen_params && cv[i].rms_px < cv[chosen].rms_px)) {
        chosen = static_cast<int>(i);
      }
    }
  } else {
    chosen = reference;  // nothing could be cross-validated: keep the most flexible fit
  }
  result.selection[chosen].note = forced ? "forced" : "selected";
  const std::string chosen_name = candidates[chosen].ToString();
  if (forced) {
    result.selection_reason =
        best < 0 ? fmt::format("{} (forced by calibration.model), not cross-validated: {}",
                               chosen_name, cv[chosen].failure)
                 : fmt::format("{} (forced by calibration.model): held-out RMS {:.4f} px ({})",
                               chosen_name, cv[chosen].rms_px, result.validation_scheme);
  } else if (best < 0) {
    result.selection_reason = fmt::format(
        "{} chosen without cross-validation: no candidate could be fitted on the folds ({})",
        chosen_name, result.validation_scheme);
  } else if (chosen == best) {
    result.selection_reason = fmt::format(
        "{} chosen: lowest held-out RMS ({:.4f} px, {}), and no simpler candidate within the "
        "noise margin of {:.4f} px",
        chosen_name, cv[best].rms_px, result.validation_scheme, margin);
  } else {
    result.selection_reason = fmt::format(
        "{} chosen: held-out RMS {:.4f} px is within the noise margin ({:.4f} px) of the best, "
        "{} at {:.4f} px ({}), with {} fewer parameters",
        chosen_name, cv[chosen].rms_px, margin, candidates[best].ToString(), cv[best].rms_px,
        result.validation_scheme,
        full[best].summary.parameter_count - full[chosen].summary.parameter_count);
  }
  if (best >= 0) {
    CheckHeldOut(result, chosen, std::span(folds).subspan(chosen * fold_count, fold_count), levels,
                 fold_count == static_cast<int>(levels.size()), options);
  } else {
    CheckFitRms(chosen_name, result.selection[chosen].fit_rms_px, options);
  }
  result.model = std::move(full[chosen].model);
  result.summary = std::move(full[chosen].summary);
  ReportProgress(progress, {"calibration", total, total, chosen_name});
  return result;
}

void ReadCalibrateOptions(const ConfigNode& node, CalibrateOptions* options) {
  node.GetEnum("model", &options->model, kModelChoiceNames);
  std::vector<int> orders = {options->soloff_orders.x, options->soloff_orders.y,
                             options->soloff_orders.z};
  node.Child("soloff").Get("orders", &orders);
  if (orders.size() != 3) node.Child("soloff").Fail("orders", "must be three orders [x, y, z]");
  options->soloff_orders = {orders[0], orders[1], orders[2]};
  std::string why;
  if (!options->soloff_orders.IsValid(&why)) node.Child("soloff").Fail("orders", why);
  std::string distortion = options->pinhole_distortion.ToString();
  node.Child("pinhole").Get("distortion", &distortion);
  if (!PinholeDistortion::FromString(distortion, &options->pinhole_distortion)) {
    node.Child("pinhole").Fail("distortion",
                               "must be none or k1, k2, k3, p1, p2 run together (k1k2p1p2)");
  }
  node.Get("candidates", &options->candidates);
  node.Get("noise_factor", &options->noise_factor);
  node.Get("max_held_out_ratio", &options->max_held_out_ratio);
  node.Get("held_out_floor_px", &options->held_out_floor_px);
  node.Get("max_fit_rms_px", &options->max_fit_rms_px);
  const ConfigNode robust = node.Child("robust");
  robust.GetEnum("loss", &options->robust.loss, kRobustLossNames);
  robust.Get("loss_scale_sigma", &options->robust.loss_scale_sigma);
  robust.Get("outlier_sigma", &options->robust.outlier_sigma);
  robust.Get("min_outlier_px", &options->robust.min_outlier_px);
  robust.Get("max_rejection_rounds", &options->robust.max_rejection_rounds);
  robust.Get("max_condition_number", &options->robust.max_condition_number);
  if (!options->IsValid(&why)) throw InputError(node.SourceFor(why) + ": " + why);
}

std::vector<std::string> WriteCalibrationReport(const CalibrationResult& result,
                                                std::span<const CalibrationPoint> points,
                                                const std::string& stem,
                                                std::span<const TargetDotRejection> not_found) {
  const CameraModel& model = *result.model;
  const std::string md_path = stem + "_report.md";
  const std::string png_path = stem + "_residuals.png";
  const FitStatistics& s = model.statistics();

  // Residual vectors, magnified so the largest is 5 % of the image width.
  cv::Size size = model.image_size();
  if (size.width <= 0 || size.height <= 0) {
    double max_x = 1, max_y = 1;
    for (const auto& p : points) {
      max_x = std::max(max_x, p.pixel.x());
      max_y = std::max(max_y, p.pixel.y());
    }
    size = cv::Size(static_cast<int>(max_x) + 2, static_cast<int>(max_y) + 2);
  }
  double max_residual = 1e-12;
  std::vector<Eigen::Vector2d> residuals;
  for (const auto& p : points) {
    residuals.push_back(p.pixel - model.Project(p.world));
    max_residual = std::max(max_residual, residuals.back().norm());
  }
  const double gain = 0.05 * size.width / max_residual;
  cv::Mat canvas(size, CV_8UC3, cv::Scalar(255, 255, 255));
  const auto& inlier = result.summary.inlier;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const bool kept = inlier.empty() || inlier[i];
    const cv::Point2d a(points[i].pixel.x(), points[i].pixel.y());
    const cv::Point2d b = a + gain * cv::Point2d(residuals[i].x(), residuals[i].y());
    const cv::Scalar colour = kept ? cv::Scalar(160, 60, 0) : cv::Scalar(0, 0, 220);
    cv::circle(canvas, a, 2, cv::Scalar(120, 120, 120), cv::FILLED, cv::LINE_AA);
    cv::line(canvas, a, b, colour, 1, cv::LINE_AA);
    if (!kept) cv::circle(canvas, a, 7, colour, 1, cv::LINE_AA);
  }
  for (const auto& r : not_found) {
    const cv::Point2d a(r.predicted.x(), r.predicted.y());
    cv::drawMarker(canvas, a, cv::Scalar(0, 140, 255), cv::MARKER_TILTED_CROSS, 9, 1, cv::LINE_AA);
  }
  cv::putText(canvas,
              fmt::format("{} residuals x {:.0f} (max {:.3f} px); red circle: rejected by the fit; "
                          "orange cross: target dot not found",
                          model.Kind(), gain, max_residual),
              {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  WriteColourImage(png_path, canvas);

  std::ostringstream out;
  out << "# Calibration report: " << model.name() << "\n\n";
  out << "Model: " << result.summary.model << "\n\n" << result.summary.BriefReport() << "\n\n";
  out << "## Reprojection per plane\n\n| Z (m) | dots | RMS (px) | max (px) |\n|---|---|---|---|\n";
  for (const auto& plane : s.planes) {
    out << fmt::format("| {:.6g} | {} | {:.4f} | {:.4f} |\n", plane.z_m, plane.count, plane.rms_px,
                       plane.max_px);
  }
  out << fmt::format("| all | {} | {:.4f} | {:.4f} |\n\n", s.point_count, s.rms_px, s.max_px);
  out << "Rejected dots: " << s.outlier_count
      << ". Condition number: " << fmt::format("{:.3g}", s.condition_number) << ".\n\n";
  if (s.outlier_count > 0) {
    out << fmt::format(
        "## Dots rejected by the fit\n\nRule: residual > max({:g} x sigma, {:g} px) = {:.3f} px "
        "(sigma = {:.3f} px, the robust residual scale of the kept dots).\n\n| x (px) | y (px) | "
        "X (m) | Y (m) | Z (m) | residual (px) |\n|---|---|---|---|---|---|\n",
        result.robust.outlier_sigma, result.robust.min_outlier_px,
        result.summary.outlier_threshold_px, result.summary.outlier_sigma_px);
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (inlier.empty() || inlier[i]) continue;
      out << fmt::format("| {:.2f} | {:.2f} | {:.6g} | {:.6g} | {:.6g} | {:.3f} |\n",
                         points[i].pixel.x(), points[i].pixel.y(), points[i].world.x(),
                         points[i].world.y(), points[i].world.z(), residuals[i].norm());
    }
    out << "\n";
  }
  if (!not_found.empty()) {
    out << "## Target dots not found\n\n| target row | X (m) | Y (m) | Z (m) | predicted x | "
           "predicted y | best SNR | rule |\n|---|---|---|---|---|---|---|---|\n";
    for (const auto& r : not_found) {
      out << fmt::format("| {} | {:.6g} | {:.6g} | {:.6g} | {:.1f} | {:.1f} | {:.1f} | {} |\n",
                         r.target_index + 1, r.world.x(), r.world.y(), r.world.z(), r.predicted.x(),
                         r.predicted.y(), r.snr, r.rule);
    }
    out << "\n";
  }
  out << "## Model selection\n\nValidation: " << result.validation_scheme << "\n\n";
  out << "| model | parameters | fit RMS (px) | held-out RMS (px) | note "
         "|\n|---|---|---|---|---|\n";
  for (const auto& row : result.selection) {
    out << fmt::format("| {} | {} | {} | {} | {} |\n", row.model, row.parameter_count,
                       row.parameter_count ? fmt::format("{:.4f}", row.fit_rms_px) : "-",
                       row.held_out_rms_px >= 0 ? fmt::format("{:.4f}", row.held_out_rms_px) : "-",
                       row.note);
  }
  out << "\n" << result.selection_reason << "\n\n";
  out << "Residual vectors: `" << png_path << "` (magnified " << fmt::format("{:.0f}", gain)
      << " times).\n";
  WriteFileAtomically(md_path, out.str());
  return {md_path, png_path};
}

}  // namespace chutelab::calibration
