#include "chutelab/synth/tracers.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "chutelab/core/error.h"

namespace chutelab::synth {

double ChuteStreamOptions::Bottom(double x_m) const {
  const double r2 = radius_m * radius_m - x_m * x_m;
  return radius_m - std::sqrt(std::max(r2, 0.0));
}

double ChuteStreamOptions::Surface(double z_m) const {
  return surface_height_m + surface_slope * z_m +
         surface_amplitude_m * std::sin(2 * std::numbers::pi * z_m / surface_wavelength_m);
}

Eigen::Vector3d ChuteStreamOptions::Position(double x0_m, double eta, double z0_m,
                                             double t_s) const {
  const double z = z0_m + surface_speed_m_s * std::pow(eta, shear_exponent) * t_s;
  const double x = x0_m + drift_m_s * t_s;
  const double bottom = Bottom(x);
  const double y = bottom + eta * std::max(Surface(z) - bottom, 0.0);
  return {x, y, z};
}

namespace {
// Lamb-Oseen: u(r) = Gamma / (2 pi r) (1 - exp(-r^2 / rc^2)); its maximum is at
// r = 1.12091 rc with u = 0.638 Gamma / (2 pi rc) (alpha = 1.25643 in r^2 / r_peak^2 form).
constexpr double kAlpha = 1.25643;
}  // namespace

double VortexOptions::AngularSpeed(double r_m) const {
  const double r = std::max(r_m, 1e-9);
  const double shape = (1 + 1 / (2 * kAlpha)) * (core_radius_m / r) *
                       (1 - std::exp(-kAlpha * r * r / (core_radius_m * core_radius_m)));
  return peak_speed_m_s * shape / r;
}

Eigen::Vector3d VortexOptions::Position(double x0_m, double r_m, double theta0, double t_s) const {
  const double theta = theta0 + AngularSpeed(r_m) * t_s;
  return {x0_m + axial_speed_m_s * t_s, centre_y_m + r_m * std::cos(theta),
          centre_z_m + r_m * std::sin(theta)};
}

namespace {

bool InBox(const TracerSetOptions& set, const Eigen::Vector3d& p) {
  return (p.array() >= set.box_min.array()).all() && (p.array() <= set.box_max.array()).all();
}

// Samples `count` tracers with `position(rng_params, t)`, records their runs inside the box.
template <class Seed, class Path>
std::vector<TruthTrack> Collect(const TracerSetOptions& set, int count, Seed seed, Path path) {
  std::mt19937_64 rng(set.seed);
  std::vector<TruthTrack> tracks;
  std::int64_t next_id = 0;
  for (int n = 0; n < count; ++n) {
    const auto params = seed(rng);
    TruthTrack current;
    bool open = false;
    for (int f = 0; f < set.frames; ++f) {
      const Eigen::Vector3d p = path(params, f * set.dt_s);
      if (InBox(set, p)) {
        if (!open) {
          current = TruthTrack{next_id++, f, {}};
          open = true;
        }
        current.positions.push_back(p);
      } else if (open) {
        tracks.push_back(std::move(current));
        open = false;
      }
    }
    if (open) tracks.push_back(std::move(current));
  }
  // Renumber in order of first frame, so ids are stable and sorted.
  std::stable_sort(tracks.begin(), tracks.end(), [](const TruthTrack& a, const TruthTrack& b) {
    return a.first_frame < b.first_frame;
  });
  for (std::size_t i = 0; i < tracks.size(); ++i) tracks[i].id = static_cast<std::int64_t>(i);
  return tracks;
}

double MeanPerFrame(const std::vector<TruthTrack>& tracks, int frames) {
  double points = 0;
  for (const TruthTrack& t : tracks) points += static_cast<double>(t.positions.size());
  return points / std::max(frames, 1);
}

// Two passes: a trial count, then rescaled to the requested mean inside the box.
template <class Seed, class Path>
std::vector<TruthTrack> Generate(const TracerSetOptions& set, Seed seed, Path path) {
  if (set.tracers < 0 || set.frames < 1 || !(set.dt_s > 0) ||
      !((set.box_max - set.box_min).array() > 0).all()) {
    throw InputError("tracer set: needs tracers >= 0, frames >= 1, dt_s > 0 and box_max > box_min");
  }
  if (set.tracers == 0) return {};
  const int trial = std::max(200, set.tracers);
  const double mean = MeanPerFrame(Collect(set, trial, seed, path), set.frames);
  if (mean <= 0) throw InputError("tracer set: no tracer enters the box; check box and flow");
  const int count = static_cast<int>(std::lround(trial * set.tracers / mean));
  return Collect(set, count, seed, path);
}

}  // namespace

std::vector<TruthTrack> GenerateChuteTracers(const ChuteStreamOptions& flow,
                                             const TracerSetOptions& set) {
  const double duration = set.frames * set.dt_s;
  const double z_lo = set.box_min.z() - flow.surface_speed_m_s * duration;
  const double x_reach = std::abs(flow.drift_m_s) * duration;
  const double x_lo = std::max(set.box_min.x() - x_reach, -flow.radius_m);
  const double x_hi = std::min(set.box_max.x() + x_reach, flow.radius_m);
  auto seed = [=](std::mt19937_64& rng) {
    std::uniform_real_distribution<double> ux(x_lo, x_hi), ue(0.02, 1.0), uz(z_lo, set.box_max.z());
    return Eigen::Vector3d(ux(rng), ue(rng), uz(rng));
  };
  auto path = [&flow](const Eigen::Vector3d& q, double t) {
    return flow.Position(q.x(), q.y(), q.z(), t);
  };
  return Generate(set, seed, path);
}

std::vector<TruthTrack> GenerateVortexTracers(const VortexOptions& flow,
                                              const TracerSetOptions& set) {
  const double duration = set.frames * set.dt_s;
  const double x_reach = std::abs(flow.axial_speed_m_s) * duration;
  const Eigen::Vector3d lo = set.box_min, hi = set.box_max;
  // Radius large enough to cover the box corners seen from the axis.
  double r_max = 0;
  for (double y : {lo.y(), hi.y()}) {
    for (double z : {lo.z(), hi.z()}) {
      r_max = std::max(r_max, std::hypot(y - flow.centre_y_m, z - flow.centre_z_m));
    }
  }
  auto seed = [=](std::mt19937_64& rng) {
    std::uniform_real_distribution<double> ux(lo.x() - x_reach, hi.x() + x_reach), u01(0, 1),
        ut(0, 2 * std::numbers::pi);
    // Uniform over the disc: r = r_max sqrt(u).
    return Eigen::Vector3d(ux(rng), r_max * std::sqrt(u01(rng)), ut(rng));
  };
  auto path = [&flow](const Eigen::Vector3d& q, double t) {
    return flow.Position(q.x(), q.y(), q.z(), t);
  };
  return Generate(set, seed, path);
}

FrameTruth TruthAtFrame(std::span<const TruthTrack> tracks, std::int64_t frame) {
  FrameTruth out;
  for (const TruthTrack& t : tracks) {
    if (frame < t.first_frame || frame > t.last_frame()) continue;
    out.ids.push_back(t.id);
    out.positions.push_back(t.positions[frame - t.first_frame]);
  }
  return out;
}

namespace {

// Per-tracer constants from its id (splitmix64), in [0, 1).
double Hash01(std::uint64_t id, std::uint64_t salt) {
  std::uint64_t z =
      id * 0x9E3779B97F4A7C15ull + salt * 0xBF58476D1CE4E5B9ull + 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0);
}

}  // namespace

