// YAML configuration read into option structs whose defaults are written in place.
//
//   Config config = Config::Load("scene.yaml");
//   config.ApplyOverrides({"piv.passes[0].window=64"});
//   ConfigNode piv = config.Root().Child("piv");
//   piv.Get("dt_s", &options.dt_s);       // keeps the default when the key is absent
//   config.CheckUnknownKeys();            // "scene.yaml: unknown key piv.dt (did you mean dt_s?)"
//   std::string effective = config.EffectiveYaml();
//
// Every Get records the value in use, given or default, so EffectiveYaml() is the complete
// configuration that ran; it is written beside outputs and into every HDF5 product.
#pragma once

#include <yaml-cpp/yaml.h>

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "chutelab/core/error.h"

namespace chutelab {

// Names for an enum a user can write in YAML: {{"gaussian", Subpixel::kGaussian}, ...}.
template <class E, std::size_t N>
using EnumNames = std::array<std::pair<std::string_view, E>, N>;

template <class E, std::size_t N>
std::string_view EnumToString(const EnumNames<E, N>& names, E value) {
  for (const auto& [name, v] : names) {
    if (v == value) return name;
  }
  return "?";
}

template <class E, std::size_t N>
bool EnumFromString(const EnumNames<E, N>& names, std::string_view text, E* value) {
  for (const auto& [name, v] : names) {
    if (name == text) {
      *value = v;
      return true;
    }
  }
  return false;
}

// Levenshtein distance; used to suggest the nearest valid key or name.
int EditDistance(std::string_view a, std::string_view b);
// The candidate nearest to `word`, or "" if none is reasonably close.
std::string NearestName(std::string_view word, const std::vector<std::string>& candidates);

namespace internal {
struct ConfigState;
}

// One map in the configuration tree. Cheap to copy (a handle).
class ConfigNode {
 public:
  // Reads `key` into *value if present; records the value in use either way.
  template <class T>
  void Get(std::string_view key, T* value) const;
  // A point or direction written as a list of three numbers: [x, y, z].
  void Get(std::string_view key, Eigen::Vector3d* value) const;
  // Like Get, then the value must lie in [min, max] (RangeProblem in core/limits.h).
  void GetInRange(std::string_view key, double* value, double min, double max) const;
  // Like Get, but the key must be present.
  template <class T>
  void Require(std::string_view key, T* value) const;
  // Reads an enum through its name table; an unknown name lists the valid ones.
  template <class E, std::size_t N>
  void GetEnum(std::string_view key, E* value, const EnumNames<E, N>& names) const;

  bool Has(std::string_view key) const;
  // A nested map; an empty one if absent (its Gets then record defaults).
  ConfigNode Child(std::string_view key) const;
  // A list of maps (e.g. PIV passes). Absent: `count_if_absent` empty maps, so the caller's
  // defaults for each element are recorded.
  std::vector<ConfigNode> ChildList(std::string_view key, std::size_t count_if_absent = 0) const;

  // "piv.passes[1].window"
  std::string PathOf(std::string_view key) const;
  const std::string& source() const;

  // Throws InputError naming the path, the source and what went wrong. The source is the
  // `--set` assignment that gave the key, if one did, else the file.
  [[noreturn]] void Fail(std::string_view key, std::string_view problem) const;
  // A key given with no value (`rpm:`, `--set dem.rpm=` from an unset shell variable) is
  // refused: taking the default there would run another setting than the one written.
  [[noreturn]] void FailEmpty(std::string_view key) const;
  // Where an IsValid message came from: `why` starts with a key path, relative to this node
  // or absolute ("passes[1].window = 4: ...", "dem.rpm = ..."); the --set assignment that gave
  // that key, or else the file.
  std::string SourceFor(std::string_view why) const;

 private:
  friend class Config;
  explicit ConfigNode(std::shared_ptr<internal::ConfigState> state) : state_(std::move(state)) {}
  YAML::Node Raw(std::string_view key) const;
  void Record(std::string_view key, const YAML::Node& value) const;
  std::shared_ptr<internal::ConfigState> state_;
};

class Config {
 public:
  Config();  // empty: every option at its default
  static Config Load(const std::string& path);
  static Config FromString(const std::string& yaml_text, const std::string& source = "<string>");

  // "section.key=value" or "section.list[2].key=value"; value parsed as YAML.
  void ApplyOverride(std::string_view assignment);
  void ApplyOverrides(const std::vector<std::string>& assignments);

  ConfigNode Root() const;
  // Throws InputError for the first key in the file that no Get/Child asked for.
  void CheckUnknownKeys() const;
  // The configuration that ran, defaults included, as YAML text.
  std::string EffectiveYaml() const;
  const std::string& source() const;

