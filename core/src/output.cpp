#include "chutelab/core/output.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include "chutelab/core/error.h"

namespace chutelab {

namespace fs = std::filesystem;

namespace {

std::string FolderOf(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

std::string NameOf(const std::string& path) { return fs::path(path).filename().string(); }

// Test-only hook (docs/cli.md): CHUTELAB_TEST_COMMIT_DELAY_MS=N announces each commit on stderr
// and pauses N ms before its rename, so kill tests can hit a complete product not yet in place.
int CommitDelayMs() {
  static const int ms = [] {
    const char* text = std::getenv("CHUTELAB_TEST_COMMIT_DELAY_MS");
    return text ? std::atoi(text) : 0;
  }();
  return ms;
}

// The hook itself: announces the commit of `what` and waits, if asked.
void TestHookBeforeCommit(const std::string& what) {
  if (CommitDelayMs() <= 0) return;
  std::fprintf(stderr, "chutelab test hook: committing %s\n", what.c_str());
  std::this_thread::sleep_for(std::chrono::milliseconds(CommitDelayMs()));
}

void SyncPath(const std::string& path, bool folder) {
  const int fd = ::open(path.c_str(), (folder ? O_DIRECTORY : 0) | O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;  // a folder that cannot be opened read-only: the rename still stands
  ::fsync(fd);
  ::close(fd);
}

bool ProcessAlive(long pid) {
  return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM);
}

// Temporaries ".tmp.<pid>.<n>.<name...>" for `name` or its sidecars left by runs that died.
void RemoveStaleTemporaries(const std::string& path) {
  const std::string folder = FolderOf(path), name = NameOf(path);
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string file = entry.path().filename().string();
    if (file.rfind(".tmp.", 0) != 0) continue;
    char* end = nullptr;
    const long pid = std::strtol(file.c_str() + 5, &end, 10);
    if (*end != '.') continue;
    const std::size_t dot = file.find('.', static_cast<std::size_t>(end - file.c_str()) + 1);
    if (dot == std::string::npos || file.compare(dot + 1, name.size(), name) != 0) continue;
    if (ProcessAlive(pid)) continue;
    fs::remove(entry.path(), ec);
  }
}

volatile std::sig_atomic_t g_stop_signal = 0;

void OnStopSignal(int signal) {
  if (g_stop_signal != 0) {  // a second signal: stop now
    std::signal(signal, SIG_DFL);
    std::raise(signal);
    return;
  }
  g_stop_signal = signal;
}

bool SamePath(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

void CheckNotInput(const std::string& output, const std::vector<std::string>& inputs) {
  for (const std::string& input : inputs) {
    if (!input.empty() && SamePath(output, input)) {
      throw InputError(output + ": this output is also an input; give another output name");
    }
  }
}

}  // namespace

AtomicFile::AtomicFile(std::string path, Join join) : path_(std::move(path)), join_(join) {
  static std::atomic<int> counter{0};
  const fs::path p(path_);
  temp_path_ =
      (p.parent_path() / fmt::format(".tmp.{}.{}.{}", ::getpid(), counter++, NameOf(path_)))
          .string();
}

AtomicFile::~AtomicFile() {
  if (!committed_) ::unlink(temp_path_.c_str());
}

namespace {
CommitGroup* g_commit_group = nullptr;  // the set being written, if any
}  // namespace

void AtomicFile::Commit() {
  CHUTELAB_CHECK(!committed_, "an AtomicFile is committed once");
  SyncPath(temp_path_, false);
  if (g_commit_group != nullptr && join_ == Join::kGroup) {  // renamed with the rest of the set
    g_commit_group->pending_.emplace_back(temp_path_, path_);
    committed_ = true;
    return;
  }
  TestHookBeforeCommit(path_);
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    throw IoError(fmt::format("{}: cannot write ({})", path_, std::strerror(errno)));
  }
  committed_ = true;
  SyncPath(FolderOf(path_), true);
}

CommitGroup::CommitGroup() {
  CHUTELAB_CHECK(g_commit_group == nullptr, "one CommitGroup at a time");
  g_commit_group = this;
}

CommitGroup::~CommitGroup() {
  g_commit_group = nullptr;
  for (const auto& [temp, final_name] : pending_) ::unlink(temp.c_str());
}

void CommitGroup::Commit() {
  g_commit_group = nullptr;  // what follows commits on its own
  if (StopRequested()) throw Cancelled();
  if (!pending_.empty()) TestHookBeforeCommit(pending_.front().second);
  std::set<std::string> folders;
  while (!pending_.empty()) {
    const auto [temp, final_name] = pending_.front();
    if (std::rename(temp.c_str(), final_name.c_str()) != 0) {
      throw IoError(fmt::format("{}: cannot write ({})", final_name, std::strerror(errno)));
    }
    pending_.erase(pending_.begin());
    folders.insert(FolderOf(final_name));
  }
  for (const std::string& folder : folders) SyncPath(folder, true);
}

void WriteFileAtomically(const std::string& path, const std::string& text) {
  AtomicFile target(path);
  {
    std::ofstream out(target.temp_path(), std::ios::binary);
    if (!out) throw IoError(path + ": cannot write");
    out << text;
    out.close();
    if (!out) throw IoError(path + ": write failed (disk full?)");
  }
  target.Commit();
}

std::string PathComponentProblem(std::string_view name) {
  if (name.empty()) return "is empty";
  if (name == "." || name == "..") return "must not be '.' or '..'";
  for (const char c : name) {
    if (c == '/') return "must be a plain name, without '/'";
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      return "must not hold control characters";
    }
  }
  return "";
}

