// Safe outputs (issue 16): atomic files, the one-writer lock, the checks before any work, the
// stop flag.
#include "chutelab/core/output.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "chutelab/core/error.h"
#include "chutelab/core/hdf5.h"
#include "chutelab/core/progress.h"

namespace chutelab {
namespace {

namespace fs = std::filesystem;

// A fresh folder per test (ctest runs tests in parallel).
fs::path Folder(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("chutelab_output_" + name + "_" + std::to_string(::getpid()));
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

std::vector<std::string> Names(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

TEST(AtomicFile, UncommittedLeavesTheOldFileAndNoTemporary) {
  const fs::path dir = Folder("uncommitted");
  const std::string path = (dir / "product.h5").string();
  WriteFileAtomically(path, "old");
  {
    AtomicFile target(path);
    EXPECT_EQ(fs::path(target.temp_path()).parent_path(), dir);
    EXPECT_EQ(fs::path(target.temp_path()).extension(), ".h5");  // image writers go by it
    H5File file = H5File::Create(target.temp_path());
    file.Write("a", std::vector<double>{1, 2});
    // No Commit: an exception or a stop signal unwinds here.
  }
  EXPECT_EQ(Slurp(path), "old");
  EXPECT_EQ(Names(dir), std::vector<std::string>{"product.h5"});
}

TEST(AtomicFile, CommitReplacesTheFileWhole) {
  const fs::path dir = Folder("commit");
  const std::string path = (dir / "product.h5").string();
  WriteFileAtomically(path, "old");
  AtomicFile target(path);
  H5File file = H5File::Create(target.temp_path());
  file.Write("a", std::vector<double>{1, 2});
  file.Close();
  EXPECT_EQ(Slurp(path), "old");  // until the rename
  target.Commit();
  EXPECT_EQ(H5File::OpenReadOnly(path).Read<double>("a").data, (std::vector<double>{1, 2}));
  EXPECT_EQ(Names(dir), std::vector<std::string>{"product.h5"});
}

TEST(AtomicFile, TwoInOneProcessUseDistinctTemporaries) {
  const fs::path dir = Folder("distinct");
  AtomicFile a((dir / "x.csv").string()), b((dir / "x.csv").string());
  EXPECT_NE(a.temp_path(), b.temp_path());
}

TEST(ScratchFile, HasNoNameInTheFolder) {
  const fs::path dir = Folder("scratch");
  std::FILE* file = OpenScratchFile(dir.string());
  ASSERT_NE(file, nullptr);
  ASSERT_GE(std::fputs("spooled", file), 0);
  EXPECT_TRUE(Names(dir).empty());  // nothing to leave behind on any exit, SIGKILL included
  std::rewind(file);
  char text[8] = {};
  EXPECT_EQ(std::fread(text, 1, 7, file), 7u);
  EXPECT_STREQ(text, "spooled");
  std::fclose(file);
  EXPECT_THROW(OpenScratchFile((dir / "missing").string()), IoError);
}

// The lock is between processes: a forked child tries to take what the parent holds.
TEST(OutputLock, SecondRunIsRefusedNamingTheFirstRunsPid) {
  const fs::path dir = Folder("lock");
  const std::string path = (dir / "same.h5").string();
  const OutputLock held(path);
  const pid_t parent = ::getpid();
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    int code = 10;
    try {
      const OutputLock second(path);
      code = 11;  // not refused
    } catch (const InputError& e) {
      const std::string message = e.what();
      code = message.find("pid " + std::to_string(parent)) != std::string::npos &&
                     message.find(path) != std::string::npos &&
                     message.find('\n') == std::string::npos
                 ? 0
                 : 12;
    }
    ::_exit(code);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "10: other error, 11: not refused, 12: message";
}

// A planted lock file is never written through (issue 31, item 2): a symbolic link or a hard
// link to another file is refused by name, and the file it points at keeps its bytes.
TEST(OutputLock, RefusesALockFileThatIsALinkAndLeavesItsTargetAlone) {
  const fs::path dir = Folder("planted");
  const fs::path victim = dir / "victim.txt";
  std::ofstream(victim) << "keep me";
  const std::string path = (dir / "run.h5").string();
  fs::create_symlink(victim, dir / ".run.h5.lock");
  try {
    const OutputLock lock(path);
    ADD_FAILURE() << "a symlinked lock file was taken";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("symbolic link"), std::string::npos) << e.what();
  }
  fs::remove(dir / ".run.h5.lock");
  fs::create_hard_link(victim, dir / ".run.h5.lock");
  try {
    const OutputLock lock(path);
    ADD_FAILURE() << "a hard-linked lock file was taken";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("hard link"), std::string::npos) << e.what();
  }
  std::ifstream in(victim);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(bytes, "keep me");
  fs::remove(dir / ".run.h5.lock");
  EXPECT_NO_THROW(OutputLock{path});  // a plain lock file again once the link is gone
}

TEST(OutputLock, IsReleasedAndItsFileRemoved) {
  const fs::path dir = Folder("release");
  const std::string path = (dir / "run.h5").string();
  { const OutputLock lock(path); }
  EXPECT_TRUE(Names(dir).empty());
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    try {
      const OutputLock again(path);
      ::_exit(0);
    } catch (...) {
      ::_exit(1);
    }
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

TEST(OutputClaim, RefusesBadOutputsBeforeAnyWork) {
  const fs::path dir = Folder("claim");
  const std::string input = (dir / "tracks.h5").string();
  WriteFileAtomically(input, "input");
  auto message = [&](const std::vector<std::string>& outputs) -> std::string {
    try {
      const OutputClaim claim(outputs, {input});
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message({input}).find("also an input"), std::string::npos);
  EXPECT_NE(message({(dir / "." / "tracks.h5").string()}).find("also an input"), std::string::npos);
  EXPECT_NE(message({(dir / "missing" / "x.h5").string()}).find("does not exist"),
            std::string::npos);
  EXPECT_NE(message({(dir / "tracks.h5" / "x.h5").string()}).find("is a file, not a folder"),
            std::string::npos);
  EXPECT_NE(message({dir.string()}).find("is a folder"), std::string::npos);
  const std::string out = (dir / "bed.h5").string();
  EXPECT_NE(message({out, out}).find("two outputs"), std::string::npos);
  // Refused claims touch nothing.
  EXPECT_EQ(Names(dir), std::vector<std::string>{"tracks.h5"});
  EXPECT_EQ(message({out, ""}), "");
}

// Issue 31, item 4a: the names a job writes beside its output are claimed with it: another run
// cannot take `run.h5.checkpoint.h5` as its output, nor one run a CSV named like a sidecar.
TEST(OutputClaim, SidecarNamesAreClaimedWithTheOutput) {
  const fs::path dir = Folder("sidecars");
  const std::string out = (dir / "run.h5").string();
  const OutputClaim held({out}, {});
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    int code = 0;
    for (const char* suffix : kSidecarSuffixes) {
      try {
        const OutputClaim second({out + suffix}, {});
        code = 11;  // not refused
      } catch (const InputError& e) {
        if (std::string(e.what()).find("another chutelab run") == std::string::npos) code = 12;
      }
    }
    ::_exit(code);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "11: a sidecar name was taken, 12: another message";
  const std::string bed = (dir / "b.h5").string();
  try {
    const OutputClaim both({bed, bed + ".config.yaml"}, {});
    ADD_FAILURE() << "a CSV named like the product's config sidecar was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("written beside " + bed), std::string::npos) << e.what();
  }
}

TEST(OutputClaim, UnwritableFolderIsInputError) {
  // Root may write anywhere on a normal file system; /proc refuses everyone.
  const std::string out = ::geteuid() == 0 ? "/proc/chutelab_x.h5" : "/x.h5";
  EXPECT_THROW(OutputClaim({out}, {}), InputError);
}

TEST(OutputClaim, RemovesTemporariesOfDeadRunsOnItsOutputOnly) {
  const fs::path dir = Folder("stale");
  // pid 0x7ffffff0 is above pid_max: no such process.
  const std::string dead = ".tmp.2147483632.0.run.h5",
                    dead_sidecar = ".tmp.2147483632.1.run.h5.xdmf";
  const std::string alive = ".tmp." + std::to_string(::getpid()) + ".0.run.h5";
  const std::string other = ".tmp.2147483632.0.other.h5";
  for (const auto& name : {dead, dead_sidecar, alive, other})
    WriteFileAtomically((dir / name).string(), "x");
  {
    const OutputClaim claim({(dir / "run.h5").string()}, {});
    EXPECT_FALSE(fs::exists(dir / dead));
    EXPECT_FALSE(fs::exists(dir / dead_sidecar));
    EXPECT_TRUE(fs::exists(dir / alive));
    EXPECT_TRUE(fs::exists(dir / other));
  }
}

TEST(OutputFolderClaim, AFileOrAnInputIsRefusedAndANewFolderIsCreatedAndLocked) {
  const fs::path dir = Folder("folder");
  const std::string file = (dir / "run.h5").string();
  WriteFileAtomically(file, "x");
  EXPECT_THROW(OutputFolderClaim(file, {}), InputError);
  EXPECT_THROW(OutputFolderClaim((dir / "run.h5" / "sub").string(), {}), InputError);
  EXPECT_THROW(OutputFolderClaim(dir.string(), {dir.string()}), InputError);
  EXPECT_FALSE(fs::exists(dir / "new"));
  {
    const OutputFolderClaim claim((dir / "new" / "deeper").string() + "/", {});
    EXPECT_TRUE(fs::is_directory(dir / "new" / "deeper"));
    EXPECT_TRUE(fs::exists(dir / "new" / ".deeper.lock"));
  }
  EXPECT_FALSE(fs::exists(dir / "new" / ".deeper.lock"));
}

// Issue 31 row 6: a product and its sidecar renamed together, or neither.
TEST(CommitGroup, RenamesTheSetTogetherOrLeavesTheOldOne) {
  const fs::path dir = Folder("group");
  WriteFileAtomically((dir / "p.h5").string(), "old product");
  WriteFileAtomically((dir / "p.csv").string(), "old csv");
  {
    CommitGroup set;
    WriteFileAtomically((dir / "p.h5").string(), "new product");
    EXPECT_EQ(Slurp(dir / "p.h5"), "old product") << "renamed before the set was complete";
    // The sidecar fails: the set is dropped.
  }
  EXPECT_EQ(Names(dir), (std::vector<std::string>{"p.csv", "p.h5"})) << "a temporary left";
  EXPECT_EQ(Slurp(dir / "p.h5"), "old product");
  {
    CommitGroup set;
    WriteFileAtomically((dir / "p.h5").string(), "new product");
    WriteFileAtomically((dir / "p.csv").string(), "new csv");
    set.Commit();
    WriteFileAtomically((dir / "later.txt").string(), "after the group: on its own");
  }
  EXPECT_EQ(Slurp(dir / "p.h5"), "new product");
  EXPECT_EQ(Slurp(dir / "p.csv"), "new csv");
  EXPECT_EQ(Names(dir), (std::vector<std::string>{"later.txt", "p.csv", "p.h5"}));
}

// Issue 31 row 6: a folder's set staged and put in place whole, or not at all.
TEST(StagedFolder, CommitPutsTheSetInPlaceAndAnUncommittedOneLeavesTheOldSet) {
  const fs::path dir = Folder("staged");
  WriteFileAtomically((dir / "truth.csv").string(), "old truth");
  WriteFileAtomically((dir / "frame_0.png").string(), "old frame");
  WriteFileAtomically((dir / "fig.png").string(), "old figure");
  {  // failed or stopped: nothing of the new set appears
    const StagedFolder staged(dir.string());
    WriteFileAtomically(staged.path() + "/truth.csv", "new truth");
    WriteFileAtomically(staged.path() + "/frame_1.png", "new frame");
  }
  EXPECT_EQ(Names(dir), (std::vector<std::string>{"fig.png", "frame_0.png", "truth.csv"}));
  EXPECT_EQ(Slurp(dir / "truth.csv"), "old truth");
  {  // a stop before the commit moves nothing
    StagedFolder staged(dir.string());
    WriteFileAtomically(staged.path() + "/truth.csv", "new truth");
    RequestStopForTesting(SIGTERM);
    EXPECT_THROW(staged.Commit(), Cancelled);
    RequestStopForTesting(0);
  }
  EXPECT_EQ(Slurp(dir / "truth.csv"), "old truth");
  // An older, longer render's frames 1 and 2 beside the new set's frame 0.
  fs::create_directories(dir / "cam1");
  for (const char* name : {"00000.png", "00001.png", "00002.png", "sketch.png"}) {
    WriteFileAtomically((dir / "cam1" / name).string(), "old");
  }
  StagedFolder staged(dir.string());
  fs::create_directories(staged.path() + "/cam1");
  WriteFileAtomically(staged.path() + "/cam1/00000.png", "new cam1 frame");
  WriteFileAtomically(staged.path() + "/truth.csv", "new truth");
  staged.Commit({"fig.png", "truth.csv"});  // fig.png belongs to the set but was not drawn
  EXPECT_EQ(Slurp(dir / "truth.csv"), "new truth");
  EXPECT_EQ(Slurp(dir / "cam1" / "00000.png"), "new cam1 frame");
  EXPECT_FALSE(fs::exists(dir / "fig.png"));
  EXPECT_EQ(Slurp(dir / "frame_0.png"), "old frame");  // not a member: left
  // The old set's frames numbered as the new ones are gone; an image named otherwise stays.
  EXPECT_EQ(Names(dir / "cam1"), (std::vector<std::string>{"00000.png", "sketch.png"}));
}

TEST(StopFlag, ReportProgressStopsOnceASignalWasCaught) {
  RequestStopForTesting(SIGTERM);
  EXPECT_TRUE(StopRequested());
  EXPECT_EQ(StopSignal(), SIGTERM);
  EXPECT_THROW(ReportProgress({}, {"work", 1, 2, ""}), Cancelled);
  RequestStopForTesting(0);
  EXPECT_NO_THROW(ReportProgress({}, {"work", 1, 2, ""}));
}

TEST(StopFlag, SigtermSetsTheFlagInsteadOfEndingTheProcess) {
  InstallStopHandlers();
  ::raise(SIGTERM);
  EXPECT_EQ(StopSignal(), SIGTERM);
  RequestStopForTesting(0);
  std::signal(SIGTERM, SIG_DFL);
  std::signal(SIGINT, SIG_DFL);
}

}  // namespace
}  // namespace chutelab