 private:
  std::shared_ptr<internal::ConfigState> root_;
};

// ----------------------------------------------------------------------------------------------
namespace internal {

// What --set gave, shared by every node of one Config: "piv.passes[0].window" -> the assignment,
// and the lists --set created (elements it does not name keep their defaults).
struct ConfigOverrides {
  std::vector<std::pair<std::string, std::string>> assignments;
  std::set<std::string> padded_lists;
};

struct ConfigState {
  YAML::Node node;       // the user's map at this level (may be undefined/null)
  YAML::Node effective;  // what is in use at this level
  std::string path;      // "piv.passes[1]"
  std::string source;    // file name
  std::shared_ptr<ConfigOverrides> overrides;
  std::vector<std::string> used;
  std::map<std::string, std::shared_ptr<ConfigState>> children;
  std::map<std::string, std::vector<std::shared_ptr<ConfigState>>> lists;
};

template <class T>
struct IsVector : std::false_type {};
template <class T>
struct IsVector<std::vector<T>> : std::true_type {};

}  // namespace internal

template <class T>
void ConfigNode::Get(std::string_view key, T* value) const {
  YAML::Node raw = Raw(key);
  if (raw && raw.IsNull()) FailEmpty(key);
  if (raw) {
    try {
      if constexpr (std::is_same_v<T, bool>) {
        *value = raw.as<bool>();
      } else if constexpr (std::is_integral_v<T>) {
        // yaml-cpp accepts 2.5 for an int on some versions; be strict. The range is checked
        // in double first: casting 1e30 to an integer is undefined.
        const double d = raw.as<double>();
        constexpr double kLowest = static_cast<double>(std::numeric_limits<T>::lowest());
        constexpr double kMax = static_cast<double>(std::numeric_limits<T>::max());
        if (!(d >= kLowest && d <= kMax)) {
          Fail(key, "must be a whole number in [" +
                        std::to_string(std::numeric_limits<T>::lowest()) + ", " +
                        std::to_string(std::numeric_limits<T>::max()) + "], got '" + raw.Scalar() +
                        "'");
        }
        if (d != std::trunc(d)) Fail(key, "must be a whole number, got '" + raw.Scalar() + "'");
        // Below 2^53 the double is exact ("1e3" is a whole number too); above, parse as T.
        *value = std::abs(d) < 9007199254740992.0 ? static_cast<T>(d) : raw.as<T>();
      } else {
        *value = raw.as<T>();
      }
      // Every number that enters through a config must be finite (.nan, .inf are refused).
      if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(*value)) {
          Fail(key, "must be a finite number, got '" + raw.Scalar() + "'");
        }
      } else if constexpr (internal::IsVector<T>::value) {
        if constexpr (std::is_floating_point_v<typename T::value_type>) {
          for (std::size_t i = 0; i < value->size(); ++i) {
            if (!std::isfinite((*value)[i])) {
              Fail(key, "must be a list of finite numbers, got '" + raw[i].Scalar() + "' at [" +
                            std::to_string(i) + "]");
            }
          }
        }
      }
    } catch (const YAML::Exception&) {
      std::string got = raw.IsScalar() ? "'" + raw.Scalar() + "'" : "a non-scalar value";
      if constexpr (internal::IsVector<T>::value) {
        Fail(key, "must be a list of values, got " + got);
      } else if constexpr (std::is_same_v<T, bool>) {
        Fail(key, "must be true or false, got " + got);
      } else if constexpr (std::is_arithmetic_v<T>) {
        Fail(key, "must be a number, got " + got);
      } else {
        Fail(key, "has the wrong type, got " + got);
      }
    }
  }
  Record(key, YAML::Node(*value));
}

template <class T>
void ConfigNode::Require(std::string_view key, T* value) const {
  if (!Has(key)) Fail(key, "is required");
  Get(key, value);
}

template <class E, std::size_t N>
void ConfigNode::GetEnum(std::string_view key, E* value, const EnumNames<E, N>& names) const {
  YAML::Node raw = Raw(key);
  if (raw && raw.IsNull()) FailEmpty(key);
  if (raw) {
    const std::string text = raw.IsScalar() ? raw.Scalar() : std::string{};
    if (!EnumFromString(names, text, value)) {
      std::string valid;
      std::vector<std::string> candidates;
      for (const auto& [name, v] : names) {
        valid += (valid.empty() ? "" : ", ") + std::string(name);
        candidates.emplace_back(name);
      }
      std::string near = NearestName(text, candidates);
      Fail(key, "unknown value '" + text + "'" +
                    (near.empty() ? "" : " (did you mean " + near + "?)") + "; valid: " + valid);
    }
  }
  Record(key, YAML::Node(std::string(EnumToString(names, *value))));
}

// A finite number from a YAML text outside a Config (a product's config attribute, a geometry
// file); InputError "<source>: <key> must be a (finite) number" otherwise.
double FiniteYamlNumber(const YAML::Node& node, const std::string& source, const std::string& key);

}  // namespace chutelab
