// Physics tests of issue 6: impacts, energy, the rotating frame, and a sphere in the chute.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <vector>

#include "chutelab/core/error.h"
#include "chutelab/dem/contact.h"
#include "chutelab/dem/engine.h"
#include "require.h"

namespace chutelab::dem {
namespace {

std::string Sci(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3e", v);
  return buffer;
}

constexpr double kRadius = 1.5e-3;
constexpr double kDensity = 2550;
const double kMass = kDensity * 4.0 / 3.0 * std::numbers::pi * kRadius * kRadius * kRadius;

EngineOptions Quiet() {
  EngineOptions o;
  o.dt_check = DtCheck::kWarn;  // free-flight tests use steps far longer than a contact
  o.gravity = Eigen::Vector3d::Zero();
  o.box_lo = Eigen::Vector3d::Constant(-0.1);
  o.box_hi = Eigen::Vector3d::Constant(0.1);
  return o;
}

ParticleState At(Eigen::Vector3d position, Eigen::Vector3d velocity, std::int64_t id = 1) {
  ParticleState p;
  p.position = position;
  p.velocity = velocity;
  p.radius = kRadius;
  p.density = kDensity;
  p.id = id;
  return p;
}

Wall Floor() {
  Wall w;
  w.kind = Wall::Kind::kPlane;
  w.point = Eigen::Vector3d::Zero();
  w.normal = Eigen::Vector3d::UnitY();
  w.name = "floor";
  return w;
}

double FormulaContactTime(const EngineOptions& o, bool wall) {
  const double m_star = wall ? kMass : kMass / 2;
  const auto c = CoefficientsFromRestitution(wall ? o.particle_wall : o.particle_particle,
                                             wall ? o.k_n_wall : o.k_n_particle, m_star);
  return ContactTime(c.k_n, c.eta_n, m_star);
}

struct Impact {
  double e_n = 0;
  double contact_time = 0;
};

// Head-on impact on the floor; contact start and end are interpolated between steps.
Impact WallImpact(double speed, Integrator integrator) {
  EngineOptions o = Quiet();
  o.integrator = integrator;
  o.dt = FormulaContactTime(o, true) / 50;
  Engine engine(o, {Floor()});
  engine.AddParticles({At({0, kRadius + 0.2 * speed * o.dt, 0}, {0, -speed, 0})});
  double t_in = -1, t_out = -1, prev_gap = engine.Particle(0).position.y() - kRadius;
  for (int s = 0; s < 2000 && t_out < 0; ++s) {
    engine.Step();
    const double gap = engine.Particle(0).position.y() - kRadius;
    const double t = engine.time();
    if (t_in < 0 && gap < 0) t_in = t - o.dt * gap / (gap - prev_gap);
    if (t_in >= 0 && gap >= 0 && prev_gap < 0) t_out = t - o.dt * gap / (gap - prev_gap);
    prev_gap = gap;
  }
  engine.Step(5);
  return {engine.Particle(0).velocity.y() / speed, t_out - t_in};
}

Impact PairImpact(double speed, Integrator integrator) {
  EngineOptions o = Quiet();
  o.integrator = integrator;
  o.dt = FormulaContactTime(o, false) / 50;
  Engine engine(o, {});
  const double start = kRadius + 0.1 * speed * o.dt;
  engine.AddParticles(
      {At({0, start, 0}, {0, -speed / 2, 0}, 1), At({0, -start, 0}, {0, speed / 2, 0}, 2)});
  auto gap_of = [&] {
    const auto a = engine.Particle(0), b = engine.Particle(1);
    return (a.position - b.position).norm() - 2 * kRadius;
  };
  double t_in = -1, t_out = -1, prev_gap = gap_of();
  for (int s = 0; s < 2000 && t_out < 0; ++s) {
    engine.Step();
    const double gap = gap_of();
    const double t = engine.time();
    if (t_in < 0 && gap < 0) t_in = t - o.dt * gap / (gap - prev_gap);
    if (t_in >= 0 && gap >= 0 && prev_gap < 0) t_out = t - o.dt * gap / (gap - prev_gap);
    prev_gap = gap;
  }
  engine.Step(5);
  const auto a = engine.Particle(0), b = engine.Particle(1);
  const double v_sep = (a.velocity - b.velocity).dot((a.position - b.position).normalized());
  return {v_sep / speed, t_out - t_in};
}

TEST(DemImpact, NormalRestitutionAndContactTimeParticleWall) {
  const EngineOptions o = Quiet();
  const double t_c = FormulaContactTime(o, true);
  double worst_e = 0, worst_t = 0;
  for (Integrator integrator : {Integrator::kSymplecticEuler, Integrator::kVelocityVerlet}) {
    for (double v : {0.1, 0.3, 1.0, 3.0}) {
      const Impact impact = WallImpact(v, integrator);
      SCOPED_TRACE(testing::Message()
                   << "v = " << v << ", integrator " << EnumToString(kIntegratorNames, integrator));
      EXPECT_LE(std::abs(impact.e_n / 0.97 - 1), 0.005) << "e_n = " << impact.e_n;
      EXPECT_LE(std::abs(impact.contact_time / t_c - 1), 0.01)
          << "t_c = " << impact.contact_time << " vs " << t_c;
      worst_e = std::max(worst_e, std::abs(impact.e_n / 0.97 - 1));
      worst_t = std::max(worst_t, std::abs(impact.contact_time / t_c - 1));
    }
  }
  RecordProperty("worst_e_n_rel", Sci(worst_e));
  RecordProperty("worst_t_c_rel", Sci(worst_t));
}

TEST(DemImpact, NormalRestitutionAndContactTimeParticleParticle) {
  const EngineOptions o = Quiet();
  const double t_c = FormulaContactTime(o, false);
  double worst_e = 0, worst_t = 0;
  for (Integrator integrator : {Integrator::kSymplecticEuler, Integrator::kVelocityVerlet}) {
    for (double v : {0.1, 0.3, 1.0, 3.0}) {
      const Impact impact = PairImpact(v, integrator);
      worst_e = std::max(worst_e, std::abs(impact.e_n / 0.97 - 1));
      worst_t = std::max(worst_t, std::abs(impact.contact_time / t_c - 1));
      SCOPED_TRACE(testing::Message()
                   << "v = " << v << ", integrator " << EnumToString(kIntegratorNames, integrator));
      EXPECT_LE(std::abs(impact.e_n / 0.97 - 1), 0.005) << "e_n = " << impact.e_n;
      EXPECT_LE(std::abs(impact.contact_time / t_c - 1), 0.01)
          << "t_c = " << impact.contact_time << " vs " << t_c;
    }
  }
  RecordProperty("worst_e_n_rel", Sci(worst_e));
  RecordProperty("worst_t_c_rel", Sci(worst_t));
}

// Tangential restitution of the contact point for an oblique wall impact at 1 m/s, `angle`
// from the normal: beta = -(slip after) / (slip before).
// `gap`: the sphere starts this far above the wall (the phase of the first contact step
// against the time grid moves beta by up to 0.012 near the stick-slip transition).
double ObliqueBeta(double angle_deg, double mu,
                   TangentialModel tangential = TangentialModel::kHistory, double gap = 1e-9) {
  EngineOptions o = Quiet();
  o.integrator = Integrator::kVelocityVerlet;
  o.particle_wall.friction = mu;
  o.particle_wall.tangential = tangential;
  o.dt = 2.5e-7;
  Engine engine(o, {Floor()});
  const double a = angle_deg * std::numbers::pi / 180;
  const Eigen::Vector3d v0(std::sin(a), -std::cos(a), 0);
  engine.AddParticles({At({0, kRadius + gap, 0}, v0)});
  auto slip = [&] {
    const auto p = engine.Particle(0);
    const Eigen::Vector3d n = Eigen::Vector3d::UnitY();
    return (p.velocity + p.omega.cross(-kRadius * n)).x();
  };
  const double before = slip();
  bool touched = false;  // until the sphere has met the wall and left it
  for (int s = 0; s < 20000; ++s) {
    engine.Step();
    const double y = engine.Particle(0).position.y();
    touched = touched || y < kRadius;
    if (touched && y >= kRadius + 1e-6) break;
  }
  return -slip() / before;
}

TEST(DemImpact, ObliqueTangentialRestitutionFollowsRigidBodyReference) {
  double worst = 0;
  for (double mu : {0.22, 0.5}) {
    for (double angle : {5.0, 15.0, 25.0, 35.0, 45.0, 55.0, 65.0, 76.0, 85.0}) {
      const double tan_a = std::tan(angle * std::numbers::pi / 180);
      const double reference = std::min(0.33, -1 + 3.5 * mu * (1 + 0.97) / tan_a);
      const double beta = ObliqueBeta(angle, mu);
      worst = std::max(worst, std::abs(beta - reference));
      EXPECT_LE(std::abs(beta - reference), 0.02)
          << "mu " << mu << ", angle " << angle << ": beta " << beta << " vs " << reference;
    }
  }
  RecordProperty("worst_beta_abs", Sci(worst));
}

// LIGGGHTS 3.8 on the same impacts (bench/dem/liggghts/oblique.py, run here: 1-2 s), its rows
// "angle_deg,mu,e_n,beta,energy_ratio" after a comment line.
struct LiggghtsImpact {
  double angle = 0, mu = 0, e_n = 0, beta = 0;
};
std::vector<LiggghtsImpact> RunLiggghtsObliqueImpacts() {
  const std::string script = std::string(CHUTELAB_SOURCE_DIR) + "/bench/dem/liggghts/oblique.py";
  const std::string csv = testing::TempDir() + "chutelab_oblique_liggghts.csv";
  const std::string command =
      "/usr/bin/python3 '" + script + "' --mu 0.22,0.5 --out '" + csv + "' > /dev/null";
  if (std::system(command.c_str()) != 0) return {};
  std::vector<LiggghtsImpact> rows;
  std::FILE* f = std::fopen(csv.c_str(), "r");
  if (!f) return {};
  char line[512];
  while (std::fgets(line, sizeof line, f)) {
    LiggghtsImpact r;
    if (std::sscanf(line, "%lf,%lf,%lf,%lf", &r.angle, &r.mu, &r.e_n, &r.beta) == 4) {
      rows.push_back(r);
    }
  }
  std::fclose(f);
  return rows;
}

// history_spring_cap is LIGGGHTS's law: the same impacts give its rebound within 0.01 at
// 5-85 deg (what remains is LIGGGHTS's lever arm r - delta/2 where ours is r: 0.008 while
// sticking), where the default law (the cap on the total force) differs by up to 0.3 in the
// partly sticking range (45 deg at mu 0.22, 65 deg at mu 0.5).
TEST(DemImpact, SpringCapFollowsLiggghtsOnObliqueImpacts) {
  const bool have = std::system("command -v liggghts > /dev/null 2>&1") == 0;
  CHUTELAB_REQUIRE(have, "liggghts (Debian package liggghts)");
  const std::vector<LiggghtsImpact> rows = RunLiggghtsObliqueImpacts();
  ASSERT_EQ(rows.size(), 18u) << "bench/dem/liggghts/oblique.py gave no full table";
  double worst = 0, worst_default = 0;
  std::string table;  // "mu angle LIGGGHTS spring_cap default" per impact, for the record
  for (const LiggghtsImpact& r : rows) {
    // oblique.py starts each sphere 10 um above the wall.
    const double beta = ObliqueBeta(r.angle, r.mu, TangentialModel::kHistorySpringCap, 1e-5);
    worst = std::max(worst, std::abs(beta - r.beta));
    const double beta_default = ObliqueBeta(r.angle, r.mu, TangentialModel::kHistory, 1e-5);
    worst_default = std::max(worst_default, std::abs(beta_default - r.beta));
    char row[96];
    std::snprintf(row, sizeof row, "%g %g %.4f %.4f %.4f; ", r.mu, r.angle, r.beta, beta,
                  beta_default);
    table += row;
    EXPECT_LE(std::abs(beta - r.beta), 0.01)
        << "mu " << r.mu << ", angle " << r.angle << ": beta " << beta << ", LIGGGHTS " << r.beta;
    EXPECT_NEAR(r.e_n, 0.97, 0.005) << "LIGGGHTS e_n at " << r.angle << " deg";
  }
  // The two laws differ where the test can see it.
  EXPECT_GE(worst_default, 0.1);
  RecordProperty("worst_beta_vs_liggghts", Sci(worst));
  RecordProperty("worst_beta_default_law_vs_liggghts", Sci(worst_default));
  RecordProperty("beta_mu_angle_liggghts_spring_cap_default", table);
}

// A few particles in a closed box (six planes).
std::vector<Wall> Box(double half) {
  std::vector<Wall> walls;
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {-1.0, 1.0}) {
      Wall w;
      w.point = Eigen::Vector3d::Zero();
      w.point[axis] = sign * half;
      w.normal = Eigen::Vector3d::Zero();
      w.normal[axis] = -sign;
      walls.push_back(w);
    }
  }
  return walls;
}

