#include "chutelab/core/config.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>

#include "chutelab/core/error.h"

namespace chutelab {
namespace {

enum class Interp { kLinear, kBspline3 };
constexpr EnumNames<Interp, 2> kInterpNames{
    {{"linear", Interp::kLinear}, {"bspline3", Interp::kBspline3}}};

struct PassOptions {
  int window = 32;
  double overlap = 0.5;
};

struct Options {
  double dt_s = 1e-3;
  int threads = 2;
  bool mask = false;
  std::string name = "run";
  Interp interpolation = Interp::kBspline3;
  std::vector<PassOptions> passes = {{32, 0.5}, {16, 0.0}};
};

Options ReadOptions(const Config& config) {
  Options options;
  ConfigNode piv = config.Root().Child("piv");
  piv.Get("dt_s", &options.dt_s);
  piv.Get("threads", &options.threads);
  piv.Get("mask", &options.mask);
  piv.Get("name", &options.name);
  piv.GetEnum("interpolation", &options.interpolation, kInterpNames);
  const auto passes = piv.ChildList("passes", options.passes.size());
  if (piv.Has("passes")) options.passes.assign(passes.size(), PassOptions{});
  for (std::size_t i = 0; i < passes.size(); ++i) {
    passes[i].Get("window", &options.passes[i].window);
    passes[i].Get("overlap", &options.passes[i].overlap);
  }
  config.CheckUnknownKeys();
  return options;
}

// A FIFO would block the read, /dev/zero never end it; a 5 MiB file is no settings file.
TEST(Config, OnlyRegularFilesOfAFewMegabytesAreRead) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "chutelab_config_io";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string fifo = (dir / "fifo.yaml").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const std::string& path : {fifo, std::string("/dev/zero"), dir.string()}) {
    try {
      Config::Load(path);
      ADD_FAILURE() << path << " was read";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("not a regular file"), std::string::npos) << e.what();
    }
  }
  const std::string big = (dir / "big.yaml").string();
  {
    std::ofstream out(big);
    const std::string line = "- 1\n";
    for (int i = 0; i < (5 << 20) / 4; ++i) out << line;
  }
  try {
    Config::Load(big);
    ADD_FAILURE() << "a 5 MiB config was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("at most"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

// Issue 31 row 15: nine levels of ten aliases name 10^9 nodes in 400 bytes ("billion laughs");
// the duplicate-key walk expanded them for minutes. Refused at once, in a file and in --set.
TEST(Config, NestedAliasesThatExpandBeyondAnySettingsAreRefused) {
  std::string yaml = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n", flow = "{a0: &a0 [x, x, x]";
  for (int level = 1; level <= 8; ++level) {
    yaml += fmt::format("a{}: &a{} [", level, level);
    flow += fmt::format(", a{}: &a{} [", level, level);
    for (int k = 0; k < 10; ++k) {
      yaml += fmt::format("{}*a{}", k ? ", " : "", level - 1);
      flow += fmt::format("{}*a{}", k ? ", " : "", level - 1);
    }
    yaml += "]\n";
    flow += "]";
  }
  const auto start = std::chrono::steady_clock::now();
  try {
    Config::FromString(yaml + "piv: {bomb: *a8}\n", "laughs.yaml");
    ADD_FAILURE() << "the alias bomb was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("aliases"), std::string::npos) << e.what();
  }
  Config config;
  EXPECT_THROW(config.ApplyOverride("piv.x=" + flow + "}"), InputError);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5);
  // An alias used inside its own anchor nests forever (found by bench/fuzz/run: a stack
  // overflow in the count): refused by its depth.
  try {
    Config::FromString("a: &a [x, *a]\npiv: {b: *a}\n", "cycle.yaml");
    ADD_FAILURE() << "the recursive alias was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("nested deeper"), std::string::npos) << e.what();
  }
  // A config with aliases that stay small reads as before.
  const Config small = Config::FromString("base: &b {window: 32}\npiv: {first: *b}\n", "ok.yaml");
  EXPECT_TRUE(small.Root().Child("piv").Child("first").Has("window"));
}

TEST(Config, DefaultsStayWhenKeysAreAbsent) {
  const Options options = ReadOptions(Config());
  EXPECT_EQ(options.threads, 2);
  EXPECT_EQ(options.passes.size(), 2u);
  EXPECT_EQ(options.interpolation, Interp::kBspline3);
}

TEST(Config, ReadsGivenValues) {
  const Config config = Config::FromString(
      "piv:\n  dt_s: 0.5\n  mask: true\n  interpolation: linear\n  passes:\n    - {window: 64}\n");
  const Options options = ReadOptions(config);
  EXPECT_DOUBLE_EQ(options.dt_s, 0.5);
  EXPECT_TRUE(options.mask);
  EXPECT_EQ(options.interpolation, Interp::kLinear);
  ASSERT_EQ(options.passes.size(), 1u);
  EXPECT_EQ(options.passes[0].window, 64);
  EXPECT_DOUBLE_EQ(options.passes[0].overlap, 0.5);
}

TEST(Config, MisspeltKeyIsNamedWithSuggestion) {
  const Config config = Config::FromString("piv:\n  dt_ss: 0.5\n", "scene.yaml");
  try {
    ReadOptions(config);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "scene.yaml: unknown key 'piv.dt_ss' (did you mean 'piv.dt_s'?)");
  }
}

