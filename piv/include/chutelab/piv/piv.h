// Multipass PIV with symmetric window deformation.
//
//   PivOptions options;                       // the paper's scheme: 32 px / 50 %, then 16 px / 0 %
//   PivSummary summary;
//   PivField field = ProcessPair(a, b, options, /*mask=*/{}, &summary);
//
// Pass 1 correlates the raw images. From then on both images are deformed symmetrically by the
// predictor (the previous result, interpolated smoothly to every pixel): a(p - d/2), b(p + d/2),
// so each window measures only a residual and the displacement is central in time and space
// (Scarano 2002, Meas. Sci. Technol. 13:R1; Astarita 2007, Exp. Fluids 43:859). Each pass may
// repeat; the last one repeats until the largest update is below `tolerance_px`, which drives the
// sub-pixel residual towards zero where the 3-point fit is unbiased (no peak locking).
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "chutelab/core/config.h"
#include "chutelab/core/progress.h"
#include "chutelab/piv/correlation.h"
#include "chutelab/piv/interpolation.h"
#include "chutelab/piv/validation.h"

namespace chutelab::piv {

struct PassOptions {
  int window = 32;       // px, square; any size >= 8 (powers of two are fastest)
  double overlap = 0.5;  // fraction of the window shared by neighbours, in [0, 1)
  int iterations = 1;    // correlations at this pass (the last pass: at most this many)
};

// The paper's scheme (Shirsath et al. 2015): 32x32 px with 50 % overlap, then 16x16 px with no
// overlap, the last pass iterated (at most 3 times) to convergence.
std::vector<PassOptions> PaperPasses();

struct PivOptions {
  std::vector<PassOptions> passes = PaperPasses();
  double tolerance_px = 0.002;  // last pass stops when the RMS change of valid vectors is below
  Subpixel subpixel = Subpixel::kGaussian;
  Interpolation interpolation = Interpolation::kBspline7;
  bool normalised = false;
  // Low-pass filtering of the predictor between iterations (keeps iterations stable; the result
  // at each node is still the smoothed predictor plus the measured residual).
  bool smooth_predictor = true;
  // Per-vector convergence on noisy images. The noise level of a field is the robust spread of the
  // field minus its smoothed self. At the last pass's second iteration, if the RMS update is below
  // the noise level of the first iteration's field, the pass is only moving within the noise
  // (each further iteration feeds the noise back through the deformation and adds error: 5 %
  // noise and 20 % out-of-plane loss, 0.1151 px after one iteration, 0.1238 px after three);
  // then every vector whose update is below the noise level keeps its previous value (for the
  // rest of the pass). Converging passes (gradients, the sub-pixel bias on clean images: updates
  // 1.2 to 3.5 times the noise level) are not affected.
  bool freeze_within_noise = true;
  // Initial search: before the first pass, the first pass's window (no overlap) on images
  // downsampled 2x2, so it spans twice the pixels and sees half the displacement. When at least
  // 5 % of its valid vectors exceed a third of the first window, its field is the first pass's
  // predictor; otherwise it is dropped (nothing changes; the first pass alone is accurate up to
  // about a third of its window). The search runs the same search before itself, on images
  // halved again, as long as they hold the window: a pyramid that holds about a third of the
  // window times 2^levels (the default 32 px: 21 px with one level, 43 px with two, ...; a
  // 1-MP pair has four), each level used only when the one below needs it. Costs about a
  // twelfth of the first pass's correlations.
  bool initial_search = true;
  ValidationOptions validation;
  // Windows whose share of flow pixels (mask != 0) is below this are kInvalid.
  double min_mask_fraction = 0.5;

  // Names the first offending field, e.g. "passes[1].window = 4: must be at least 8".
  bool IsValid(std::string* why) const;
};

// A displacement field on the window-centre grid, image coordinates (px; origin at the centre
// of the top-left pixel, x right, y down). u, v in px per pair; 0 where flag == kInvalid.
struct PivField {
  int nx = 0, ny = 0;
  int window = 0, step = 0;
  std::vector<double> x, y;  // node centres (nx, ny)
  std::vector<float> u, v, peak_ratio;
  std::vector<std::uint8_t> flag;  // Flag values
  std::size_t size() const { return u.size(); }
  std::size_t Index(int i, int j) const { return static_cast<std::size_t>(j) * nx + i; }
};

struct StageSeconds {
  double prepare = 0;    // conversion, B-spline prefilter
  double predictor = 0;  // dense predictor field
  double deform = 0;     // image deformation
  double correlate = 0;  // window extraction, FFT correlation, peak fit
  double validate = 0;   // median test and replacement
  double search = 0;     // the initial search (all its stages)
  double Total() const { return prepare + predictor + deform + correlate + validate + search; }
};

struct PassReport {
  int window = 0, step = 0, nx = 0, ny = 0;
  int iterations = 0;           // correlations done at this pass
  double last_update_px = 0.0;  // RMS change at the last iteration (valid vectors)
  int no_texture = 0;           // windows without contrast (at the last iteration)
  int fallback = 0;             // peaks that needed the parabolic fallback
  ValidationCounts validation;  // at the last iteration
  int frozen = 0;               // vectors that kept their previous value (freeze_within_noise)
  double noise_px = 0.0;        // noise level of the previous field, when compared
};

struct PivSummary {
  std::vector<PassReport> passes;
  bool converged = false;    // the last pass met tolerance_px
  bool search_run = false;   // the initial search ran (enabled and the images large enough)
  bool search_used = false;  // its field was the first pass's predictor
  int search_levels = 0;     // levels used (1: half resolution; 2: that level had its own, ...)
  double search_max_px = 0;  // the largest displacement among its valid vectors
  double search_share = 0;   // share of its valid vectors beyond a third of the first window
  StageSeconds seconds;
  std::string BriefReport() const;
};

// Checks images at the API boundary: single channel, 8- or 16-bit or float (finite), same size and
// depth (names used in messages); mask (optional) of the same size, any integer type, non-zero =
// flow. Throws InputError.
void CheckPairInput(const cv::Mat& a, const std::string& a_name, const cv::Mat& b,
                    const std::string& b_name, const cv::Mat& mask = {},
                    const std::string& mask_name = "mask");

// One image pair. Throws InputError for invalid options or images (too small for the first
// window, different sizes, colour...).
PivField ProcessPair(const cv::Mat& a, const cv::Mat& b, const PivOptions& options,
                     const cv::Mat& mask = {}, PivSummary* summary = nullptr,
                     const ProgressCallback& progress = {});

// Ensemble correlation: for each window, the correlation planes of all pairs are summed before
// the peak fit (one field for the whole set; every pair is deformed by the common predictor).
// `load(k, &a, &b)` provides pair k; it is called once per pass iteration and pair.
using PairLoader = std::function<void(std::size_t index, cv::Mat* a, cv::Mat* b)>;
PivField ProcessEnsemble(std::size_t pair_count, const PairLoader& load, const PivOptions& options,
                         const cv::Mat& mask = {}, PivSummary* summary = nullptr,
                         const ProgressCallback& progress = {});

}  // namespace chutelab::piv