std::vector<ParticleState> Gas(int per_side, double spacing, double speed, unsigned seed) {
  std::vector<ParticleState> out;
  std::uint64_t state = seed;
  auto uniform = [&] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) / 9007199254740992.0 * 2 - 1;
  };
  std::int64_t id = 1;
  for (int i = 0; i < per_side; ++i) {
    for (int j = 0; j < per_side; ++j) {
      for (int k = 0; k < per_side; ++k) {
        const Eigen::Vector3d r((i - (per_side - 1) / 2.0) * spacing,
                                (j - (per_side - 1) / 2.0) * spacing,
                                (k - (per_side - 1) / 2.0) * spacing);
        ParticleState p = At(r, speed * Eigen::Vector3d(uniform(), uniform(), uniform()), id++);
        p.omega = 50 * Eigen::Vector3d(uniform(), uniform(), uniform());
        out.push_back(p);
      }
    }
  }
  return out;
}

// Total energy with the gravity potential measured from the box floor at y = -half, so that the
// relative error is relative to the energy the particles actually have.
double EnergyAboveFloor(const Engine& engine, double half) {
  double floor_offset = 0;
  for (double m : engine.mass()) floor_offset += m * 9.81 * half;
  return engine.Energies().Total() + floor_offset;
}

TEST(DemEnergy, ElasticFrictionlessBoxConservesEnergy) {
  EngineOptions o = Quiet();
  o.gravity = Eigen::Vector3d(0, -9.81, 0);
  o.integrator = Integrator::kVelocityVerlet;
  o.particle_particle.restitution_normal = 1;
  o.particle_particle.tangential = TangentialModel::kNone;
  o.particle_wall.restitution_normal = 1;
  o.particle_wall.tangential = TangentialModel::kNone;
  o.dt = FormulaContactTime(o, false) / 50;
  Engine engine(o, Box(0.01));
  engine.AddParticles(Gas(3, 0.005, 0.5, 7));
  const double e0 = EnergyAboveFloor(engine, 0.01);
  double worst = 0;
  for (int k = 0; k < 100; ++k) {
    engine.Step(1000);
    worst = std::max(worst, std::abs(EnergyAboveFloor(engine, 0.01) / e0 - 1));
  }
  EXPECT_GT(engine.stats().rebuilds, 10);  // the particles did move and collide
  EXPECT_LE(worst, 1e-4) << "after " << engine.step() << " steps";
  RecordProperty("worst_energy_rel", Sci(worst));
}