RenderedFrame RenderTracerFrame(const PinholeCamera& camera,
                                std::span<const Eigen::Vector3d> positions,
                                std::span<const std::int64_t> ids,
                                const TracerImageOptions& options, std::uint64_t frame_seed) {
  if (ids.size() != positions.size()) throw InputError("tracer rendering: one id per position");
  if (options.bit_depth != 8 && options.bit_depth != 16) {
    throw InputError("tracer rendering: bit_depth must be 8 or 16");
  }
  if (!(options.sigma_px > 0.2)) throw InputError("tracer rendering: sigma_px must be > 0.2");
  const int w = camera.image_size.width, h = camera.image_size.height;
  RenderedFrame out;
  const std::size_t n = positions.size();
  out.pixel.resize(n);
  out.visible.assign(n, 0);
  std::vector<double> depth(n);
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < n; ++i) {
    depth[i] = camera.Depth(positions[i]);
    out.pixel[i] = camera.Project(positions[i]);
    const Eigen::Vector2d& p = out.pixel[i];
    if (depth[i] > 0 && p.allFinite() && p.x() > -3 && p.y() > -3 && p.x() < w + 2 &&
        p.y() < h + 2) {
      order.push_back(i);
    }
  }
  // Nearest first: a tracer is hidden if a nearer drawn one covers its image centre.
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return depth[a] != depth[b] ? depth[a] < depth[b] : a < b;
  });
  cv::Mat accum(h, w, CV_32F, cv::Scalar(0));
  cv::Mat owner(h, w, CV_32S, cv::Scalar(-1));  // nearest drawn tracer at each pixel centre
  const double r_occ2 = options.occlusion_radius_px * options.occlusion_radius_px;
  std::vector<std::size_t> drawn;
  for (std::size_t i : order) {
    const Eigen::Vector2d& p = out.pixel[i];
    bool hidden = false;
    const int px = static_cast<int>(std::lround(p.x())), py = static_cast<int>(std::lround(p.y()));
    for (int dy = -2; dy <= 2 && !hidden; ++dy) {
      for (int dx = -2; dx <= 2 && !hidden; ++dx) {
        const int x = px + dx, y = py + dy;
        if (x < 0 || y < 0 || x >= w || y >= h) continue;
        const int o = owner.at<int>(y, x);
        if (o >= 0 && (out.pixel[o] - p).squaredNorm() < r_occ2) hidden = true;
      }
    }
    if (hidden) continue;
    const std::uint64_t id = static_cast<std::uint64_t>(ids[i]);
    const double sigma = options.sigma_px * (1 + options.sigma_spread * (2 * Hash01(id, 1) - 1));
    const double peak = options.peak * (1 - options.peak_spread * Hash01(id, 2));
    const double s = std::sqrt(2.0) * sigma;
    const double e0 = std::erf(0.5 / s);
    const double amplitude = peak / (e0 * e0);
    const int reach = static_cast<int>(std::ceil(3 * sigma)) + 1;
    std::array<double, 16> ex{}, ey{};
    const int nreach = std::min(2 * reach + 1, 16);
    for (int k = 0; k < nreach; ++k) {
      const double cx = px - reach + k - p.x(), cy = py - reach + k - p.y();
      ex[k] = 0.5 * (std::erf((cx + 0.5) / s) - std::erf((cx - 0.5) / s));
      ey[k] = 0.5 * (std::erf((cy + 0.5) / s) - std::erf((cy - 0.5) / s));
    }
    bool any = false;
    for (int ky = 0; ky < nreach; ++ky) {
      const int y = py - reach + ky;
      if (y < 0 || y >= h) continue;
      for (int kx = 0; kx < nreach; ++kx) {
        const int x = px - reach + kx;
        if (x < 0 || x >= w) continue;
        accum.at<float>(y, x) += static_cast<float>(amplitude * ex[kx] * ey[ky]);
        any = true;
      }
    }
    if (px >= 0 && py >= 0 && px < w && py < h) {
      if (owner.at<int>(py, px) < 0) owner.at<int>(py, px) = static_cast<int>(i);
    }
    const bool inside = p.x() >= -0.5 && p.y() >= -0.5 && p.x() <= w - 0.5 && p.y() <= h - 0.5;
    out.visible[i] = any && inside ? 1 : 0;
    drawn.push_back(i);
  }
  std::mt19937_64 rng(options.seed * 0x9E3779B97F4A7C15ull + frame_seed * 7919 +
                      std::hash<std::string>{}(camera.name));
  std::normal_distribution<float> noise(0.f, static_cast<float>(options.noise_std));
  const float top = options.bit_depth == 8 ? 255.f : 65535.f;
  out.image.create(h, w, options.bit_depth == 8 ? CV_8UC1 : CV_16UC1);
  for (int y = 0; y < h; ++y) {
    const float* a = accum.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      float v = a[x] + static_cast<float>(options.background);
      if (options.noise_std > 0) v += noise(rng);
      v = std::clamp(std::round(v), 0.f, top);
      if (options.bit_depth == 8) {
        out.image.ptr<std::uint8_t>(y)[x] = static_cast<std::uint8_t>(v);
      } else {
        out.image.ptr<std::uint16_t>(y)[x] = static_cast<std::uint16_t>(v);
      }
    }
  }
  return out;
}

}  // namespace chutelab::synth
