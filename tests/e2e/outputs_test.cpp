// Outputs of the `chutelab` command under faults (issue 16, part A): one writer per output,
// nothing touched by a refused run, restarts that check the scene, SIGTERM, and SIGKILL at
// random moments (a DEM run, a PIV sequence, a PTV run) leaving the old product or the new one,
// never a corrupt file. CHUTELAB_TEST_EXE=path runs these against another build; the seed of
// the kill moments is printed and CHUTELAB_KILL_SEED=n repeats it.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <thread>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"

extern char** environ;

namespace chutelab {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string Exe() {
  const char* other = std::getenv("CHUTELAB_TEST_EXE");
  return other && *other ? other : CHUTELAB_EXE;
}
const std::string kSamples = CHUTELAB_SOURCE_DIR "/data_samples";

fs::path Folder(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("chutelab_outputs_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// A child `chutelab` with stdout and stderr in `log`; `env` adds NAME=value entries.
pid_t Start(const std::vector<std::string>& args, const fs::path& log,
            const std::vector<std::string>& env = {}) {
  std::vector<std::string> argv_text{Exe()};
  argv_text.insert(argv_text.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_text) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_text = env;
  for (char** e = environ; *e; ++e) env_text.emplace_back(*e);
  std::vector<char*> envp;
  for (auto& e : env_text) envp.push_back(e.data());
  envp.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw IoError("cannot start " + Exe());
  return pid;
}

// Exit status, or 128 + signal as a shell reports it.
int Wait(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

struct Result {
  int code;
  std::string log;
};
Result RunCli(const std::vector<std::string>& args, const fs::path& log,
              const std::vector<std::string>& env = {}) {
  const int code = Wait(Start(args, log, env));
  return {code, Slurp(log)};
}

// Waits until `ready()` or the child ends or `timeout`; true if ready.
bool WaitFor(pid_t pid, const std::function<bool()>& ready, double timeout_s = 60) {
  const auto start = Clock::now();
  while (std::chrono::duration<double>(Clock::now() - start).count() < timeout_s) {
    if (ready()) return true;
    siginfo_t info{};  // peek, not reap: Wait() still gets the status
    if (::waitid(P_PID, static_cast<id_t>(pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 &&
        info.si_pid == pid) {
      return ready();
    }
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  return false;
}

bool HasTemporary(const fs::path& dir, const std::string& suffix) {
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(".tmp.", 0) == 0 && name.size() > suffix.size() &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      return true;
    }
  }
  return false;
}

int Lines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

// ---- the commands -----------------------------------------------------------------------------

std::vector<std::string> DemArgs(const fs::path& out, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args{"dem",
                                "--config",
                                kSamples + "/scenes/small.yaml",
                                "--out",
                                out.string(),
                                "--threads",
                                "1",
                                "--set",
                                "dem.run.end_time=0.03",
                                "--set",
                                "dem.run.average_time=0.01",
                                "--set",
                                "dem.run.snapshot_interval=0",
                                "--set",
                                "dem.run.checkpoint_interval=0.006"};
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

std::vector<std::string> PivArgs(const fs::path& out, int last_frame) {
  return {"piv",
          "--sequence",
          kSamples + "/piv/frame_%05d.png",
          "--last",
          std::to_string(last_frame),
          "--out",
          out.string(),
          "--threads",
          "1"};
}

// The small three-camera PTV sample (tests/ptv/ptv_sample.h), written once.
const fs::path& PtvSample() {
  static const fs::path dir = [] {
    const fs::path d = Folder("ptv_sample");
    const std::string command = std::string(PTV_SAMPLE_WRITER) + " " + d.string();
    if (std::system(command.c_str()) != 0) throw IoError("write_ptv_sample failed");
    return d;
  }();
  return dir;
}

std::vector<std::string> PtvArgs(const fs::path& out, const std::vector<std::string>& extra = {}) {
  const fs::path& s = PtvSample();
  std::vector<std::string> args{"ptv"};
  for (int c = 1; c <= 3; ++c) {
    args.insert(args.end(), {"--camera", (s / ("cam" + std::to_string(c) + ".yaml")).string()});
  }
  for (int c = 1; c <= 3; ++c) {
    args.insert(args.end(), {"--frames", (s / ("cam" + std::to_string(c)) / "%05d.tif").string()});
  }
  args.insert(args.end(), {"--out", out.string(), "--threads", "1", "--set",
                           "ptv.detection.background_level=10"});
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

// The last snapshot's state of a DEM run, every array as bytes.
std::string FinalState(const fs::path& run) {
  const H5File file = H5File::OpenReadOnly(run.string());
  const std::vector<std::string> snaps = file.List("snapshots");
  const std::string g = "snapshots/" + snaps.back();
  std::string bytes;
  auto add = [&](const auto& array) {
    bytes.append(reinterpret_cast<const char*>(array.data.data()),
                 array.data.size() * sizeof(array.data[0]));
  };
  for (const char* name : {"position", "velocity", "omega", "radius"}) {
    add(file.Read<double>(g + "/" + name));
  }
  add(file.Read<std::int64_t>(g + "/id"));
  const double t = file.GetDoubleAttribute(g, "time");
  bytes.append(reinterpret_cast<const char*>(&t), sizeof t);
  return bytes;
}

std::string Kind(const fs::path& path) {
  return H5File::OpenReadOnly(path.string()).GetStringAttribute("/", "kind");
}

// ---- one writer per output (rows 1 and 11) ------------------------------------------------------

TEST(OneWriter, SecondPtvRunOnTheSameOutputExits2NamingTheFirstRunsPid) {
  const fs::path dir = Folder("ptv_same");
  const fs::path out = dir / "same.h5";
  // The first run pauses before its commit, so the second surely starts while it writes.
  const pid_t first =
      Start(PtvArgs(out), dir / "first.log", {"CHUTELAB_TEST_COMMIT_DELAY_MS=1500"});
  ASSERT_TRUE(WaitFor(first, [&] { return fs::exists(dir / ".same.h5.lock"); }))
      << "the first run took no lock: " << Slurp(dir / "first.log");
  const Result second =
      RunCli(PtvArgs(out, {"--set", "ptv.tracking.min_length_frames=50"}), dir / "second.log");
  EXPECT_EQ(second.code, 2) << second.log;
  EXPECT_NE(second.log.find("pid " + std::to_string(first)), std::string::npos) << second.log;
  EXPECT_EQ(Lines(second.log), 1) << second.log;
  ASSERT_EQ(Wait(first), 0) << Slurp(dir / "first.log");
  // The product is the first run's alone, and readable.
  const H5File file = H5File::OpenReadOnly(out.string());
  EXPECT_EQ(file.GetStringAttribute("/", "kind"), "ptv_tracks");
  EXPECT_EQ(file.GetStringAttribute("/", "config").find("min_length_frames: 50"),
            std::string::npos);
  EXPECT_GT(file.Read<std::int64_t>("tracks/id").size(), 0u);
  EXPECT_FALSE(fs::exists(dir / ".same.h5.lock"));
}

TEST(OneWriter, SecondDemRunLeavesTheFirstRunsConfigAlone) {
  const fs::path dir = Folder("dem_same");
  const fs::path out = dir / "run.h5";
  const pid_t first = Start(DemArgs(out), dir / "first.log", {"CHUTELAB_TEST_COMMIT_DELAY_MS=300"});
  ASSERT_TRUE(WaitFor(first, [&] { return fs::exists(dir / ".run.h5.lock"); }))
      << Slurp(dir / "first.log");
  const Result second = RunCli(DemArgs(out, {"--set", "dem.rpm=4"}), dir / "second.log");
  EXPECT_EQ(second.code, 2) << second.log;
  EXPECT_NE(second.log.find("pid " + std::to_string(first)), std::string::npos) << second.log;
  ASSERT_EQ(Wait(first), 0) << Slurp(dir / "first.log");
  const std::string config = Slurp(dir / "run.h5.config.yaml");
  EXPECT_NE(config.find("rpm: 16"), std::string::npos) << config;
  EXPECT_EQ(Kind(out), "dem_run");
}

TEST(OneWriter, SecondRenderIntoTheSameFolderExits2AndLeavesTheFirstRunsFiles) {
  const fs::path dir = Folder("render_same");
  const fs::path out = dir / "pairs";
  auto args = [&](const std::string& seed) {
    return std::vector<std::string>{"render", "piv",
                                    "--out",  out.string() + "/",
                                    "--set",  "render_piv.pairs=2",
                                    "--set",  "render_piv.image.seed=" + seed};
  };
  const pid_t first = Start(args("1"), dir / "first.log", {"CHUTELAB_TEST_COMMIT_DELAY_MS=400"});
  ASSERT_TRUE(WaitFor(first, [&] { return fs::exists(dir / ".pairs.lock"); }))
      << "the first run took no lock: " << Slurp(dir / "first.log");
  const Result second = RunCli(args("7"), dir / "second.log");
  EXPECT_EQ(second.code, 2) << second.log;
  EXPECT_NE(second.log.find("pid " + std::to_string(first)), std::string::npos) << second.log;
  EXPECT_EQ(Lines(second.log), 1) << second.log;
  ASSERT_EQ(Wait(first), 0) << Slurp(dir / "first.log");
  EXPECT_NE(Slurp(out / "render_piv.config.yaml").find("seed: 1"), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "frame_00003.png"));
  EXPECT_FALSE(fs::exists(dir / ".pairs.lock"));
}

// ---- a refused run touches nothing (row 4, row 13, row 12) --------------------------------------

TEST(RefusedRun, BadDemSettingsLeaveTheGoodRunByteForByte) {
  const fs::path dir = Folder("dem_refused");
  const fs::path out = dir / "r.h5";
  ASSERT_EQ(RunCli(DemArgs(out, {"--set", "dem.run.checkpoint_interval=0"}), dir / "good.log").code,
            0);
  const std::string product = Slurp(out), config = Slurp(dir / "r.h5.config.yaml"),
                    xdmf = Slurp(dir / "r.h5.xdmf");
  const Result bad =
      RunCli(DemArgs(out, {"--set", "dem.stiffness.steps_per_contact=0", "--set", "dem.dt=1e-3"}),
             dir / "bad.log");
  EXPECT_EQ(bad.code, 2) << bad.log;
  EXPECT_TRUE(Slurp(out) == product) << "out was changed";
  EXPECT_TRUE(Slurp(dir / "r.h5.config.yaml") == config) << "r.h5.config.yaml was changed";
  EXPECT_TRUE(Slurp(dir / "r.h5.xdmf") == xdmf) << "r.h5.xdmf was changed";
}

TEST(RefusedRun, OutputNamingAnInputIsRefusedAndTheInputKept) {
  const fs::path dir = Folder("over_input");
  const fs::path tracks = dir / "tr.h5";
  ASSERT_EQ(RunCli(PtvArgs(tracks), dir / "ptv.log").code, 0) << Slurp(dir / "ptv.log");
  const std::string before = Slurp(tracks);
  const Result bed =
      RunCli({"bedheight", "--tracks", tracks.string(), "--out", tracks.string()}, dir / "bed.log");
  EXPECT_EQ(bed.code, 2) << bed.log;
  EXPECT_NE(bed.log.find("also an input"), std::string::npos) << bed.log;
  EXPECT_TRUE(Slurp(tracks) == before) << "tracks was changed";

  const fs::path image = dir / "a.png";
  fs::copy_file(kSamples + "/piv/frame_00000.png", image);
  const std::string pixels = Slurp(image);
  const Result piv =
      RunCli({"piv", image.string(), kSamples + "/piv/frame_00001.png", "--out", image.string()},
             dir / "piv.log");
  EXPECT_EQ(piv.code, 2) << piv.log;
  EXPECT_EQ(Lines(piv.log), 1) << piv.log;
  EXPECT_TRUE(Slurp(image) == pixels) << "image was changed";
}

TEST(RefusedRun, UnusableOutputPathsAreExit2BeforeAnyWork) {
  const fs::path dir = Folder("bad_out");
  const std::string a = kSamples + "/piv/frame_00000.png", b = kSamples + "/piv/frame_00001.png";
  const fs::path file = dir / "plain.txt";
  std::ofstream(file) << "x";
  const fs::path fifo = dir / "pipe.h5";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  for (const fs::path& out : {dir / "missing" / "x.h5", file / "x.h5", dir, fifo}) {
    const Result r = RunCli({"piv", a, b, "--out", out.string()}, dir / "piv.log");
    EXPECT_EQ(r.code, 2) << out << ": " << r.log;
    EXPECT_EQ(Lines(r.log), 1) << r.log;
    EXPECT_NE(r.log.find(out.string()), std::string::npos) << r.log;
  }
  EXPECT_TRUE(fs::is_fifo(fifo)) << "the FIFO was replaced";  // issue 31, item 4a
  // Issue 31, item 7: an empty name (an unset shell variable) and a name too long for the
  // temporaries beside it are usage errors before any work.
  for (const std::string& out : {std::string(), (dir / (std::string(243, 'x') + ".h5")).string()}) {
    const Result r = RunCli({"piv", a, b, "--out", out}, dir / "piv.log");
    EXPECT_EQ(r.code, 2) << r.log;
    EXPECT_EQ(Lines(r.log), 1) << r.log;
    EXPECT_NE(r.log.find(out.empty() ? "empty" : "longer than"), std::string::npos) << r.log;
  }
  const Result csv =
      RunCli({"piv", a, b, "--out", (dir / "f.h5").string(), "--csv", ""}, dir / "csv.log");
  EXPECT_EQ(csv.code, 2) << csv.log;
  EXPECT_FALSE(fs::exists(dir / "f.h5"));
  // ptv --csv into a missing folder: refused at the start, so no product either.
  const fs::path tracks = dir / "tracks.h5";
  const Result ptv =
      RunCli(PtvArgs(tracks, {"--csv", (dir / "no" / "t.csv").string()}), dir / "ptv.log");
  EXPECT_EQ(ptv.code, 2) << ptv.log;
  EXPECT_FALSE(fs::exists(tracks));
}

// Issue 31, item 12b: a run that blows up (a step too large for the stiffness under
// dt_check: warn, a k_n of 1e300) stops with exit 2 naming it, and a spring too soft to hold a
// particle's weight, a step count beyond counting or a nanometre particle are refused up front.
TEST(RefusedRun, ADemRunThatBlowsUpOrCannotHoldABedIsExit2WithNoProduct) {
  const fs::path dir = Folder("dem_blowup");
  const std::vector<std::string> warn = {"--set", "dem.run.end_time=0.1",
                                         "--set", "dem.stiffness.steps_per_contact=0",
                                         "--set", "dem.dt_check=warn"};
  auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.begin(), warn.begin(), warn.end());
    return extra;
  };
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {with({"--set", "dem.dt=2e-4"}), "blew up"},
      {with({"--set", "dem.stiffness.max_overlap=0", "--set",
             "dem.contact.particle_particle.k_n=1e300"}),
       "blew up"},
      {{"--set", "dem.stiffness.max_overlap=0", "--set", "dem.contact.particle_particle.k_n=1e300"},
       "steps of dem.dt"},
      {{"--set", "dem.stiffness.max_overlap=0", "--set", "dem.contact.particle_wall.k_n=1e-3"},
       "too soft"},
      {{"--set", "dem.particles.diameter=1e-9"}, "feed slab"}};
  for (const auto& [extra, expected] : cases) {
    const fs::path out = dir / "r.h5";
    const Result r = RunCli(DemArgs(out, extra), dir / "dem.log");
    EXPECT_EQ(r.code, 2) << expected << ": " << r.log;
    // One error line (after the progress lines of a run that started).
    EXPECT_NE(r.log.find("error: "), std::string::npos) << r.log;
    EXPECT_EQ(r.log.find("error: "), r.log.rfind("error: ")) << r.log;
    EXPECT_NE(r.log.find(expected), std::string::npos) << r.log;
    EXPECT_FALSE(fs::exists(out)) << expected;
  }
  // The same scene with a sound step runs as before.
  EXPECT_EQ(RunCli(DemArgs(dir / "ok.h5"), dir / "ok.log").code, 0) << Slurp(dir / "ok.log");
}

// Issue 31, item 1: a rig's camera name becomes a folder under --out, so one that climbs out
// ("../x/cam1"), or two cameras with one name, are refused before anything is written.
TEST(RefusedRun, RigCameraNamesThatAreNotOneFolderNameAreExit2) {
  const fs::path dir = Folder("rig_names");
  const std::string rig = Slurp(kSamples + "/rigs/ptv_rig.yaml");
  ASSERT_NE(rig.find("name: cam1"), std::string::npos);
  auto with = [&](const std::string& from, const std::string& to) {
    std::string text = rig;
    text.replace(text.find(from), from.size(), to);
    return text;
  };
  fs::create_directories(dir / "x");
  std::ofstream(dir / "x/keep.txt") << "keep";
  for (const auto& [name, text] : {std::pair{"climbs", with("name: cam1", "name: ../x/cam1")},
                                   {"dots", with("name: cam1", "name: ..")},
                                   {"twice", with("name: cam1", "name: cam2")}}) {
    const fs::path yaml = dir / (std::string(name) + ".yaml");
    std::ofstream(yaml) << text;
    for (const char* what : {"plates", "tracers"}) {
      const fs::path out = dir / "out" / (std::string(name) + what);
      const Result r = RunCli({"render", what, "--rig", yaml.string(), "--out", out.string()},
                              dir / "render.log");
      EXPECT_EQ(r.code, 2) << name << " " << what << ": " << r.log;
      EXPECT_EQ(Lines(r.log), 1) << r.log;
      EXPECT_NE(r.log.find("name"), std::string::npos) << r.log;
      EXPECT_FALSE(fs::exists(out)) << name << " " << what;
    }
  }
  std::vector<std::string> under_x;
  for (const auto& e : fs::directory_iterator(dir / "x")) {
    under_x.push_back(e.path().filename().string());
  }
  EXPECT_EQ(under_x, std::vector<std::string>{"keep.txt"});
}

// ---- restarts check the scene (row 10) ---------------------------------------------------------

TEST(Restart, AnotherSceneOrAnEarlierEndIsRefusedByKey) {
  const fs::path dir = Folder("restart");
  const fs::path out = dir / "run.h5";
  ASSERT_EQ(RunCli(DemArgs(out), dir / "run.log").code, 0) << Slurp(dir / "run.log");
  const std::string checkpoint = out.string() + ".checkpoint.h5";
  ASSERT_TRUE(fs::exists(checkpoint));
  const std::string product = Slurp(out);
  const fs::path next = dir / "next.h5";
  const Result rpm =
      RunCli(DemArgs(next, {"--set", "dem.rpm=8", "--restart", checkpoint}), dir / "rpm.log");
  EXPECT_EQ(rpm.code, 2) << rpm.log;
  EXPECT_NE(rpm.log.find("dem.rpm"), std::string::npos) << rpm.log;
  EXPECT_EQ(Lines(rpm.log), 1) << rpm.log;
  const Result mu =
      RunCli(DemArgs(next, {"--set", "dem.contact.particle_wall.mu=0.3", "--restart", checkpoint}),
             dir / "mu.log");
  EXPECT_EQ(mu.code, 2) << mu.log;
  EXPECT_NE(mu.log.find("dem.contact.particle_wall.mu"), std::string::npos) << mu.log;
  const Result early = RunCli(
      DemArgs(next, {"--set", "dem.run.end_time=0.01", "--restart", checkpoint}), dir / "e.log");
  EXPECT_EQ(early.code, 2) << early.log;
  EXPECT_NE(early.log.find("end_time"), std::string::npos) << early.log;
  EXPECT_FALSE(fs::exists(next));
  // The run's length and outputs may change.
  const Result longer =
      RunCli(DemArgs(next, {"--set", "dem.run.end_time=0.036", "--set",
                            "dem.run.checkpoint_interval=0", "--restart", checkpoint}),
             dir / "longer.log");
  EXPECT_EQ(longer.code, 0) << longer.log;
  EXPECT_TRUE(Slurp(out) == product) << "out was changed";
}

// ---- a full disk (row 5) ----------------------------------------------------------------------

// Runs `args` with files limited to `bytes` (RLIMIT_FSIZE, SIGXFSZ ignored: a write past it
// fails with EFBIG, as on a full disk it fails with ENOSPC), quiet.
Result RunWithFileLimit(std::vector<std::string> args, const fs::path& log, rlim_t bytes) {
  args.insert(args.begin(), "-q");
  rlimit old{};
  ::getrlimit(RLIMIT_FSIZE, &old);
  rlimit limited = old;
  limited.rlim_cur = bytes;
  struct sigaction ignore {
  }, previous{};
  ignore.sa_handler = SIG_IGN;
  ::sigaction(SIGXFSZ, &ignore, &previous);
  ::setrlimit(RLIMIT_FSIZE, &limited);
  const pid_t pid = Start(args, log);
  ::setrlimit(RLIMIT_FSIZE, &old);
  ::sigaction(SIGXFSZ, &previous, nullptr);
  const int code = Wait(pid);
  return {code, Slurp(log)};
}

TEST(DiskFull, EveryWritingCommandFailsWithOneLineAndKeepsTheOldProduct) {
  const fs::path dir = Folder("disk_full");
  const fs::path tracks = dir / "tracks.h5";
  ASSERT_EQ(RunCli(PtvArgs(tracks), dir / "tracks.log").code, 0) << Slurp(dir / "tracks.log");
  struct Job {
    std::string name;
    std::vector<std::string> args;
  };
  const std::vector<Job> jobs = {
      {"field.h5", PivArgs(dir / "field.h5", 1)},
      {"ptv.h5", PtvArgs(dir / "ptv.h5")},
      {"bed.h5", {"bedheight", "--tracks", tracks.string(), "--out", (dir / "bed.h5").string()}},
      {"run.h5", DemArgs(dir / "run.h5", {"--set", "dem.run.checkpoint_interval=0"})}};
  for (const Job& job : jobs) {
    SCOPED_TRACE(job.name);
    ASSERT_EQ(RunCli(job.args, dir / "old.log").code, 0) << Slurp(dir / "old.log");
    const std::string old = Slurp(dir / job.name);
    ASSERT_GT(old.size(), 8192u);
    const Result full = RunWithFileLimit(job.args, dir / "full.log", 8192);
    EXPECT_EQ(full.code, 2) << full.log;
    EXPECT_EQ(Lines(full.log), 1) << full.log;
    EXPECT_NE(full.log.find("write failed"), std::string::npos) << full.log;
    EXPECT_TRUE(Slurp(dir / job.name) == old) << "the old product was changed";
    EXPECT_FALSE(HasTemporary(dir, job.name));
  }
  // calibrate's set (issue 31 row 6): the camera, its config and report fit under 16 KiB, the
  // residual plot does not. Before: the new camera beside the old report and plot.
  std::vector<std::string> calibrate = {"calibrate", "--plate", kSamples + "/plates/plate.yaml",
                                        "--out", (dir / "cam1.yaml").string()};
  {
    std::ifstream heights(kSamples + "/plates/heights.txt");
    std::string z, file;
    while (heights >> z >> file) {
      calibrate.insert(calibrate.end(), {"--image", z + "=" + kSamples + "/plates/cam1/" + file});
    }
  }
  ASSERT_EQ(RunCli(calibrate, dir / "old.log").code, 0) << Slurp(dir / "old.log");
  const std::vector<fs::path> camera_set = {dir / "cam1.yaml", dir / "cam1.yaml.config.yaml",
                                            dir / "cam1_report.md", dir / "cam1_residuals.png"};
  std::vector<std::string> old_camera_set;
  for (const fs::path& f : camera_set) {
    { std::ofstream(f, std::ios::app) << "# old\n"; }
    old_camera_set.push_back(Slurp(f));
  }
  ASSERT_GT(old_camera_set[3].size(), 16384u);
  const Result calibrate_full = RunWithFileLimit(calibrate, dir / "full.log", 16384);
  EXPECT_EQ(calibrate_full.code, 2) << calibrate_full.log;
  EXPECT_EQ(Lines(calibrate_full.log), 1) << calibrate_full.log;
  for (std::size_t k = 0; k < camera_set.size(); ++k) {
    EXPECT_TRUE(Slurp(camera_set[k]) == old_camera_set[k]) << camera_set[k] << " was replaced";
    EXPECT_FALSE(HasTemporary(dir, camera_set[k].filename().string()));
  }
  // A render set (issue 31 row 6): small frames that fit under the limit and a truth table that
  // does not. The old frames and truth stay as they were, no new frame beside them (before:
  // three new pairs beside the old truth), nothing staged left.
  const fs::path pairs = dir / "pairs";
  std::vector<std::string> render = {"render", "piv", "--out", pairs.string()};
  for (const char* set : {"render_piv.image.width=64", "render_piv.image.height=64",
                          "render_piv.truth_step_px=0.5", "render_piv.pairs=2"}) {
    render.insert(render.end(), {"--set", set});
  }
  ASSERT_EQ(RunCli(render, dir / "old.log").code, 0) << Slurp(dir / "old.log");
  const std::string truth = Slurp(pairs / "truth.csv"), frame = Slurp(pairs / "frame_00000.png");
  ASSERT_GT(truth.size(), 32768u);
  ASSERT_LT(frame.size(), 32768u);
  std::vector<std::string> bigger = render;
  bigger.back() = "render_piv.pairs=3";
  const Result full = RunWithFileLimit(bigger, dir / "full.log", 32768);
  EXPECT_EQ(full.code, 2) << full.log;
  EXPECT_EQ(Lines(full.log), 1) << full.log;
  EXPECT_NE(full.log.find("truth.csv"), std::string::npos) << full.log;
  EXPECT_TRUE(Slurp(pairs / "truth.csv") == truth);
  EXPECT_TRUE(Slurp(pairs / "frame_00000.png") == frame);
  EXPECT_FALSE(fs::exists(pairs / "frame_00005.png"));
  EXPECT_FALSE(fs::exists(pairs / ".staging"));
}

// ---- SIGTERM (row 15) --------------------------------------------------------------------------

TEST(Sigterm, PivStopsWithoutTouchingTheOldProduct) {
  const fs::path dir = Folder("term_piv");
  const fs::path out = dir / "field.h5";
  ASSERT_EQ(RunCli(PivArgs(out, 1), dir / "old.log").code, 0) << Slurp(dir / "old.log");
  const std::string old = Slurp(out);
  const pid_t pid = Start(PivArgs(out, 11), dir / "term.log");
  ASSERT_TRUE(WaitFor(pid, [&] { return fs::exists(dir / ".field.h5.lock"); }));
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  ::kill(pid, SIGTERM);
  const int code = Wait(pid);
  const std::string log = Slurp(dir / "term.log");
  if (code == 0) {  // it had finished all pairs: the new product, whole
    EXPECT_EQ(H5File::OpenReadOnly(out.string()).Shape("u")[0], 6u);
  } else {
    EXPECT_EQ(code, 128 + SIGTERM) << log;
    EXPECT_NE(log.find("stopped by SIGTERM"), std::string::npos) << log;
    EXPECT_TRUE(Slurp(out) == old) << "out was changed";
  }
  EXPECT_FALSE(HasTemporary(dir, "field.h5")) << "a temporary left behind";
}

// `render piv` of `pairs` pairs with image seed `seed` into the folder `out`.
std::vector<std::string> RenderPivArgs(const fs::path& out, int pairs, const std::string& seed) {
  return {"render", "piv",
          "--out",  out.string(),
          "--set",  "render_piv.pairs=" + std::to_string(pairs),
          "--set",  "render_piv.image.seed=" + seed};
}

// Issue 31 rows 6 and 12e: render stops at SIGTERM at the next frame (it ran to the end), and
// its set is staged, so the folder keeps the old frames and truth, not new frames beside them.
TEST(Sigterm, RenderStopsAndLeavesTheOldSetWhole) {
  const fs::path dir = Folder("term_render");
  const fs::path out = dir / "pairs";
  auto args = [&](int pairs, const std::string& seed) { return RenderPivArgs(out, pairs, seed); };
  ASSERT_EQ(RunCli(args(2, "1"), dir / "old.log").code, 0) << Slurp(dir / "old.log");
  const std::string truth = Slurp(out / "truth.csv"), frame = Slurp(out / "frame_00000.png");
  const pid_t pid = Start(args(400, "7"), dir / "term.log");
  ASSERT_TRUE(WaitFor(pid, [&] { return fs::exists(out / ".staging" / "frame_00003.png"); }))
      << Slurp(dir / "term.log");
  ::kill(pid, SIGTERM);
  const int code = Wait(pid);
  const std::string log = Slurp(dir / "term.log");
  EXPECT_EQ(code, 128 + SIGTERM) << log;
  EXPECT_NE(log.find("stopped by SIGTERM"), std::string::npos) << log;
  EXPECT_TRUE(Slurp(out / "truth.csv") == truth) << "the old truth was changed";
  EXPECT_NE(Slurp(out / "render_piv.config.yaml").find("pairs: 2"), std::string::npos);
  EXPECT_TRUE(Slurp(out / "frame_00000.png") == frame) << "an old frame was changed";
  EXPECT_FALSE(fs::exists(out / "frame_00004.png")) << "a new frame beside the old set";
  EXPECT_FALSE(fs::exists(out / ".staging")) << "the staging folder was left";
  // A killed run's staging folder is removed by the next run, and the new set replaces the old.
  fs::create_directories(out / ".staging");
  std::ofstream(out / ".staging" / "frame_00009.png") << "left by a killed run";
  ASSERT_EQ(RunCli(args(3, "7"), dir / "new.log").code, 0) << Slurp(dir / "new.log");
  EXPECT_NE(Slurp(out / "render_piv.config.yaml").find("pairs: 3"), std::string::npos);
  EXPECT_FALSE(Slurp(out / "frame_00000.png") == frame);
  EXPECT_TRUE(fs::exists(out / "frame_00005.png"));
  EXPECT_FALSE(fs::exists(out / "frame_00009.png"));
  EXPECT_FALSE(fs::exists(out / ".staging"));
}

TEST(Sigterm, DemWritesACheckpointAndLeavesTheOldProduct) {
  const fs::path dir = Folder("term_dem");
  const fs::path out = dir / "run.h5";
  ASSERT_EQ(RunCli(DemArgs(out, {"--set", "dem.run.checkpoint_interval=0"}), dir / "old.log").code,
            0);
  const std::string old = Slurp(out);
  const pid_t pid =
      Start(DemArgs(out, {"--set", "dem.run.end_time=5", "--set", "dem.run.checkpoint_interval=0"}),
            dir / "term.log");
  ASSERT_TRUE(WaitFor(pid, [&] { return HasTemporary(dir, "run.h5"); }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(pid, SIGTERM);
  EXPECT_EQ(Wait(pid), 128 + SIGTERM) << Slurp(dir / "term.log");
  EXPECT_TRUE(Slurp(out) == old) << "out was changed";
  EXPECT_FALSE(HasTemporary(dir, "run.h5"));
  ASSERT_TRUE(fs::exists(out.string() + ".checkpoint.h5"));
  EXPECT_EQ(Kind(out.string() + ".checkpoint.h5"), "dem_checkpoint");
  // It continues from there.
  const Result resumed =
      RunCli(DemArgs(dir / "resumed.h5", {"--set", "dem.run.checkpoint_interval=0", "--restart",
                                          out.string() + ".checkpoint.h5"}),
             dir / "resumed.log");
  EXPECT_TRUE(resumed.code == 0 || resumed.log.find("before the checkpoint") != std::string::npos)
      << resumed.log;
}

// ---- SIGKILL at random moments (rows 2, 3, 15)
// ---------------------------------------------------

unsigned Seed() {
  static const unsigned seed = [] {
    const char* text = std::getenv("CHUTELAB_KILL_SEED");
    return text ? static_cast<unsigned>(std::strtoul(text, nullptr, 10))
                : static_cast<unsigned>(Clock::now().time_since_epoch().count());
  }();
  return seed;
}

// kSidecarCommit: the commit of a sidecar (`sidecar` of KillAt) once announced on its own, after
// the product's (a set committed as one has no such moment, and the run ends).
enum class Moment { kRandom, kTemporaryAppears, kCommit, kCheckpointCommit, kSidecarCommit };
const char* Name(Moment m) {
  switch (m) {
    case Moment::kRandom:
      return "random";
    case Moment::kTemporaryAppears:
      return "while the product is written";
    case Moment::kCommit:
      return "product complete, before its rename";
    case Moment::kCheckpointCommit:
      return "second checkpoint complete, before its rename";
    case Moment::kSidecarCommit:
      return "sidecar complete, before its rename";
  }
  return "?";
}

// Starts `args`, kills it with SIGKILL at `moment`; returns what was hit.
std::string KillAt(const std::vector<std::string>& args, const fs::path& out, Moment moment,
                   double run_seconds, std::mt19937& random, const fs::path& sidecar = {}) {
  const fs::path dir = out.parent_path(), log = dir / "kill.log";
  const std::string name = out.filename().string();
  std::vector<std::string> env;
  if (moment == Moment::kCommit || moment == Moment::kCheckpointCommit ||
      moment == Moment::kSidecarCommit) {
    env.push_back("CHUTELAB_TEST_COMMIT_DELAY_MS=400");
  }
  const pid_t pid = Start(args, log, env);
  bool hit = true;
  double at = 0;
  switch (moment) {
    case Moment::kRandom:
      at = std::uniform_real_distribution<double>(0.05, 1.0)(random) * run_seconds;
      std::this_thread::sleep_for(std::chrono::duration<double>(at));
      break;
    case Moment::kTemporaryAppears:
      hit = WaitFor(pid, [&] { return HasTemporary(dir, name); });
      break;
    case Moment::kCommit:
      hit = WaitFor(pid, [&] {
        return Slurp(log).find("committing " + out.string() + "\n") != std::string::npos;
      });
      break;
    case Moment::kCheckpointCommit:
      hit = WaitFor(pid, [&] {
        const std::string text = Slurp(log), mark = "committing " + out.string() + ".checkpoint.h5";
        const auto first = text.find(mark);
        return first != std::string::npos && text.find(mark, first + 1) != std::string::npos;
      });
      break;
    case Moment::kSidecarCommit:
      hit = WaitFor(pid, [&] {
        return Slurp(log).find("committing " + sidecar.string() + "\n") != std::string::npos;
      });
      break;
  }
  ::kill(pid, SIGKILL);
  const int code = Wait(pid);
  EXPECT_TRUE(hit || moment == Moment::kSidecarCommit)
      << Name(moment) << " was not reached: " << Slurp(log);
  return std::string(Name(moment)) +
         (moment == Moment::kRandom ? " at " + std::to_string(at) + " s" : "") +
         (code == 128 + SIGKILL ? "" : " (had ended, status " + std::to_string(code) + ")");
}

double Timed(const std::function<void()>& work) {
  const auto start = Clock::now();
  work();
  return std::chrono::duration<double>(Clock::now() - start).count();
}

const std::vector<Moment>& Moments(bool dem) {
  static const std::vector<Moment> dem_moments{Moment::kRandom, Moment::kRandom, Moment::kRandom,
                                               Moment::kCheckpointCommit, Moment::kCommit};
  static const std::vector<Moment> moments{Moment::kRandom, Moment::kRandom, Moment::kRandom,
                                           Moment::kTemporaryAppears, Moment::kCommit};
  return dem ? dem_moments : moments;
}

TEST(Sigkill, DemLeavesOldOrNewAndARestartReproducesTheRunBitForBit) {
  std::mt19937 random(Seed());
  std::cout << "kill moments: CHUTELAB_KILL_SEED=" << Seed() << "\n";
  const fs::path dir = Folder("kill_dem");
  const fs::path reference = dir / "reference.h5";
  const double seconds = Timed([&] {
    ASSERT_EQ(RunCli(DemArgs(reference), dir / "reference.log").code, 0)
        << Slurp(dir / "reference.log");
  });
  const std::string truth = FinalState(reference);
  // The old product: a shorter run of the same scene.
  const fs::path out = dir / "k.h5";
  ASSERT_EQ(RunCli(DemArgs(out, {"--set", "dem.run.end_time=0.01", "--set",
                                 "dem.run.checkpoint_interval=0"}),
                   dir / "old.log")
                .code,
            0);
  const std::string old = Slurp(out);
  // The run file and its config are one set (issue 31 row 6).
  const fs::path config = out.string() + ".config.yaml";
  const std::string old_config = Slurp(config),
                    new_config = Slurp(reference.string() + ".config.yaml");
  ASSERT_NE(old_config, new_config);
  std::vector<Moment> moments = Moments(true);
  moments.push_back(Moment::kSidecarCommit);
  for (const Moment moment : moments) {
    fs::remove(out.string() + ".checkpoint.h5");
    { std::ofstream(out, std::ios::binary) << old; }
    { std::ofstream(config, std::ios::binary) << old_config; }
    const std::string what = KillAt(DemArgs(out), out, moment, seconds, random, config);
    SCOPED_TRACE(what);
    // The final path: the old bytes or a whole new run, with its own config.
    if (Slurp(out) != old) {
      EXPECT_EQ(FinalState(out), truth);
      EXPECT_EQ(Slurp(config), new_config) << "a new run file beside the old config";
    } else {
      EXPECT_EQ(Slurp(config), old_config) << "the old run file beside a new config";
    }
    const std::string checkpoint = out.string() + ".checkpoint.h5";
    std::vector<std::string> extra;
    if (fs::exists(checkpoint)) {
      EXPECT_EQ(Kind(checkpoint), "dem_checkpoint");  // never a half-written one
      extra = {"--restart", checkpoint};
    }
    if (moment == Moment::kCheckpointCommit) {
      EXPECT_FALSE(extra.empty()) << "the first checkpoint was lost";
    }
    const Result again = RunCli(DemArgs(out, extra), dir / "again.log");
    ASSERT_EQ(again.code, 0) << again.log;
    EXPECT_EQ(FinalState(out), truth) << "restart does not reproduce the run";
  }
}

// With --csv the product, its CSV and its config are one set (issue 31 row 6): after a kill the
// three are all old or all new.
TEST(Sigkill, PivSequenceLeavesOldOrNew) {
  std::mt19937 random(Seed() + 1);
  const fs::path dir = Folder("kill_piv");
  auto with_csv = [](const fs::path& out, int last) {
    std::vector<std::string> args = PivArgs(out, last);
    args.insert(args.end(), {"--csv", fs::path(out).replace_extension(".csv").string()});
    return args;
  };
  const fs::path reference = dir / "reference.h5";
  const double seconds = Timed([&] {
    ASSERT_EQ(RunCli(with_csv(reference, 7), dir / "reference.log").code, 0)
        << Slurp(dir / "reference.log");
  });
  const auto truth = H5File::OpenReadOnly(reference.string()).Read<float>("u").data;
  const std::string truth_csv = Slurp(dir / "reference.csv");
  const fs::path out = dir / "k.h5", csv = dir / "k.csv", config = dir / "k.h5.config.yaml";
  ASSERT_EQ(RunCli(with_csv(out, 1), dir / "old.log").code, 0);
  const std::string old = Slurp(out), old_csv = Slurp(csv), old_config = Slurp(config);
  ASSERT_NE(old_csv, truth_csv);
  std::vector<Moment> moments = Moments(false);
  moments.push_back(Moment::kSidecarCommit);
  for (const Moment moment : moments) {
    { std::ofstream(out, std::ios::binary) << old; }
    { std::ofstream(csv, std::ios::binary) << old_csv; }
    { std::ofstream(config, std::ios::binary) << old_config; }
    const std::string what = KillAt(with_csv(out, 7), out, moment, seconds, random, csv);
    SCOPED_TRACE(what);
    if (Slurp(out) != old) {
      EXPECT_EQ(H5File::OpenReadOnly(out.string()).Read<float>("u").data, truth);
      EXPECT_TRUE(Slurp(csv) == truth_csv) << "a new product beside the old CSV";
    } else {
      EXPECT_TRUE(Slurp(csv) == old_csv) << "a new CSV beside the old product";
      EXPECT_TRUE(Slurp(config) == old_config) << "a new config beside the old product";
    }
  }
  // The next run on that output cleans what a kill left, and no lock outlives its run.
  ASSERT_EQ(RunCli(PivArgs(out, 7), dir / "last.log").code, 0) << Slurp(dir / "last.log");
  EXPECT_FALSE(HasTemporary(dir, "k.h5"));
}

// A render set (issue 31 row 6): after a kill at any moment the folder holds the old frames,
// truth and config, or the new ones, and the next run clears what the kill left.
TEST(Sigkill, RenderLeavesTheOldSetOrTheNew) {
  std::mt19937 random(Seed() + 3);
  const fs::path dir = Folder("kill_render");
  const fs::path out = dir / "pairs";
  auto args = [&](int pairs, const std::string& seed) { return RenderPivArgs(out, pairs, seed); };
  const double seconds = Timed([&] { ASSERT_EQ(RunCli(args(6, "7"), dir / "new.log").code, 0); });
  const std::string new_frame = Slurp(out / "frame_00000.png");
  fs::remove_all(out);
  ASSERT_EQ(RunCli(args(2, "1"), dir / "old.log").code, 0) << Slurp(dir / "old.log");
  const std::string old_frame = Slurp(out / "frame_00000.png");
  ASSERT_NE(old_frame, new_frame);
  for (const Moment moment : {Moment::kRandom, Moment::kRandom, Moment::kRandom, Moment::kCommit}) {
    const std::string what = KillAt(args(6, "7"), out, moment, seconds, random);
    SCOPED_TRACE(what);
    const std::string config = Slurp(out / "render_piv.config.yaml");
    if (Slurp(out / "frame_00000.png") == old_frame) {
      EXPECT_NE(config.find("pairs: 2"), std::string::npos) << config;
      EXPECT_FALSE(fs::exists(out / "frame_00004.png")) << "a new frame beside the old set";
    } else {
      EXPECT_TRUE(Slurp(out / "frame_00000.png") == new_frame);
      EXPECT_NE(config.find("pairs: 6"), std::string::npos) << "new frames beside the old config";
      EXPECT_TRUE(fs::exists(out / "frame_00011.png"));
    }
    // Back to the old set for the next kill.
    fs::remove_all(out);
    ASSERT_EQ(RunCli(args(2, "1"), dir / "old.log").code, 0) << Slurp(dir / "old.log");
  }
  ASSERT_EQ(RunCli(args(2, "1"), dir / "last.log").code, 0);
  EXPECT_FALSE(fs::exists(out / ".staging"));
}

TEST(Sigkill, PtvLeavesOldOrNewAndNoSpoolFiles) {
  std::mt19937 random(Seed() + 2);
  const fs::path dir = Folder("kill_ptv");
  const fs::path reference = dir / "reference.h5";
  const double seconds = Timed([&] {
    ASSERT_EQ(RunCli(PtvArgs(reference), dir / "reference.log").code, 0)
        << Slurp(dir / "reference.log");
  });
  const auto truth = H5File::OpenReadOnly(reference.string()).Read<double>("tracks/X").data;
  const fs::path out = dir / "k.h5";
  ASSERT_EQ(
      RunCli(PtvArgs(out, {"--set", "ptv.tracking.min_length_frames=20"}), dir / "old.log").code,
      0);
  const std::string old = Slurp(out);
  for (const Moment moment : Moments(false)) {
    { std::ofstream(out, std::ios::binary) << old; }
    const std::string what = KillAt(PtvArgs(out), out, moment, seconds, random);
    SCOPED_TRACE(what);
    if (Slurp(out) != old) {
      EXPECT_EQ(H5File::OpenReadOnly(out.string()).Read<double>("tracks/X").data, truth);
    }
    for (const auto& entry : fs::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      EXPECT_EQ(name.find("spool"), std::string::npos) << name;
      EXPECT_EQ(name.find(".tracks.tmp"), std::string::npos) << name;
      EXPECT_EQ(name.find(".particles.tmp"), std::string::npos) << name;
    }
  }
}

}  // namespace
}  // namespace chutelab
