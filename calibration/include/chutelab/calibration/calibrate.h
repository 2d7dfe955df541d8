// Calibrating one camera from its calibration points: candidate models and orders,
// leave-one-plane-out model selection, and the report.
//
//   CalibrateOptions options;                    // model: auto, candidates 2-2-1 ... pinhole
//   CalibrationResult result = Calibrate(points, image_size, options);
//   SaveCameraModel(*result.model, "cam1.yaml");
//   WriteCalibrationReport(result, points, "cam1");   // cam1_report.md, cam1_residuals.png
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "chutelab/calibration/camera_model.h"
#include "chutelab/calibration/fit.h"
#include "chutelab/calibration/pinhole_fit.h"
#include "chutelab/calibration/target.h"
#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"

namespace chutelab::calibration {

enum class ModelChoice { kAuto, kSoloff, kPinhole };
inline constexpr EnumNames<ModelChoice, 3> kModelChoiceNames{{{"auto", ModelChoice::kAuto},
                                                              {"soloff", ModelChoice::kSoloff},
                                                              {"pinhole", ModelChoice::kPinhole}}};

// One candidate model: a Soloff polynomial of some orders, or a pinhole with some distortion.
struct ModelCandidate {
  ModelChoice kind = ModelChoice::kSoloff;  // kSoloff or kPinhole
  SoloffOrders orders;                      // kSoloff
  PinholeDistortion distortion;             // kPinhole
  std::string ToString() const;             // "soloff 3-3-2", "pinhole k1k2p1p2"
  // "soloff 3-3-2", "soloff", "pinhole", "pinhole k1k2p1p2"; false if unknown.
  static bool FromString(const std::string& text, ModelCandidate* candidate);
};

struct CalibrateOptions {
  // auto: cross-validate `candidates` and pick the simplest within noise of the best;
  // soloff/pinhole: fit `soloff_orders` / `pinhole_distortion` only.
  ModelChoice model = ModelChoice::kAuto;
  SoloffOrders soloff_orders;
  PinholeDistortion pinhole_distortion;
  std::vector<std::string> candidates = {"soloff 2-2-1", "soloff 2-2-2", "soloff 3-3-1",
                                         "soloff 3-3-2", "pinhole k1",   "pinhole k1k2p1p2"};
  RobustOptions robust;
  // A candidate is "within noise" of the best if its held-out RMS exceeds the best's by less
  // than `noise_factor` standard errors of the best's held-out RMS (plus 1e-4 px).
  double noise_factor = 2.0;
  // The selected model's held-out RMS must stay below max_held_out_ratio times its in-sample
  // RMS, and every left-out plate's below max_held_out_ratio times the median plate's; an
  // error at or below held_out_floor_px passes. Otherwise the plates disagree (different
  // cameras, a wrong Z, a moved camera) and Calibrate throws InputError.
  double max_held_out_ratio = 4.0;
  double held_out_floor_px = 0.5;
  // A model whose in-sample RMS exceeds this cannot explain the dots at all (plates from
  // different cameras, mismatched dots): InputError rather than a camera file.
  double max_fit_rms_px = 3.0;
  bool IsValid(std::string* why) const;
};

struct SelectionRow {
  std::string model;
  int parameter_count = 0;
  double fit_rms_px = 0;       // over every plane, inliers
  double held_out_rms_px = 0;  // cross-validated; < 0 when the candidate could not be fitted
  std::string note;            // why it was refused, or "selected"
};

struct CalibrationResult {
  std::unique_ptr<CameraModel> model;
  CalibrationSummary summary;  // of the final fit
  std::vector<SelectionRow> selection;
  std::string validation_scheme;  // "leave-one-plane-out (4 planes)" or "5-fold over dots"
  std::string selection_reason;   // one sentence: what was chosen and why
  RobustOptions robust;           // the outlier rule the fit applied
};

// Fits the chosen model (or selects one). Throws InputError if no candidate can be fitted.
CalibrationResult Calibrate(std::span<const CalibrationPoint> points, cv::Size image_size,
                            const CalibrateOptions& options, const ProgressCallback& progress = {});

// Fits one candidate.
std::unique_ptr<CameraModel> FitCandidate(const ModelCandidate& candidate,
                                          std::span<const CalibrationPoint> points,
                                          cv::Size image_size, const RobustOptions& robust,
                                          CalibrationSummary* summary);

// Reads the `calibration` section of a config into options (keys documented in
// docs/cli.md).
void ReadCalibrateOptions(const ConfigNode& node, CalibrateOptions* options);

// `<stem>_report.md` (per-plane RMS/max, selection table and reason, every dot the fit rejected
// with its residual and the rule, every target dot not found with the rule that refused it) and
// `<stem>_residuals.png` (residual vectors over the image, magnified; rejected dots circled in
// red, target dots not found marked by a cross). Returns the two paths.
std::vector<std::string> WriteCalibrationReport(const CalibrationResult& result,
                                                std::span<const CalibrationPoint> points,
                                                const std::string& stem,
                                                std::span<const TargetDotRejection> not_found = {});

}  // namespace chutelab::calibration
