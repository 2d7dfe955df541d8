// Safe outputs: a product appears at its final name complete or not at all, one run writes an
// output at a time, and SIGINT/SIGTERM stop long work at a safe point.
//
//   OutputClaim claim({args.out, args.csv}, inputs);  // before any work: checks, then locks
//   AtomicFile target(args.out);
//   H5File file = H5File::Create(target.temp_path());
//   ... file.Close();
//   target.Commit();  // fsync, rename over args.out; without it the temporary is removed
#pragma once

#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace chutelab {

// A file written under a temporary name in its final folder (`.tmp.<pid>.<n>.<name>`, so
// the extension that image writers go by is kept), renamed over the final name on Commit().
// A kill at any moment leaves the old file or the new one at the final name, never a part.
class AtomicFile {
 public:
  // kAlone: Commit() renames at once even while a CommitGroup is alive (a checkpoint written
  // during the work whose product and sidecars the group commits).
  enum class Join { kGroup, kAlone };
  explicit AtomicFile(std::string path, Join join = Join::kGroup);
  ~AtomicFile();  // removes the temporary if it was not committed
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }
  // Flushes the temporary to disk, renames it over path() and flushes the folder entry.
  // Throws IoError naming path() if the temporary is missing or the rename fails.
  void Commit();

 private:
  std::string path_, temp_path_;
  Join join_;
  bool committed_ = false;
};

// A product and its sidecars (`.config.yaml`, CSV) committed as one set: while a CommitGroup
// is alive, AtomicFile::Commit() flushes its temporary and leaves the rename to the group, whose
// Commit() renames them back to back once every file is complete (not at all after SIGINT or
// SIGTERM: Cancelled). A group destroyed uncommitted removes the temporaries: a run that fails
// or is stopped while writing its set leaves the old set whole, never a new product beside the
// old CSV. Only the renames themselves (microseconds) can be cut by SIGKILL. One group at a
// time per process, on the thread that commits.
class CommitGroup {
 public:
  CommitGroup();
  ~CommitGroup();
  CommitGroup(const CommitGroup&) = delete;
  CommitGroup& operator=(const CommitGroup&) = delete;
  void Commit();  // throws IoError naming the file that could not be renamed

 private:
  friend class AtomicFile;
  std::vector<std::pair<std::string, std::string>> pending_;  // temporary, final name
};

// Writes `text` to `path` through an AtomicFile.
void WriteFileAtomically(const std::string& path, const std::string& text);

// Why `name` (a camera name, anything read from a file that becomes a file or folder name) is
// not one plain path component: empty, "." or "..", or holding '/', a NUL or a control
// character. Empty if it is one.
std::string PathComponentProblem(std::string_view name);

// Why `path` cannot name an output: empty, or a file name so long that the temporaries and
// sidecars written beside it (".tmp.<pid>.<n>.<name>.checkpoint.h5") would not fit in a
// file name (255 bytes). Empty if it can.
std::string OutputNameProblem(const std::string& path);

// A scratch file in `folder` that no name points to (created and unlinked at once): the
// system frees it on any exit, SIGKILL included. Throws IoError naming the folder.
std::FILE* OpenScratchFile(const std::string& folder);

// An advisory lock (fcntl) on `<folder>/.<name>.lock` for one output path. A second run on the
// same output throws InputError naming the path and the other run's process id. The lock file
// is removed when the lock is released; the kernel releases the lock itself if the run dies.
class OutputLock {
 public:
  explicit OutputLock(const std::string& path);
  ~OutputLock();
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;

 private:
  std::string lock_path_;
  int fd_ = -1;
};

// The files a job writes beside an output `X`: `X.config.yaml` (every job), `X.xdmf` and
// `X.checkpoint.h5` (dem). They are locked with it, so no other run takes one as its output.
inline constexpr const char* kSidecarSuffixes[] = {".config.yaml", ".xdmf", ".checkpoint.h5"};

// What a run checks and claims before any work. Outputs that are empty strings are skipped.
// Each output must lie in an existing, writable folder, must not be a folder itself, must not
// name an input, another output or another output's sidecar (InputError naming the path). Then
// every output and its sidecar names are locked and temporaries left by killed runs on it are
// removed.
class OutputClaim {
 public:
  OutputClaim(const std::vector<std::string>& outputs, const std::vector<std::string>& inputs);
  ~OutputClaim();

 private:
  std::vector<std::unique_ptr<OutputLock>> locks_;
};

// The same for an output folder (render, compare): it may exist (a folder, writable) or be
// creatable in a writable parent, and must not be an input (InputError naming the path). Then it
// is created and locked as one output (`<parent>/.<name>.lock`), so two runs cannot mix files.
class OutputFolderClaim {
 public:
  OutputFolderClaim(const std::string& folder, const std::vector<std::string>& inputs);
  ~OutputFolderClaim();

 private:
  std::unique_ptr<OutputLock> lock_;
};

// A folder's new set of files (render's frames and truth, compare's report), written under
// `<folder>/.staging` and moved into the folder only by Commit(): a run that fails, is stopped or
// fills the disk leaves the old set as it was and removes its staging folder (a killed run's is
// removed by the next run, which holds the folder's claim). Commit moves images first and every
// other file (truth tables, configs, summaries) after them, so a reader who sees the new truth
// sees the new frames; only the renames themselves (milliseconds) can be cut by SIGKILL. Images
// of the old set numbered as the new set's are (frames 30-47 of an older, longer render in a
// folder where this one wrote 00000.png-00029.png) are removed once the new set is in place;
// other files the new set does not have are left, unless named in Commit's `members`.
class StagedFolder {
 public:
  explicit StagedFolder(const std::string& folder);  // once the folder is claimed
  ~StagedFolder();
  StagedFolder(const StagedFolder&) = delete;
  StagedFolder& operator=(const StagedFolder&) = delete;

  const std::string& path() const { return staging_; }  // write the new set here
  // Throws Cancelled if SIGINT/SIGTERM came (nothing is moved), IoError naming the file that
  // could not be moved. `members` (paths relative to the
  // folder) are the set's possible files: those this run did not stage are removed.
  void Commit(const std::vector<std::string>& members = {});

 private:
  std::string folder_, staging_;
};

// SIGINT and SIGTERM set a stop flag (a second signal ends the process at once). Long loops
// poll StopRequested() or go through ReportProgress, which throws Cancelled once it is set.
void InstallStopHandlers();
bool StopRequested();
int StopSignal();  // the signal that set the flag, 0 if none
// For tests: sets or clears the flag as a signal would.
void RequestStopForTesting(int signal);

}  // namespace chutelab
