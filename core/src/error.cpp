#include "chutelab/core/error.h"

#include <fmt/format.h>

namespace chutelab::internal {

void ThrowCheckFailure(const char* expr, const char* file, int line, const std::string& message) {
  throw InternalError(fmt::format("internal check failed: {} at {}:{}{}{}", expr, file, line,
                                  message.empty() ? "" : ": ", message));
}

}  // namespace chutelab::internal