std::string OutputNameProblem(const std::string& path) {
  if (path.empty()) return "an output name is empty";
  // ".tmp." + pid + "." + counter + "." + name + ".checkpoint.h5" within NAME_MAX (255).
  constexpr std::size_t kLongest = 255 - 48;
  const std::size_t length = fs::path(path).filename().string().size();
  if (length > kLongest) {
    return fmt::format(
        "{}: the file name is {} bytes, longer than the {} that leave room for "
        "the temporaries written beside it",
        path, length, kLongest);
  }
  return "";
}

std::FILE* OpenScratchFile(const std::string& folder) {
  std::string pattern = (fs::path(folder.empty() ? "." : folder) / ".tmp.scratch.XXXXXX").string();
  const int fd = ::mkstemp(pattern.data());
  if (fd < 0) {
    throw IoError(
        fmt::format("{}: cannot create a scratch file ({})", folder, std::strerror(errno)));
  }
  ::unlink(pattern.c_str());
  std::FILE* file = ::fdopen(fd, "w+b");
  if (!file) {
    ::close(fd);
    throw IoError(folder + ": cannot open a scratch file");
  }
  return file;
}

OutputLock::OutputLock(const std::string& path)
    : lock_path_((fs::path(FolderOf(path)) / ("." + NameOf(path) + ".lock")).string()) {
  for (int attempt = 0; attempt < 10; ++attempt) {
    // Never through a link: a planted `.name.lock` pointing elsewhere must not be written.
    fd_ = ::open(lock_path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
    if (fd_ < 0 && errno == ELOOP) {
      throw InputError(
          fmt::format("{}: the lock file {} is a symbolic link; remove it", path, lock_path_));
    }
    if (fd_ < 0) {
      throw InputError(fmt::format("{}: cannot create files in folder '{}' ({})", path,
                                   FolderOf(path), std::strerror(errno)));
    }
    struct stat opened {};
    if (::fstat(fd_, &opened) == 0 && S_ISREG(opened.st_mode) && opened.st_nlink == 0) {
      ::close(fd_);  // removed by the previous holder since our open: take the new one
      fd_ = -1;
      continue;
    }
    if (::fstat(fd_, &opened) != 0 || !S_ISREG(opened.st_mode) || opened.st_nlink != 1) {
      ::close(fd_);
      fd_ = -1;
      throw InputError(fmt::format(
          "{}: the lock file {} is not a plain file of its own (a device, or a hard link to "
          "another file); remove it",
          path, lock_path_));
    }
    struct flock lock {};
    lock.l_type = F_WRLCK;
    lock.l_whence = SEEK_SET;
    if (::fcntl(fd_, F_SETLK, &lock) != 0) {
      struct flock holder {};
      holder.l_type = F_WRLCK;
      holder.l_whence = SEEK_SET;
      const bool known = ::fcntl(fd_, F_GETLK, &holder) == 0 && holder.l_type != F_UNLCK;
      ::close(fd_);
      fd_ = -1;
      throw InputError(fmt::format("{}: another chutelab run (pid {}) is writing this output", path,
                                   known ? std::to_string(holder.l_pid) : "unknown"));
    }
    // The previous holder may have removed the file between our open and our lock: then the
    // lock is on a name nobody else sees, so take it again on the current file.
    struct stat held {
    }, named{};
    if (::fstat(fd_, &held) == 0 && ::stat(lock_path_.c_str(), &named) == 0 &&
        held.st_ino == named.st_ino && held.st_dev == named.st_dev) {
      const std::string pid = std::to_string(::getpid()) + "\n";
      if (::ftruncate(fd_, 0) == 0) {
        [[maybe_unused]] const ssize_t n = ::pwrite(fd_, pid.data(), pid.size(), 0);
      }
      return;
    }
    ::close(fd_);
    fd_ = -1;
  }
  throw IoError(lock_path_ + ": the lock file keeps changing");
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  ::unlink(lock_path_.c_str());  // while still locked, so no other run holds a removed name
  ::close(fd_);
}

OutputClaim::OutputClaim(const std::vector<std::string>& outputs,
                         const std::vector<std::string>& inputs) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const std::string& out = outputs[i];
    if (out.empty()) continue;
    if (const std::string problem = OutputNameProblem(out); !problem.empty()) {
      throw InputError(problem);
    }
    std::error_code ec;
    if (fs::is_directory(out, ec)) {
      throw InputError(out + ": is a folder; give the name of the file to write");
    }
    // The product replaces `out` by a rename: a device or a FIFO there (`--out /dev/null` as
    // root) would be replaced by a plain file.
    if (const fs::file_status st = fs::status(out, ec);
        fs::exists(st) && !fs::is_regular_file(st)) {
      throw InputError(out + ": is a device, FIFO or socket, not a file; give a file name");
    }
    const std::string folder = FolderOf(out);
    if (!fs::exists(folder, ec)) throw InputError(out + ": folder '" + folder + "' does not exist");
    if (!fs::is_directory(folder, ec)) {
      throw InputError(out + ": '" + folder + "' is a file, not a folder");
    }
    if (::access(folder.c_str(), W_OK | X_OK) != 0) {
      throw InputError(out + ": folder '" + folder + "' is not writable");
    }
    CheckNotInput(out, inputs);
    for (std::size_t j = 0; j < outputs.size(); ++j) {
      if (j == i || outputs[j].empty()) continue;
      if (j < i && SamePath(out, outputs[j])) {
        throw InputError(out + ": given as two outputs of one run");
      }
      for (const char* suffix : kSidecarSuffixes) {
        if (SamePath(out, outputs[j] + suffix)) {
          throw InputError(out + ": is the name of the file written beside " + outputs[j]);
        }
      }
    }
  }
  for (const std::string& out : outputs) {
    if (out.empty()) continue;
    locks_.push_back(std::make_unique<OutputLock>(out));
    for (const char* suffix : kSidecarSuffixes) {
      locks_.push_back(std::make_unique<OutputLock>(out + suffix));
    }
    RemoveStaleTemporaries(out);
  }
}