TEST(DemEnergy, DampedFrictionalRunClosesEnergyBalance) {
  EngineOptions o = Quiet();
  o.gravity = Eigen::Vector3d(0, -9.81, 0);
  o.integrator = Integrator::kVelocityVerlet;
  o.track_energy = true;
  o.particle_particle.restitution_normal = 0.8;
  o.particle_particle.friction = 0.3;
  o.particle_wall.restitution_normal = 0.7;
  o.particle_wall.friction = 0.4;
  o.dt = FormulaContactTime(o, false) / 50;
  Engine engine(o, Box(0.01));
  engine.AddParticles(Gas(3, 0.005, 0.5, 11));
  const double e0 = EnergyAboveFloor(engine, 0.01);
  double worst = 0;
  for (int k = 0; k < 100; ++k) {
    engine.Step(1000);
    worst = std::max(worst, std::abs(EnergyAboveFloor(engine, 0.01) / e0 - 1));
  }
  const EnergyReport end = engine.Energies();
  EXPECT_GT(end.dissipated, 0.1 * e0);  // the run did dissipate
  EXPECT_LE(worst, 1e-3) << "dissipated " << end.dissipated << " of " << e0;
  RecordProperty("worst_balance_rel", Sci(worst));
  RecordProperty("dissipated_fraction", Sci(end.dissipated / e0));
}

