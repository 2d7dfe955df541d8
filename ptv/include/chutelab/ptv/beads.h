// Coloured tracer beads among beads of the same size and brightness, as the paper's lab films
// them (blue glass among clear glass, every bead in view): the colours fitted to the recording,
// a tracer signal in which only tracers show, tracer images found by their outline, and sphere
// centres fitted to those outlines in several cameras.
//
//   const BeadColours colours = FitBeadColours(first_frames, {});  // the caller logs Describe()
//   std::vector<BeadImage> found = DetectTracerBeads(frame, colours, {});
//   SphereFit centre = FitSphereCentre(cameras, outlines, bead_radius_m, start);
//
// Why outlines: a partly hidden sphere's visible part has its centroid off the projected centre
// (toward the unhidden side), and centroids triangulated from several views put the point
// between the sphere's centre and its surface. The visible part of the outline still lies on the
// sphere's silhouette, and the tangent cone of a sphere of known radius fixes its centre.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <map>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "chutelab/calibration/camera_model.h"

namespace chutelab::ptv {

// The colours as directions in BGR space (unit vectors; shading scales a colour, it does not
// turn it). The tracer signal is the pixel's component along `axis`, which is orthogonal to the
// bulk beads' colour and to white (when the bulk is not itself near white): bulk beads, the grey
// wall and specular highlights (white on glass) give no or little signal, a tracer gives
// `contrast` times its brightness.
struct BeadColours {
  Eigen::Vector3d bulk = Eigen::Vector3d::Constant(1 / std::sqrt(3.0));
  Eigen::Vector3d tracer = Eigen::Vector3d::UnitX();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  double contrast = 0;  // axis . tracer: sine of the tracer's angle to bulk and white
  // The bulk's component orthogonal to the tracer colour: where it beats the tracer signal,
  // a pixel is more bulk than tracer (used to tell a tracer's outline from its shading).
  Eigen::Vector3d bulk_axis = Eigen::Vector3d::UnitY();
  double bulk_contrast = 0;
  double tracer_pixel_share = 0;   // of the coloured pixels fitted, the tracers' share
  std::int64_t pixels_fitted = 0;  // pixels bright enough to carry a colour
  std::string Describe() const;    // one line for the log
};

struct BeadColourOptions {
  // Pixels whose mean channel is below this fraction of the image's full scale (the gaps between
  // beads) carry no reliable colour and are left out of the fit.
  double min_brightness = 0.08;
  // A pixel counts as a tracer's in the fit when its colour is at least this far (degrees) from
  // the colours the signal ignores (bulk, white), and beyond the bulk pixels' own scatter.
  double min_angle_deg = 3;
  bool IsValid(std::string* why) const;
};

// Fits the bulk colour (the dominant one) and the tracers' (the pixels far from the bulk and
// white, all to one side) to the frames (CV_8UC3 or CV_16UC3, BGR). InputError if the frames
// are not colour, carry too few coloured pixels, or show no second colour.
BeadColours FitBeadColours(std::span<const cv::Mat> frames, const BeadColourOptions& options);
// The same from known RGB albedos (a renderer's, or a lab's measured ones).
BeadColours BeadColoursFromRgb(const Eigen::Vector3d& bulk_rgb, const Eigen::Vector3d& tracer_rgb);

// CV_32FC1: each pixel's component along colours.axis, in image counts.
cv::Mat TracerSignal(const cv::Mat& bgr, const BeadColours& colours);

struct BeadDetectionOptions {
  // Outline edges must rise above this many times the signal's noise (the robust spread of the
  // tracer signal over the frame, mostly bulk beads), in gradient terms.
  double edge_snr = 6;
  // Blobs of tracer signal: pixels above this many noise sigmas.
  double blob_snr = 5;
  // Radius of a tracer image (px); 0: from the frame (the median radius of the circles that show
  // most of their outline in the largest blobs), then accepted within [0.85, 1.15] times it.
  double min_radius_px = 0;
  double max_radius_px = 0;
  // A circle is a tracer image when edge points cover at least this share of its perimeter
  // (below half, its centre is refitted at the frame's typical radius).
  double min_arc_share = 0.2;
  // Edge points within this distance (px) of a circle belong to it.
  double inlier_px = 0.6;
  bool IsValid(std::string* why) const;
};

// One tracer image: the circle fitted to the visible part of its outline, the outline points
// that fitted it (sub-pixel edge points, the rest of the outline hidden by neighbours), and the
// centroid of its blob of signal, the estimate blob-based trackers use.
struct BeadImage {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // px
  double radius_px = 0;
  double arc_share = 0;  // share of the perimeter with outline points, in (0, 1]
  double rms_px = 0;     // outline points' RMS distance from the circle
  std::vector<Eigen::Vector2d> outline;
  Eigen::Vector2d blob_centroid = Eigen::Vector2d::Zero();  // signal-weighted, px
  float peak = 0;                                           // brightest signal in the blob (counts)
};

struct BeadDetectionStats {
  double noise = 0;        // robust sigma of the signal (counts)
  double radius_px = 0;    // typical tracer image radius (estimated), or the given range's centre
  int blobs = 0;           // connected regions of tracer signal
  int edge_points = 0;     // sub-pixel outline points in them
  int rejected_blobs = 0;  // blobs in which no circle met min_arc_share
  // The calling thread's CPU time (s) per stage: the tracer signal, its noise and blobs; the
  // outline points; the circle search (with the radius estimate); the blob centroids.
  double signal_s = 0, edges_s = 0, circles_s = 0, centroids_s = 0;
};

// Tracer images in a colour frame (CV_8UC3 or CV_16UC3, BGR): blobs of tracer signal, their
// sub-pixel outline points (edges with no tracer outside them), circles fitted to those. A blob
// of touching tracers gives one circle each.
std::vector<BeadImage> DetectTracerBeads(const cv::Mat& bgr, const BeadColours& colours,
                                         const BeadDetectionOptions& options,
                                         BeadDetectionStats* stats = nullptr);

// The 3-D centre of a sphere of known radius from its outline points in the cameras that see it.
// In each camera the sphere's silhouette is the ellipse {q : (q - p)^T (J J^T)^-1 (q - p) = r^2},
// p the projected centre and J the projection's Jacobian there (the tangent cone to second order
// in radius / distance); the centre minimises the outline points' distances to their ellipses
// (Gauss-Newton from `start`). An offset of the outline (px, outward positive) common to all
// views is held at `offset_px`, or fitted beside the centre when it is NaN: an edge detector that
// put the outline inside or outside the silhouette would read as a change of size, i.e. of
// depth. DetectTracerBeads's outlines have none (the bead test measures it on whole tracers),
// and with part of an outline hidden a free offset trades against the centre.
struct SphereFit {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double offset_px = 0;  // the outline offset used (fitted or held)
  double rms_px = 0;     // outline points' RMS distance from the fitted silhouettes
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // from the residual scatter, m^2
  int points = 0;
  bool converged = false;
};
SphereFit FitSphereCentre(std::span<const calibration::CameraModel* const> cameras,
                          std::span<const std::vector<Eigen::Vector2d>> outlines, double radius_m,
                          const Eigen::Vector3d& start, double offset_px = 0);

// The bed's surface as its triplets show it: tracers that all three cameras above a bed see lie
// in its top layer. The median world Z (the plate normal, toward the cameras) of the triplets in
// square cells across X, Y, accumulated over the frames. A tracer that two cameras see lies in
// that layer too; a pair's point far below the surface around it would be under beads that hide
// it from every camera: two images that do not belong together (a ghost).
class BedSurface {
 public:
  explicit BedSurface(double cell_m);
  void Add(const Eigen::Vector3d& world);
  // The median Z of the triplets in the cell holding (x, y); NaN with fewer than three.
  double HeightAt(double x, double y) const;
  // Whether a pair's point at `world` (two cameras see it) is two images that do not belong
  // together, given the bed around it: more than `max_depth_m` below the surface (beads hide it
  // from every camera), or missing from the third camera only `behind_bead` where the bed is
  // unknown, or more than `diameter_m` above it (nothing lies above the top layer to hide it).
  bool RefusesPair(const Eigen::Vector3d& world, bool behind_bead, double max_depth_m,
                   double diameter_m) const;

 private:
  std::pair<long, long> Cell(double x, double y) const;
  double cell_m_;
  std::map<std::pair<long, long>, std::vector<double>> heights_;
};

}  // namespace chutelab::ptv
