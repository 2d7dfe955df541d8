#include "chutelab/synth/particle_images.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/core/limits.h"

namespace chutelab::synth {
namespace {

// a in u_theta = C/r (1 - exp(-a r^2/r0^2)) such that the maximum lies at r = r0: the root of
// 1 + 2a = exp(a).
constexpr double kLambOseenA = 1.25643;

double FullScale(int bit_depth) { return std::ldexp(1.0, bit_depth) - 1.0; }

bool CheckBitDepth(int bit_depth, std::string* why) {
  if (bit_depth != 8 && bit_depth != 12 && bit_depth != 16) {
    if (why) *why = fmt::format("bit_depth = {}: must be 8, 12 or 16", bit_depth);
    return false;
  }
  return true;
}

// Quantises an image of fractions of full scale, with optional Gaussian noise.
cv::Mat Quantise(const std::vector<double>& level, int width, int height, int bit_depth,
                 double noise_std, std::mt19937_64& rng) {
  const double full = FullScale(bit_depth);
  cv::Mat out(height, width, bit_depth == 8 ? CV_8UC1 : CV_16UC1);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      double value = level[static_cast<std::size_t>(r) * width + c];
      if (noise_std > 0.0) value += noise_std * noise(rng);
      const double counts = std::clamp(std::round(value * full), 0.0, full);
      if (bit_depth == 8) {
        out.at<std::uint8_t>(r, c) = static_cast<std::uint8_t>(counts);
      } else {
        out.at<std::uint16_t>(r, c) = static_cast<std::uint16_t>(counts);
      }
    }
  }
  return out;
}

// Adds a pixel-integrated Gaussian (e^-2 diameter d = 4 sigma) of peak `peak` centred at (x, y).
void AddParticle(std::vector<double>* level, int width, int height, double x, double y, double d,
                 double peak) {
  const double sigma = d / 4.0;
  const double s = std::numbers::sqrt2 * sigma;
  // Integral of the Gaussian over a pixel: peak * 2 pi sigma^2 * Px * Py with Px the fraction of
  // the 1-D Gaussian mass inside the pixel's x extent.
  const double scale = peak * 2.0 * std::numbers::pi * sigma * sigma;
  const int reach = static_cast<int>(std::ceil(3.0 * sigma + 1.0));
  const int c0 = std::max(0, static_cast<int>(std::floor(x)) - reach);
  const int c1 = std::min(width - 1, static_cast<int>(std::floor(x)) + reach + 1);
  const int r0 = std::max(0, static_cast<int>(std::floor(y)) - reach);
  const int r1 = std::min(height - 1, static_cast<int>(std::floor(y)) + reach + 1);
  if (c0 > c1 || r0 > r1) return;
  std::vector<double> px(c1 - c0 + 1);
  for (int c = c0; c <= c1; ++c) {
    px[c - c0] = 0.5 * (std::erf((c + 0.5 - x) / s) - std::erf((c - 0.5 - x) / s));
  }
  for (int r = r0; r <= r1; ++r) {
    const double py = 0.5 * (std::erf((r + 0.5 - y) / s) - std::erf((r - 0.5 - y) / s));
    double* row = level->data() + static_cast<std::size_t>(r) * width;
    for (int c = c0; c <= c1; ++c) row[c] += scale * py * px[c - c0];
  }
}

// The margin around the image from which particles may enter: the largest displacement on the
// image's boundary box plus a particle.
double Margin(const AnalyticFlow& flow, int width, int height, double particle) {
  double largest = 0.0;
  for (int i = 0; i <= 32; ++i) {
    const double t = i / 32.0;
    for (const Eigen::Vector2d& p :
         {Eigen::Vector2d(t * width, 0), Eigen::Vector2d(t * width, height),
          Eigen::Vector2d(0, t * height), Eigen::Vector2d(width, t * height),
          Eigen::Vector2d(t * width, t * height)}) {
      largest = std::max(largest, flow.Displacement(p.x(), p.y()).norm());
    }
  }
  return largest + 2.0 * particle + 2.0;
}

// Sizes are checked before allocation: the two images (double levels) and the area seeded
// around them, which the flow's largest displacement widens (a flow of 1e30 px per pair asks for
// 10^62 px). `what` starts the message.
void CheckRenderSize(const std::string& what, int width, int height, double margin) {
  const double area = static_cast<double>(width) * height;
  std::string problem = SizeProblem(area, 2 * sizeof(double));
  if (!problem.empty()) {
    throw InputError(fmt::format("{}: a {}x{} px image: {}", what, width, height, problem));
  }
  const double seeded = (width + 2 * margin) * (height + 2 * margin);
  problem = SizeProblem(seeded, sizeof(double));
  if (!problem.empty()) {
    throw InputError(fmt::format(
        "{}: the flow moves particles up to {:.3g} px, so {:.3g} px around the image would be "
        "seeded ({}); reduce the displacement or the image size",
        what, margin, seeded, problem));
  }
}

}  // namespace