// Exact motion of a free particle seen from the frame rotating at omega about the axis through
// `axis`: a straight line in the inertial frame, turned back by -omega t.
Eigen::Vector3d FreeParticleExact(const Eigen::Vector3d& omega, const Eigen::Vector3d& axis,
                                  const Eigen::Vector3d& r0, const Eigen::Vector3d& v0, double t) {
  const Eigen::Vector3d v_inertial = v0 + omega.cross(r0 - axis);
  const Eigen::Vector3d r_inertial = r0 + v_inertial * t;
  const Eigen::AngleAxisd turn_back(-omega.norm() * t, omega.normalized());
  return axis + turn_back * (r_inertial - axis);
}

Eigen::Vector3d ChuteUp(double inclination_deg) {
  const double th = inclination_deg * std::numbers::pi / 180;
  return {0, std::cos(th), -std::sin(th)};
}

double FreeParticleError(double rpm, Integrator integrator, double dt) {
  EngineOptions o = Quiet();
  o.box_lo = Eigen::Vector3d::Constant(-10);
  o.box_hi = Eigen::Vector3d::Constant(10);
  o.integrator = integrator;
  o.dt = dt;
  o.frame_omega = rpm * 2 * std::numbers::pi / 60 * ChuteUp(25);
  o.axis_point = {0, 0, -0.035};
  Engine engine(o, {});
  const Eigen::Vector3d r0(0.01, 0.02, 0.3), v0(0.05, 0.1, 1.0);
  engine.AddParticles({At(r0, v0)});
  const double revolution = 2 * std::numbers::pi / o.frame_omega.norm();
  const auto steps = static_cast<std::int64_t>(std::round(revolution / dt));
  double worst = 0;
  for (int k = 0; k < 10; ++k) {
    engine.Step(steps / 10);
    const Eigen::Vector3d exact =
        FreeParticleExact(o.frame_omega, o.axis_point, r0, v0, engine.time());
    worst = std::max(worst,
                     (engine.Particle(0).position - exact).norm() / (exact - o.axis_point).norm());
  }
  return worst;
}