OutputClaim::~OutputClaim() = default;

OutputFolderClaim::OutputFolderClaim(const std::string& folder,
                                     const std::vector<std::string>& inputs) {
  std::error_code ec;
  if (fs::exists(folder, ec)) {
    if (!fs::is_directory(folder, ec)) {
      throw InputError(folder + ": is a file; this output is a folder");
    }
    if (::access(folder.c_str(), W_OK | X_OK) != 0) {
      throw InputError(folder + ": folder is not writable");
    }
  } else {
    // The nearest existing ancestor must be a writable folder (the rest is created).
    fs::path parent = fs::absolute(folder, ec).parent_path();
    while (!parent.empty() && !fs::exists(parent, ec)) parent = parent.parent_path();
    if (!fs::is_directory(parent, ec)) {
      throw InputError(folder + ": '" + parent.string() + "' is a file, not a folder");
    }
    if (::access(parent.c_str(), W_OK | X_OK) != 0) {
      throw InputError(folder + ": folder '" + parent.string() + "' is not writable");
    }
  }
  CheckNotInput(folder, inputs);
  fs::create_directories(folder, ec);
  if (ec) throw IoError(fmt::format("{}: cannot create folder: {}", folder, ec.message()));
  // The lock sits beside the folder, named after it ("out/" and "out/." name "out").
  fs::path name = fs::absolute(folder).lexically_normal();
  if (name.filename().empty()) name = name.parent_path();
  lock_ = std::make_unique<OutputLock>(name.string());
}