AnalyticFlow AnalyticFlow::Uniform(double u_px, double v_px) {
  AnalyticFlow flow;
  flow.u_px = u_px;
  flow.v_px = v_px;
  return flow;
}

AnalyticFlow AnalyticFlow::Shear(double rate, double y0_px) {
  AnalyticFlow flow;
  flow.kind = FlowKind::kShear;
  flow.shear_rate = rate;
  flow.y0_px = y0_px;
  return flow;
}

AnalyticFlow AnalyticFlow::Sinusoid(double amplitude_px, double wavelength_px) {
  AnalyticFlow flow;
  flow.kind = FlowKind::kSinusoid;
  flow.amplitude_px = amplitude_px;
  flow.wavelength_px = wavelength_px;
  return flow;
}

AnalyticFlow AnalyticFlow::LambOseen(double x0_px, double y0_px, double peak_px,
                                     double core_radius_px) {
  AnalyticFlow flow;
  flow.kind = FlowKind::kLambOseen;
  flow.x0_px = x0_px;
  flow.y0_px = y0_px;
  flow.peak_px = peak_px;
  flow.core_radius_px = core_radius_px;
  return flow;
}

AnalyticFlow AnalyticFlow::Turbulent(double rms_px, double rms_gradient, std::uint64_t seed,
                                     int mode_count) {
  if (!(rms_px > 0 && rms_gradient > 0 && std::isfinite(rms_px) && std::isfinite(rms_gradient))) {
    throw InputError(fmt::format("turbulent flow: rms_px = {}, rms_gradient = {}: must be > 0",
                                 rms_px, rms_gradient));
  }
  if (mode_count < 1) throw InputError("turbulent flow: at least one mode");
  AnalyticFlow flow;
  flow.kind = FlowKind::kTurbulent;
  flow.rms_px = rms_px;
  flow.rms_gradient = rms_gradient;
  flow.turbulence_seed = seed;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  // Wavenumbers s = k / k0 log-uniform over [1/8, 8]: a mode stands for E(s) ds = E(s) s dln s,
  // and carries a^2 s^2 / 2 of the mean square displacement.
  double sum2 = 0.0, sum4 = 0.0;
  for (int m = 0; m < mode_count; ++m) {
    const double s = std::exp(std::log(8.0) * (2.0 * unit(rng) - 1.0));
    const double angle = 2.0 * std::numbers::pi * unit(rng);
    FlowMode mode;
    mode.k = s * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    mode.phase = 2.0 * std::numbers::pi * unit(rng);
    const double energy = std::pow(s, 4) / std::pow(1.0 + s * s, 3.5);
    mode.amplitude = std::sqrt(2.0 * energy * s) / s;
    sum2 += mode.amplitude * mode.amplitude * s * s;
    sum4 += mode.amplitude * mode.amplitude * std::pow(s, 4);
    flow.modes.push_back(mode);
  }
  // Mean squares over the plane: |u|^2 = sum a^2 k^2 / 2, the gradient's sum a^2 k^4 / 2.
  // Scaling k by c multiplies their ratio by c; the amplitudes then set the RMS.
  const double c = rms_gradient / (rms_px * std::sqrt(sum4 / sum2));
  const double b = rms_px / (c * std::sqrt(0.5 * sum2));
  for (FlowMode& mode : flow.modes) {
    mode.k *= c;
    mode.amplitude *= b;
  }
  return flow;
}