TEST(DemFrame, FreeParticleFollowsInertialLineOverOneRevolution) {
  const double error = FreeParticleError(16, Integrator::kVelocityVerlet, 1e-4);
  EXPECT_LE(error, 1e-6);
  RecordProperty("relative_error", Sci(error));
}

TEST(DemFrame, ExtremeRotationRateStaysExact) {
  // 600 rpm (Omega dt = 6e-4 rad per step): still the exact inertial line.
  EXPECT_LE(FreeParticleError(600, Integrator::kVelocityVerlet, 1e-5), 1e-6);
}

TEST(DemFrame, FreeSphereSpinPrecessesAtMinusOmega) {
  EngineOptions o = Quiet();
  o.integrator = Integrator::kSymplecticEuler;
  o.dt = 1e-4;
  o.frame_omega = 16 * 2 * std::numbers::pi / 60 * ChuteUp(25);
  Engine engine(o, {});
  ParticleState p = At({0, 0, 0}, {0, 0, 0});
  const Eigen::Vector3d up = ChuteUp(25);
  p.omega = 100 * Eigen::Vector3d::UnitX() + 30 * up;
  engine.AddParticles({p});
  const double revolution = 2 * std::numbers::pi / o.frame_omega.norm();
  double worst_direction = 0, worst_norm = 0;
  for (int k = 0; k < 8; ++k) {
    engine.Step(static_cast<std::int64_t>(revolution / o.dt / 8));
    const Eigen::Vector3d w = engine.Particle(0).omega;
    const Eigen::AngleAxisd turn(-o.frame_omega.norm() * engine.time(), up);
    const Eigen::Vector3d exact = turn * p.omega;
    worst_direction = std::max(worst_direction, (w - exact).norm() / exact.norm());
    worst_norm = std::max(worst_norm, std::abs(w.norm() / p.omega.norm() - 1));
  }
  EXPECT_LE(worst_direction, 1e-6);
  RecordProperty("direction_error", Sci(worst_direction));
  RecordProperty("norm_error", Sci(worst_norm));
  EXPECT_LE(worst_norm, 1e-10);  // Cayley keeps |w| exactly; this is round-off over 37 500 steps
}

// The chute of the paper: semi-cylinder R = 35 mm, axis at y = R, inclined 25 deg, rotating
// about the lab vertical through (0, 0, -0.035).
EngineOptions ChuteOptions(double rpm) {
  EngineOptions o;
  const double th = 25 * std::numbers::pi / 180;
  o.gravity = 9.81 * Eigen::Vector3d(0, -std::cos(th), std::sin(th));
  o.frame_omega = rpm * 2 * std::numbers::pi / 60 * ChuteUp(25);
  o.axis_point = {0, 0, -0.035};
  o.box_lo = {-0.04, -0.005, -0.05};
  o.box_hi = {0.04, 0.08, 1.0};
  return o;
}

Wall Chute() {
  Wall w;
  w.kind = Wall::Kind::kSemiCylinder;
  w.point = {0, 0.035, 0};
  w.radius = 0.035;
  w.name = "chute";
  return w;
}