TEST(Config, UnknownKeyInListElement) {
  const Config config = Config::FromString("piv:\n  passes:\n    - {windw: 64}\n", "a.yaml");
  try {
    ReadOptions(config);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(
        e.what(),
        "a.yaml: unknown key 'piv.passes[0].windw' (did you mean 'piv.passes[0].window'?)");
  }
}

TEST(Config, UnknownSectionHasNoWildSuggestion) {
  const Config config = Config::FromString("zzzzzz: {a: 1}\n", "a.yaml");
  try {
    ReadOptions(config);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "a.yaml: unknown key 'zzzzzz'");
  }
}

TEST(Config, WrongTypesAreNamed) {
  EXPECT_THROW(
      {
        try {
          ReadOptions(Config::FromString("piv:\n  threads: 2.5\n", "a.yaml"));
        } catch (const InputError& e) {
          EXPECT_STREQ(e.what(), "a.yaml: piv.threads must be a whole number, got '2.5'");
          throw;
        }
      },
      InputError);
  EXPECT_THROW(ReadOptions(Config::FromString("piv:\n  dt_s: fast\n")), InputError);
  EXPECT_THROW(ReadOptions(Config::FromString("piv:\n  mask: maybe\n")), InputError);
  EXPECT_THROW(ReadOptions(Config::FromString("piv: 3\n")), InputError);
}