Eigen::Vector2d AnalyticFlow::Displacement(double x_px, double y_px) const {
  Eigen::Vector2d d(u_px, v_px);
  switch (kind) {
    case FlowKind::kUniform:
      break;
    case FlowKind::kShear:
      d.x() += shear_rate * (y_px - y0_px);
      break;
    case FlowKind::kSinusoid: {
      const double k = 2.0 * std::numbers::pi / wavelength_px;
      d.x() += amplitude_px * std::sin(k * y_px);
      d.y() += amplitude_px * std::sin(k * x_px);
      break;
    }
    case FlowKind::kLambOseen: {
      const double dx = x_px - x0_px, dy = y_px - y0_px;
      const double r2 = dx * dx + dy * dy;
      const double r02 = core_radius_px * core_radius_px;
      // u_theta / r, finite at the centre (limit peak (1 + 1/2a) a / r0).
      const double a = kLambOseenA;
      const double c = peak_px * (1.0 + 0.5 / a) * core_radius_px;
      const double omega = r2 < 1e-12 * r02 ? c * a / r02 : c * (-std::expm1(-a * r2 / r02)) / r2;
      d.x() += -omega * dy;
      d.y() += omega * dx;
      break;
    }
    case FlowKind::kTurbulent:
      for (const FlowMode& mode : modes) {
        const double s =
            mode.amplitude * std::sin(mode.k.x() * x_px + mode.k.y() * y_px + mode.phase);
        d.x() -= mode.k.y() * s;
        d.y() += mode.k.x() * s;
      }
      break;
  }
  return d;
}

bool ParticleImageOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (width < 8 || height < 8) return fail(fmt::format("size {}x{}: at least 8x8", width, height));
  if (!(diameter_px >= 0.5 && diameter_px <= 50))
    return fail(fmt::format("diameter_px = {}: must be in [0.5, 50]", diameter_px));
  if (!(density_ppp > 0 && density_ppp <= 1))
    return fail(fmt::format("density_ppp = {}: must be in (0, 1]", density_ppp));
  if (!(peak_intensity > 0 && peak_intensity <= 10))
    return fail(fmt::format("peak_intensity = {}: must be in (0, 10]", peak_intensity));
  if (!(diameter_spread >= 0 && diameter_spread < 1))
    return fail(fmt::format("diameter_spread = {}: must be in [0, 1)", diameter_spread));
  if (!(out_of_plane_loss >= 0 && out_of_plane_loss <= 1))
    return fail(fmt::format("out_of_plane_loss = {}: must be in [0, 1]", out_of_plane_loss));
  if (!(background >= 0 && background < 1))
    return fail(fmt::format("background = {}: must be in [0, 1)", background));
  if (!(noise_std >= 0 && noise_std <= 1))
    return fail(fmt::format("noise_std = {}: must be in [0, 1]", noise_std));
  return CheckBitDepth(bit_depth, why);
}

ImagePair RenderParticlePair(const ParticleImageOptions& options, const AnalyticFlow& flow) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("particle images: " + why);
  const int w = options.width, h = options.height;
  const double margin = Margin(flow, w, h, options.diameter_px);
  CheckRenderSize("particle images", w, h, margin);
  const double ext_w = w + 2 * margin, ext_h = h + 2 * margin;
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const auto count = static_cast<std::size_t>(std::llround(options.density_ppp * ext_w * ext_h));

  std::vector<double> level_a(static_cast<std::size_t>(w) * h, options.background);
  std::vector<double> level_b = level_a;
  // Position across the sheet in [-1, 1]; the out-of-plane motion shifts it by 2 * loss, so that
  // fraction of particles leaves the sheet (and as many enter, at new random places).
  const double dz = 2.0 * options.out_of_plane_loss;
  auto intensity = [&](double z) {
    return options.sheet == SheetProfile::kGaussian ? options.peak_intensity * std::exp(-2 * z * z)
                                                    : options.peak_intensity;
  };
  auto diameter = [&] {
    return std::max(0.5, options.diameter_px * (1.0 + options.diameter_spread * normal(rng)));
  };
  for (std::size_t i = 0; i < count; ++i) {
    const double mx = unit(rng) * ext_w - margin, my = unit(rng) * ext_h - margin;
    const double z = 2.0 * unit(rng) - 1.0;
    const double d = diameter();
    const Eigen::Vector2d f = flow.Displacement(mx, my);
    AddParticle(&level_a, w, h, mx - 0.5 * f.x(), my - 0.5 * f.y(), d, intensity(z));
    double zb = z + dz;
    if (zb <= 1.0) {
      AddParticle(&level_b, w, h, mx + 0.5 * f.x(), my + 0.5 * f.y(), d, intensity(zb));
    } else {
      // A particle that was outside the sheet in image A enters it: a new one in image B.
      zb -= 2.0;
      const double nx = unit(rng) * ext_w - margin, ny = unit(rng) * ext_h - margin;
      const Eigen::Vector2d g = flow.Displacement(nx, ny);
      AddParticle(&level_b, w, h, nx + 0.5 * g.x(), ny + 0.5 * g.y(), d, intensity(zb));
    }
  }
  const double noise = options.noise_std * options.peak_intensity;
  ImagePair pair;
  pair.a = Quantise(level_a, w, h, options.bit_depth, noise, rng);
  pair.b = Quantise(level_b, w, h, options.bit_depth, noise, rng);
  return pair;
}

