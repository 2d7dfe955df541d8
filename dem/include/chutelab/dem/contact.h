// The soft-sphere contact law of Shirsath et al. (2015), split by physical concern: a normal
// spring, a normal dashpot, and a tangential spring with history, its own dashpot and the
// Coulomb cap. Each piece is selected by name in the scene file and validated when built.
// Coefficients follow from the restitution coefficients (docs/physics.md derives them).
#pragma once

#include <string>

#include "chutelab/core/config.h"

namespace chutelab::dem {

// F_n = -k_n delta n. The only normal spring so far; the enum leaves room for Hertz.
enum class NormalModel { kLinear };
inline constexpr EnumNames<NormalModel, 1> kNormalModelNames{{{"linear", NormalModel::kLinear}}};

// -eta_n v_n (viscous) or nothing.
enum class DampingModel { kViscous, kNone };
inline constexpr EnumNames<DampingModel, 2> kDampingModelNames{
    {{"viscous", DampingModel::kViscous}, {"none", DampingModel::kNone}}};

// history: spring integrated from the contact-point slip, its dashpot and the Coulomb cap on
// their sum (as LAMMPS's gran/hooke/history); history_spring_cap: the same spring and dashpot,
// but the cap tests the spring alone and a sliding contact has no dashpot (as LIGGGHTS 3.8's
// `tangential history`), for runs side by side with LIGGGHTS; none: frictionless.
enum class TangentialModel { kHistory, kHistorySpringCap, kNone };
inline constexpr EnumNames<TangentialModel, 3> kTangentialModelNames{
    {{"history", TangentialModel::kHistory},
     {"history_spring_cap", TangentialModel::kHistorySpringCap},
     {"none", TangentialModel::kNone}}};

// What the user writes for one pair of materials (particle-particle or particle-wall).
struct ContactOptions {
  NormalModel normal = NormalModel::kLinear;
  DampingModel damping = DampingModel::kViscous;
  TangentialModel tangential = TangentialModel::kHistory;
  double restitution_normal = 0.97;      // e_n in (0, 1]
  double restitution_tangential = 0.33;  // e_t in (0, 1]
  double friction = 0.12;                // Coulomb mu >= 0

  // Reads normal/damping/tangential/e_n/e_t/mu from `node`.
  void Read(const ConfigNode& node);
  // `prefix` names the section in the message: "dem.contact.particle_wall.e_n = 1.2: ...".
  bool IsValid(std::string* why, const std::string& prefix = "") const;
};

// The numbers the force kernel uses for one material pair.
struct ContactCoefficients {
  double k_n = 0;    // normal stiffness, N/m
  double eta_n = 0;  // normal damping, kg/s
  double k_t = 0;    // tangential stiffness, N/m
  double eta_t = 0;  // tangential damping, kg/s
  double mu = 0;     // Coulomb friction
  bool tangential = true;
  bool spring_cap = false;  // history_spring_cap: the cap on the spring alone
};

// Coefficients for stiffness k_n and effective mass m_star (m/2 between equal particles, m for
// a wall):
//   eta_n = 2 sqrt(m* k_n) (-ln e_n) / sqrt(pi^2 + ln^2 e_n)
//   k_t   = (2/7) k_n (pi^2 + ln^2 e_t) / (pi^2 + ln^2 e_n)
//   eta_t = 2 sqrt((2/7) m* k_t) (-ln e_t) / sqrt(pi^2 + ln^2 e_t)
// Throws InputError (naming `where`) for invalid options or a non-positive k_n or m*.
ContactCoefficients CoefficientsFromRestitution(const ContactOptions& options, double k_n,
                                                double m_star, const std::string& where = "");

// Duration of a normal contact, t_c = pi / sqrt(k_n/m* - (eta_n / (2 m*))^2).
double ContactTime(double k_n, double eta_n, double m_star);

// The stiffness for which an undamped head-on impact at `impact_speed` reaches an overlap of
// `max_overlap` (m): k_n = m* (v / delta_max)^2. A softer spring allows a larger time step.
double StiffnessForMaxOverlap(double m_star, double impact_speed, double max_overlap);

}  // namespace chutelab::dem