// Issue 31, item 12a: an empty value is not the default. `threads:` in a file, or
// `--set piv.threads=` from an unset shell variable, is refused naming the key and its source.
TEST(Config, AnEmptyValueIsRefusedNotTakenAsTheDefault) {
  auto message = [](Config config) -> std::string {
    try {
      ReadOptions(config);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(message(Config::FromString("piv:\n  threads:\n", "a.yaml")),
            "a.yaml: piv.threads has no value (remove the key to take the default)");
  Config set = Config::FromString("piv:\n  threads: 4\n", "a.yaml");
  set.ApplyOverride("piv.threads=");
  EXPECT_NE(message(set).find("--set 'piv.threads='"), std::string::npos) << message(set);
  EXPECT_NE(message(Config::FromString("piv:\n  interpolation: ~\n")).find("has no value"),
            std::string::npos);
  EXPECT_NE(message(Config::FromString("piv:\n  passes:\n    - {window: }\n")).find("window"),
            std::string::npos);
  EXPECT_EQ(message(Config::FromString("piv:\n  name: ''\n")), "");  // an empty string is a value
  EXPECT_EQ(message(Config::FromString("piv:\n")), "");              // an empty section is not
}

TEST(Config, UnknownEnumValueListsValidOnes) {
  try {
    ReadOptions(Config::FromString("piv:\n  interpolation: bspline\n", "a.yaml"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(),
                 "a.yaml: piv.interpolation unknown value 'bspline' (did you mean bspline3?); "
                 "valid: linear, bspline3");
  }
}

TEST(Config, OverridesApplyAndCreateSections) {
  Config config = Config::FromString("piv:\n  dt_s: 0.5\n  passes:\n    - {window: 64}\n");
  config.ApplyOverrides({"piv.dt_s=0.25", "piv.passes[0].overlap=0.75", "piv.name=abc"});
  const Options options = ReadOptions(config);
  EXPECT_DOUBLE_EQ(options.dt_s, 0.25);
  EXPECT_DOUBLE_EQ(options.passes[0].overlap, 0.75);
  EXPECT_EQ(options.name, "abc");

  Config empty;
  empty.ApplyOverride("piv.threads=7");
  EXPECT_EQ(ReadOptions(empty).threads, 7);
}

TEST(Config, BadOverrideIsAnInputError) {
  Config config;
  EXPECT_THROW(config.ApplyOverride("piv.threads"), InputError);
  EXPECT_THROW(config.ApplyOverride("=3"), InputError);
  config.ApplyOverride("piv.thread=3");
  EXPECT_THROW(ReadOptions(config), InputError);  // misspelt via --set too
}

TEST(Config, EffectiveYamlHoldsDefaultsAndGivenValues) {
  const Config config = Config::FromString("piv:\n  dt_s: 0.5\n");
  ReadOptions(config);
  const std::string yaml = config.EffectiveYaml();
  const Config again = Config::FromString(yaml);
  const Options options = ReadOptions(again);
  EXPECT_DOUBLE_EQ(options.dt_s, 0.5);
  EXPECT_EQ(options.threads, 2);
  EXPECT_NE(yaml.find("bspline3"), std::string::npos);
  EXPECT_NE(yaml.find("window: 16"), std::string::npos);
}

TEST(Config, SyntaxErrorNamesFileAndLine) {
  try {
    Config::FromString("piv:\n  a: [1, 2\n", "bad.yaml");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("bad.yaml:", 0), 0u) << e.what();
  }
  EXPECT_THROW(Config::Load("/nonexistent/file.yaml"), InputError);
  EXPECT_THROW(Config::FromString("- a\n- b\n"), InputError);
}

TEST(Config, NearestName) {
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3);
  EXPECT_EQ(NearestName("windw", {"window", "overlap"}), "window");
  EXPECT_EQ(NearestName("q", {"window", "overlap"}), "");
}

}  // namespace
}  // namespace chutelab

namespace chutelab {
namespace {

TEST(Config, ThreeVectorsReadAsEigen) {
  const Config config = Config::FromString("rig:\n  eye: [1, 2.5, -3]\n  bad: [1, 2]\n", "r.yaml");
  const ConfigNode rig = config.Root().Child("rig");
  Eigen::Vector3d eye = Eigen::Vector3d::Zero(), up(0, 0, 1), bad = Eigen::Vector3d::Zero();
  rig.Require("eye", &eye);
  rig.Get("up", &up);
  EXPECT_EQ(eye, Eigen::Vector3d(1, 2.5, -3));
  EXPECT_EQ(up, Eigen::Vector3d(0, 0, 1));  // default kept
  try {
    rig.Get("bad", &bad);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "r.yaml: rig.bad must be a list of 3 numbers");
  }
  EXPECT_NE(config.EffectiveYaml().find("up"), std::string::npos);
}

}  // namespace
}  // namespace chutelab