bool GranularSurfaceOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& text) {
    if (why) *why = text;
    return false;
  };
  if (width < 8 || height < 8) return fail(fmt::format("size {}x{}: at least 8x8", width, height));
  if (!(diameter_min_px >= 2 && diameter_min_px <= diameter_max_px && diameter_max_px <= 64))
    return fail(
        fmt::format("diameter_min_px = {}, diameter_max_px = {}: need 2 <= min <= max <= 64",
                    diameter_min_px, diameter_max_px));
  if (!(packing_fraction > 0.1 && packing_fraction <= 0.95))
    return fail(fmt::format("packing_fraction = {}: must be in (0.1, 0.95]", packing_fraction));
  if (!(ambient >= 0 && diffuse >= 0 && specular >= 0 && ambient + diffuse + specular <= 1.5))
    return fail("ambient, diffuse, specular: must be >= 0 with a sum <= 1.5");
  if (!(shininess >= 1)) return fail(fmt::format("shininess = {}: must be >= 1", shininess));
  if (!(light.norm() > 0 && light.z() > 0)) return fail("light: must point upwards (z > 0)");
  if (!(noise_std >= 0 && noise_std <= 1))
    return fail(fmt::format("noise_std = {}: must be in [0, 1]", noise_std));
  if (supersample < 1 || supersample > 8)
    return fail(fmt::format("supersample = {}: must be in [1, 8]", supersample));
  return CheckBitDepth(bit_depth, why);
}