TEST(DemChute, FrictionlessSphereSlidingDownRotatingChuteMatchesOde) {
  EngineOptions o = ChuteOptions(16);
  o.particle_wall.tangential = TangentialModel::kNone;
  o.integrator = Integrator::kVelocityVerlet;
  Engine engine(o, {Chute()});
  const double overlap = kMass * 9.81 * std::cos(25 * std::numbers::pi / 180) / o.k_n_wall;
  const Eigen::Vector3d r0(0, kRadius - overlap, 0.05), v0(0, 0, 0.5);
  engine.AddParticles({At(r0, v0)});
  const double duration = 0.3;
  engine.Step(static_cast<std::int64_t>(std::round(duration / o.dt)));

  // Independent integration: the centre moves on the cylinder rho = R - a; coordinates
  // (phi, z), centre = (rho sin phi, R - rho cos phi, z); RK4.
  const double R = 0.035, rho = R - kRadius;
  auto accel = [&](const Eigen::Vector4d& s) {  // s = (phi, z, phi', z')
    const double phi = s[0];
    const Eigen::Vector3d r(rho * std::sin(phi), R - rho * std::cos(phi), s[1]);
    const Eigen::Vector3d e_phi(std::cos(phi), std::sin(phi), 0);
    const Eigen::Vector3d v = rho * s[2] * e_phi + s[3] * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d a = o.gravity + FrameAcceleration(o.frame_omega, o.axis_point, r, v);
    return Eigen::Vector4d(s[2], s[3], a.dot(e_phi) / rho, a.z());
  };
  Eigen::Vector4d s(0, r0.z(), 0, v0.z());
  const double h = 1e-5;
  for (int k = 0; k < static_cast<int>(std::round(duration / h)); ++k) {
    const Eigen::Vector4d k1 = accel(s), k2 = accel(s + 0.5 * h * k1), k3 = accel(s + 0.5 * h * k2),
                          k4 = accel(s + h * k3);
    s += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  const Eigen::Vector3d ode(rho * std::sin(s[0]), R - rho * std::cos(s[0]), s[1]);
  const Eigen::Vector3d dem = engine.Particle(0).position;
  EXPECT_GT(std::abs(ode.x()), 1e-3);  // Coriolis did push the sphere sideways
  EXPECT_LE((dem - ode).norm(), 1e-5) << "DEM " << dem.transpose() << " ODE " << ode.transpose();
  RecordProperty("distance_m", Sci((dem - ode).norm()));
  RecordProperty("sideways_m", Sci(ode.x()));
}

TEST(DemHardCases, ParticleRestingInChuteCornerDoesNotCreepOrGainEnergy) {
  EngineOptions o = ChuteOptions(0);
  Wall end;
  end.kind = Wall::Kind::kPlane;
  end.point = {0, 0, 0.1};
  end.normal = {0, 0, -1};
  end.name = "outlet wall";
  Engine engine(o, {Chute(), end});
  engine.AddParticles({At({0, kRadius, 0.1 - kRadius}, {0, 0, 0})});
  engine.Step(100000);  // settle
  const Eigen::Vector3d settled = engine.Particle(0).position;
  const double e_settled = engine.Energies().Total();
  engine.Step(900000);
  const ParticleState end_state = engine.Particle(0);
  EXPECT_LE((end_state.position - settled).norm(), 1e-9);
  EXPECT_LE(engine.Energies().Total() - e_settled, 1e-12);
  EXPECT_LE(end_state.velocity.norm(), 1e-6);
}

TEST(DemHardCases, OverlappingInsertionIsRefused) {
  Engine engine(Quiet(), {});
  engine.AddParticles({At({0, 0, 0}, {0, 0, 0}, 1)});
  try {
    engine.AddParticles({At({0.002, 0, 0}, {0, 0, 0}, 2)});
    FAIL() << "overlap accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("overlaps"), std::string::npos) << e.what();
  }
  EXPECT_EQ(engine.size(), 1u);
}

TEST(DemHardCases, TimeStepTooLargeForStiffness) {
  EngineOptions o = Quiet();
  o.dt_check = DtCheck::kRefuse;
  o.dt = 1e-5;  // t_c = 5e-5 s between particles: 5 steps per contact
  Engine engine(o, {});
  try {
    engine.AddParticles({At({0, 0, 0}, {0, 0, 0})});
    FAIL() << "coarse dt accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dem.dt"), std::string::npos) << e.what();
  }
  o.dt_check = DtCheck::kWarn;
  Engine warned(o, {});
  warned.AddParticles({At({0, 0, 0}, {0, 0, 0})});
  EXPECT_EQ(warned.stats().warnings.size(), 1u);
}

TEST(DemHardCases, EscapingParticlesAreRemovedAndCounted) {
  EngineOptions o = Quiet();
  Sink outlet;
  outlet.point = {0, 0, 0.05};
  outlet.normal = {0, 0, 1};
  outlet.name = "outlet";
  Engine engine(o, {}, {outlet});
  engine.AddParticles({At({0, 0, 0}, {0, 0, 10}, 1), At({0, 0.01, 0}, {0, 10, 0}, 2),
                       At({0, -0.01, 0}, {0, 0, 0}, 3)});
  engine.Step(10000);
  EXPECT_EQ(engine.size(), 1u);
  EXPECT_EQ(engine.Particle(0).id, 3);
  EXPECT_EQ(engine.stats().escaped, 1);
  EXPECT_EQ(engine.sink_counts()[0].particles, 1);
  EXPECT_NEAR(engine.sink_counts()[0].mass, kMass, 1e-15);
}

