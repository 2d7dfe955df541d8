// Error types shared by every module. Bad user input or a bad file throws InputError (the CLI
// prints its one line and exits 2); a failing system call or library throws IoError; a broken
// programmer invariant throws InternalError through CHUTELAB_CHECK (exit 1).
#pragma once

#include <stdexcept>
#include <string>

namespace chutelab {

// Bad input: the message names the file, key or frame at fault.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A file that exists and is well-formed could not be read or written (disk, permissions, HDF5).
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A violated invariant: a bug in chutelab, never the user's fault.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

// The user asked long work to stop through a progress callback.
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("cancelled") {}
};

namespace internal {
[[noreturn]] void ThrowCheckFailure(const char* expr, const char* file, int line,
                                    const std::string& message);
}  // namespace internal

}  // namespace chutelab

// CHUTELAB_CHECK(n > 0, "window count") throws InternalError naming the expression and place.
#define CHUTELAB_CHECK(cond, ...)                                          \
  do {                                                                     \
    if (!(cond)) {                                                         \
      ::chutelab::internal::ThrowCheckFailure(#cond, __FILE__, __LINE__,   \
                                              ::std::string{__VA_ARGS__}); \
    }                                                                      \
  } while (false)
