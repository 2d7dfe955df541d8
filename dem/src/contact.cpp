#include "chutelab/dem/contact.h"

#include <cmath>
#include <numbers>

#include "chutelab/core/error.h"

namespace chutelab::dem {

void ContactOptions::Read(const ConfigNode& node) {
  node.GetEnum("normal", &normal, kNormalModelNames);
  node.GetEnum("damping", &damping, kDampingModelNames);
  node.GetEnum("tangential", &tangential, kTangentialModelNames);
  node.Get("e_n", &restitution_normal);
  node.Get("e_t", &restitution_tangential);
  node.Get("mu", &friction);
}

bool ContactOptions::IsValid(std::string* why, const std::string& prefix) const {
  auto fail = [&](const std::string& key, double value, const char* rule) {
    if (why) *why = prefix + key + " = " + std::to_string(value) + ": " + rule;
    return false;
  };
  if (!(restitution_normal > 0 && restitution_normal <= 1)) {
    return fail("e_n", restitution_normal, "must be in (0, 1]");
  }
  if (!(restitution_tangential > 0 && restitution_tangential <= 1)) {
    return fail("e_t", restitution_tangential, "must be in (0, 1]");
  }
  if (!(friction >= 0) || !std::isfinite(friction)) {
    return fail("mu", friction, "must be zero or positive");
  }
  return true;
}

namespace {
// 2 (-ln e) / sqrt(pi^2 + ln^2 e): the damping ratio times 2 of a linear oscillator whose
// amplitude decays by e over half a period.
double DampingFactor(double e) {
  const double ln_e = std::log(e);
  return 2 * (-ln_e) / std::sqrt(std::numbers::pi * std::numbers::pi + ln_e * ln_e);
}
}  // namespace

ContactCoefficients CoefficientsFromRestitution(const ContactOptions& options, double k_n,
                                                double m_star, const std::string& where) {
  std::string why;
  if (!options.IsValid(&why, where)) throw InputError(why);
  if (!(k_n > 0) || !std::isfinite(k_n)) {
    throw InputError(where + "k_n = " + std::to_string(k_n) + ": must be positive");
  }
  if (!(m_star > 0) || !std::isfinite(m_star)) {
    throw InputError(where + "effective mass = " + std::to_string(m_star) + ": must be positive");
  }
  constexpr double kPi2 = std::numbers::pi * std::numbers::pi;
  const double ln_en = std::log(options.restitution_normal);
  const double ln_et = std::log(options.restitution_tangential);
  ContactCoefficients c;
  c.k_n = k_n;
  c.eta_n = options.damping == DampingModel::kViscous
                ? DampingFactor(options.restitution_normal) * std::sqrt(m_star * k_n)
                : 0.0;
  c.tangential = options.tangential != TangentialModel::kNone && options.friction > 0;
  c.spring_cap = c.tangential && options.tangential == TangentialModel::kHistorySpringCap;
  // Equal normal and tangential periods for a solid sphere (tangential effective mass 2/7 m*).
  c.k_t = c.tangential ? 2.0 / 7.0 * k_n * (kPi2 + ln_et * ln_et) / (kPi2 + ln_en * ln_en) : 0.0;
  c.eta_t = c.tangential ? DampingFactor(options.restitution_tangential) *
                               std::sqrt(2.0 / 7.0 * m_star * c.k_t)
                         : 0.0;
  c.mu = c.tangential ? options.friction : 0.0;
  return c;
}

double ContactTime(double k_n, double eta_n, double m_star) {
  const double gamma = eta_n / (2 * m_star);
  const double w2 = k_n / m_star - gamma * gamma;
  if (!(w2 > 0)) return std::numeric_limits<double>::infinity();
  return std::numbers::pi / std::sqrt(w2);
}

double StiffnessForMaxOverlap(double m_star, double impact_speed, double max_overlap) {
  if (!(m_star > 0 && impact_speed > 0 && max_overlap > 0)) {
    throw InputError("stiffness from overlap: mass, impact speed and overlap must be positive");
  }
  const double ratio = impact_speed / max_overlap;
  return m_star * ratio * ratio;
}

}  // namespace chutelab::dem