TEST(DemHardCases, ZeroOrNegativeParametersAreRefused) {
  auto expect_refused = [](EngineOptions o, const std::string& key) {
    try {
      Engine engine(o, {});
      FAIL() << key << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  EngineOptions o = Quiet();
  o.k_n_particle = 0;
  expect_refused(o, "particle_particle.k_n");
  o = Quiet();
  o.k_n_wall = -1;
  expect_refused(o, "particle_wall.k_n");
  o = Quiet();
  o.dt = 0;
  expect_refused(o, "dem.dt");
  o = Quiet();
  o.particle_wall.friction = -0.1;
  expect_refused(o, "particle_wall.mu");
  Engine engine(Quiet(), {});
  ParticleState p = At({0, 0, 0}, {0, 0, 0});
  p.radius = -1e-3;
  EXPECT_THROW(engine.AddParticles({p}), InputError);
  p.radius = kRadius;
  p.density = 0;
  EXPECT_THROW(engine.AddParticles({p}), InputError);
}

TEST(DemHardCases, RestitutionOutsideUnitIntervalIsRefused) {
  for (double e : {0.0, -0.5, 1.2}) {
    EngineOptions o = Quiet();
    o.particle_particle.restitution_normal = e;
    EXPECT_THROW(Engine(o, {}), InputError) << "e_n = " << e;
    o = Quiet();
    o.particle_wall.restitution_tangential = e;
    EXPECT_THROW(Engine(o, {}), InputError) << "e_t = " << e;
  }
  EngineOptions o = Quiet();
  o.particle_particle.restitution_normal = 1.0;  // the closed end of the interval is allowed
  EXPECT_NO_THROW(Engine(o, {}));
}

TEST(DemHardCases, NonFiniteStateStopsNamingParticleAndStep) {
  Engine engine(Quiet(), {});
  engine.AddParticles({At({0, 0, 0}, {0, 0, 0}, 5), At({0.01, 0, 0}, {0, 0, 0}, 7)});
  engine.Step(3);
  ParticleState p = engine.Particle(1);
  const std::int64_t id = p.id;
  p.velocity.x() = std::numeric_limits<double>::quiet_NaN();
  engine.SetParticle(1, p);
  try {
    engine.Step(10);
    FAIL() << "NaN not detected";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("particle id " + std::to_string(id)), std::string::npos) << message;
    EXPECT_NE(message.find("step 4"), std::string::npos) << message;
  }
}

// A heap of particles settling with friction: used for determinism and restart checks.
Engine Heap() {
  EngineOptions o = Quiet();
  o.gravity = Eigen::Vector3d(0, -9.81, 0);
  o.dt = 2.5e-6;
  o.parallel_min_particles = 0;  // use every thread even for this small heap
  Engine engine(o, Box(0.012));
  engine.AddParticles(Gas(6, 0.0031, 1.0, 3));
  return engine;
}

TEST(DemEngine, ResultsDoNotDependOnThreadCount) {
  const int saved = omp_get_max_threads();
  std::vector<ParticleState> result[2];
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    Engine engine = Heap();
    std::int64_t contacts = 0;
    for (int k = 0; k < 40; ++k) {
      engine.Step(100);
      contacts += engine.stats().contacts + engine.stats().wall_contacts;
    }
    EXPECT_GT(contacts, 200);
    result[threads - 1] = engine.Particles();
  }
  omp_set_num_threads(saved);
  ASSERT_EQ(result[0].size(), result[1].size());
  for (std::size_t i = 0; i < result[0].size(); ++i) {
    EXPECT_EQ(result[0][i].id, result[1][i].id);
    EXPECT_EQ(result[0][i].position, result[1][i].position) << "particle " << i;
    EXPECT_EQ(result[0][i].omega, result[1][i].omega) << "particle " << i;
  }
}

// The same with rotation and a removal sink (the general integration path), and with the thread
// count changed between Step calls (the work parts are made again, the forces kept).
TEST(DemEngine, ResultsDoNotDependOnThreadsWhenRotatingRemovingOrSwitching) {
  const int saved = omp_get_max_threads();
  auto make = [] {
    EngineOptions o = Quiet();
    o.gravity = Eigen::Vector3d(0, -9.81, 0);
    o.frame_omega = Eigen::Vector3d(0, 40, 0);  // rad/s, far beyond the lab's 1.7
    o.integrator = Integrator::kVelocityVerlet;
    o.dt = 2.5e-6;
    o.parallel_min_particles = 0;
    std::vector<Wall> walls = Box(0.012);
    walls.erase(walls.begin() + 1);  // open at x = +0.012: particles leave into the sink
    Sink outlet;
    outlet.point = Eigen::Vector3d(0.0125, 0, 0);
    outlet.normal = Eigen::Vector3d::UnitX();
    Engine engine(o, walls, {outlet});
    engine.AddParticles(Gas(6, 0.0031, 1.0, 5));
    return engine;
  };
  std::vector<ParticleState> result[2];
  std::int64_t removed[2] = {0, 0};
  for (int run : {0, 1}) {
    Engine engine = make();
    for (int k = 0; k < 30; ++k) {
      omp_set_num_threads(run == 0 ? 1 : 1 + k % 2);
      engine.Step(100);
    }
    result[run] = engine.Particles();
    removed[run] = engine.sink_counts()[0].particles;
  }
  omp_set_num_threads(saved);
  EXPECT_GT(removed[0], 0);
  EXPECT_EQ(removed[0], removed[1]);
  ASSERT_EQ(result[0].size(), result[1].size());
  for (std::size_t i = 0; i < result[0].size(); ++i) {
    EXPECT_EQ(result[0][i].id, result[1][i].id);
    EXPECT_EQ(result[0][i].position, result[1][i].position) << "particle " << i;
    EXPECT_EQ(result[0][i].velocity, result[1][i].velocity) << "particle " << i;
    EXPECT_EQ(result[0][i].omega, result[1][i].omega) << "particle " << i;
  }
}