OutputFolderClaim::~OutputFolderClaim() = default;

namespace {

bool IsImageName(const std::string& name) {
  const std::string ext = fs::path(name).extension().string();
  return ext == ".png" || ext == ".tif" || ext == ".tiff" || ext == ".bmp";
}

// "cam1/00012.png" -> "cam#/#.png": names of one numbered sequence share it.
std::string NumberingOf(const std::string& name) {
  std::string out;
  for (std::size_t i = 0; i < name.size(); ++i) {
    const bool digit = name[i] >= '0' && name[i] <= '9';
    if (!digit) {
      out += name[i];
    } else if (i == 0 || !(name[i - 1] >= '0' && name[i - 1] <= '9')) {
      out += '#';
    }
  }
  return out;
}

}  // namespace

StagedFolder::StagedFolder(const std::string& folder)
    : folder_(folder), staging_((fs::path(folder) / ".staging").string()) {
  std::error_code ec;
  fs::remove_all(staging_, ec);  // a killed run's
  if (ec) throw IoError(fmt::format("{}: cannot remove: {}", staging_, ec.message()));
  fs::create_directories(staging_, ec);
  if (ec) throw IoError(fmt::format("{}: cannot create folder: {}", staging_, ec.message()));
}

StagedFolder::~StagedFolder() {
  std::error_code ec;
  fs::remove_all(staging_, ec);
}

void StagedFolder::Commit(const std::vector<std::string>& members) {
  if (StopRequested()) throw Cancelled();  // a stop during the last steps is not swallowed
  TestHookBeforeCommit(folder_);
  std::vector<fs::path> files, others;  // images first, then the rest
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(staging_, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    (IsImageName(it->path().string()) ? files : others).push_back(it->path());
  }
  if (ec) throw IoError(fmt::format("{}: cannot list: {}", staging_, ec.message()));
  std::sort(files.begin(), files.end());
  std::sort(others.begin(), others.end());
  files.insert(files.end(), others.begin(), others.end());
  std::set<std::string> folders, moved;
  for (const fs::path& from : files) {
    const fs::path relative = fs::relative(from, staging_);
    moved.insert(relative.lexically_normal().string());
    const fs::path to = fs::path(folder_) / relative;
    fs::create_directories(to.parent_path(), ec);
    if (!ec) fs::rename(from, to, ec);
    if (ec) throw IoError(fmt::format("{}: cannot put in place: {}", to.string(), ec.message()));
    folders.insert(to.parent_path().string());
  }
  for (const std::string& member : members) {
    if (moved.count(fs::path(member).lexically_normal().string())) continue;
    fs::remove(fs::path(folder_) / member, ec);
  }
  // Older frames beside the new ones: images in a folder this set wrote images to, numbered
  // the way its images are, that it did not write.
  std::set<std::string> numbering;  // folder/name with every run of digits as '#'
  for (const std::string& name : moved) {
    if (IsImageName(name)) numbering.insert(NumberingOf(name));
  }
  std::vector<fs::path> older;
  for (const std::string& f : folders) {
    for (auto it = fs::directory_iterator(f, ec); !ec && it != fs::directory_iterator();
         it.increment(ec)) {
      const std::string relative = fs::relative(it->path(), folder_).lexically_normal().string();
      if (!it->is_regular_file() || !IsImageName(relative) || moved.count(relative)) continue;
      if (numbering.count(NumberingOf(relative))) older.push_back(it->path());
    }
  }
  for (const fs::path& file : older) fs::remove(file, ec);
  for (const std::string& f : folders) SyncPath(f, true);
}

void InstallStopHandlers() {
  struct sigaction action {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

bool StopRequested() { return g_stop_signal != 0; }
int StopSignal() { return g_stop_signal; }
void RequestStopForTesting(int signal) { g_stop_signal = signal; }

}  // namespace chutelab
