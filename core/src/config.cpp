#include "chutelab/core/config.h"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>

#include "chutelab/core/limits.h"

namespace chutelab {

using internal::ConfigOverrides;
using internal::ConfigState;

int EditDistance(std::string_view a, std::string_view b) {
  std::vector<int> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = static_cast<int>(j);
  for (std::size_t i = 1; i <= a.size(); ++i) {
    int diagonal = row[0];
    row[0] = static_cast<int>(i);
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const int above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::string NearestName(std::string_view word, const std::vector<std::string>& candidates) {
  std::string best;
  int best_distance = 1 << 30;
  for (const auto& candidate : candidates) {
    const int d = EditDistance(word, candidate);
    if (d < best_distance) {
      best_distance = d;
      best = candidate;
    }
  }
  // Suggest only when at most a third of the letters differ.
  const int limit = std::max<int>(2, static_cast<int>(word.size()) / 3);
  return best_distance <= limit ? best : std::string{};
}

namespace {

std::string Join(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

std::shared_ptr<ConfigState> MakeState(YAML::Node node, std::string path, std::string source,
                                       std::shared_ptr<ConfigOverrides> overrides) {
  auto state = std::make_shared<ConfigState>();
  state->node.reset(node);
  state->effective.reset(YAML::Node(YAML::NodeType::Map));
  state->path = std::move(path);
  state->source = std::move(source);
  state->overrides = std::move(overrides);
  return state;
}

// The --set assignment that gave `path` (or a map or list above it), else the file.
std::string SourceOf(const ConfigState& state, const std::string& path) {
  const auto& assignments = state.overrides->assignments;
  for (auto it = assignments.rbegin(); it != assignments.rend(); ++it) {
    const std::string& given = it->first;
    if (path.compare(0, given.size(), given) == 0 &&
        (path.size() == given.size() || path[given.size()] == '.' || path[given.size()] == '[')) {
      return "--set '" + it->second + "'";
    }
  }
  return state.source;
}

// Aliases let a few lines name a tree of billions of nodes (each level of "&a [*b, *b, ...]"
// multiplies it), which every walk of the settings would expand. A config is a few hundred
// nodes; more than this many, counted as the walks see them, is refused before any walk.
constexpr long kMaxConfigNodes = 1'000'000;

// Nesting deeper than this is no settings file (an alias inside its own anchor nests forever).
constexpr int kMaxConfigDepth = 64;

// Counts the nodes under `node` as a walk expands them, stopping once past `*budget` or
// kMaxConfigDepth levels (then `*too_deep`).
void CountNodes(const YAML::Node& node, int depth, long* budget, bool* too_deep) {
  if (--*budget < 0 || *too_deep) return;
  if (depth > kMaxConfigDepth) {
    *too_deep = true;
    return;
  }
  if (node.IsMap()) {
    for (const auto& entry : node) {
      CountNodes(entry.first, depth + 1, budget, too_deep);
      CountNodes(entry.second, depth + 1, budget, too_deep);
      if (*budget < 0 || *too_deep) return;
    }
  } else if (node.IsSequence()) {
    for (const auto& item : node) {
      CountNodes(item, depth + 1, budget, too_deep);
      if (*budget < 0 || *too_deep) return;
    }
  }
}

void CheckNodeCount(const YAML::Node& node, const std::string& source) {
  long budget = kMaxConfigNodes;
  bool too_deep = false;
  CountNodes(node, 0, &budget, &too_deep);
  if (too_deep) {
    throw InputError(fmt::format(
        "{}: settings nested deeper than {} levels (an alias used inside its own anchor?)", source,
        kMaxConfigDepth));
  }
  if (budget < 0) {
    throw InputError(fmt::format(
        "{}: more than {} settings once its aliases are expanded (a config is a few hundred; "
        "nested aliases?)",
        source, kMaxConfigNodes));
  }
}

// yaml-cpp keeps both entries of a repeated key and reads the first: refuse the file instead.
void CheckDuplicateKeys(const YAML::Node& node, const std::string& source,
                        const std::string& path) {
  if (node.IsMap()) {
    std::map<std::string, int> first_line;
    for (const auto& entry : node) {
      const int line = entry.first.Mark().line + 1;
      if (!entry.first.IsScalar()) {
        throw InputError(fmt::format("{}:{}: a key in {} is not a name", source, line,
                                     path.empty() ? "the top level" : path));
      }
      const std::string key = entry.first.Scalar();
      const auto [found, inserted] = first_line.emplace(key, line);
      if (!inserted) {
        throw InputError(fmt::format("{}:{}: duplicate key '{}' (first given on line {})", source,
                                     line, Join(path, key), found->second));
      }
      CheckDuplicateKeys(entry.second, source, Join(path, key));
    }
  } else if (node.IsSequence()) {
    for (std::size_t i = 0; i < node.size(); ++i) {
      CheckDuplicateKeys(node[i], source, fmt::format("{}[{}]", path, i));
    }
  }
}

void MarkUsed(ConfigState& state, std::string_view key) {
  if (std::find(state.used.begin(), state.used.end(), key) == state.used.end()) {
    state.used.emplace_back(key);
  }
}

void CheckState(const ConfigState& state) {
  if (state.node.IsMap()) {
    for (const auto& entry : state.node) {
      const std::string key = entry.first.as<std::string>();
      if (std::find(state.used.begin(), state.used.end(), key) != state.used.end()) continue;
      const std::string near = NearestName(key, state.used);
      throw InputError(fmt::format(
          "{}: unknown key '{}'{}", SourceOf(state, Join(state.path, key)), Join(state.path, key),
          near.empty() ? std::string{}
                       : fmt::format(" (did you mean '{}'?)", Join(state.path, near))));
    }
  }
  for (const auto& [key, child] : state.children) CheckState(*child);
  for (const auto& [key, list] : state.lists) {
    for (const auto& element : list) CheckState(*element);
  }
}

// Splits "a.b[2].c" into {"a", "b", "[2]", "c"}.
std::vector<std::string> SplitPath(std::string_view path) {
  std::vector<std::string> parts;
  std::string current;
  for (std::size_t i = 0; i < path.size(); ++i) {
    const char c = path[i];
    if (c == '.') {
      if (!current.empty()) parts.push_back(current);
      current.clear();
    } else if (c == '[') {
      if (!current.empty()) parts.push_back(current);
      current = "[";
    } else if (c == ']') {
      current += c;
      parts.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty()) parts.push_back(current);
  return parts;
}

}  // namespace

// ---------------------------------------------------------------------------- ConfigNode

YAML::Node ConfigNode::Raw(std::string_view key) const {
  MarkUsed(*state_, key);
  const YAML::Node& node = state_->node;
  if (!node.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
  // A missing key yields an invalid node whose type queries throw: normalise it.
  YAML::Node value = node[std::string(key)];
  return value.IsDefined() ? value : YAML::Node(YAML::NodeType::Undefined);
}

bool ConfigNode::Has(std::string_view key) const {
  const YAML::Node& node = state_->node;
  return node.IsMap() && node[std::string(key)].IsDefined() && !node[std::string(key)].IsNull();
}

void ConfigNode::Record(std::string_view key, const YAML::Node& value) const {
  state_->effective[std::string(key)] = value;
}

void ConfigNode::Get(std::string_view key, Eigen::Vector3d* value) const {
  std::vector<double> values = {value->x(), value->y(), value->z()};
  Get(key, &values);
  if (values.size() != 3) Fail(key, "must be a list of 3 numbers");
  *value = Eigen::Vector3d(values[0], values[1], values[2]);
}

std::string ConfigNode::PathOf(std::string_view key) const { return Join(state_->path, key); }

const std::string& ConfigNode::source() const { return state_->source; }

void ConfigNode::GetInRange(std::string_view key, double* value, double min, double max) const {
  Get(key, value);
  if (const std::string problem = RangeProblem(*value, min, max); !problem.empty()) {
    Fail(key, problem);
  }
}

void ConfigNode::Fail(std::string_view key, std::string_view problem) const {
  throw InputError(fmt::format("{}: {} {}", SourceOf(*state_, PathOf(key)), PathOf(key), problem));
}

void ConfigNode::FailEmpty(std::string_view key) const {
  Fail(key, "has no value (remove the key to take the default)");
}

std::string ConfigNode::SourceFor(std::string_view why) const {
  const std::string key(why.substr(0, why.find_first_of(" :=")));
  for (const std::string& path : {key, PathOf(key)}) {
    const std::string source = SourceOf(*state_, path);
    if (source != state_->source) return source;
  }
  // A message about a whole section ("dem.fields: 1000 x 1000 x 1000 cells") that --set
  // changed inside: name both.
  const auto& assignments = state_->overrides->assignments;
  for (auto it = assignments.rbegin(); it != assignments.rend(); ++it) {
    for (const std::string& path : {key, PathOf(key)}) {
      if (!path.empty() && it->first.compare(0, path.size(), path) == 0 &&
          it->first.size() > path.size() &&
          (it->first[path.size()] == '.' || it->first[path.size()] == '[')) {
        const std::string set = "--set '" + it->second + "'";
        return state_->source == "--set" ? set : state_->source + " with " + set;
      }
    }
  }
  return state_->source;
}

ConfigNode ConfigNode::Child(std::string_view key) const {
  const std::string name(key);
  auto found = state_->children.find(name);
  if (found != state_->children.end()) return ConfigNode(found->second);
  YAML::Node raw = Raw(key);
  if (raw.IsDefined() && !raw.IsNull() && !raw.IsMap()) Fail(key, "must be a map of settings");
  auto child = MakeState(raw.IsMap() ? raw : YAML::Node(YAML::NodeType::Map), PathOf(key),
                         state_->source, state_->overrides);
  state_->effective[name] = YAML::Node(YAML::NodeType::Map);
  child->effective.reset(state_->effective[name]);
  state_->children[name] = child;
  return ConfigNode(child);
}

std::vector<ConfigNode> ConfigNode::ChildList(std::string_view key,
                                              std::size_t count_if_absent) const {
  const std::string name(key);
  YAML::Node raw = Raw(key);
  if (raw.IsDefined() && !raw.IsNull() && !raw.IsSequence()) Fail(key, "must be a list");
  const bool given = raw.IsSequence();
  // A list that only --set made ("--set piv.passes[0].window=64") changes the elements it
  // names; the others keep their defaults.
  const bool padded = given && state_->overrides->padded_lists.count(PathOf(key)) > 0;
  const std::size_t count =
      given ? (padded ? std::max(raw.size(), count_if_absent) : raw.size()) : count_if_absent;
  std::vector<std::shared_ptr<ConfigState>> states;
  YAML::Node sequence(YAML::NodeType::Sequence);
  for (std::size_t i = 0; i < count; ++i) {
    YAML::Node element = given && i < raw.size() ? raw[i] : YAML::Node(YAML::NodeType::Map);
    if (!element.IsMap()) Fail(fmt::format("{}[{}]", key, i), "must be a map of settings");
    sequence.push_back(YAML::Node(YAML::NodeType::Map));
    states.push_back(MakeState(element, fmt::format("{}[{}]", PathOf(key), i), state_->source,
                               state_->overrides));
  }
  state_->effective[name] = sequence;
  std::vector<ConfigNode> nodes;
  for (std::size_t i = 0; i < count; ++i) {
    states[i]->effective.reset(state_->effective[name][i]);
    nodes.push_back(ConfigNode(states[i]));
  }
  state_->lists[name] = std::move(states);
  return nodes;
}

// ---------------------------------------------------------------------------- Config

Config::Config()
    : root_(MakeState(YAML::Node(YAML::NodeType::Map), "", "--set",
                      std::make_shared<ConfigOverrides>())) {}

Config Config::Load(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::exists(path, error)) throw InputError(path + ": config file not found");
  // A FIFO or a device (/dev/zero) would block or never end; a settings file is a few kB.
  if (!std::filesystem::is_regular_file(path, error)) {
    throw InputError(path + ": not a regular file (a config file is a YAML text file)");
  }
  constexpr std::uintmax_t kMaxBytes = 4u << 20;
  if (const std::uintmax_t size = std::filesystem::file_size(path, error);
      !error && size > kMaxBytes) {
    throw InputError(
        fmt::format("{}: {} bytes; a config file holds at most {} (4 MiB)", path, size, kMaxBytes));
  }
  std::string text;
  {
    std::FILE* file = std::fopen(path.c_str(), "rb");
    if (file == nullptr) throw InputError(path + ": cannot open config file");
    char buffer[4096];
    std::size_t n;
    while ((n = std::fread(buffer, 1, sizeof buffer, file)) > 0 && text.size() <= kMaxBytes) {
      text.append(buffer, n);
    }
    std::fclose(file);
  }
  if (text.size() > kMaxBytes) throw InputError(path + ": grew past 4 MiB while being read");
  return FromString(text, path);
}

Config Config::FromString(const std::string& yaml_text, const std::string& source) {
  YAML::Node node;
  try {
    node = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw InputError(fmt::format("{}:{}:{}: YAML syntax error: {}", source, e.mark.line + 1,
                                 e.mark.column + 1, e.msg));
  }
  if (node.IsNull() || !node.IsDefined()) node = YAML::Node(YAML::NodeType::Map);
  if (!node.IsMap()) throw InputError(source + ": a config file must be a map of sections");
  CheckNodeCount(node, source);
  CheckDuplicateKeys(node, source, "");
  Config config;
  config.root_ = MakeState(node, "", source, std::make_shared<ConfigOverrides>());
  return config;
}

void Config::ApplyOverride(std::string_view assignment) {
  const auto equals = assignment.find('=');
  if (equals == std::string_view::npos || equals == 0) {
    throw InputError(fmt::format("--set '{}': expected section.key=value", assignment));
  }
  const std::vector<std::string> parts = SplitPath(assignment.substr(0, equals));
  YAML::Node value;
  try {
    value = YAML::Load(std::string(assignment.substr(equals + 1)));
  } catch (const YAML::Exception& e) {
    throw InputError(fmt::format("--set '{}': cannot parse the value: {}", assignment, e.msg));
  }
  CheckNodeCount(value, fmt::format("--set '{}'", assignment));
  CheckDuplicateKeys(value, fmt::format("--set '{}'", assignment), "");
  if (parts.empty() || parts.front().front() == '[') {
    throw InputError(fmt::format("--set '{}': expected section.key=value", assignment));
  }
  ConfigOverrides& overrides = *root_->overrides;
  std::string path;  // "piv.passes[0].window", as ConfigNode::PathOf spells it
  YAML::Node current;
  current.reset(root_->node);
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string& part = parts[i];
    const bool last = i + 1 == parts.size();
    YAML::Node next;
    if (part.front() == '[') {
      std::size_t index = 0;
      try {
        index = std::stoul(part.substr(1, part.size() - 2));
      } catch (const std::exception&) {
        throw InputError(fmt::format("--set '{}': bad list index {}", assignment, part));
      }
      if (!current.IsSequence()) {
        throw InputError(
            fmt::format("--set '{}': {} is not a list in the config", assignment, parts[i - 1]));
      }
      if (index > 1000) {
        throw InputError(fmt::format("--set '{}': list index {} is above 1000", assignment, index));
      }
      while (current.size() <= index) current.push_back(YAML::Node(YAML::NodeType::Map));
      path += fmt::format("[{}]", index);
      if (last) {
        current[index] = value;
        overrides.assignments.emplace_back(path, std::string(assignment));
        return;
      }
      next.reset(current[index]);
    } else {
      if (current.IsNull() || !current.IsDefined()) current = YAML::Node(YAML::NodeType::Map);
      if (!current.IsMap()) {
        throw InputError(fmt::format("--set '{}': {} is not a section", assignment, part));
      }
      path = Join(path, part);
      if (last) {
        current[part] = value;
        overrides.assignments.emplace_back(path, std::string(assignment));
        return;
      }
      const bool next_is_index = parts[i + 1].front() == '[';
      if (!current[part].IsDefined() || current[part].IsNull()) {
        current[part] = YAML::Node(next_is_index ? YAML::NodeType::Sequence : YAML::NodeType::Map);
        if (next_is_index) overrides.padded_lists.insert(path);
      }
      next.reset(current[part]);
    }
    current.reset(next);
  }
}

void Config::ApplyOverrides(const std::vector<std::string>& assignments) {
  for (const auto& assignment : assignments) ApplyOverride(assignment);
}

ConfigNode Config::Root() const { return ConfigNode(root_); }

void Config::CheckUnknownKeys() const { CheckState(*root_); }

std::string Config::EffectiveYaml() const {
  YAML::Emitter out;
  out << root_->effective;
  return std::string(out.c_str()) + "\n";
}

const std::string& Config::source() const { return root_->source; }

double FiniteYamlNumber(const YAML::Node& node, const std::string& source, const std::string& key) {
  double value = 0;
  try {
    value = node.as<double>();
  } catch (const YAML::Exception&) {
    throw InputError(source + ": " + key + " must be a number");
  }
  if (!std::isfinite(value)) throw InputError(source + ": " + key + " must be a finite number");
  return value;
}

}  // namespace chutelab