// Velocity Verlet fuses the closing half kick of a step with the opening one of the next; a
// Step call ends with the closing one alone. The state must not depend on how the steps are
// split into calls, also in the rotating frame and with a sink (the frame kernels).
TEST(DemEngine, StateDoesNotDependOnHowStepsAreSplit) {
  EngineOptions o = Quiet();
  o.gravity = Eigen::Vector3d(0, -9.81, 0);
  o.frame_omega = Eigen::Vector3d(0.5, 20, 0);
  o.integrator = Integrator::kVelocityVerlet;
  o.dt = 2.5e-6;
  std::vector<Wall> walls = Box(0.012);
  walls.erase(walls.begin() + 1);
  Sink outlet;
  outlet.point = Eigen::Vector3d(0.0125, 0, 0);
  outlet.normal = Eigen::Vector3d::UnitX();
  std::vector<ParticleState> result[2];
  for (int run : {0, 1}) {
    Engine engine(o, walls, {outlet});
    engine.AddParticles(Gas(5, 0.0031, 1.0, 9));
    if (run == 0) {
      engine.Step(1500);
    } else {
      for (int k = 0; k < 1500; k += 1 + k % 7) engine.Step(std::min(1 + k % 7, 1500 - k));
    }
    EXPECT_EQ(engine.step(), 1500);
    result[run] = engine.Particles();
  }
  ASSERT_EQ(result[0].size(), result[1].size());
  for (std::size_t i = 0; i < result[0].size(); ++i) {
    EXPECT_EQ(result[0][i].position, result[1][i].position) << "particle " << i;
    EXPECT_EQ(result[0][i].velocity, result[1][i].velocity) << "particle " << i;
    EXPECT_EQ(result[0][i].omega, result[1][i].omega) << "particle " << i;
  }
}

// The Verlet list, the active list and the wall candidates are only shortcuts: in a gas that
// moves fast as a whole (the lists follow a common drift) and spreads, every overlapping pair
// found by brute force must be a contact of the engine, at every step.
TEST(DemEngine, ListsMissNoContactUnderAFastCommonDrift) {
  EngineOptions o = Quiet();
  o.integrator = Integrator::kVelocityVerlet;  // contacts counted at the positions after a step
  o.dt = 2.5e-6;
  o.box_lo = Eigen::Vector3d(-0.012, -0.012, -0.012);
  o.box_hi = Eigen::Vector3d(0.012, 0.012, 0.012);
  o.periodic_z = true;
  o.parallel_min_particles = 0;
  std::vector<Wall> walls = Box(0.012);
  walls.resize(4);  // the x and y walls; z is periodic
  Engine engine(o, walls);
  std::vector<ParticleState> gas = Gas(7, 0.0032, 0.5, 11);
  const Eigen::Vector3d drift(0.4, -0.3, 3.0);  // m/s, six times the spread
  for (ParticleState& p : gas) p.velocity += drift;
  engine.AddParticles(gas);
  const double len_z = o.box_hi.z() - o.box_lo.z();
  std::int64_t contacts = 0, wall_contacts = 0;
  for (int step = 0; step < 4000; ++step) {
    engine.Step(1);
    const auto &x = engine.x(), &y = engine.y(), &z = engine.z(), &r = engine.radius();
    std::int64_t expected = 0, expected_wall = 0;
    for (std::size_t i = 0; i < engine.size(); ++i) {
      for (std::size_t j = i + 1; j < engine.size(); ++j) {
        const double dx = x[i] - x[j], dy = y[i] - y[j];
        double dz = z[i] - z[j];
        dz -= len_z * std::nearbyint(dz / len_z);
        expected += dx * dx + dy * dy + dz * dz < (r[i] + r[j]) * (r[i] + r[j]);
      }
      expected_wall += (std::abs(x[i]) > 0.012 - r[i]) + (std::abs(y[i]) > 0.012 - r[i]);
    }
    ASSERT_EQ(engine.stats().contacts, expected) << "step " << step;
    ASSERT_EQ(engine.stats().wall_contacts, expected_wall) << "step " << step;
    contacts += expected;
    wall_contacts += expected_wall;
  }
  EXPECT_GT(contacts, 1000);
  EXPECT_GT(wall_contacts, 100);
  EXPECT_GT(engine.stats().rebuilds, 3);
  EXPECT_GT(engine.stats().active_lists, engine.stats().rebuilds);
}

}  // namespace
}  // namespace chutelab::dem