namespace {

struct Bead {
  double x, y, radius, lift;  // lift: small random height offset, so occlusion is random
};

// A random dense packing: beads dropped at random, then overlaps relaxed by pairwise pushes
// (a cheap stand-in for a jammed packing; a perfect lattice would make correlations periodic).
std::vector<Bead> PackBeads(const GranularSurfaceOptions& o, double x0, double y0, double w,
                            double h, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double mean_r = 0.25 * (o.diameter_min_px + o.diameter_max_px);
  const double mean_area = std::numbers::pi * mean_r * mean_r;
  const auto count = static_cast<std::size_t>(std::ceil(o.packing_fraction * w * h / mean_area));
  std::vector<Bead> beads(count);
  for (auto& b : beads) {
    b.x = x0 + unit(rng) * w;
    b.y = y0 + unit(rng) * h;
    b.radius = 0.5 * (o.diameter_min_px + unit(rng) * (o.diameter_max_px - o.diameter_min_px));
    b.lift = 0.1 * b.radius * unit(rng);
  }
  const double cell = o.diameter_max_px;
  const int nx = std::max(1, static_cast<int>(std::ceil(w / cell)));
  const int ny = std::max(1, static_cast<int>(std::ceil(h / cell)));
  std::vector<std::vector<std::size_t>> grid(static_cast<std::size_t>(nx) * ny);
  for (int iteration = 0; iteration < 40; ++iteration) {
    for (auto& g : grid) g.clear();
    for (std::size_t i = 0; i < beads.size(); ++i) {
      const int cx = std::clamp(static_cast<int>((beads[i].x - x0) / cell), 0, nx - 1);
      const int cy = std::clamp(static_cast<int>((beads[i].y - y0) / cell), 0, ny - 1);
      grid[static_cast<std::size_t>(cy) * nx + cx].push_back(i);
    }
    std::vector<Eigen::Vector2d> push(beads.size(), Eigen::Vector2d::Zero());
    for (std::size_t i = 0; i < beads.size(); ++i) {
      const int cx = std::clamp(static_cast<int>((beads[i].x - x0) / cell), 0, nx - 1);
      const int cy = std::clamp(static_cast<int>((beads[i].y - y0) / cell), 0, ny - 1);
      for (int gy = std::max(0, cy - 1); gy <= std::min(ny - 1, cy + 1); ++gy) {
        for (int gx = std::max(0, cx - 1); gx <= std::min(nx - 1, cx + 1); ++gx) {
          for (std::size_t j : grid[static_cast<std::size_t>(gy) * nx + gx]) {
            if (j == i) continue;
            Eigen::Vector2d d(beads[i].x - beads[j].x, beads[i].y - beads[j].y);
            const double dist = d.norm();
            // Allow 10 % overlap: densely packed beads seen from above hide each other a little.
            const double contact = 0.9 * (beads[i].radius + beads[j].radius);
            if (dist >= contact) continue;
            if (dist < 1e-9) d = Eigen::Vector2d(unit(rng) - 0.5, unit(rng) - 0.5);
            push[i] += 0.5 * (contact - dist) * d.normalized();
          }
        }
      }
    }
    for (std::size_t i = 0; i < beads.size(); ++i) {
      beads[i].x = std::clamp(beads[i].x + push[i].x(), x0, x0 + w);
      beads[i].y = std::clamp(beads[i].y + push[i].y(), y0, y0 + h);
    }
  }
  return beads;
}

std::vector<double> RenderBeads(const GranularSurfaceOptions& o, const std::vector<Bead>& beads,
                                const std::vector<Eigen::Vector2d>& centres) {
  const int ss = o.supersample;
  const int sw = o.width * ss, sh = o.height * ss;
  std::vector<double> depth(static_cast<std::size_t>(sw) * sh, -1e30);
  std::vector<double> shade(static_cast<std::size_t>(sw) * sh, o.gap_intensity);
  const Eigen::Vector3d light = o.light.normalized();
  const Eigen::Vector3d half = (light + Eigen::Vector3d(0, 0, 1)).normalized();
  for (std::size_t i = 0; i < beads.size(); ++i) {
    const double r = beads[i].radius;
    const double cx = centres[i].x(), cy = centres[i].y();
    // Sub-sample (sx, sy) sits at image position ((sx + 0.5) / ss - 0.5, ...).
    const int sx0 = std::max(0, static_cast<int>(std::floor((cx - r + 0.5) * ss)));
    const int sx1 = std::min(sw - 1, static_cast<int>(std::ceil((cx + r + 0.5) * ss)));
    const int sy0 = std::max(0, static_cast<int>(std::floor((cy - r + 0.5) * ss)));
    const int sy1 = std::min(sh - 1, static_cast<int>(std::ceil((cy + r + 0.5) * ss)));
    for (int sy = sy0; sy <= sy1; ++sy) {
      const double dy = (sy + 0.5) / ss - 0.5 - cy;
      for (int sx = sx0; sx <= sx1; ++sx) {
        const double dx = (sx + 0.5) / ss - 0.5 - cx;
        const double rho2 = dx * dx + dy * dy;
        if (rho2 >= r * r) continue;
        const double dz = std::sqrt(r * r - rho2);
        const double top = beads[i].lift + dz;
        const std::size_t k = static_cast<std::size_t>(sy) * sw + sx;
        if (top <= depth[k]) continue;
        depth[k] = top;
        const Eigen::Vector3d normal(dx / r, dy / r, dz / r);
        const double lambert = std::max(0.0, normal.dot(light));
        const double highlight = std::pow(std::max(0.0, normal.dot(half)), o.shininess);
        shade[k] = o.ambient + o.diffuse * lambert + o.specular * highlight;
      }
    }
  }
  std::vector<double> level(static_cast<std::size_t>(o.width) * o.height, 0.0);
  const double norm = 1.0 / (ss * ss);
  for (int sy = 0; sy < sh; ++sy) {
    for (int sx = 0; sx < sw; ++sx) {
      level[static_cast<std::size_t>(sy / ss) * o.width + sx / ss] +=
          norm * shade[static_cast<std::size_t>(sy) * sw + sx];
    }
  }
  return level;
}

}  // namespace

ImagePair RenderGranularSurfacePair(const GranularSurfaceOptions& options,
                                    const AnalyticFlow& flow) {
  std::string why;
  if (!options.IsValid(&why)) throw InputError("granular surface: " + why);
  const double margin = Margin(flow, options.width, options.height, options.diameter_max_px);
  CheckRenderSize("granular surface", options.width, options.height, margin);
  std::mt19937_64 rng(options.seed);
  const std::vector<Bead> beads = PackBeads(options, -margin, -margin, options.width + 2 * margin,
                                            options.height + 2 * margin, rng);
  std::vector<Eigen::Vector2d> at_a(beads.size()), at_b(beads.size());
  for (std::size_t i = 0; i < beads.size(); ++i) {
    const Eigen::Vector2d f = flow.Displacement(beads[i].x, beads[i].y);
    at_a[i] = Eigen::Vector2d(beads[i].x, beads[i].y) - 0.5 * f;
    at_b[i] = Eigen::Vector2d(beads[i].x, beads[i].y) + 0.5 * f;
  }
  ImagePair pair;
  pair.a = Quantise(RenderBeads(options, beads, at_a), options.width, options.height,
                    options.bit_depth, options.noise_std, rng);
  pair.b = Quantise(RenderBeads(options, beads, at_b), options.width, options.height,
                    options.bit_depth, options.noise_std, rng);
  return pair;
}

}  // namespace chutelab::synth
